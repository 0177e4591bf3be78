"""What the planner returns: :class:`PlanResult`, :class:`Verification` and the failure
reasons :data:`REASONS`.

Units SI (m, m/s, s), frame LVLH (x radial outward, y along-track, z orbit normal), times
in s since the target's periapsis passage. Delta V is ``sum_i |dv_i|_1`` over the impulses
(the measure of J, eq. 15; deviation: the paper sums its Delta V^+/- velocity symbols).
See docs/planning.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["REASONS", "Verification", "PlanResult"]

REASONS = {
    "": "a plan was found",
    "invalid_request": "start/goal/time not finite or of the wrong shape",
    "start_in_keepout": "the start position is inside a (padded) keep-out",
    "goal_in_keepout": "the goal position is inside a (padded) keep-out",
    "unreachable": "the goal cannot be reached within T_max with at most max_impulses "
                   "impulses of delta_v_max each (LP lower bound)",
    "budget_exhausted": "the wall-time budget ended before a feasible plan was found",
    "iterations_exhausted": "the x_rand sample budget ended before a feasible plan was found",
    "milestones_exhausted": "max_first_milestones were added without a feasible plan",
    "internal_error": "the assembled plan failed its final verification (a bug: please "
                      "report the request)",
}


@dataclass(frozen=True)
class Verification:
    """Exact constraint check of a plan (:meth:`PlanGrid.verify`).

    delta_v_ok (eq. 12), collision_free (eq. 13 along the whole path, sampled at dt with
    the conservative pad), plume_free (eq. 14 for every burn), goal_ok (final post-burn
    state = goal); min_clearance_m: smallest gap (m) between the robot body and a keep-out
    surface at the samples (inf without keep-outs); min_margin_m: smallest slack of the
    padded collision test (m, >= 0 when collision_free); min_plume_gap_m: smallest gap
    between a plume cone and a body (m); max_dv_mps: largest |dv|_2; states: the plan's
    post-burn states (j_end+1, 6) at grid indices 0..j_end that were checked (m, m/s).
    """

    delta_v_ok: bool
    collision_free: bool
    plume_free: bool
    goal_ok: bool
    min_clearance_m: float
    min_margin_m: float
    min_plume_gap_m: float
    max_dv_mps: float
    bad_samples: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    bad_burns: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    states: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def feasible(self) -> bool:
        return self.delta_v_ok and self.collision_free and self.plume_free and self.goal_ok


@dataclass
class PlanResult:
    """Answer of :meth:`Planner.plan` (SI, LVLH, times in s since periapsis).

    success/reason: a feasible plan was found, else why not (:data:`REASONS`); on failure
    the best partial information (tree size, feasible_count, ...) is still filled and the
    impulse list is empty. detail: for ``invalid_request``, which argument is wrong and
    why (names the field, e.g. ``t_max_s``); for ``start_in_keepout``, the start's
    clearance, the required one and the nearest keep-out; on success, why the margins
    were lowered when the start stood within ``start_tolerance_m`` inside them; ""
    otherwise.
    impulse_times (N,) s and impulse_dvs (N,3) m/s: all burns in time order, including
    the departure burn at t0 (may be ~0) and the final velocity-matching burn at
    ``t0 + flight_time_s``; ``impulses`` gives them as ``[(t, dv)]``.
    delta_v: sum_i |dv_i|_1 (m/s), the measure of J (eq. 15); delta_v_max_used: largest
    |dv_i|_2; cost_j = delta_v + k * flight_time_s; lower_bound_delta_v: rigorous LP floor
    (same measure) for the same boundary states and flight time without keep-outs
    (:func:`lower_bound.delta_v_lower_bound`); unrefined_delta_v/unrefined_cost_j: the
    sampled plan before refinement.
    sample_times (K,) s and sample_states (K,6): the plan every dt (post-burn at burns).
    feasible_count: milestones from which a feasible goal connection was found (paper's
    "feasible trajectories"); n_first/n_second: milestones added; iterations: x_rand
    samples; planning_time_s: wall time (s) of the whole request, of which
    search_time_s is the tree search (Tables 1-4, the part the paper's solution times
    measure) and refine_time_s the LP refinement (the LP floor and the checks are the rest).
    """

    success: bool
    reason: str
    t0: float
    start: np.ndarray
    goal: np.ndarray
    detail: str = ""
    impulse_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    impulse_dvs: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    flight_time_s: float = float("nan")
    delta_v: float = float("nan")
    delta_v_max_used: float = float("nan")
    cost_j: float = float("nan")
    k_weight: float = 0.0
    lower_bound_delta_v: float = float("nan")
    unrefined_delta_v: float = float("nan")
    unrefined_cost_j: float = float("nan")
    sample_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sample_states: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    feasible_count: int = 0
    n_first: int = 0
    n_second: int = 0
    iterations: int = 0
    refine_steps: int = 0
    planning_time_s: float = 0.0
    search_time_s: float = 0.0
    refine_time_s: float = 0.0
    feasible: bool = False
    delta_v_ok: bool = False
    collision_free: bool = False
    plume_free: bool = False
    min_clearance_m: float = float("nan")
    dt_s: float = float("nan")

    @property
    def impulses(self) -> list[tuple[float, np.ndarray]]:
        return [(float(t), dv.copy()) for t, dv in zip(self.impulse_times, self.impulse_dvs)]

    def to_dict(self) -> dict:
        """JSON-ready dict (the ``plans`` entries of ``truss-cell plan --json``)."""
        def f(x):                          # a finite float, else None (JSON null)
            x = float(x)
            return x if math.isfinite(x) else None
        return {
            "success": bool(self.success),
            "reason": self.reason,
            "detail": self.detail,
            "t0": f(self.t0),
            "start": [float(v) for v in self.start],
            "goal": [float(v) for v in self.goal],
            "impulses": [{"t": float(t), "dv": [float(v) for v in dv]}
                         for t, dv in zip(self.impulse_times, self.impulse_dvs)],
            "flight_time_s": f(self.flight_time_s),
            "delta_v_mps": f(self.delta_v),
            "delta_v_max_used_mps": f(self.delta_v_max_used),
            "cost_j": f(self.cost_j),
            "k_weight": f(self.k_weight),
            "lower_bound_delta_v_mps": f(self.lower_bound_delta_v),
            "unrefined_delta_v_mps": f(self.unrefined_delta_v),
            "planning_time_s": f(self.planning_time_s),
            "search_time_s": f(self.search_time_s),
            "refine_time_s": f(self.refine_time_s),
            "feasible_count": int(self.feasible_count),
            "first_milestones": int(self.n_first),
            "second_milestones": int(self.n_second),
            "iterations": int(self.iterations),
            "feasible": bool(self.feasible),
            "delta_v_ok": bool(self.delta_v_ok),
            "collision_free": bool(self.collision_free),
            "plume_free": bool(self.plume_free),
            "min_clearance_m": f(self.min_clearance_m),
        }
