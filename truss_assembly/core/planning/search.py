"""The tree search of one planning request (paper Tables 2-4), vectorised.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); states
m, m/s; burns m/s; costs J (eq. 15) in m/s; times as grid indices/steps of the request's
:class:`~.grid.PlanGrid` (dt s each). Build_Tree (Table 2) = :meth:`TreeSearch.build_tree`,
First_Milestone (Table 3) = :meth:`TreeSearch.first_milestones`, Second_Milestone
(Table 4) = :meth:`TreeSearch.second_milestones`, the goal test =
:meth:`TreeSearch.connect_goals`. See docs/planning.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from truss_assembly.core.planning.chunks import chunks_by_count, run_starts
from truss_assembly.core.planning.grid import PlanGrid
from truss_assembly.core.planning.options import PlannerOptions
from truss_assembly.core.planning.parent_bound import ParentBounds
from truss_assembly.core.planning.pick import CandidatePicker, GoalBurns, PackedBurns, load_kernel
from truss_assembly.core.planning.pools import MilestonePools
from truss_assembly.core.planning.rows import ExplicitEquationRows
from truss_assembly.core.planning.tree import FIRST, ROOT, SECOND, MilestoneTree

__all__ = ["TreeSearch", "Solution"]

# new milestones whose goal tests may wait to be done together (TreeSearch.build_tree),
# at most this many and at most this fraction of the request's time budget: a budget
# ending mid-search leaves untested only the milestones of its last tenth
_GOAL_BATCH = 1024
_GOAL_WAIT = 0.1
# requests trying at least this many neighbours (n_neighbors) evaluate First_Milestone
# candidates lazily (TreeSearch._pick_first_lazy): only the parents whose lower bound
# (ParentBounds) is below a J already reached ...
LAZY_NEIGHBOURS = 32
# ... found by evaluating exactly this many least-bound parents of each x_rand first;
# an x_rand whose evaluated candidates all fail evaluates this many times more parents next
# (8: a fifth fewer numpy calls per Table 7 row than 2; 16 after the four-sample arc
# prescreen made screening cheaper than passes: 4-7 % less search CPU than 8 at dt 1-2 s,
# interleaved in one process, the same at 0.5 s, ~5 % more at 0.1 s; one probe parent: a
# quarter to a third fewer candidate cells and 3-8 % fewer arcs screened per Table 7 row
# at dt 0.5-2 s than 4, for a few more passes)
_PROBE_PARENTS = 1
_WIDEN = 16


@dataclass
class Solution:
    """A feasible goal connection: from milestone ``node``, ``flight_steps`` grid steps
    with departure burn ``dv_depart`` and final burn ``dv_final`` (m/s); ``cost_j`` its
    J (m/s, eq. 15)."""

    node: int
    flight_steps: int
    dv_depart: np.ndarray
    dv_final: np.ndarray
    cost_j: float


#: milestones the search's arrays are sized for at the start (the paper's 200 first + 200
#: second fit); past it they grow by doubling
INITIAL_MILESTONE_CAPACITY = 1024


class TreeSearch:
    """One planning request: the tree search of Tables 1-4 on a :class:`PlanGrid`, from
    ``start`` to ``goal`` (6,) with randomness from ``rng``, until ``deadline``
    (perf_counter s) or ``max_iterations`` x_rand samples; ``workspace`` (lo, hi) the
    x_rand box (m); ``rows`` a shared :class:`ExplicitEquationRows` table to reuse."""

    def __init__(self, grid: PlanGrid, options: PlannerOptions, start, goal, rng,
                 deadline: float, max_iterations: int, workspace,
                 rows: ExplicitEquationRows | None = None):
        self.grid = grid
        self.options = options
        self.start = start
        self.goal = goal
        self.rng = rng
        self.deadline = deadline
        self.max_iterations = max_iterations
        self.tree = MilestoneTree()
        self.tree.add(start[:3], start[3:], 0, 0.0, -1, np.zeros(3), 0, ROOT, 0)
        self.solutions: list[Solution] = []
        self.feasible_count = 0
        self.iterations = 0
        self.n_first = 0
        self.n_second = 0
        self.stop_reason = ""
        self.workspace_lo, self.workspace_hi = workspace
        # flight steps of one arc: p_min .. p_max (t_edge_min_s .. t_edge_max_s or T_max)
        min_steps = max(1, int(math.ceil(options.t_edge_min_s / grid.dt - 1e-9)))
        edge_max = options.t_edge_max_s or options.t_max_s
        max_steps = max(min_steps, int(math.floor(edge_max / grid.dt + 1e-9)))
        self.min_arc_steps = min_steps
        # Q: flight columns of a pool, N_s or every admissible flight time when fewer
        width = int(min(options.n_flight_times, max(1, max_steps - min_steps + 1)))
        # milestones the arrays start with; they grow (doubling) past it, so a request
        # allowing 1e5 milestones does not allocate gigabytes before its budget is checked
        capacity = min(options.max_first_milestones * (1 + options.n_second) + 1,
                       INITIAL_MILESTONE_CAPACITY)
        # explicit-equation rows: one per departure grid index m when the pool is every
        # flight time (shared between requests when ``rows`` is given), else one per
        # milestone
        self.shared_rows = max_steps - min_steps + 1 <= width
        if rows is None or not self.shared_rows:
            rows = ExplicitEquationRows(
                min(capacity, grid.n_steps + 1) if self.shared_rows else capacity,
                width, grid.n_steps + 1, min_steps)
        self.rows = rows
        self.pools = MilestonePools(grid, options, self.tree, rng, rows, max_steps,
                                    self.shared_rows, capacity)
        # the compiled pick (pick_kernel) for the searches that try many neighbours (the
        # paper's N_n = V): the cell's n_n = 12 requests keep the numpy pick, so that a
        # planner node never imports numba nor meets its first-call compile (~7 s CPU
        # without the on-disk cache) inside a 2 s budget
        self.picker = CandidatePicker(grid, self.tree, self.pools, options.check_chunk,
                                      deadline,
                                      compiled=options.n_neighbors >= LAZY_NEIGHBOURS)
        # lazy First_Milestone candidates: per-parent lower bounds of J, kept for the
        # milestones below n_bounded. (Their K x_rand products are elementwise: a pair
        # gets the same bits in any batch, so the lazy and the dense evaluation give the
        # same answers bit for bit; see _first_candidates.)
        self.lazy = options.n_neighbors >= LAZY_NEIGHBOURS
        self.bounds = ParentBounds(capacity, width) if self.lazy else None
        if self.bounds is not None and self.picker.compiled:
            self.bounds.kernel = self.pools.kernel = load_kernel()
        self.n_bounded = 0

    def _out_of_time(self) -> bool:
        return time.perf_counter() > self.deadline

    # ------------------------------------------------------------ goal connection
    def connect_goals(self, nodes) -> dict:
        """Is x_end reachable from each milestone (Build_Tree's loop test)? Per node N_s
        flight times from its pool (RandomTime), eq. 12 on both burns, then the least-J
        feasible arc (departure + final velocity-matching burn); one batch for all
        nodes. Returns {node: :class:`Solution`} for the nodes with a connection."""
        options, grid, tree, pools = self.options, self.grid, self.tree, self.pools
        nodes = np.asarray(nodes, int)
        nodes = nodes[tree.depth[nodes] + 2 <= options.max_impulses]
        out = {}
        if len(nodes) == 0:
            return out
        pools.ensure(nodes)
        nodes = nodes[pools.count[nodes] > 0]
        if len(nodes) == 0:
            return out
        rows = pools.row[nodes]
        pools.ensure_k_goal(rows, self.goal[:3])
        if self.picker.goal_plume_free is None:
            n_grid = grid.n_steps + 1
            self.picker.goal_plume_free = grid.plume_free_around(
                np.broadcast_to(self.goal[:3], (n_grid, 3)), np.arange(n_grid))
        n_nodes, width = len(nodes), pools.width
        limit = options.delta_v_max_mps ** 2                            # eq. 12, squared
        depart_burns = GoalBurns(pools.k_goal, rows, pools.depart_offset, nodes)
        kernel = load_kernel() if self.picker.compiled else None
        if kernel is not None:
            # the same J and final-burn bits in one compiled loop (pick_kernel)
            cost, final_burns = kernel.goal_candidates(
                nodes.astype(np.int64), rows.astype(np.int64), pools.count, pools.k_goal,
                pools.depart_offset, pools.singular, pools.arrive_offset, self.rows.phi22,
                tree.vel, tree.cost, pools.steps, np.ascontiguousarray(self.goal[3:], float),
                float(limit), float(options.k_weight * grid.dt), int(width))
        else:
            cost, final_burns = self._goal_candidates(nodes, rows, depart_burns, limit)
            if cost is None:
                return out
        end = np.broadcast_to(self.goal[:3], (n_nodes, 3))
        best = self.picker.pick(cost, nodes[:, None], depart_burns, end,
                                final_burns=final_burns[:, None])
        found = (best >= 0).nonzero()[0]
        column = best[found]
        # (gathered once: rows of fresh arrays, no per-solution numpy indexing)
        steps = pools.steps[nodes[found], column].tolist()
        for node, flight_steps, dv_dep, dv_fin, cost_j in zip(
                nodes[found].tolist(), steps, depart_burns.at(found, 0, column),
                final_burns[found, :, column], cost[found, column].tolist()):
            out[node] = Solution(node, flight_steps, dv_dep, dv_fin, cost_j)
        return out

    def _goal_candidates(self, nodes, rows, depart_burns, limit):
        """(J (n, Q) with inf = excluded, final burns dV^+ (n, 3, Q) read where J is
        finite) of the goal connections from ``nodes`` (explicit-equation ``rows``), or
        (None, None) when no flight time passes eq. 12 at departure."""
        options, grid, tree, pools = self.options, self.grid, self.tree, self.pools
        n_nodes, width = len(nodes), pools.width
        # departure burns (eq. 9) on each node's first count flight columns (the others
        # reach beyond T_max), nodes sorted by that count in chunks, for eq. 12 only: they
        # are read again only where J is finite (a few per cent), recomputed there by
        # GoalBurns (the same sum), not stored. Eq. 12 on the departure burn first: only
        # the flight times that pass it get their arrival velocity (eq. 10) and final burn.
        hits = []
        for part, cols in chunks_by_count(pools.count[nodes]):
            # (columns past a node's own count are unset -- any value, NaN or huge -- and
            # singular: excluded below; no floating-point warnings from them)
            with np.errstate(over="ignore", invalid="ignore"):
                d = (pools.k_goal[rows[part], :, :cols]
                     + pools.depart_offset[nodes[part], :, :cols])         # dV^-
                good = np.einsum("niq,niq->nq", d, d) <= limit
            good &= ~pools.singular[nodes[part], :cols]
            node_hit, flight_hit = good.nonzero()
            hits.append((part[node_hit], flight_hit))
        if not hits:
            return None, None
        node_i = np.concatenate([h[0] for h in hits])
        flight_i = np.concatenate([h[1] for h in hits])
        dv_depart = depart_burns.at(node_i, 0, flight_i)                  # (P,3) dV^-
        v_arrive = pools.arrive_offset[nodes[node_i], :, flight_i] + np.einsum(  # eq. 10
            "pij,pj->pi", self.rows.phi22[rows[node_i], flight_i],
            dv_depart + tree.vel[nodes[node_i]])
        dv_final = self.goal[3:] - v_arrive                                # dV^+
        final_ok = np.einsum("pi,pi->p", dv_final, dv_final) <= limit      # eq. 12, final
        node_i, flight_i = node_i[final_ok], flight_i[final_ok]
        dv_depart, dv_final = dv_depart[final_ok], dv_final[final_ok]
        cost = np.full((n_nodes, width), np.inf)                           # J (eq. 15)
        cost[node_i, flight_i] = (tree.cost[nodes[node_i]] + np.abs(dv_depart).sum(1)
                                  + np.abs(dv_final).sum(1)
                                  + (options.k_weight * grid.dt)
                                  * pools.steps[nodes[node_i], flight_i])
        # final burns where J is finite (the picker reads no other entry)
        final_burns = np.empty((n_nodes, 3, width))
        final_burns[node_i, :, flight_i] = dv_final
        return cost, final_burns

    def _try_goals(self, nodes) -> None:
        solutions = self.connect_goals(nodes)       # (in the order of ``nodes``)
        self.feasible_count += len(solutions)
        self.solutions.extend(solutions.values())

    # --------------------------------------------------------------- milestones
    def _random_states(self, n: int) -> np.ndarray:
        """RandomState(), n times: positions uniform in the workspace box and in X_free
        (static keep-outs, and moving ones at t0 with the grid's motion pad, as the
        search's checks see them); resampled up to 100 times."""
        grid = self.grid
        lo, hi = self.workspace_lo, self.workspace_hi
        out = np.zeros((0, 3))
        for _ in range(100):
            p = lo + (hi - lo) * self.rng.random((n - len(out), 3))
            if not grid.keepouts.empty:
                p = p[grid.keepout_grid.clearance(p, 0, cutoff=grid.required_clearance_m + 1.0)
                      >= grid.required_clearance_m]
            out = np.concatenate([out, p])
            if len(out) >= n:
                break
        return out[:n]

    def first_milestones(self, n: int) -> list[int]:
        """First_Milestone() (Table 3) for ``n`` samples x_rand at once, each against the
        tree as it stands (so none is another's parent). Per x_rand: neighbours N_n
        (n_n nearest), N_s flight times per neighbour (RandomTime), the explicit
        equation (eqs. 9-10), eq. 12, then the least-J feasible parent x_pn (V_pn) and
        ``t_fms = t_pn + t_j``. An x_rand without feasible parent is dropped (the paper's
        "sample a new x_rand"). Every x_rand counts as one iteration. Deviation: the paper
        takes t_j = the smallest feasible t_p; we take the t_p of least J, the evident
        intent of choosing by J (with k > 0, J already prefers short flights)."""
        tree, pools = self.tree, self.pools
        self.iterations += n
        x_rand = self._random_states(n)
        if len(x_rand) == 0:
            return []
        n_n = self.options.n_neighbors
        lazy = self.lazy and min(n_n, tree.size) >= LAZY_NEIGHBOURS
        if lazy:            # N_n (X, k) in index order (_pick_first_lazy orders by distance)
            neighbours = tree.neighbour_sets(x_rand, n_n)
            pools.ensure(np.arange(tree.size) if n_n >= tree.size else neighbours.reshape(-1))
        else:
            neighbours = tree.neighbours(x_rand, n_n).reshape(len(x_rand), -1)  # N_n (X, k)
            pools.ensure(neighbours.reshape(-1))
        # t_p: the pools (Q flight columns; the candidates keep Q' <= Q of them)
        # Explicit_Equation: dV^- = v_depart - v_parent = K x_rand + c - v_parent (eq. 9)
        # K x_rand as one matrix product per run of (x_rand, neighbour) pairs sharing a
        # row of K (BLAS; see _first_candidates), only on the flight times that can give
        # a first milestone: a neighbour's pool columns from first_count on have J = inf
        # whatever x_rand is (about two thirds of them: late parents leave little time).
        # Pairs sorted by that count are done in chunks, each over the columns its longest
        # pair needs; J = inf and the burn unset (never read) elsewhere.
        if lazy:
            sel, parent, flight, dv_depart, cost = self._pick_first_lazy(x_rand, neighbours)
        else:
            sel, parent, flight, dv_depart, cost = self._pick_first(x_rand, neighbours)[:5]
        if len(sel) == 0:                                       # V_pn empty: dropped
            return []
        steps = pools.steps[parent, flight]
        v_arrive = pools.arrive_offset[parent, :, flight] + np.einsum(      # dV^+ eq. 10
            "nij,nj->ni", self.rows.phi22[pools.row[parent], flight],
            dv_depart + tree.vel[parent])
        self.n_first += len(sel)
        return tree.add_many(x_rand[sel], v_arrive, tree.grid_index[parent] + steps,
                             cost, parent, dv_depart, tree.depth[parent] + 1,
                             FIRST, steps)

    def _pick_first(self, x_rand, neighbours, valid=None, cap=None):
        """Per x_rand (X,3) the least-J feasible candidate from its ``neighbours`` (X, k)
        (only those where ``valid``, if given; only candidates with J <= ``cap`` (X,), if
        given): (samples with a parent (n,), their parent, pool column, dV^- (n,3), J (n,)
        and the parent's column in ``neighbours``)."""
        n_samples, k = neighbours.shape
        cost, burns = (self._first_candidates(x_rand, neighbours) if valid is None
                       else self._first_candidates(x_rand, neighbours, valid))
        width = cost.shape[2]                    # (columns beyond every pair's dropped)
        cost = cost.reshape(n_samples, k * width)
        if cap is not None:
            cost[cost > cap[:, None]] = np.inf
        best = self.picker.pick(cost, neighbours, burns, x_rand)
        sel = (best >= 0).nonzero()[0]
        column = best[sel]
        neighbour, flight = np.divmod(column, width)
        return (sel, neighbours[sel, neighbour], flight, burns.at(sel, neighbour, flight),
                cost[sel, column], neighbour)

    def _pick_first_lazy(self, x_rand, neighbours):
        """:meth:`_pick_first` with exact evaluation of few parents, for ``neighbours``
        (X, k) in index order (MilestoneTree.neighbour_sets: the parents evaluated are
        put in the dense pick's order, nearest first, so ties break alike). Per x_rand, the
        parents' lower bounds (:class:`ParentBounds`); the ``_PROBE_PARENTS`` least-bound
        ones evaluated give a J0 (the least J among them); the parents with a bound <= J0
        are evaluated and picked from. An answer a whose J is below the bound of every
        parent not yet evaluated is the answer of all parents (each of their candidates
        has a larger J, so no tie either). Else the parents not yet evaluated with a
        bound <= J(a) are picked from, only among candidates with J <= J(a), and the
        better by J, then by column (the dense pick's tie-break), is the answer; without
        an a (every candidate evaluated so far infeasible) the next least-bound parents
        (``_WIDEN`` times as many as before) are evaluated, until an
        answer is proven or no parent is left. (Parents evaluated before cannot hold a
        better answer: their candidates before a in J order were screened infeasible.)"""
        tree, pools = self.tree, self.pools
        n_samples, k = neighbours.shape
        top = tree.size
        kernel = self.bounds.kernel             # (pick_kernel or None: numpy)
        if self.n_bounded < top:
            fresh = np.arange(self.n_bounded, top)
            pools.ensure(fresh)
            self.bounds.update(fresh, self.grid, tree, pools)
            self.n_bounded = top
        # coarse bounds of every pair, refined (block by block) where below a threshold
        bound = self.bounds.lower_bound(x_rand, top, self.options.delta_v_max_mps)
        if k < top:
            bound = np.take_along_axis(bound, neighbours, axis=1)        # (X, k)
        refined = np.zeros(bound.shape, bool)
        remaining = np.isfinite(bound)
        every = np.arange(n_samples)
        self._refine_bounds(x_rand, neighbours, bound, refined, every,
                            _kth_bound(bound, 2 * _PROBE_PARENTS, kernel))
        probe = np.sort(np.argpartition(np.where(refined, bound, np.inf), _PROBE_PARENTS - 1,
                                        axis=1)[:, :_PROBE_PARENTS], axis=1)
        probe_cost, _ = self._first_candidates(
            x_rand, np.take_along_axis(neighbours, probe, axis=1),
            np.take_along_axis(np.isfinite(bound), probe, axis=1))
        threshold = probe_cost.reshape(n_samples, -1).min(axis=1)       # J0 (inf: none)
        widen = ~np.isfinite(threshold)
        threshold[widen] = _kth_bound(bound[widen], 2 * _PROBE_PARENTS, kernel)
        # the answer so far per x_rand: J (inf: none), the parent's squared distance (the
        # dense pick's order of parents: nearest first, then by index), parent, pool
        # column and dV^-
        best_cost = np.full(n_samples, np.inf)
        best_d2 = np.full(n_samples, np.inf)
        best_parent = np.zeros(n_samples, int)
        best_flight = np.zeros(n_samples, int)
        best_burn = np.zeros((n_samples, 3))
        taken = np.full(n_samples, _PROBE_PARENTS)       # parents evaluated, per x_rand
        active = np.arange(n_samples)
        first = True
        while len(active):
            self._refine_bounds(x_rand, neighbours, bound, refined, active,
                                threshold[active])
            remaining[active] &= np.isfinite(bound[active])
            chosen = remaining[active] & (bound[active] <= threshold[active, None])
            remaining[active] &= ~chosen
            taken[active] = chosen.sum(axis=1)
            # the chosen parents of each x_rand, nearest first (equal distances by index)
            compact, real = _compact(neighbours[active], chosen, kernel)
            d2 = tree.squared_distances(x_rand[active], compact)
            order = np.argsort(np.where(real, d2, np.inf), axis=1, kind="stable")
            compact, real, d2 = (np.take_along_axis(a, order, axis=1)
                                 for a in (compact, real, d2))
            cap = None if first else best_cost[active]
            sel, parent, flight, burn, cost, at = self._pick_first(x_rand[active], compact,
                                                                   real, cap)
            d2 = d2[sel, at]
            group = active[sel]
            better = (cost < best_cost[group]) | (
                (cost == best_cost[group]) & ((d2 < best_d2[group])
                                              | ((d2 == best_d2[group])
                                                 & (parent < best_parent[group]))))
            group, sel_better = group[better], better.nonzero()[0]
            best_cost[group], best_d2[group] = cost[sel_better], d2[sel_better]
            best_parent[group], best_flight[group] = parent[sel_better], flight[sel_better]
            best_burn[group] = burn[sel_better]
            left = np.where(remaining[active], bound[active], np.inf).min(axis=1)
            proven = (best_cost[active] < left) | ~np.isfinite(left)
            active = active[~proven]
            # next: every parent that can beat the answer, or twice as many parents
            found = np.isfinite(best_cost[active])
            threshold[active] = best_cost[active]
            lost = active[~found]
            if len(lost):
                threshold[lost] = _kth_bound(np.where(remaining[lost], bound[lost], np.inf),
                                             _WIDEN * np.maximum(taken[lost], _PROBE_PARENTS),
                                             kernel)
            first = False
        sel = np.isfinite(best_cost).nonzero()[0]
        return sel, best_parent[sel], best_flight[sel], best_burn[sel], best_cost[sel]

    def _refine_bounds(self, x_rand, neighbours, bound, refined, rows, threshold) -> None:
        """Block-wise bounds (ParentBounds.refine) in ``bound`` (X, k) for the pairs of
        x_rand ``rows`` whose coarse bound is <= ``threshold`` (per row), marked in
        ``refined``."""
        need = ~refined[rows] & (bound[rows] <= np.asarray(threshold)[:, None])
        row, column = need.nonzero()
        if len(row):
            group = rows[row]
            bound[group, column] = self.bounds.refine(
                x_rand[group], neighbours[group, column], self.options.delta_v_max_mps)
            refined[group, column] = True

    def _first_candidates(self, x_rand, neighbours,
                          valid=None) -> tuple[np.ndarray, PackedBurns]:
        """(J (X, k, Q' <= Q), dV^-) of First_Milestone for samples ``x_rand`` (X,3) and
        their ``neighbours`` (X, k): J = cost-to-come + |dV^-|_1 + k t (eq. 15) where eq.
        12 holds and the flight leaves room for the goal connection after the new
        milestone (pools.base_cost), else inf; dV^- (m/s) packed chunk by chunk, read
        where J is finite. ``valid`` (X, k): only those pairs (J = inf for the others)."""
        pools = self.pools
        n_samples, k = neighbours.shape
        limit = self.options.delta_v_max_mps ** 2                       # eq. 12, squared
        kernel = load_kernel() if self.lazy and self.picker.compiled else None
        if kernel is not None:
            # the same J bits and burns in one compiled loop (pick_kernel)
            cost, buf, off, span = kernel.first_candidates(
                np.ascontiguousarray(x_rand, float), np.ascontiguousarray(neighbours, np.int64),
                np.ones((n_samples, k), bool) if valid is None
                else np.ascontiguousarray(valid, bool),
                pools.first_count, pools.row, self.rows.phi12_inv, pools.depart_offset,
                pools.base_cost, float(limit))
            return cost.reshape(n_samples, k, -1), PackedBurns(buf, off, span, k)
        pairs = neighbours.reshape(-1)
        if valid is None:
            chunks = list(chunks_by_count(pools.first_count[pairs]))
        else:
            kept = valid.reshape(-1).nonzero()[0]
            chunks = [(kept[part], cols)
                      for part, cols in chunks_by_count(pools.first_count[pairs[kept]])]
        sizes = [3 * len(part) * cols for part, cols in chunks]
        buf = np.empty(sum(sizes))
        off = np.zeros(n_samples * k, int)
        span = np.zeros(n_samples * k, int)
        # columns from the longest pair's length on are inf for every pair: not stored
        # (the column order, hence every tie-break by column, is unchanged)
        cost = np.full((n_samples * k, max((cols for _, cols in chunks), default=1)), np.inf)
        pair_rows = pools.row[pairs]
        phi12_inv, depart_offset, base_cost = (self.rows.phi12_inv, pools.depart_offset,
                                               pools.base_cost)
        at = 0
        # (a pair's columns past its own node's count are unset -- any value, NaN or huge
        # -- with base = inf: J = inf there; no floating-point warnings from them)
        with np.errstate(over="ignore", invalid="ignore"):
            for (part, cols), size in zip(chunks, sizes):
                # the chunk's pairs ordered by explicit-equation row (stable: ties keep
                # their order), so that each run of pairs sharing a row -- ~6-8 on
                # average: a neighbour of several x_rand, milestones at one grid time --
                # gets K x_rand as one product x_rand (m,3) @ K^T (3, 3L) written
                # straight into the pairs' (3, L) blocks. Gathering K for every pair
                # instead moved 3x more memory than the products compute (paired, same
                # process: -7 % / -3 % CPU per Table 7 row at dt 1 / 2 s, though +6 % in
                # instructions: ~1,000 small products per row)
                if not self.lazy:
                    part = part[np.argsort(pair_rows[part], kind="stable")]
                n = len(part)
                part_nodes, part_rows = pairs[part], pair_rows[part]
                off[part] = at + 3 * cols * np.arange(n)
                span[part] = cols
                kx = buf[at:at + size].reshape(n, 3 * cols)             # K x_rand
                xs = x_rand.take(part // k, axis=0)
                d = kx.reshape(n, 3, cols)                              # -> dV^-
                if self.lazy:
                    # elementwise, K gathered per pair (the lazy path evaluates few
                    # pairs, rarely two on one row): every pair's bits are then the same
                    # in any batch, so lazy and dense evaluations agree bit for bit
                    # (a BLAS product of one row rounds unlike one of several). One
                    # einsum (its sum over j in order: the bits of K[:, 0] x_0 + K[:, 1]
                    # x_1 + K[:, 2] x_2) without the temporaries of three products
                    np.einsum("nijq,nj->niq", phi12_inv[part_rows, :, :, :cols], xs,
                              out=d)
                else:
                    cut = run_starts(part_rows).nonzero()[0].tolist() + [n]
                    for s0, s1 in zip(cut[:-1], cut[1:]):
                        np.dot(xs[s0:s1], phi12_inv[part_rows[s0], :, :, :cols]
                               .transpose(1, 0, 2).reshape(3, 3 * cols), out=kx[s0:s1])
                np.add(d, depart_offset[part_nodes, :, :cols], out=d)
                ad = np.abs(d)
                l1 = np.add(ad[:, 0], ad[:, 1])                         # |dV^-|_1
                l1 += ad[:, 2]
                chunk_cost = base_cost[part_nodes, :cols]
                chunk_cost += l1
                sq = np.multiply(ad, ad, out=ad)                # |dV^-|^2 (eq. 12)
                n2 = np.add(sq[:, 0], sq[:, 1])
                n2 += sq[:, 2]
                # (not <=: a neighbour's unset pool columns may hold NaN; J = inf there)
                np.copyto(chunk_cost, np.inf, where=~(n2 <= limit))
                cost[part, :cols] = chunk_cost
                at += size
        return cost.reshape(n_samples, k, -1), PackedBurns(buf, off, span, k)

    def second_milestones(self, firsts) -> list[int]:
        """Second_Milestone (Table 4) for first milestones ``firsts`` at once: per x_fms,
        n_s splits of its verified edge x_pn -> x_fms at t_rand uniform in the grid steps
        (0, t_fms - t_pn); the coasting state there is x_sms (same departure burn at
        x_pn), its edge already verified."""
        options, grid, tree = self.options, self.grid, self.tree
        firsts = np.asarray(firsts, int)
        firsts = firsts[tree.arc_steps[firsts] >= 2]   # (a one-step edge has no inner time)
        if len(firsts) == 0 or options.n_second == 0:
            return []
        firsts = np.repeat(firsts, options.n_second)
        parent, arc_steps = tree.parent[firsts], tree.arc_steps[firsts]
        t_rand = self.rng.integers(1, arc_steps)                             # grid steps
        burn = tree.burn[firsts]
        x_post = np.concatenate([tree.pos[parent], tree.vel[parent] + burn], axis=1)
        parent_index = tree.grid_index[parent]
        index = parent_index + t_rand
        x = np.einsum("nij,nj->ni", grid.stm[index],
                      np.einsum("nij,nj->ni", grid.stm_inv[parent_index], x_post))
        cost = tree.cost[parent] + np.abs(burn).sum(1) + options.k_weight * t_rand * grid.dt
        self.n_second += len(firsts)
        return tree.add_many(x[:, :3], x[:, 3:], index, cost, parent, burn,
                             tree.depth[parent] + 1, SECOND, t_rand)

    def build_tree(self) -> None:
        """Build_Tree (Table 2), repeated until I solutions (Table 1) or a budget ends.

        The root x_init is tried first (its goal test deferred like the others' when I >
        1); then rounds of First_Milestone (a batch of x_rand, 1, g, g^2, ... up to
        ``milestone_batch``, g = ``milestone_growth``; g = 1 with batch 1 is the paper's
        one x_rand at a time), Second_Milestone for each new x_fms, and the goal test from
        every new milestone (one batch). Each x_rand of a round sees the tree as it stood
        before the round: larger rounds mean fewer, larger numpy batches and a staler
        tree for their samples."""
        options = self.options
        self.pools.ensure(np.array([0]))            # the root's RandomTime draw comes first
        if options.n_solutions <= 1:
            self._try_goals([0])
            pending: list[int] = []
        else:
            pending = [0]
        batch = 1
        # Goal tests of new milestones are deferred (up to _GOAL_BATCH of them, for at
        # most _GOAL_WAIT of the budget) while even all of them succeeding could not
        # complete I solutions: the loop would go on either way, so the tree, the
        # solutions and the stop are the same as testing after every batch, in fewer,
        # larger batches (fewer numpy calls). Pools are still computed when a milestone
        # is added, so RandomTime draws keep their order.
        flushed = time.perf_counter()
        wait = _GOAL_WAIT * max(self.deadline - flushed, 0.0)
        try:
            while len(self.solutions) < options.n_solutions:
                if self.n_first >= options.max_first_milestones:
                    self.stop_reason = self.stop_reason or "milestones_exhausted"
                    return
                if self._out_of_time():
                    self.stop_reason = "budget_exhausted"
                    return
                if self.iterations >= self.max_iterations:
                    self.stop_reason = "iterations_exhausted"
                    return
                n = min(batch, options.max_first_milestones - self.n_first,
                        self.max_iterations - self.iterations)
                firsts = self.first_milestones(n)
                new = firsts + self.second_milestones(firsts)
                if new:
                    self.pools.ensure(np.asarray(new))
                    pending += new
                if (len(self.solutions) + len(pending) >= options.n_solutions
                        or len(pending) >= _GOAL_BATCH
                        or time.perf_counter() - flushed >= wait):
                    self._try_goals(pending)
                    pending = []
                    flushed = time.perf_counter()
                if self._out_of_time() and len(self.solutions) < options.n_solutions:
                    self.stop_reason = "budget_exhausted"
                    return
                batch = min(options.milestone_growth * batch, options.milestone_batch)
        finally:
            if pending:                 # (past the deadline the picker stops at once)
                self._try_goals(pending)

    def solution_plan(self, solution: Solution) -> tuple[np.ndarray, np.ndarray, int]:
        """(impulse grid indices, impulses (n,3) m/s, end index) of a solution: the burns
        at each milestone of the path, the departure at the last one and the final burn."""
        tree = self.tree
        burn_index, burns = [], []
        for node in tree.path(solution.node)[1:]:
            burn_index.append(int(tree.grid_index[tree.parent[node]]))
            burns.append(tree.burn[node])
        last = int(tree.grid_index[solution.node])
        end = last + solution.flight_steps
        burn_index += [last, end]
        burns += [solution.dv_depart, solution.dv_final]
        burn_index = np.array(burn_index, int)
        burns = np.array(burns, float)
        # merge burns at the same grid index (second milestones share their parent's burn
        # index only through distinct nodes, so this only happens for zero-length edges)
        unique_index, inverse = np.unique(burn_index, return_inverse=True)
        merged = np.zeros((len(unique_index), 3))
        np.add.at(merged, inverse, burns)
        return unique_index, merged, end


def _compact(neighbours: np.ndarray, chosen: np.ndarray,
             kernel=None) -> tuple[np.ndarray, np.ndarray]:
    """The ``chosen`` (X, k) entries of ``neighbours`` (X, k) moved to the front of each
    row, in their order, in (X, k') arrays, k' the most chosen in a row; and the mask of
    the real entries (the rest pad the rows). ``kernel``: pick_kernel (the same arrays by
    one loop)."""
    if kernel is not None:
        return kernel.compact(np.ascontiguousarray(neighbours, np.int64),
                              np.ascontiguousarray(chosen, bool))
    order = np.argsort(~chosen, axis=1, kind="stable")[:, :max(1, int(chosen.sum(1).max()))]
    return (np.take_along_axis(neighbours, order, axis=1),
            np.take_along_axis(chosen, order, axis=1))


def _kth_bound(bound: np.ndarray, kth, kernel=None) -> np.ndarray:
    """Per row of ``bound`` (X, k) its ``kth`` (int or (X,)) smallest value (the largest
    when a row has fewer). ``kernel``: pick_kernel (the same values by a partition)."""
    if kernel is not None:
        return kernel.kth_smallest(np.ascontiguousarray(bound, float), np.ascontiguousarray(
            np.broadcast_to(kth, (len(bound),)), np.int64))
    kth = np.minimum(np.broadcast_to(kth, (len(bound),)), bound.shape[1]) - 1
    return np.take_along_axis(np.sort(bound, axis=1), kth[:, None], axis=1)[:, 0]
