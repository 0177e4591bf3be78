"""Candidate selection: per group the least-J candidate arc that satisfies eqs. 13-14.

Frame and units: target LVLH; positions m, burns m/s, costs J (eq. 15) in m/s, flight
times in grid steps of the request's :class:`~.grid.PlanGrid`. See docs/planning.md.
"""

from __future__ import annotations

import os
import time

import numpy as np

from truss_assembly.core.planning.arc_screen import SCREEN_STRIDE_S
from truss_assembly.core.planning.chunks import run_starts

__all__ = ["CandidatePicker", "PackedBurns", "GoalBurns"]

# a first candidate window of fewer groups than this is screened in one call (a head
# pass would cost a call for a few arcs); others by rank passes (CandidatePicker.pick)
_SPLIT_GROUPS = 4
# ... and the first pass of the second window (all the rest) ranks 0 to this - 1, each
# later pass this many times more
_LATE_PASS = 32
_LATE_GROWTH = 8

# the compiled pick (pick_kernel, numba): loaded on first use; "0" keeps the numpy path
NUMBA_ENV = "TRUSS_ASSEMBLY_NUMBA"
_KERNEL: list = []


def load_kernel():
    """The :mod:`.pick_kernel` module, or None when numba is not installed or the
    environment variable ``TRUSS_ASSEMBLY_NUMBA`` is ``0`` (read on every call; the
    import, ~0.5 s with numba's own, happens once per process, at the first pick that
    can use it, not at start-up)."""
    if os.environ.get(NUMBA_ENV, "1") == "0":
        return None
    if not _KERNEL:
        try:
            from truss_assembly.core.planning import pick_kernel
        except ImportError:
            pick_kernel = None
        _KERNEL.append(pick_kernel)
    return _KERNEL[0]


class PackedBurns:
    """Candidate burns dV (m/s, LVLH) of (group g, neighbour n, flight column q), stored
    per (g, n) pair as a (3, span) block at ``buf[off:]`` (component-major), for columns
    q < span (first-milestone candidates); ``at`` gathers (m,3) rows."""

    def __init__(self, buf: np.ndarray, off: np.ndarray, span: np.ndarray, k: int):
        self.buf, self.off, self.span, self.k = buf, off, span, k

    def at(self, g, n, q) -> np.ndarray:
        pair = np.asarray(g) * self.k + np.asarray(n)
        first = self.off[pair] + np.asarray(q)
        return self.buf[first[:, None] + self.span[pair][:, None] * np.arange(3)]


class GoalBurns:
    """Departure burns dV^- = K r_goal + c - v (m/s, LVLH) of a goal test's candidates
    (group g = node ``nodes[g]`` with explicit-equation row ``rows[g]``, flight column
    q), computed where read -- :meth:`CandidatePicker.pick` and the solutions read only
    the few with finite J; ``at`` returns (m,3) rows (n: the one parent column, 0)."""

    def __init__(self, k_goal: np.ndarray, rows: np.ndarray, depart_offset: np.ndarray,
                 nodes: np.ndarray):
        self.k_goal, self.rows, self.depart_offset, self.nodes = (k_goal, rows,
                                                                  depart_offset, nodes)

    def at(self, g, n, q) -> np.ndarray:
        g = np.asarray(g)
        return self.k_goal[self.rows[g], :, q] + self.depart_offset[self.nodes[g], :, q]


