"""The impulsive transfer planner: ``Planner(options[, orbit]).plan(start, goal, t0)``
(paper §4, Table 1: Motion_Planning).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); states
``[x, y, z, vx, vy, vz]`` in m and m/s; times in s since the target's periapsis passage;
impulses in m/s, applied instantaneously. Grows one tree until I solutions or a budget
ends, takes the least-J one, verifies it exactly and refines it toward the LP floor
(:mod:`.refine`); the returned plan always passes :meth:`PlanGrid.verify`. See
docs/planning.md.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict

import numpy as np

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.geometry import KeepOuts
from truss_assembly.core.planning.grid import PlanGrid
from truss_assembly.core.planning.lower_bound import reachable_within
from truss_assembly.core.planning.lp import _highs_core
from truss_assembly.core.planning.options import PlannerOptions, override_problem
from truss_assembly.core.planning.refine import refine_plan
from truss_assembly.core.planning.result import PlanResult
from truss_assembly.core.planning.search import TreeSearch

__all__ = ["Planner"]


class Planner:
    """Impulsive transfer planner (paper §4). ``Planner(options[, orbit]).plan(...)``.

    ``orbit``: the target's :class:`Orbit`; default ``Orbit(options.orbit_a_m,
    options.orbit_e, options.orbit_mu)``.
    """

    #: requests' grids whose STM tables and explicit-equation rows are kept (LRU)
    CACHE_ENTRIES = 4

    def __init__(self, options: PlannerOptions | None = None, orbit: Orbit | None = None):
        self.options = options or PlannerOptions()
        self.orbit = orbit or Orbit(self.options.orbit_a_m, self.options.orbit_e,
                                    self.options.orbit_mu)
        # Orbit-only quantities shared by requests on the same grid (same t0, dt, number
        # of steps and flight-time range): the STM tables of PlanGrid and the
        # explicit-equation rows K = Phi12^-1, Phi22 of the search (when every milestone's
        # pool is every admissible flight time, i.e. they do not depend on random draws).
        # A planner process serves many requests (e.g. the robots of one cell planned at
        # the same t0); the cache holds at most CACHE_ENTRIES grids (least recently used
        # dropped; ~15 MB per grid at dt = 1 s, T_max = 250 s). Same answers as without it
        # (the rows are computed elementwise, independent of which request adds them).
        self._cache: OrderedDict = OrderedDict()
        # every plan is refined by LPs: load scipy's HiGHS now (lp imports it lazily, ~1 s),
        # not inside the first request's time budget
        _highs_core()

    def _cached(self, key) -> dict:
        entry = self._cache.pop(key, None)
        if entry is None:
            entry = {}
            while len(self._cache) >= self.CACHE_ENTRIES:
                self._cache.popitem(last=False)
        self._cache[key] = entry
        return entry

    def plan(self, start_state, goal_state, t0: float = 0.0, keepouts: KeepOuts | None = None,
             rng: np.random.Generator | None = None, time_budget_s: float | None = None,
             max_iterations: int | None = None, t_max_s: float | None = None,
             delta_v_max_mps: float | None = None, workspace=None) -> PlanResult:
        """Plan a transfer from ``start_state`` (6, at ``t0`` s since periapsis) to the full
        state ``goal_state`` (6) -- m, m/s, LVLH -- avoiding ``keepouts``.

        ``rng``: the only source of randomness (default ``default_rng(0)``; same seed, same
        plan). ``time_budget_s``/``max_iterations``/``t_max_s``/``delta_v_max_mps``
        override the options for this request (0 or None = configured value).
        ``workspace``: (lo(3), hi(3)) box for x_rand (m); default the start/goal box
        widened by ``workspace_margin_m`` (and by half the start-goal distance).
        Never raises for an infeasible request: returns ``success=False`` and a reason.
        """
        t_start = time.perf_counter()
        options = self.options
        changes = {}
        if t_max_s:
            changes["t_max_s"] = float(t_max_s)
        if delta_v_max_mps:
            changes["delta_v_max_mps"] = float(delta_v_max_mps)
        if time_budget_s:
            changes["time_budget_s"] = float(time_budget_s)
        if changes:
            problem = override_problem(options, changes)
            if problem:
                return PlanResult(success=False, reason="invalid_request", detail=problem,
                                  t0=float(t0) if np.isfinite(t0) else float("nan"),
                                  start=np.asarray(start_state, float).reshape(-1),
                                  goal=np.asarray(goal_state, float).reshape(-1),
                                  planning_time_s=time.perf_counter() - t_start)
            options = options.replace(**changes)
        deadline = t_start + options.time_budget_s
        max_iter = int(max_iterations) if max_iterations else options.max_iterations
        rng = rng if rng is not None else np.random.default_rng(0)
        keepouts = keepouts if keepouts is not None else KeepOuts()
        start = np.asarray(start_state, dtype=float).reshape(-1)
        goal = np.asarray(goal_state, dtype=float).reshape(-1)
        common = dict(t0=float(t0) if np.isfinite(t0) else float("nan"), start=start,
                      goal=goal, k_weight=options.k_weight, dt_s=options.dt_s)

        def fail(reason, **extra):
            return PlanResult(success=False, reason=reason,
                              planning_time_s=time.perf_counter() - t_start, **common, **extra)

        if start.shape != (6,) or goal.shape != (6,):
            return fail("invalid_request", detail=f"start_state and goal_state must have 6 "
                        f"entries, got {start.size} and {goal.size}")
        for name, v in (("start_state", start), ("goal_state", goal)):
            if not np.all(np.isfinite(v)):
                return fail("invalid_request", detail=f"{name} must be finite")
        if not np.isfinite(t0):
            return fail("invalid_request", detail=f"t0 must be finite, got {t0!r}")
        relaxed = ""
        if not keepouts.empty:
            start_clear = float(keepouts.clearance(start[:3], t0))
            required = options.required_clearance_m
            if start_clear < required:
                where = (f"clearance {start_clear:.3f} m < required {required:.3f} m at "
                         f"{np.round(start[:3], 3).tolist()} (nearest: "
                         f"{keepouts.nearest_kind(start[:3], t0)})")
                if start_clear < required - options.start_tolerance_m:
                    return fail("start_in_keepout", detail=where)
                # The robot already stands inside the pad its errors were given (it held
                # or stopped off its nominal): the pad cannot be kept from here, and what
                # it guards against has happened -- plan with the margins lowered by the
                # tolerance (the body still clear by robot radius + the unpadded margin).
                tolerance = options.start_tolerance_m
                options = options.replace(
                    safety_margin_m=options.safety_margin_m - tolerance,
                    plume_margin_m=max(0.0, options.plume_margin_m - tolerance),
                    start_tolerance_m=0.0)
                relaxed = f"start inside the padded keep-out ({where}): margins " \
                          f"lowered by start_tolerance_m = {tolerance:.3f} m"
        n_steps = int(math.floor(options.t_max_s / options.dt_s + 1e-9))
        entry = self._cached((float(t0), float(options.dt_s), n_steps, options.t_edge_min_s,
                              options.t_edge_max_s, options.n_flight_times))
        if "tables" not in entry:
            entry["tables"] = PlanGrid.stm_tables(self.orbit, t0, options.dt_s, n_steps)
        grid = PlanGrid(self.orbit, options, t0, keepouts, n_steps, tables=entry["tables"])
        if not keepouts.empty:
            # the goal must be free over the whole window in which the robot may arrive
            arrivals = np.arange(min(n_steps, int(math.ceil(options.t_edge_min_s
                                                            / options.dt_s))), n_steps + 1)
            goal_clear = grid.keepout_grid.clearance(
                np.broadcast_to(goal[:3], (len(arrivals), 3)), arrivals)
            if np.all(goal_clear < grid.required_clearance_m):
                return fail("goal_in_keepout")
        if not reachable_within(self.orbit, start, goal, t0, options, grid=grid):
            return fail("unreachable")
        if workspace is None:
            lo = np.minimum(start[:3], goal[:3])
            hi = np.maximum(start[:3], goal[:3])
            widen = options.workspace_margin_m + 0.5 * np.linalg.norm(goal[:3] - start[:3])
            workspace = (lo - widen, hi + widen)
        workspace = (np.asarray(workspace[0], float), np.asarray(workspace[1], float))
        search = TreeSearch(grid, options, start, goal, rng, deadline, max_iter, workspace,
                            rows=entry.get("rows"))
        if search.shared_rows:
            entry["rows"] = search.rows
        t_search = time.perf_counter()
        search.build_tree()
        stats = dict(feasible_count=search.feasible_count, n_first=search.n_first,
                     n_second=search.n_second, iterations=search.iterations,
                     search_time_s=time.perf_counter() - t_search)
        if not search.solutions:
            return fail(search.stop_reason or "milestones_exhausted", **stats)
        best = min(search.solutions, key=lambda s: s.cost_j)
        idx, dvs, j_end = search.solution_plan(best)
        ver = grid.verify(start, goal, idx, dvs, j_end, goal_tol_m=1e-5, goal_tol_mps=1e-7)
        if not ver.feasible:  # pragma: no cover - the search only keeps verified arcs
            return fail("internal_error", **stats)
        flight_time = j_end * options.dt_s                      # T (eq. 15)
        dv_unrefined = float(np.abs(dvs).sum())
        refine_steps = 0
        floor = grid.lower_bound(start, goal, j_end, options.lower_bound_grid).value
        t_refine = time.perf_counter()
        if options.refine and dv_unrefined > floor * (1.0 + 1e-3):
            idx, dvs, ver, refine_steps = refine_plan(grid, start, goal, idx, dvs, j_end,
                                                      ver, deadline=deadline)
        refine_s = time.perf_counter() - t_refine
        dv = float(np.abs(dvs).sum())
        return PlanResult(
            success=True, reason="", impulse_times=grid.times[idx], impulse_dvs=dvs,
            flight_time_s=flight_time, delta_v=dv, delta_v_max_used=ver.max_dv_mps,
            cost_j=dv + options.k_weight * flight_time, lower_bound_delta_v=floor,
            unrefined_delta_v=dv_unrefined,
            unrefined_cost_j=dv_unrefined + options.k_weight * flight_time,
            sample_times=grid.times[:j_end + 1],
            sample_states=ver.states,           # (the verified plan's, = plan_states)
            refine_steps=refine_steps, refine_time_s=refine_s,
            planning_time_s=time.perf_counter() - t_start, feasible=ver.feasible,
            delta_v_ok=ver.delta_v_ok, collision_free=ver.collision_free,
            plume_free=ver.plume_free, min_clearance_m=ver.min_clearance_m, detail=relaxed,
            **stats, **common)
