"""RandomTime pools: each milestone's flight times and explicit-equation terms (Table 3).

Frame and units: target LVLH; positions m, velocities and burns m/s, flight times as grid
steps of the request's :class:`~.grid.PlanGrid` (dt s each). See docs/planning.md.
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.planning.chunks import chunks_by_count, run_starts
from truss_assembly.core.planning.rows import ROW_BLOCK, ExplicitEquationRows

__all__ = ["MilestonePools"]


class MilestonePools:
    """RandomTime() of every milestone used as a parent, in per-tree arrays (row i =
    milestone i).

    A pool is the milestone's N_s flight times (grid steps uniform in [p_min, min(p_max,
    n_steps - j_i)] without repetition; all of them when fewer), drawn once when the
    milestone is first used, with the explicit-equation terms of each (eqs. 9-10, ``Phi =
    Phi(t_j, t_i) = G[j] G^-1[i]``): ``v_depart = K r1 + c`` with K = Phi12^-1, c = -K
    Phi11 r_i, and ``v_arrive = u + Phi22 v_depart`` with u = Phi21 r_i. Phi11 r_i and
    Phi21 r_i are the grid-table rows ``G[j] (G^-1[i][:, :3] r_i)`` -- one matrix-vector
    product for all flight times -- and K, Phi22 come from the milestone's
    :class:`~.rows.ExplicitEquationRows` row. Every query against the parent (each
    x_rand, the goal) then evaluates all N_s arcs with one small matrix product.

    Arrays, component-major ("structure of arrays", flight columns last) so the batched
    products run over contiguous memory: ``count`` (N,) flight times (-1: not computed),
    ``steps`` (N,Q), ``singular`` (N,Q), ``depart_offset`` = c - v_i (N,3,Q) (so dV^- = K
    r1 + depart_offset), ``arrive_offset`` = u (N,3,Q), ``base_cost`` (N,Q) the part of a
    first-milestone J that does not depend on x_rand (inf where the flight time is
    excluded), ``first_count`` (N,) one past its last finite column, ``row`` (N,) its
    explicit-equation row, ``plume_free`` (N,) no body within plume reach at its grid
    time; ``k_goal`` (rows, 3, Q) K r_goal per explicit-equation row (``has_k_goal``).
    """

    def __init__(self, grid, options, tree, rng, rows: ExplicitEquationRows,
                 max_steps: int, shared_rows: bool, capacity: int):
        self.grid = grid
        self.options = options
        self.tree = tree
        self.rng = rng
        self.rows = rows
        self.min_steps = rows.min_steps
        self.max_steps = max_steps
        self.width = width = rows.width
        self.shared_rows = shared_rows
        self.count = np.full(capacity, -1)
        # (a pool's rows are written when it is computed, count >= 0 -- the offsets only
        # up to its chunk's longest count, the columns beyond unset: no zeroing)
        self.steps = np.empty((capacity, width), int)
        self.depart_offset = np.empty((capacity, 3, width))
        self.base_cost = np.full((capacity, width), np.inf)
        # first-milestone columns end here (base_cost is inf from this column on: later
        # flight times leave no room for a goal connection -- pools are sorted by flight
        # time -- or the tree is at its depth limit)
        self.first_count = np.zeros(capacity, int)
        self.arrive_offset = np.empty((capacity, 3, width))
        self.singular = np.ones((capacity, width), bool)
        self.row = np.full(capacity, -1)
        # every departure burn from the milestone passes eq. 14 (PlanGrid.plume_free_around)
        self.plume_free = np.zeros(capacity, bool)
        self.k_goal = np.empty((len(rows.phi12_inv), 3, width))   # read where has_k_goal
        self.has_k_goal = np.zeros(len(rows.phi12_inv), bool)
        # the compiled pool terms (pick_kernel.pool_terms), set by the search when it
        # uses the compiled pick; None: numpy
        self.kernel = None

    def _grow(self, top: int) -> None:
        if top <= len(self.count):
            return
        extra = max(top, 2 * len(self.count)) - len(self.count)
        width = self.width
        self.count = np.concatenate([self.count, np.full(extra, -1)])
        self.steps = np.concatenate([self.steps, np.zeros((extra, width), int)])
        self.depart_offset = np.concatenate([self.depart_offset, np.zeros((extra, 3, width))])
        self.base_cost = np.concatenate([self.base_cost, np.full((extra, width), np.inf)])
        self.first_count = np.concatenate([self.first_count, np.zeros(extra, int)])
        self.arrive_offset = np.concatenate([self.arrive_offset, np.zeros((extra, 3, width))])
        self.singular = np.concatenate([self.singular, np.ones((extra, width), bool)])
        self.row = np.concatenate([self.row, np.full(extra, -1)])
        self.plume_free = np.concatenate([self.plume_free, np.zeros(extra, bool)])

    def ensure(self, nodes) -> None:
        """Compute the missing pools of milestones ``nodes``, all in one batch.

        The matrices K, Phi22 of a flight time depend only on the departure grid index
        m and the flight steps, not on the milestone: when a milestone's pool is every
        admissible flight time (no random draw) its row is shared by all milestones at
        the same m and computed once per request (or kept by the Planner)."""
        grid, tree, rows_table = self.grid, self.tree, self.rows
        p_min, width = self.min_steps, self.width
        nodes = np.asarray(nodes)
        self._grow(int(nodes.max()) + 1 if len(nodes) else 0)    # (rarely)
        nodes = nodes[self.count[nodes] < 0]
        if len(nodes) == 0:
            return
        nodes = np.sort(nodes)                                  # sorted: RandomTime order
        nodes = nodes[run_starts(nodes)]                        # (np.unique, cheaper)
        node_index = tree.grid_index[nodes]
        self.plume_free[nodes] = grid.plume_free_around(tree.pos[nodes], node_index)
        if self.shared_rows:
            # every milestone's pool is every admissible flight time: rows by grid index
            rows = rows_table.row_of_index[node_index]
            miss = rows < 0
            if miss.any():
                # rows for whole aligned blocks of ROW_BLOCK grid indices (fewer, larger
                # batches; most of a block's grid times get milestones soon anyway)
                blocks = np.unique(node_index[miss] // ROW_BLOCK)
                new_m = (blocks[:, None] * ROW_BLOCK + np.arange(ROW_BLOCK)).ravel()
                new_m = new_m[new_m <= grid.n_steps]
                new_m = new_m[rows_table.row_of_index[new_m] < 0]
                rows_table.row_of_index[new_m] = rows_table.n_rows + np.arange(len(new_m))
                last = np.minimum(self.max_steps, grid.n_steps - new_m)
                rows_table.add(grid, new_m, [np.arange(p_min, h + 1) for h in last.tolist()],
                               np.maximum(last - p_min + 1, 0))
                rows = rows_table.row_of_index[node_index]
        else:
            new_m, new_steps, new_counts = [], [], []           # rows to compute
            rows = np.zeros(len(nodes), int)
            for r, i in enumerate(nodes):                       # RandomTime draws
                m = int(tree.grid_index[i])
                last = min(self.max_steps, grid.n_steps - m)
                count = last - p_min + 1
                if count <= width:                              # every flight time
                    row = int(rows_table.row_of_index[m])
                    if row < 0:
                        row = rows_table.n_rows + len(new_m)
                        rows_table.row_of_index[m] = row
                        new_m.append(m)
                        new_steps.append(np.arange(p_min, last + 1) if count > 0
                                         else np.zeros(0, int))
                        new_counts.append(max(count, 0))
                else:
                    row = rows_table.n_rows + len(new_m)
                    new_m.append(m)
                    new_steps.append(np.sort(p_min + self.rng.choice(count, width,
                                                                     replace=False)))
                    new_counts.append(width)
                rows[r] = row
            if new_m:
                rows_table.add(grid, np.array(new_m, int), new_steps,
                               np.array(new_counts, int))
        self.row[nodes] = rows
        steps = rows_table.steps.take(rows, axis=0)             # (n,Q)
        counts = rows_table.count.take(rows)
        self.steps[nodes] = steps
        self.singular[nodes] = rows_table.singular.take(rows, axis=0)
        self.count[nodes] = counts
        # w = Phi11 r_i and u = Phi21 r_i for all flight times: G[m+p] (G^-1[m][:, :3] r_i)
        epoch_pos = np.einsum("nij,nj->ni", grid.stm_inv[node_index, :, :3],
                              tree.pos[nodes])                  # (n,6)
        n_grid = grid.n_steps + 1
        vel = tree.vel[nodes][:, :, None]
        if n_grid <= 3 * width:
            # few grid times: G[j] a_r for every grid time j and node r as one matrix
            # product (component-major: at_grid[r, i, j]), then each node's flight times
            # taken (_terms)
            at_grid = epoch_pos @ grid.stm_component_major                # (n, 6 n_grid)
            self._terms(nodes, node_index, steps, counts, rows, at_grid)
        else:
            wu = np.empty((len(nodes), width, 6))               # [w; u] per flight column
            for r, i in enumerate(nodes):
                n_i = int(self.count[i])
                if n_i == 0:
                    wu[r] = 0.0
                    continue
                steps_i = self.steps[i, :n_i]
                j0 = int(tree.grid_index[i])
                stm = (grid.stm[j0 + steps_i[0]:j0 + steps_i[0] + n_i]
                       if steps_i[-1] - steps_i[0] == n_i - 1 else grid.stm[j0 + steps_i])
                wu[r, :n_i] = (stm.reshape(-1, 6) @ epoch_pos[r]).reshape(n_i, 6)
                wu[r, n_i:] = 0.0
            wu = wu.transpose(0, 2, 1)                          # (n,6,Q)
            self.depart_offset[nodes] = (-np.einsum("nijq,njq->niq",
                                                    rows_table.phi12_inv.take(rows, axis=0),
                                                    wu[:, :3]) - vel)
            self.arrive_offset[nodes] = wu[:, 3:]
            self._costs(nodes, rows, width)

    def _terms(self, nodes, node_index, steps, counts, rows, at_grid) -> None:
        """depart_offset, arrive_offset, base_cost and first_count of new ``nodes`` (at
        grid indices ``node_index``, pool ``steps`` (n, Q), ``counts``, explicit-equation
        ``rows``) from ``at_grid`` (n, 6 n_grid): [w; u] of every node at every grid
        time, component-major. Each node's flight times are taken -- only up to its
        chunk's longest count (nodes sorted by that count, chunks_by_count, as the
        candidates); columns beyond stay unset: they are excluded everywhere (base_cost
        inf, singular true) and their reads are NaN-safe (first-milestone candidates, goal
        connections). With ``kernel`` (pick_kernel.pool_terms) the same values, bit for
        bit, in one compiled loop."""
        grid, tree, rows_table = self.grid, self.tree, self.rows
        n_grid = grid.n_steps + 1
        if self.kernel is not None:
            options = self.options
            self.kernel.pool_terms(
                at_grid.reshape(-1), nodes.astype(np.int64), node_index.astype(np.int64),
                counts.astype(np.int64), steps.astype(np.int64), rows.astype(np.int64),
                rows_table.phi12_inv, tree.vel, tree.cost,
                tree.depth[nodes] + 3 > options.max_impulses, rows_table.steps_float,
                rows_table.first_ok, rows_table.first_count,
                float(options.k_weight * grid.dt), int(n_grid), self.depart_offset,
                self.arrive_offset, self.base_cost, self.first_count)
            return
        vel = tree.vel[nodes][:, :, None]
        for part, cols in chunks_by_count(counts):
            chunk_nodes = nodes[part]
            # (a node's columns from its count on index past its flights -- clipped;
            # K = 0 there, so the depart offset is -v exactly, u never read there)
            flat = ((part * (6 * n_grid))[:, None, None] + (np.arange(6) * n_grid)[:, None]
                    + (node_index[part, None] + steps[part, :cols])[:, None, :])
            wu = at_grid.take(flat, mode="clip")              # [w; u] (c,6,cols)
            self.depart_offset[chunk_nodes, :, :cols] = (
                -np.einsum("nijq,njq->niq", rows_table.phi12_inv[rows[part], :, :, :cols],
                           wu[:, :3]) - vel[part])
            self.arrive_offset[chunk_nodes, :, :cols] = wu[:, 3:]
            self._costs(chunk_nodes, rows[part], cols)

    def _costs(self, nodes, rows, cols: int) -> None:
        """base_cost and first_count of ``nodes`` (explicit-equation rows ``rows``) from
        their first ``cols`` pool columns (base_cost stays inf beyond, as allocated): the
        first-milestone cost without the burn, cost-to-come + k * flight time, for flight
        times that leave room for a goal connection and are not singular (Table 3, eq.
        15; the row's ``first_ok``), else inf -- and inf for all of a milestone at the
        depth limit. The row-level parts come precomputed (ExplicitEquationRows.add: the
        same values as computing them here per milestone; several milestones share a
        row)."""
        tree, rows_table, options = self.tree, self.rows, self.options
        base = rows_table.steps_float[rows, :cols]
        base *= options.k_weight * self.grid.dt
        base += tree.cost[nodes][:, None]
        np.copyto(base, np.inf, where=~rows_table.first_ok[rows, :cols])
        deep = tree.depth[nodes] + 3 > options.max_impulses
        if deep.any():
            base[deep] = np.inf
        self.base_cost[nodes, :cols] = base
        self.first_count[nodes] = np.where(deep, 0,
                                           np.minimum(rows_table.first_count[rows], cols))

    def ensure_k_goal(self, rows: np.ndarray, goal_pos: np.ndarray) -> None:
        """K r_goal (3,Q) of explicit-equation rows ``rows`` not computed yet for this
        request's goal position ``goal_pos`` (3,) m."""
        n_table = len(self.rows.phi12_inv)
        if len(self.k_goal) < n_table:
            extra = n_table - len(self.k_goal)
            self.k_goal = np.concatenate([self.k_goal,
                                          np.zeros((extra,) + self.k_goal.shape[1:])])
            self.has_k_goal = np.concatenate([self.has_k_goal, np.zeros(extra, bool)])
        todo = np.unique(rows[~self.has_k_goal[rows]])
        if len(todo) == 0:
            return
        # only each row's first count flight columns (the only ones goal connections
        # read), rows sorted by that count in chunks
        for part, cols in chunks_by_count(self.rows.count[todo]):
            chunk_rows = todo[part]
            # (one einsum: its sum over j in order, the bits of K[:, 0] r_0 + K[:, 1] r_1
            # + K[:, 2] r_2, without the temporaries)
            self.k_goal[chunk_rows, :, :cols] = np.einsum(
                "nijq,j->niq", self.rows.phi12_inv[chunk_rows, :, :, :cols], goal_pos)
        self.has_k_goal[todo] = True