class CandidatePicker:
    """Checks candidate arcs of one request lazily in J order (eqs. 13-14) on ``grid``
    (a PlanGrid) from the milestones of ``tree`` with the flight steps of ``pools``;
    stops at ``deadline`` (perf_counter s). ``goal_plume_free`` (per grid index: no body
    within plume reach of the goal) is set by the first goal test. ``compiled``: pick by
    :mod:`.pick_kernel` where it applies (:meth:`pick`)."""

    def __init__(self, grid, tree, pools, check_chunk: int, deadline: float,
                 compiled: bool = False):
        self.grid = grid
        self.tree = tree
        self.pools = pools
        self.check_chunk = check_chunk
        self.deadline = deadline
        self.stride = max(1, int(round(SCREEN_STRIDE_S / grid.dt)))
        self.goal_plume_free = None
        # the compiled pick's keep-out tables (pick_kernel: spheres and moving spheres
        # only; with struts, or without numba, the numpy path below), made at first use
        self._kernel_tables = None
        self.compiled = compiled

    def _kernel_args(self):
        """(kernel module, its grid and keep-out arguments) when the compiled pick
        applies to this request, else None."""
        grid = self.grid
        if not self.compiled or len(grid.keepouts.capsule_radii):
            return None
        kernel = load_kernel()
        if kernel is None:
            return None
        if self._kernel_tables is None:
            kg = grid.keepout_grid
            n_grid = grid.n_steps + 1
            n_sph = len(grid.keepouts.sphere_radii)
            centers = np.ascontiguousarray(np.concatenate(
                [np.broadcast_to(grid.keepouts.sphere_centers.reshape(1, n_sph, 3),
                                 (n_grid, n_sph, 3)), kg.moving_centers], axis=1), float)
            radii = np.ascontiguousarray(
                np.concatenate([grid.keepouts.sphere_radii, kg.moving_radii]), float)
            options = grid.options
            half_angle = options.plume_half_angle_rad
            self._kernel_tables = (
                np.ascontiguousarray(kg.body_targets, float),
                np.ascontiguousarray(kg.body_target_radii, float),
                float(np.cos(half_angle)), float(np.sin(half_angle)),
                float(options.plume_length_m), float(options.plume_margin_m),
                np.ascontiguousarray(grid.stm), np.ascontiguousarray(grid.stm_inv),
                np.ascontiguousarray(grid._stm_pos), centers, radii, int(grid.n_steps),
                float(grid.required_clearance_m), float(grid.dt), int(self.stride),
                float(grid._accel_per_m), float(grid._accel_per_mps),
                float(kg.max_moving_speed))
        return kernel, self._kernel_tables

    def _pick_compiled(self, kernel, tables, cost, parents, burns, end_pos,
                       final_burns) -> np.ndarray:
        """:meth:`pick` by :func:`.pick_kernel.pick_groups` (the same answer)."""
        tree, pools = self.tree, self.pools
        no_int, no_float3 = np.zeros(1, np.int64), np.zeros((1, 3, 1))
        if isinstance(burns, PackedBurns):
            mode, k = 0, int(burns.k)
            packed = (np.ascontiguousarray(burns.buf, float),
                      np.ascontiguousarray(burns.off, np.int64),
                      np.ascontiguousarray(burns.span, np.int64))
            goal = (no_float3, no_int, no_float3, no_int)
        else:
            mode, k = 1, 1
            packed = (np.zeros(1), no_int, no_int)
            goal = (np.ascontiguousarray(burns.k_goal, float),
                    np.ascontiguousarray(burns.rows, np.int64),
                    np.ascontiguousarray(burns.depart_offset, float),
                    np.ascontiguousarray(burns.nodes, np.int64))
        if final_burns is None:
            final, goal_free = no_float3, np.zeros(1, bool)
        else:
            final = np.ascontiguousarray(final_burns[:, 0], float)
            goal_free = np.ascontiguousarray(self.goal_plume_free, bool)
        return kernel.pick_groups(
            np.ascontiguousarray(cost, float), np.ascontiguousarray(parents, np.int64),
            mode, k, *packed, *goal, final,
            np.array(end_pos, float, order="C"),   # (a writable copy: one signature)
            tree.grid_index, tree.pos, tree.vel, pools.steps, pools.plume_free, goal_free,
            *tables)

    def pick(self, cost, parents, burns, end_pos, final_burns=None) -> np.ndarray:
        """Per group (one x_rand, or one milestone's goal connection) the column of its
        least-J candidate whose arc and burns satisfy eqs. 13-14, or -1.

        Candidates as dense (G, C) arrays: ``cost`` J (inf = excluded, e.g. eq. 12
        failed), ``parents`` milestones (G, k) (flight steps: the parents' pools);
        departure burn ``burns`` at the parent as (G, k, 3, Q), :class:`PackedBurns` or
        :class:`GoalBurns`, with C = k Q (column c = neighbour c // Q, flight time c % Q);
        arrival points ``end_pos`` (G,3) and, for goal connections, the final burn
        ``final_burns`` (G, k, 3, Q) whose plume is checked at the arrival (end_pos is then
        the goal: plume tests are skipped at the grid indices ``goal_plume_free`` marks,
        as at the milestones ``pools.plume_free`` marks). Each group's candidates are
        checked lazily in J order: a first window of ``check_chunk`` (default 1: the
        least-J candidate, by a min reduction; else a partial sort), then all the rest
        for the groups without a feasible one -- all groups' windows in one vectorised
        batch; within a window the plume-free arcs are screened by rank in their group
        (first window: the least-J one, then ranks 1-63, 64-4095, ...; second window:
        ranks 0-31, 32-255, ...), each pass only for groups still without a feasible arc
        (in a goal test's second window the ranks are over all its candidates and only
        the arcs that pass get their plumes tested: there nearly every arc fails and few
        plumes touch a body). The answer equals checking every candidate and taking the
        least-J feasible one per group. Where numba is installed and the keep-outs are
        spheres and moving spheres only (no struts), and the picker was made
        ``compiled``, :mod:`.pick_kernel` computes that answer in one compiled loop
        instead (the candidates of a group in J order, each arc by the same adaptive
        screen; ``check_chunk`` is not used there: the answer does not depend on it);
        the deadline is checked before it."""
        grid, tree = self.grid, self.tree
        n_groups, n_cols = cost.shape
        width = n_cols // parents.shape[1]             # flight columns per parent
        best = np.full(n_groups, -1)
        if n_groups == 0 or n_cols == 0:
            return best
        compiled = None if isinstance(burns, np.ndarray) else self._kernel_args()
        if compiled is not None:
            if time.perf_counter() > self.deadline:
                return best
            return self._pick_compiled(*compiled, cost, parents, burns, end_pos,
                                       final_burns)
        open_groups = np.isfinite(cost).any(axis=1)
        win_lo, win_hi = 0, self.check_chunk           # the window: ranks [lo, hi) by J
        while win_lo < n_cols:
            open_ids = open_groups.nonzero()[0]
            if len(open_ids) == 0 or time.perf_counter() > self.deadline:
                return best
            open_cost = cost if len(open_ids) == n_groups else cost[open_ids]
            row = np.arange(len(open_cost))[:, None]   # (row index for 2-D gathers)
            if win_hi == 1:
                # the least-J candidate alone (the usual first window): a min reduction,
                # several times cheaper than a partial sort of the whole row
                cols = open_cost.argmin(axis=1)[:, None]
            elif win_hi < n_cols:
                part = open_cost.argpartition(win_hi - 1, axis=1)[:, :win_hi]
                order = open_cost[row, part].argsort(axis=1, kind="stable")
                cols = part[row, order][:, win_lo:win_hi]
            else:
                cols = open_cost.argsort(axis=1, kind="stable")[:, win_lo:win_hi]
            live = np.isfinite(open_cost[row, cols])
            # a window reaching an excluded candidate ends its group after this round
            open_groups[open_ids[~live.all(axis=1)]] = False
            group = np.repeat(open_ids, live.sum(axis=1))  # group of each candidate
            column = cols[live]
            neighbour, flight = np.divmod(column, width)
            parent = parents[group, neighbour]
            parent_index = tree.grid_index[parent]
            steps = self.pools.steps[parent, flight]
            burn = (burns[group, neighbour, :, flight] if isinstance(burns, np.ndarray)
                    else burns.at(group, neighbour, flight))
            # eq. 14 before the arc screen in the first window (for all its candidates at
            # once); in the second, pass by pass (below): a goal test's after its arcs --
            # nearly every candidate fails its arc (its group's least-J arc already did)
            # and few plumes touch a body -- a first milestone's before them
            late = win_lo > 0
            arcs_first = late and final_burns is not None
            ok = (np.ones(len(group), bool) if late else
                  self._plumes_clear(parent, burn, parent_index, group, neighbour, flight,
                                     steps, end_pos, final_burns))
            # screen the window's candidates (in the first window the plume-free ones) in
            # passes by their rank in their group -- first window: rank 0, then 1-63,
            # 64-4095, ...; the second (the rest): ranks 0-31, 32-255, 256-2047, ... --
            # each pass only for the groups without a feasible arc yet: later candidates
            # of a group with one cannot change its answer, and most groups' least-J arc
            # passes (98 % for first milestones at n_n = 12), so most candidates are
            # never screened (the first window of fewer than _SPLIT_GROUPS groups: one
            # pass)
            todo = ok.nonzero()[0]
            ok[todo] = False
            if len(todo):
                head = run_starts(group[todo])
                starts = head.nonzero()[0]
                rank = np.arange(len(todo)) - starts[np.cumsum(head) - 1]
                top = int(rank.max())
                resolved = np.zeros(n_groups, bool)
                rank_lo, rank_hi, growth = 0, 1, 64
                if win_lo:
                    # after a failed least-J arc the next feasible one is rarely among
                    # the next 30 (runs of one parent's neighbouring flight times fail
                    # together: a first milestone's is at rank ~100 in the median; a goal
                    # connection rarely succeeds past its least-J arc at all)
                    rank_hi, growth = _LATE_PASS, _LATE_GROWTH
                elif len(open_ids) < _SPLIT_GROUPS:
                    rank_hi = top + 1       # few groups, first window: one call for all
                while rank_lo <= top:
                    batch = (todo[(rank >= rank_lo) & (rank < rank_hi)] if rank_lo or top
                             else todo)
                    if rank_lo:
                        batch = batch[~resolved[group[batch]]]
                    if late and not arcs_first and len(batch):
                        batch = batch[self._plumes_clear(
                            parent[batch], burn[batch], parent_index[batch], group[batch],
                            neighbour[batch], flight[batch], steps[batch], end_pos, None)]
                    if len(batch):
                        x_post = np.concatenate([tree.pos[parent[batch]],
                                                 tree.vel[parent[batch]] + burn[batch]],
                                                axis=1)
                        clear = grid.arcs_clear_screened(parent_index[batch], x_post,
                                                         steps[batch], self.stride)
                        if arcs_first and clear.any():
                            passed = batch[clear]
                            clear[clear] = self._plumes_clear(
                                parent[passed], burn[passed], parent_index[passed],
                                group[passed], neighbour[passed], flight[passed],
                                steps[passed], end_pos, final_burns)
                        ok[batch] = clear
                        resolved[group[batch[clear]]] = True
                    rank_lo, rank_hi = rank_hi, growth * rank_hi
            # first feasible per group in J order (group is sorted by group, then by J)
            hit = ok.nonzero()[0]
            if len(hit):
                hit_group = group[hit]
                first = run_starts(hit_group).nonzero()[0]
                best[hit_group[first]] = column[hit[first]]
                open_groups[hit_group[first]] = False
            # then one window of all the rest (one sort of the few groups left; rank
            # passes keep the screening lazy)
            win_lo, win_hi = win_hi, n_cols
        return best

    def _plumes_clear(self, parent, burn, parent_index, group, neighbour, flight, steps,
                      end_pos, final_burns) -> np.ndarray:
        """Eq. 14 for candidates of :meth:`pick` (``parent`` milestones, departure
        ``burn`` (n,3) at grid indices ``parent_index``; their ``group``, ``neighbour``
        and ``flight`` columns and flight ``steps``): the departure plume, and for goal
        connections (``final_burns`` given) the final burn's at the goal. Only burns with
        a body within plume reach are tested (most milestones and arrival times have
        none: PlanGrid.plume_free_around)."""
        grid, tree = self.grid, self.tree
        ok = np.ones(len(parent), bool)
        near_depart = (~self.pools.plume_free[parent]).nonzero()[0]
        if final_burns is None:
            if len(near_depart):
                ok[near_depart] = grid.plume_ok(tree.pos[parent[near_depart]],
                                                burn[near_depart], parent_index[near_depart])
            return ok
        arrive_index = parent_index + steps
        near_goal = (~self.goal_plume_free[arrive_index]).nonzero()[0]
        if len(near_depart) or len(near_goal):
            both = grid.plume_ok(
                np.concatenate([tree.pos[parent[near_depart]], end_pos[group[near_goal]]]),
                np.concatenate([burn[near_depart],
                                final_burns[group[near_goal], neighbour[near_goal], :,
                                            flight[near_goal]]]),
                np.concatenate([parent_index[near_depart], arrive_index[near_goal]]))
            ok[near_depart] = both[:len(near_depart)]
            ok[near_goal] &= both[len(near_depart):]
        return ok
