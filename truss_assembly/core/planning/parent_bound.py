"""Lower bounds of a First_Milestone candidate's J per parent (Table 3, eq. 15).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); positions
m, burns m/s, J (eq. 15) in m/s, norms of Phi12 in s. See docs/planning.md (lazy
candidates).

For a parent milestone p (position r, arrival velocity v, grid index m) and a flight of q
steps, the departure burn that reaches x_rand = x is (eq. 9)

    dV^- = Phi12^-1 (x - y_q),     y_q = Phi11 r + Phi12 v,

y_q being the parent's coasting position after q steps without a burn. As x - y_q = Phi12
dV^-, ``|dV^-|_1 >= |x - y_q|_1 / |Phi12|_1`` (induced 1-norm: the largest column sum of
|Phi12|) and ``|dV^-|_2 >= |x - y_q|_2 / s`` with ``s = sqrt(|Phi12|_1 |Phi12|_inf)`` >= the
largest singular value. The pool's flight columns are cut into blocks of ``BLOCK``
consecutive ones; per block a box (centre c, half-widths h) holds every y_q of a column
whose J can be finite, n1 and n2 bound their |Phi12|_1 and s, and b their J without the
burn (cost-to-come + k t, ``MilestonePools.base_cost``). With the per-axis gaps d_i =
max(0, |x_i - c_i| - h_i) to the box, every candidate of the block has

    J >= b + (d_1 + d_2 + d_3) / n1,

and none passes eq. 12 when |d|_2 / n2 > Delta V_max. The bound of a parent is the least
over its blocks (inf: no candidate with a finite J); its *coarse* bound, the same with one
box over all the columns, is below it and costs a block's work: the search takes coarse
bounds for all (x_rand, parent) pairs and refines only those below a threshold. They let
the search evaluate exactly only the parents whose bound is below a J already reached
(TreeSearch), with the same answer as evaluating all of them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ParentBounds", "BLOCK"]

# flight columns per bound block (16: the least CPU time per Table 7 row at dt 0.5, 1, 2 s
# of 4, 8, 16 and 32)
BLOCK = 16
# rounding allowance (m, m/s, relative): boxes are widened and the bound lowered by this
# much, so it stays below the J and |dV| the search computes in floating point (their
# rounding is ~1e-15 relative)
_SLACK = 1e-9


class ParentBounds:
    """Per milestone (row i = milestone i of the tree) and block of its pool's flight
    columns: ``centre`` and ``half`` (3, N, B) m -- the box of the coasting positions --,
    ``inv_norm_1`` and ``inv_norm_2`` (N, B) 1/s, ``base`` least J without the burn (N, B)
    m/s (inf: an empty block)."""

    def __init__(self, capacity: int, width: int):
        self.n_blocks = n_blocks = max(1, -(-width // BLOCK))
        self.width = width
        # per block (last axis) and, with one box over all columns, coarse (last axis 1)
        self.fine = _Boxes(capacity, n_blocks)
        self.coarse = _Boxes(capacity, 1)
        # the compiled bounds (pick_kernel: the same operations, point by point), set by
        # the search when it uses the compiled pick; None: numpy
        self.kernel = None

    def _grow(self, top: int) -> None:
        self.fine.grow(top)
        self.coarse.grow(top)

    def update(self, nodes: np.ndarray, grid, tree, pools) -> None:
        """Bounds of milestones ``nodes`` from their pools (``pools``: steps, base_cost,
        explicit-equation rows) and their states in ``tree``, on ``grid`` (a PlanGrid)."""
        nodes = np.asarray(nodes, int)
        n = len(nodes)
        if n == 0:
            return
        self._grow(int(nodes.max()) + 1)
        width, nb = self.width, self.n_blocks
        padded = nb * BLOCK
        base = np.full((n, padded), np.inf)
        base[:, :width] = pools.base_cost[nodes, :width]
        live = np.isfinite(base)
        cols = int(np.max(np.where(live.any(axis=0), np.arange(padded) + 1, 0)))
        blocks = -(-cols // BLOCK)
        self.fine.base[nodes] = np.inf
        self.coarse.base[nodes] = np.inf
        if blocks == 0:
            return
        cols = blocks * BLOCK
        use = min(cols, width)
        index = tree.grid_index[nodes]
        # y_q = G[m+q][:3] (G^-1[m] [r; v]) for the used columns (clipped past the grid's
        # end: those columns have J = inf, never read), component-major (n, 3, cols)
        epoch = np.einsum("nij,nj->ni", grid.stm_inv[index],
                          np.concatenate([tree.pos[nodes], tree.vel[nodes]], axis=1))
        at = np.minimum(index[:, None] + pools.steps[nodes, :use], grid.n_steps)
        drift = np.zeros((n, 3, cols))
        n_grid = grid.n_steps + 1
        if n_grid <= 3 * width:
            # few grid times: every node's coasting positions at every grid time as one
            # matrix product (component-major, as MilestonePools.ensure), then taken
            at_grid = epoch @ grid.stm_component_major[:, :3 * n_grid]        # (n, 3 n_grid)
            flat = ((np.arange(n) * (3 * n_grid))[:, None, None]
                    + (np.arange(3) * n_grid)[:, None] + at[:, None, :])
            drift[:, :, :use] = at_grid.take(flat)
        else:
            drift[:, :, :use] = np.matmul(
                grid._stm_pos.take(at, axis=0).reshape(n, use * 3, 6),
                epoch[:, :, None]).reshape(n, use, 3).transpose(0, 2, 1)
        row = pools.row[nodes]
        live = live[:, :cols].reshape(n, 1, blocks, BLOCK)
        drift = drift.reshape(n, 3, blocks, BLOCK)
        norms = []
        for table in (pools.rows.phi12_norm_1, pools.rows.phi12_norm_2):
            norm = np.zeros((n, cols))
            norm[:, :use] = table[row, :use]
            norms.append(norm.reshape(n, blocks, BLOCK))
        base = base[:, :cols].reshape(n, blocks, BLOCK)
        if self.kernel is not None:
            live = np.ascontiguousarray(live[:, 0])
            for boxes, shape in ((self.fine, (blocks, BLOCK)), (self.coarse, (1, cols))):
                self.kernel.set_boxes(
                    nodes.astype(np.int64), live.reshape(n, *shape),
                    drift.reshape(n, 3, *shape), norms[0].reshape(n, *shape),
                    norms[1].reshape(n, *shape), base.reshape(n, *shape), boxes.centre,
                    boxes.half, boxes.inv_norm_1, boxes.inv_norm_2, boxes.base, _SLACK)
            return
        self.fine.set(nodes, blocks, live, drift, norms, base)
        self.coarse.set(nodes, 1, live.reshape(n, 1, 1, cols), drift.reshape(n, 3, 1, cols),
                        [norm.reshape(n, 1, cols) for norm in norms],
                        base.reshape(n, 1, cols))

    def lower_bound(self, x_rand: np.ndarray, n_nodes: int, delta_v_max: float) -> np.ndarray:
        """(X, n_nodes): the coarse lower bound of every First_Milestone J from each of the
        first ``n_nodes`` milestones to each x_rand (X,3) m -- inf where no candidate can
        be finite (no flight time, or none passing eq. 12 with ``delta_v_max`` m/s)."""
        c = self.coarse
        if self.kernel is not None:
            return self.kernel.coarse_bounds(np.ascontiguousarray(x_rand, float), n_nodes,
                                             c.centre, c.half, c.inv_norm_1, c.inv_norm_2,
                                             c.base, float(delta_v_max), _SLACK)
        return c.bound(x_rand.T[:, :, None], c.centre[:, None, :n_nodes, 0],
                       c.half[:, None, :n_nodes, 0], c.inv_norm_1[None, :n_nodes, 0],
                       c.inv_norm_2[None, :n_nodes, 0], c.base[None, :n_nodes, 0],
                       delta_v_max)

    def refine(self, points: np.ndarray, nodes: np.ndarray, delta_v_max: float) -> np.ndarray:
        """(P,): the block-wise lower bound (>= the coarse one) of the First_Milestone J
        from milestones ``nodes`` (P,) to x_rand ``points`` (P,3) m."""
        f = self.fine
        if self.kernel is not None:
            return self.kernel.block_bounds(np.ascontiguousarray(points, float),
                                            np.ascontiguousarray(nodes, np.int64), f.centre,
                                            f.half, f.inv_norm_1, f.inv_norm_2, f.base,
                                            float(delta_v_max), _SLACK)
        return f.bound(points.T[:, :, None], f.centre[:, nodes], f.half[:, nodes],
                       f.inv_norm_1[nodes], f.inv_norm_2[nodes], f.base[nodes],
                       delta_v_max).min(axis=1)


class _Boxes:
    """Boxes of :class:`ParentBounds`, per milestone and block (``blocks`` per row):
    ``centre`` and ``half`` (3, N, B) m, ``inv_norm_1`` and ``inv_norm_2`` (N, B) 1/s,
    ``base`` (N, B) m/s (inf: an empty block)."""

    def __init__(self, capacity: int, blocks: int):
        self.centre = np.zeros((3, capacity, blocks))
        self.half = np.zeros((3, capacity, blocks))
        self.inv_norm_1 = np.zeros((capacity, blocks))
        self.inv_norm_2 = np.zeros((capacity, blocks))
        self.base = np.full((capacity, blocks), np.inf)

    def grow(self, top: int) -> None:
        if top <= self.base.shape[0]:
            return
        extra = max(top, 2 * self.base.shape[0]) - self.base.shape[0]
        nb = self.base.shape[1]
        for name in ("centre", "half"):
            setattr(self, name, np.concatenate([getattr(self, name),
                                                np.zeros((3, extra, nb))], axis=1))
        for name in ("inv_norm_1", "inv_norm_2"):
            setattr(self, name, np.concatenate([getattr(self, name), np.zeros((extra, nb))]))
        self.base = np.concatenate([self.base, np.full((extra, nb), np.inf)])

    def set(self, nodes, blocks: int, live, drift, norms, base) -> None:
        """Boxes of ``nodes`` (n,) from their columns cut in ``blocks``: ``live`` (n, 1, b,
        L) columns with a finite J, coasting positions ``drift`` (n, 3, b, L), the two
        norms of Phi12 ``norms`` (each (n, b, L)) and J without the burn ``base`` (n, b,
        L)."""
        hi = np.where(live, drift, -np.inf).max(axis=3)                   # (n, 3, b)
        lo = np.where(live, drift, np.inf).min(axis=3)
        empty = ~live[:, 0].any(axis=2)                                   # (n, b)
        hi[np.broadcast_to(empty[:, None], hi.shape)] = 0.0
        lo[np.broadcast_to(empty[:, None], lo.shape)] = 0.0
        centre = 0.5 * (hi + lo)
        half = np.maximum(hi - centre, centre - lo)
        self.centre[:, nodes, :blocks] = centre.transpose(1, 0, 2)
        self.half[:, nodes, :blocks] = (half * (1.0 + _SLACK) + _SLACK).transpose(1, 0, 2)
        for name, norm in (("inv_norm_1", norms[0]), ("inv_norm_2", norms[1])):
            worst = np.where(live[:, 0], norm, 0.0).max(axis=2)
            with np.errstate(divide="ignore"):
                getattr(self, name)[nodes, :blocks] = np.where(
                    empty, 0.0, 1.0 / (worst * (1.0 + _SLACK)))
        self.base[nodes, :blocks] = base.min(axis=2)

    @staticmethod
    def bound(points, centre, half, inv_norm_1, inv_norm_2, base,
              delta_v_max: float) -> np.ndarray:
        """The bound (module doc) of points (3, ...) against boxes ``centre``, ``half`` (3,
        ...), norms and bases (...), broadcast together: inf where eq. 12 fails in the
        whole box."""
        gap_1 = gap_2 = None
        for c in range(3):
            gap = np.abs(points[c] - centre[c])
            gap -= half[c]
            np.maximum(gap, 0.0, out=gap)                    # d_c, to the box
            if gap_1 is None:
                gap_1, gap_2 = gap.copy(), np.square(gap, out=gap)
            else:
                gap_1 += gap
                gap_2 += np.square(gap, out=gap)
        bound = gap_1
        bound *= inv_norm_1                                             # <= |dV^-|_1
        bound += base
        # eq. 12 fails everywhere in the box: |dV^-|_2 >= |d|_2 / n2 > Delta V_max
        np.sqrt(gap_2, out=gap_2)
        gap_2 *= inv_norm_2
        bound[gap_2 > delta_v_max + _SLACK] = np.inf
        bound *= 1.0 - _SLACK                                          # (bound >= 0)
        bound -= _SLACK
        return bound
