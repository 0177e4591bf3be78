"""Randomized impulsive motion planner of the paper's §4 (Tables 1-4), vectorized.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); states
``[x, y, z, vx, vy, vz]`` in m and m/s; times in s since the target's periapsis passage;
impulses ``dv`` in m/s (LVLH), applied instantaneously.

Problem (paper §4.1). A robot at ``start`` (time ``t0``) must reach the full state
``goal`` (position *and* velocity, usually at rest at a strut site) with a sequence of
impulses, coasting in between along the linearized relative motion (eq. 8,
:meth:`Orbit.stm`). Constraints hold along the *whole* path, not only at milestones:

* eq. 12 -- every impulse ``|dv|_2 <= delta_v_max`` (the paper writes the bound on its
  "Delta V^+/-" symbols, which are velocities; the evident intent for thrusters is the
  impulse, as the issue states);
* eq. 13 -- the robot (a sphere of ``robot_radius`` plus ``safety_margin``) stays out of
  every keep-out (:mod:`truss_assembly.core.geometry`): sampled every ``dt`` with the
  conservative pad ``(v_max + a_max dt/2) dt/2`` so no point between samples can violate;
* eq. 14 -- no burn's exhaust cone (half-angle, length, axis opposite to dv) touches a
  keep-out, another robot (at the burn time) or an installed strut.

Cost (eq. 15): ``J = sum_i |dv_i|_1 + k T``. The paper writes ``|dV^+|_1 + |dV^-|_1`` per
impulse, with its "Delta V" symbols being velocities; we use the impulses themselves
(departure, intermediate and the final velocity-matching burn), the measure of
axis-aligned thrusters. ``delta_v`` in results is this sum.

Algorithm and the paper's names (Tables 1-4):

* ``Motion_Planning`` (Table 1) = :meth:`Planner.plan`: grows one tree ``V`` (all
  milestones) until ``I = options.n_solutions`` solutions (feasible milestone->goal
  connections) are found or a budget ends, and returns the best by J.
* ``Build_Tree`` (Table 2) = :meth:`_Search.build_tree`: repeat ``First_Milestone`` and
  ``Second_Milestone`` until the goal is reachable from a new milestone (``x_fms`` or an
  ``x_sms``); the root ``x_init`` is tried first.
* ``First_Milestone`` (Table 3) = :meth:`_Search.first_milestone`: sample ``x_rand`` in
  X_free (a position; the velocity on arrival follows from the arc), take the neighbour
  set ``N_n`` (``n_neighbors`` nearest milestones by position, exact distances; the paper's
  "N_n = V in general" is ``n_neighbors >= |V|``), sample ``N_s`` flight times ``t_p`` per
  neighbour, get ``Delta V^-``/``Delta V^+`` from the explicit equation (eqs. 9-10,
  :meth:`Orbit.two_impulse`), keep the constraint-satisfying parents ``V_pn`` and take
  the parent (and its flight time) of least cost-to-come J; ``t_fms = t_pn + t_j``. If
  ``V_pn`` is empty a new ``x_rand`` is sampled. The paper takes ``t_j`` = the smallest
  feasible ``t_p``; we take the ``t_p`` of least J, the evident intent of choosing by J
  (with k > 0, J already prefers short flights).
* ``Second_Milestone`` (Table 4) = :meth:`_Search.second_milestone`: ``n_s`` times, split
  the edge ``x_pn -> x_fms`` at ``t_rand`` uniform in ``(0, t_fms - t_pn)``; the coasting
  state there is a new milestone ``x_sms`` (same departure burn at ``x_pn``). Its edge is
  already verified, so no new check is needed.

Vectorization. Flight times are multiples of ``dt`` (the paper's "incremental simulator"
step), so every milestone lies on the grid ``t_j = t0 + j dt`` and one table of STMs
``G_j = Phi(t_j, t0)`` (one batched :meth:`Orbit.stm` call) serves every arc: an arc
leaving milestone m with post-burn state x has states ``G_j (G_m^-1 x)`` at all its
samples -- one einsum per parent for a whole batch of candidate flight times. Candidates
(N_s flight times x neighbours) are solved in one batch, filtered by eq. 12, sorted by J
and checked lazily in chunks in J order: the first chunk with a feasible arc gives the same
answer as checking all of them.

After the search the plan is refined toward the LP lower bound
(:mod:`truss_assembly.core.lower_bound`), re-verified with the exact check after each step;
the returned plan always passes :meth:`PlanGrid.verify`.
"""

from __future__ import annotations

import math
import re
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass, field

import numpy as np

from truss_assembly.core.dynamics import MU_EARTH, Orbit
from truss_assembly.core.geometry import KeepOutGrid, KeepOuts, relative_accel_bound
from truss_assembly.core.lower_bound import lower_bound_from_w, reachable_within, refine_plan

__all__ = ["PlannerOptions", "PlanResult", "Planner", "PlanGrid", "Verification",
           "REASONS"]

# first-level sample spacing (s) of the adaptive arc screen (PlanGrid.arcs_clear_screened;
# its answer does not depend on it: 16 s took 2 % fewer instructions per Table 7 row at
# dt = 0.5, 1 and 2 s than 24 s, 12 / 20 s about the same as 16 s, 36 s 4 % more)
_SCREEN_STRIDE_S = 16.0
# unproven screen intervals of at most this many grid steps get every inner sample in one
# level (fewer numpy calls per screen; the same answer)
_FULL_SPLIT = 16
# arc batches of at least this many arcs are prescreened (PlanGrid._prescreen) at the
# level-0 offsets ks[_PRESCREEN_SLICE] (every other one from the third, not the end)
_PRESCREEN_MIN = 64
_PRESCREEN_SLICE = slice(2, -1, 2)
# inner sample offsets of a fully split screen interval, quarter points of a longer one
_INNER = np.arange(1, _FULL_SPLIT)
_FRAC = np.array([1, 2, 3])
# burns farther than plume length + margin + this (m) from every body skip the plume
# test (PlanGrid.plume_free_around): its answer there is known
_PLUME_FREE_SLACK_M = 1e-6
# new milestones whose goal tests may wait to be done together (_Search.build_tree), at
# most this many and at most this fraction of the request's time budget: a budget ending
# mid-search leaves untested only the milestones of its last tenth
_GOAL_BATCH = 1024
_GOAL_WAIT = 0.1
# a first candidate window of fewer groups than this is screened in one call (a head
# pass would cost a call for a few arcs); others by rank passes (_Search._pick_batch)
_SPLIT_GROUPS = 4
# ... and the first pass of the second window (all the rest) ranks 0 to this - 1
_LATE_PASS = 32
# shared explicit-equation rows are computed for aligned blocks of this many grid indices
_ROW_BLOCK = 16
# items with a useful column count (First_Milestone pairs, pools, goal tests, K r_goal
# rows) are evaluated in this many chunks of similar count (_chunks_by) ...
_FM_CHUNKS = 3
# ... but batches of fewer items than this in one (per-call cost dominates there)
_CHUNK_MIN = 48


def _chunks_by(count: np.ndarray):
    """Yield ``(part, L)``: the indices of the items in each of up to ``_FM_CHUNKS`` chunks
    of items sorted by ``count`` (one chunk for fewer than ``_CHUNK_MIN`` items), and the
    chunk's largest count L (chunks with L = 0 are skipped) -- so each chunk needs only
    its first L columns."""
    order = np.argsort(count, kind="stable")
    n = len(order)
    c = _FM_CHUNKS if n >= _CHUNK_MIN else 1
    cuts = [i * n // c for i in range(c + 1)]
    for c0, c1 in zip(cuts[:-1], cuts[1:]):
        if c1 > c0 and count[order[c1 - 1]] > 0:
            yield order[c0:c1], int(count[order[c1 - 1]])


def _run_starts(a: np.ndarray) -> np.ndarray:
    """Boolean mask of the first element of each run of equal values in 1-D ``a``
    (``a`` sorted: its unique values; grouped: each group's first)."""
    first = np.empty(len(a), bool)
    if len(a):
        first[0] = True
        np.not_equal(a[1:], a[:-1], out=first[1:])
    return first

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


#: PlannerOptions fields that come from the cell-wide (``/**``) section of the cell
#: config, field -> parameter name (one source with the coordinator and the simulator)
CELL_PARAMETERS = {"orbit_a_m": "orbit.semi_major_axis_m", "orbit_e": "orbit.eccentricity",
                   "orbit_mu": "orbit.mu_m3ps2", "robot_radius_m": "robots.radius_m",
                   "safety_margin_m": "robots.safety_margin_m",
                   "plume_half_angle_rad": "robots.plume_half_angle_rad",
                   "plume_length_m": "robots.plume_length_m"}


@dataclass(frozen=True)
class PlannerOptions:
    """Options of :class:`Planner` (SI units; frame LVLH).

    Orbit of the target (used when no :class:`Orbit` is passed to :class:`Planner`):
    ``orbit_a_m`` semi-major axis (m), ``orbit_e`` eccentricity, ``orbit_mu`` (m^3/s^2).
    """

    orbit_a_m: float = 7.1e6
    orbit_e: float = 0.05
    orbit_mu: float = MU_EARTH
    delta_v_max_mps: float = 0.5          # eq. 12, per impulse, |dv|_2 (m/s)
    plume_half_angle_rad: float = 0.2618  # eq. 14, exhaust cone half-angle (15 deg)
    plume_length_m: float = 8.0           # eq. 14, exhaust cone slant length (m)
    plume_margin_m: float = 0.0           # extra gap (m) between plume and bodies
    k_weight: float = 2.0e-3              # eq. 15, (m/s)/s weight of flight time
    n_flight_times: int = 256             # N_s, flight times sampled per neighbour
    n_second: int = 1                     # n_s, second milestones per first milestone
    n_neighbors: int = 12                 # n_n, nearest milestones tried as parents
    n_solutions: int = 1                  # I, solutions to collect before stopping
    dt_s: float = 1.0                     # delta t, sampling/simulation step (s)
    t_max_s: float = 400.0                # T_max, total flight time limit (s)
    t_edge_min_s: float = 10.0            # shortest flight time of one arc (s)
    t_edge_max_s: float = 0.0             # longest flight time of one arc (s); 0 = T_max
    robot_radius_m: float = 0.5           # radius of the robot body (m)
    safety_margin_m: float = 0.2          # extra keep-out margin (m): absorbs the
                                          # linearised-vs-nonlinear motion difference
    max_impulses: int = 12                # impulses of one plan (tree depth + 2)
    max_first_milestones: int = 200       # first milestones before giving up
    max_iterations: int = 20000           # x_rand samples before giving up
    time_budget_s: float = 2.0            # wall time per plan (s)
    workspace_margin_m: float = 20.0      # x_rand box = start/goal box +- this (m)
    check_chunk: int = 1                  # candidate arcs per x_rand checked per round
    milestone_batch: int = 32             # x_rand samples evaluated together at most
    milestone_growth: int = 2             # x_rand per round: 1, g, g^2, ... up to the batch
    refine: bool = True                   # LP/SCP refinement toward the lower bound
    refine_impulses: int = 32             # impulse-time grid of the refinement LP
    refine_rounds: int = 6                # LP solves of the refinement at most
    refine_sample_step_s: float = 2.0     # keep-out linearisation sample step (s)
    refine_active_m: float = 3.0          # linearise keep-outs within this clearance (m)
    # impulse times of the lower-bound LP (its dual is then certified on every grid time,
    # so any n gives a rigorous floor): over the 60 bench cell transfers 32 times give
    # floors within 1.7e-5 (relative) of 240's in half the time (0.40 vs 0.82 ms)
    lower_bound_grid: int = 32

    def __post_init__(self):
        positive = ["orbit_a_m", "orbit_mu", "delta_v_max_mps", "dt_s", "t_max_s",
                    "t_edge_min_s", "time_budget_s", "refine_sample_step_s"]
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"PlannerOptions.{name} must be a finite number > 0, got {v!r}")
        nonneg = ["plume_length_m", "plume_margin_m", "k_weight", "robot_radius_m",
                  "safety_margin_m", "t_edge_max_s", "workspace_margin_m", "refine_active_m"]
        for name in nonneg:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"PlannerOptions.{name} must be a finite number >= 0, got {v!r}")
        if not 0 <= self.orbit_e < 1:
            raise ValueError("PlannerOptions.orbit_e must be in [0, 1)")
        if not 0 < self.plume_half_angle_rad <= math.pi / 2:
            raise ValueError("PlannerOptions.plume_half_angle_rad must be in (0, pi/2]")
        ints = ["n_flight_times", "n_neighbors", "n_solutions", "max_impulses",
                "max_first_milestones", "max_iterations", "check_chunk", "milestone_batch",
                "milestone_growth", "refine_impulses",
                "lower_bound_grid"]
        for name in ints:
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"PlannerOptions.{name} must be an integer >= 1, got {v!r}")
        if not isinstance(self.n_second, int) or self.n_second < 0:
            raise ValueError("PlannerOptions.n_second must be an integer >= 0")
        if not isinstance(self.refine_rounds, int) or self.refine_rounds < 0:
            raise ValueError("PlannerOptions.refine_rounds must be an integer >= 0")
        if self.max_impulses < 2:
            raise ValueError("PlannerOptions.max_impulses must be >= 2")
        if self.t_edge_min_s > self.t_max_s:
            raise ValueError("PlannerOptions.t_edge_min_s must be <= t_max_s")

    @property
    def required_clearance_m(self) -> float:
        """Centre-to-keep-out-surface distance (m) the robot keeps (before sampling pad)."""
        return self.robot_radius_m + self.safety_margin_m

    def replace(self, **changes) -> PlannerOptions:
        d = asdict(self)
        d.update(changes)
        return PlannerOptions(**d)

    @classmethod
    def from_mapping(cls, mapping: dict, source="options", base: PlannerOptions | None = None,
                     prefix: str = "") -> PlannerOptions:
        """Options from a flat mapping of field names (optionally ``prefix``-ed, e.g. the
        ``planner.`` parameters of config/cell.yaml) over ``base``; unknown keys, wrong
        types and out-of-range values raise :class:`UserError` naming ``source``/field."""
        from dataclasses import fields

        from truss_assembly.core.config import check_type
        from truss_assembly.core.errors import UserError

        kinds = {f.name: f.type for f in fields(cls)}
        d = asdict(base or cls())
        for key, value in mapping.items():
            if prefix and not key.startswith(prefix):
                continue
            name = key[len(prefix):]
            if name not in kinds:
                raise UserError(source, key, f"unknown planner option (known: "
                                             f"{', '.join(sorted(kinds))})")
            kind = {"float": float, "int": int, "bool": bool}[str(kinds[name])]
            d[name] = check_type(source, key, value, kind)
        try:
            return cls(**d)
        except ValueError as exc:
            # name the field when the message does ("PlannerOptions.<field> ...")
            m = re.match(r"PlannerOptions\.(\w+)", str(exc))
            field = f"{prefix}{m.group(1)}" if m else (prefix.rstrip(".") or "planner")
            raise UserError(source, field, str(exc)) from None

    @classmethod
    def from_cell_config(cls, cfg) -> PlannerOptions:
        """The options a planner node of cell config ``cfg`` (:class:`CellConfig`) runs
        with: its ``planner.*`` parameters (section ``/**/planner`` or ``planner``) over
        the cell-wide fields of :data:`CELL_PARAMETERS` from ``/**`` (orbit, robot
        radius, safety margin, plume cone). Errors are :class:`UserError` naming the
        file and field, as the node reports them."""
        from truss_assembly.core.errors import UserError

        section = next((n for n in ("**/planner", "planner") if n in cfg.nodes), "planner")
        params = cfg.params_for(section)
        check_no_shared_planner_params(params, cfg.path)
        base = cls()
        try:
            base = base.replace(**{f: cfg.get(name, getattr(base, f), kind=float)
                                   for f, name in CELL_PARAMETERS.items()})
        except ValueError as exc:
            m = re.match(r"PlannerOptions\.(\w+)", str(exc))
            raise UserError(cfg.path, CELL_PARAMETERS.get(m.group(1) if m else "", "/**"),
                            str(exc)) from None
        return cls.from_mapping(params, cfg.path, base=base, prefix="planner.")


def check_no_shared_planner_params(params, source) -> None:
    """Raise :class:`UserError` (``source``, field) when the planner parameters ``params``
    (names or a mapping) set a cell-wide field as ``planner.<field>``: those come only
    from ``/**`` (:data:`CELL_PARAMETERS`, one source with the other nodes)."""
    from truss_assembly.core.errors import UserError

    for field_name, name in CELL_PARAMETERS.items():
        if "planner." + field_name in params:
            raise UserError(source, "planner." + field_name,
                            f"set {name} in the /** section instead (shared with the "
                            "other nodes)")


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
    why (names the field, e.g. ``t_max_s``); "" otherwise.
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
        def f(x):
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


def _override_problem(o: PlannerOptions, changes: dict) -> str:
    """Why the per-request overrides ``changes`` (t_max_s, delta_v_max_mps, time_budget_s)
    of :meth:`Planner.plan` cannot be applied to options ``o`` ("" if they can), naming
    the argument: each must be a finite number > 0, and t_max_s must leave room for the
    shortest arc (>= ``o.t_edge_min_s``)."""
    for name, v in changes.items():
        if not (math.isfinite(v) and v > 0):
            return f"{name} must be a finite number > 0 (or 0/None: configured value), got {v!r}"
    if "t_max_s" in changes and changes["t_max_s"] < o.t_edge_min_s:
        return (f"t_max_s = {changes['t_max_s']:g} s is below t_edge_min_s = "
                f"{o.t_edge_min_s:g} s, the shortest arc the planner flies")
    try:
        o.replace(**changes)
    except ValueError as exc:
        return str(exc)
    return ""


class PlanGrid:
    """The time grid ``t_j = t0 + j dt`` (j = 0..n_steps) of one request, its STM table
    and the exact constraint check of plans on it (SI, LVLH).

    ``G[j] = Phi(t_j, t0)`` and ``Ginv[j] = Phi(t0, t_j)``: the state at ``t_j`` of a
    coasting arc whose state at ``t_m`` is x equals ``G[j] @ Ginv[m] @ x``. A *plan* on the
    grid is impulse indices ``idx`` (sorted, unique) with impulses ``dvs`` (n,3); its
    post-burn state at grid j is ``G[j] (x0 + sum_{idx_i <= j} Ginv[idx_i] B dv_i)`` with
    ``B = [0; I]``.
    """

    def __init__(self, orbit: Orbit, options: PlannerOptions, t0: float, keepouts: KeepOuts,
                 n_steps: int, tables: tuple | None = None):
        self.orbit = orbit
        self.options = options
        self.t0 = float(t0)
        self.dt = float(options.dt_s)
        self.n_steps = int(n_steps)
        times = self.t0 + self.dt * np.arange(self.n_steps + 1)
        self.times = times
        if tables is None:
            tables = self.stm_tables(orbit, self.t0, self.dt, self.n_steps)
        # (J+1, 6, 6) each: G = Phi(t_j, t0), Ginv = Phi(t0, t_j); GinvB = Ginv[:, :, 3:]
        self.G, self.Ginv, self.GinvB = tables
        self.keepouts = keepouts
        self.grid = KeepOutGrid(keepouts, self.t0, self.dt, self.n_steps)
        self.r_req = options.required_clearance_m
        self._acc = (orbit.a, orbit.e, orbit.mu)
        # relative_accel_bound(r, v) = _acc_v v + _acc_r r (its coefficients, m/s^2 per
        # m/s and per m) and the position rows of G, contiguous, for the arc screen
        self._acc_r = float(relative_accel_bound(*self._acc, 1.0, 0.0))
        self._acc_v = float(relative_accel_bound(*self._acc, 0.0, 1.0))
        self._G3 = np.ascontiguousarray(self.G[:, :3, :])
        # G as one (6, 6 (J+1)) matrix, G_cm[k, i (J+1) + j] = G[j][i, k]: a @ G_cm gives
        # every row i of G[j] a for all grid times j, component-major
        self.G_cm = np.ascontiguousarray(self.G.transpose(2, 1, 0).reshape(6, -1))

    @staticmethod
    def stm_tables(orbit: Orbit, t0: float, dt: float, n_steps: int) -> tuple:
        """(G, Ginv, GinvB) of the grid ``t_j = t0 + j dt``, j = 0..n_steps (read-only:
        :class:`Planner` shares them between requests with the same t0, dt, n_steps)."""
        times = float(t0) + float(dt) * np.arange(int(n_steps) + 1)
        G = orbit.stm(float(t0), times)
        Ginv = orbit.stm(times, float(t0))
        GinvB = np.ascontiguousarray(Ginv[:, :, 3:])
        for a in (G, Ginv, GinvB):
            a.flags.writeable = False
        return G, Ginv, GinvB

    # -------------------------------------------------------------- arcs (tree edges)
    def explicit_equation(self, m, steps, r0, v0, r1, rcond: float = 1e-10):
        """Batched eqs. 9-11 on the grid (same maths as :meth:`Orbit.two_impulse`, with
        ``Phi(t_{m+p}, t_m) = G[m+p] Ginv[m]`` from the table instead of new Kepler solves).

        m (A,) departure grid indices, steps (A,) flight steps, r0/v0 (A,3) position and
        velocity before the departure burn, r1 (3,) or (A,3) arrival position (m, m/s).
        Returns (v_depart (A,3) = paper's Delta V^-, v_arrive (A,3) = Delta V^+, singular
        (A,) bool: Phi12 ill-conditioned, |det| < rcond * (|Phi12|_F / sqrt 3)^3)."""
        m = np.asarray(m, int)
        Gj = self.G[m + np.asarray(steps, int)]                  # (A,6,6)
        Qi = self.Ginv[m]                                        # (A,6,6)
        yr = np.einsum("aij,aj->ai", Qi[:, :, :3], r0)           # Ginv[m] [r0; 0]
        p12 = np.matmul(Gj[:, :3, :], Qi[:, :, 3:])              # Phi12 (A,3,3)
        rhs = r1 - np.einsum("aij,aj->ai", Gj[:, :3, :], yr)
        det = np.linalg.det(p12)
        scale = (np.sqrt(np.einsum("aij,aij->a", p12, p12)) / np.sqrt(3.0)) ** 3
        singular = ~(np.abs(det) > rcond * scale)
        safe = np.where(singular[:, None, None], np.eye(3), p12)
        vd = np.linalg.solve(safe, rhs[..., None])[..., 0]
        y = yr + np.einsum("aij,aj->ai", Qi[:, :, 3:], vd)
        va = np.einsum("aij,aj->ai", Gj[:, 3:, :], y)
        return vd, va, singular

    def arc_states(self, m0: int, x_post: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """States (A, L, 6) of arcs leaving grid index ``m0`` with post-burn states
        ``x_post`` (A,6) for ``steps`` (A,) grid steps; samples beyond an arc's end repeat
        its last state. L = max(steps) + 1."""
        steps = np.asarray(steps, int)
        L = int(steps.max()) + 1
        y = x_post @ self.Ginv[m0].T                           # (A, 6) epoch-equivalent
        Gs = self.G[m0:m0 + L]                                 # (L, 6, 6) view
        states = np.einsum("lij,aj->ali", Gs, y, optimize=False)
        k = np.arange(L)
        over = k[None, :] > steps[:, None]
        if np.any(over):
            last = states[np.arange(len(steps)), steps]        # (A, 6)
            states = np.where(over[..., None], last[:, None, :], states)
        return states

    def arc_pad(self, states: np.ndarray) -> np.ndarray:
        """Conservative sampling pad (m) per arc (A,) from its sampled states (A,L,6)."""
        speed = np.sqrt(np.einsum("ali,ali->al", states[..., 3:], states[..., 3:])).max(axis=1)
        rmax = np.sqrt(np.einsum("ali,ali->al", states[..., :3], states[..., :3])).max(axis=1)
        return self.pad_from(rmax, speed)

    def pad_from(self, rmax, speed) -> np.ndarray:
        """Conservative sampling pad (m) of arcs whose samples stay within ``rmax`` (m) of
        the target at speeds <= ``speed`` (m/s): ``(v + a_max dt/2) dt/2``."""
        a_max = relative_accel_bound(*self._acc, rmax, speed)
        return (speed + a_max * self.dt / 2.0) * self.dt / 2.0

    def arcs_clear(self, m0: int, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ok (A,), min slack (A,) m): every sample of each arc clears every keep-out by
        robot radius + safety margin + the arc's pad (eq. 13)."""
        if self.keepouts.empty:
            return np.ones(len(states), bool), np.full(len(states), np.inf)
        j = m0 + np.arange(states.shape[1])
        pad = self.arc_pad(states)
        clear = self.grid.clearance(states[..., :3], j[None, :],
                                    cutoff=self.r_req + float(pad.max()) + 1.0)
        slack = clear.min(axis=1) - self.r_req - pad
        return slack >= 0.0, slack

    def arcs_clear_screened(self, m0, x_post: np.ndarray, steps: np.ndarray,
                            stride: int) -> np.ndarray:
        """Same answer as :meth:`arcs_clear` on the full samples (every grid step), for
        arcs leaving grid indices ``m0`` (A,) (or one int) with post-burn states
        ``x_post`` (A,6) for ``steps`` (A,) grid steps, computed coarse-first and refined
        only where needed. Returns ok (A,).

        Level 0 evaluates every ``stride``-th sample of each arc (and its end): the
        clearance D and the speed. Clearance is Lipschitz in time with constant ``V =
        v_up + v_obstacle`` (``v_up`` = coarse max speed + a_max stride dt/2 bounds the
        robot's speed everywhere on the arc), so every fine sample strictly between two
        evaluated samples a < b has clearance >= (D_a + D_b - V (b - a) dt) / 2. An
        interval whose bound reaches ``r_req + pad(v_up)`` (>= the fine test's threshold)
        is proven; the others are split in four and their new samples evaluated, until
        every interval is proven or has no inner sample. An evaluated sample (itself a
        fine sample) below ``r_req + pad(coarse max speed)`` (<= the fine threshold)
        rejects its arc; an arc with a sample between the two thresholds gets the full
        fine test. Accepted arcs therefore pass the fine test and rejected ones fail it.
        Batches of at least ``_PRESCREEN_MIN`` arcs first go through :meth:`_prescreen`
        (positions at every other level-0 offset); only its survivors get level 0."""
        steps = np.asarray(steps)
        A = len(steps)
        if self.keepouts.empty or A == 0:
            return np.ones(A, bool)
        m0 = np.asarray(m0)
        if m0.shape != (A,):
            m0 = np.broadcast_to(m0, (A,))
        stride = max(1, int(stride))
        y_all = np.einsum("aij,aj->ai", self.Ginv.take(m0, axis=0), x_post)
        ks = self._level0_offsets(steps, stride)
        if _PRESCREEN_MIN <= A <= max(1, 400_000 // len(ks)) and len(ks) >= 4:
            # most rejected arcs are inside a keep-out at every other level-0 sample:
            # positions alone there reject them, before the states of the whole level
            dead = self._prescreen(m0, steps, y_all, ks[_PRESCREEN_SLICE])
            if dead.any():
                live = (~dead).nonzero()[0]
                ok = np.zeros(A, bool)
                if len(live):
                    ok[live] = self._screen(m0[live], x_post[live], steps[live],
                                            y_all[live], stride)
                return ok
        return self._screen(m0, x_post, steps, y_all, stride, ks)

    @staticmethod
    def _level0_offsets(steps, stride: int) -> np.ndarray:
        """Level-0 offsets 0, stride, 2 stride, ... <= L = max(steps) and a last column
        beyond every arc's end (clipped to each arc's end by the caller: its end sample)."""
        L = int(steps.max())
        return np.concatenate((np.arange(0, L + 1, stride), (L + 1,)))

    def _screen(self, m0, x_post, steps, y_all, stride: int, ks=None) -> np.ndarray:
        """Level 0 and its refinement (:meth:`arcs_clear_screened`) for arcs with epoch
        states ``y_all`` (A,6) (= Ginv[m0] x_post); ``ks`` its offsets when known."""
        A = len(steps)
        if ks is None:
            ks = self._level0_offsets(steps, stride)
        per = max(1, 400_000 // len(ks))                          # arcs per gather block
        if A <= per:
            reject, ambiguous, thr_up, thr_lo, v_rel, pend = self._screen_level0(
                m0, steps, y_all, ks, stride)
        else:
            parts = [self._screen_level0(m0[s0:s0 + per], steps[s0:s0 + per],
                                         y_all[s0:s0 + per], ks, stride)
                     for s0 in range(0, A, per)]
            reject, ambiguous, thr_up, thr_lo, v_rel = (
                np.concatenate([q[n] for q in parts]) for n in range(5))
            pend = [np.concatenate([q[5][n] + (s0 if n == 0 else 0)
                                    for s0, q in zip(range(0, A, per), parts)])
                    for n in range(5)]
        arc, ka, kb, Da, Db = pend
        half = stride * self.dt / 2.0
        dt = self.dt
        G3 = self._G3
        while len(arc):
            keep = ~reject[arc]
            if not keep.all():
                arc, ka, kb, Da, Db = arc[keep], ka[keep], kb[keep], Da[keep], Db[keep]
                if len(arc) == 0:
                    break
            ln = kb - ka
            # intervals of <= _FULL_SPLIT steps: every inner sample at once (no further
            # level for them); longer ones: split in four (padding columns = kb: unused)
            full = ln <= _FULL_SPLIT
            if full.all():
                pts = ka[:, None] + _INNER
            else:
                quarter = np.concatenate([(ln[:, None] * _FRAC) // 4,
                                          np.broadcast_to(ln[:, None],
                                                          (len(ln), len(_INNER) - 3))],
                                         axis=1)
                pts = ka[:, None] + np.where(full[:, None], _INNER, quarter)
            valid = pts < kb[:, None]
            pa = np.repeat(arc, valid.sum(axis=1))             # arc of each sample
            pk = pts[valid]
            j = m0.take(pa) + pk
            pos = np.einsum("pij,pj->pi", G3.take(j, axis=0), y_all.take(pa, axis=0))
            tu_p = thr_up.take(pa)
            cutoff = float((tu_p + v_rel.take(pa) * half).max()) + 1.0
            d = self.grid.clearance(pos, j, cutoff=cutoff)
            reject[pa[d < thr_lo.take(pa)]] = True
            ambiguous[pa[d < tu_p]] = True
            if full.all():                      # every inner sample evaluated: done
                break
            Dp = np.broadcast_to(Db[:, None], pts.shape).copy()
            Dp[valid] = d
            P = np.where(valid, pts, kb[:, None])
            Bk = np.concatenate([ka[:, None], P, kb[:, None]], axis=1)       # (n, 5)
            BD = np.concatenate([Da[:, None], Dp, Db[:, None]], axis=1)
            lk, rk = Bk[:, :-1], Bk[:, 1:]
            bound = 0.5 * (BD[:, :-1] + BD[:, 1:] - v_rel[arc][:, None] * (rk - lk) * dt)
            todo = (rk - lk >= 2) & (bound < thr_up[arc][:, None])
            ii, ci = todo.nonzero()
            arc, ka, kb = arc[ii], lk[ii, ci], rk[ii, ci]
            Da, Db = BD[ii, ci], BD[ii, ci + 1]
        ok = ~(reject | ambiguous)
        fall = (ambiguous & ~reject).nonzero()[0]
        if len(fall):
            m0 = np.ascontiguousarray(m0)
            ok[fall] = self._arcs_clear_fine(m0, x_post, steps, fall)[fall]
        return ok

    def _prescreen(self, mm, stp, y, ks) -> np.ndarray:
        """(a,) bool: arcs (as in :meth:`_screen_level0`) with a position at offsets ``ks``
        (clipped to each arc's end) whose clearance is below ``r_req``. Every such sample
        is a fine sample and the fine test's threshold is ``r_req`` + a pad >= 0, so these
        arcs fail it."""
        off = np.minimum(ks, stp[:, None])
        idx = off + mm[:, None]
        a, K = off.shape
        pos = np.matmul(self._G3.take(idx, axis=0).reshape(a, K * 3, 6),
                        y[:, :, None]).reshape(a, K, 3)
        kg = self.grid
        if kg._few:
            comp = np.ascontiguousarray(pos.transpose(2, 0, 1)).reshape(3, -1)
            D = kg.clearance_soa(comp, idx, (a, K), self.r_req + 1.0)
        else:
            D = kg.clearance(pos, idx, cutoff=self.r_req + 1.0)
        return (D < self.r_req).any(axis=1)

    def _screen_level0(self, mm, stp, y, ks, stride):
        """Level 0 of :meth:`arcs_clear_screened` for arcs leaving grid indices ``mm``
        (a,) for ``stp`` (a,) steps with epoch states ``y`` (a,6) (= Ginv[m] x_post):
        samples at offsets ``ks`` clipped to each arc's end. Returns reject, ambiguous,
        the upper/lower thresholds and the relative speed bound (a,) each, and the
        intervals still to prove (arc, ka, kb, D_a, D_b)."""
        dt = self.dt
        half = stride * dt / 2.0
        a = len(stp)
        off = np.minimum(ks, stp[:, None])                       # (a, K+1)
        idx = off + mm[:, None]
        K1 = off.shape[1]
        # states (a, K+1, 6): one small matrix product per arc (BLAS)
        st = np.matmul(self.G.take(idx, axis=0).reshape(a, K1 * 6, 6),
                       y[:, :, None]).reshape(a, K1, 6)
        sq = np.square(st).reshape(a, K1, 2, 3)                  # |r|^2, |v|^2 per sample
        n2 = sq[..., 0] + sq[..., 1]
        n2 += sq[..., 2]
        # (max over the samples of a contiguous (a, 2, K+1) copy: 2.5x faster than over
        # the middle axis of (a, K+1, 2))
        rmax, speed = np.sqrt(np.ascontiguousarray(n2.transpose(0, 2, 1)).max(axis=2)).T
        # relative_accel_bound(rmax + speed * stride dt, speed + 1) with its
        # coefficients precomputed
        a_max = self._acc_v * (speed + 1.0) + self._acc_r * (rmax + speed * (2.0 * half))
        v_up = speed + a_max * half
        tu = self.r_req + (v_up + a_max * (dt / 2.0)) * (dt / 2.0)   # >= fine threshold
        tl = self.r_req + speed * (dt / 2.0)                         # <= fine threshold
        vr = v_up + self.grid.max_moving_speed
        cutoff = float((tu + vr * half).max()) + 1.0
        kg = self.grid
        if kg._few:                                             # component-major input
            comp = np.ascontiguousarray(st[..., :3].transpose(2, 0, 1)).reshape(3, -1)
            D = kg.clearance_soa(comp, idx, (a, K1), cutoff)     # (a, K+1)
        else:
            D = kg.clearance(st[..., :3], idx, cutoff=cutoff)
        reject = (D < tl[:, None]).any(axis=1)
        ambiguous = (D < tu[:, None]).any(axis=1)
        # intervals between consecutive evaluated samples still to prove
        ka, kb = off[:, :-1], off[:, 1:]
        bound = 0.5 * (D[:, :-1] + D[:, 1:] - vr[:, None] * (kb - ka) * dt)
        todo = (kb - ka >= 2) & (bound < tu[:, None]) & ~reject[:, None]
        fi = todo.ravel().nonzero()[0]
        ai = fi // (K1 - 1)
        fo = fi + ai                                            # flat index in (a, K+1)
        offr, Dr = off.ravel(), D.ravel()
        return (reject, ambiguous, tu, tl, vr,
                (ai, offr[fo], offr[fo + 1], Dr[fo], Dr[fo + 1]))

    def _gather(self, m0, x_post, steps, ks):
        """States (a,K,6) of arcs at offsets ks clipped to their ends, plus the end
        sample, and their grid indices (a,K)."""
        idx = np.concatenate([m0[:, None] + np.minimum(ks[None, :], steps[:, None]),
                              (m0 + steps)[:, None]], axis=1)
        y = np.einsum("aij,aj->ai", self.Ginv[m0], x_post)
        return np.einsum("akij,aj->aki", self.G[idx], y), idx

    def _arcs_clear_fine(self, m0, x_post, steps, which) -> np.ndarray:
        """Full-resolution test of :meth:`arcs_clear` (every grid sample, the arc's own
        pad) for arcs ``which``, gathered in blocks."""
        ok = np.zeros(len(steps), bool)
        L = int(steps[which].max()) if len(which) else 0
        ks = np.arange(L + 1)
        per = max(1, 400_000 // (L + 2))
        for s0 in range(0, len(which), per):
            w = which[s0:s0 + per]
            st, idx = self._gather(m0[w], x_post[w], steps[w], ks)
            pad = self.arc_pad(st)
            clear = self.grid.clearance(st[..., :3], idx,
                                        cutoff=self.r_req + float(pad.max()) + 1.0)
            ok[w] = clear.min(axis=1) - self.r_req - pad >= 0.0
        return ok

    def plume_free_around(self, points, j) -> np.ndarray:
        """(A,) bool: every burn fired at point (A,3) at grid index j (A,) passes
        :meth:`plume_ok` -- no body within plume length + margin of it (by a micrometre
        more, against rounding): its exhaust cone, inside that ball, cannot reach one."""
        o = self.options
        return (self.grid.plume_body_gap(points, j)
                >= o.plume_length_m + o.plume_margin_m + _PLUME_FREE_SLACK_M)

    def plume_ok(self, apex, dv, j) -> np.ndarray:
        """(A,) bool: burns dv (A,3) at positions apex (A,3), grid indices j, plume no
        body (eq. 14)."""
        o = self.options
        gap = self.grid.plume_clearance(apex, dv, j, o.plume_half_angle_rad, o.plume_length_m,
                                        cutoff=o.plume_margin_m + 1.0)
        return gap >= o.plume_margin_m

    def lower_bound(self, x0, goal, j_end: int, n_lp: int):
        """LP floor on sum |dv|_1 for flight time ``j_end*dt`` (:mod:`lower_bound`), with
        W(t_j) = G[j_end] Ginv[j] B from the table: LP on <= n_lp grid times, certified
        on every grid time (step dt)."""
        W = np.matmul(self.G[j_end], self.GinvB[:j_end + 1])      # (j_end+1, 6, 3)
        b = np.asarray(goal, float) - self.G[j_end] @ np.asarray(x0, float)
        pick = np.unique(np.round(np.linspace(0, j_end, min(n_lp, j_end + 1))).astype(int))
        return lower_bound_from_w(W[pick], W, self.dt, b)

    # ------------------------------------------------------------------ whole plans
    def plan_states(self, x0: np.ndarray, idx: np.ndarray, dvs: np.ndarray,
                    j_end: int) -> np.ndarray:
        """Post-burn states (j_end+1, 6) of a plan at grid indices 0..j_end."""
        # epoch-equivalent state y_j = Ginv[0] x0 + sum_{idx_i <= j} Ginv[idx_i] B dv_i as a
        # running sum of the increments (the same additions, in the same order, as adding
        # each increment to every later row)
        d = np.zeros((j_end + 1, 6))
        d[0] = x0 @ self.Ginv[0].T
        idx = np.asarray(idx, int)
        inside = idx <= j_end
        np.add.at(d, idx[inside], np.einsum("nij,nj->ni", self.GinvB[idx[inside]],
                                            np.asarray(dvs, float)[inside]))
        y = np.cumsum(d, axis=0)
        return np.einsum("jik,jk->ji", self.G[:j_end + 1], y)

    def verify(self, x0, goal, idx, dvs, j_end: int, goal_tol_m: float = 1e-6,
               goal_tol_mps: float = 1e-8) -> Verification:
        """Exact constraint check of a plan (eqs. 12-14 and the goal), as in the search:
        every coasting segment sampled at every grid step, padded by its own
        conservative pad; every burn's plume at its grid time."""
        o = self.options
        idx = np.asarray(idx, int)
        dvs = np.asarray(dvs, float).reshape(-1, 3)
        norms = np.linalg.norm(dvs, axis=1)
        max_dv = float(norms.max()) if len(norms) else 0.0
        dv_ok = bool(np.all(norms <= o.delta_v_max_mps * (1 + 1e-9)))
        post = self.plan_states(x0, idx, dvs, j_end)
        goal_ok = bool(np.linalg.norm(post[-1, :3] - goal[:3]) <= goal_tol_m
                       and np.linalg.norm(post[-1, 3:] - goal[3:]) <= goal_tol_mps)
        # coasting segments [a_k, b_k] between consecutive burn indices, all at once: the
        # positions are the plan's at every grid index, a segment's velocities its post-burn
        # ones on [a_k, b_k) and the pre-burn one at b_k; each segment padded by its own
        # conservative pad (arc_pad), a sample shared by two segments by the larger one
        starts = np.unique(np.concatenate([[0], idx[idx < j_end]]))
        min_clear = np.inf
        min_margin = np.inf
        bad = np.zeros(0, int)
        if not self.keepouts.empty and j_end > 0:
            ends = np.append(starts[1:], j_end)
            burn = np.zeros((j_end + 1, 3))
            inside = idx <= j_end
            burn[idx[inside]] = dvs[inside]
            v_post = np.sqrt(np.einsum("ji,ji->j", post[:, 3:], post[:, 3:]))
            v_pre = post[:, 3:] - burn
            v_pre = np.sqrt(np.einsum("ji,ji->j", v_pre, v_pre))
            r = np.sqrt(np.einsum("ji,ji->j", post[:, :3], post[:, :3]))
            speed = np.maximum(np.maximum.reduceat(v_post[:j_end], starts), v_pre[ends])
            rmax = np.maximum(np.maximum.reduceat(r[:j_end], starts), r[ends])
            pad = self.pad_from(rmax, speed)                                 # (segments,)
            seg = np.searchsorted(starts, np.arange(j_end + 1), side="right") - 1
            pad_at = pad[seg]
            pad_at[starts[1:]] = np.maximum(pad_at[starts[1:]], pad[:-1])
            clear = self.grid.clearance(post[:, :3], np.arange(j_end + 1))
            slack = clear - self.r_req - pad_at
            min_clear = float(clear.min()) - o.robot_radius_m
            min_margin = float(slack.min())
            bad = np.flatnonzero(slack < 0)
        # plume of every non-zero burn at its (post-burn) position
        live = norms > 1e-12
        gaps = np.full(len(idx), np.inf)
        if np.any(live):
            gaps[live] = self.grid.plume_clearance(post[idx[live], :3], dvs[live], idx[live],
                                                   o.plume_half_angle_rad, o.plume_length_m)
        bad_burns = np.nonzero(gaps < o.plume_margin_m)[0]
        return Verification(
            delta_v_ok=dv_ok, collision_free=len(bad) == 0, plume_free=len(bad_burns) == 0,
            goal_ok=goal_ok, min_clearance_m=min_clear, min_margin_m=min_margin,
            min_plume_gap_m=float(gaps.min()) if len(gaps) else float("inf"),
            max_dv_mps=max_dv, bad_samples=bad,
            bad_burns=bad_burns, states=post)


def _inv3(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverses (3,3,...) and determinants (...) of 3x3 matrices stored component-major
    (``a[i, j]`` is the array of all (i, j) entries), by cofactors as elementwise array
    operations on contiguous arrays (much faster than LAPACK per tiny matrix). Singular
    matrices give inf/nan entries; the caller masks them."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det = 1.0 / det
    out = np.empty(a.shape)
    np.multiply(c00, inv_det, out=out[0, 0])
    np.multiply(c01, inv_det, out=out[1, 0])
    np.multiply(c02, inv_det, out=out[2, 0])
    np.multiply(a02 * a21 - a01 * a22, inv_det, out=out[0, 1])
    np.multiply(a00 * a22 - a02 * a20, inv_det, out=out[1, 1])
    np.multiply(a01 * a20 - a00 * a21, inv_det, out=out[2, 1])
    np.multiply(a01 * a12 - a02 * a11, inv_det, out=out[0, 2])
    np.multiply(a02 * a10 - a00 * a12, inv_det, out=out[1, 2])
    np.multiply(a00 * a11 - a01 * a10, inv_det, out=out[2, 2])
    return out, det


class _Tree:
    """Milestones V (paper Table 1): root x_init, first (x_fms) and second (x_sms)
    milestones. Per node: position (m), arrival velocity before any burn (m/s), grid
    index of its time, cost-to-come (sum |dv|_1 of the burns before it + k * elapsed),
    parent, the burn at the parent that started its incoming arc (m/s), depth, kind
    (0 root, 1 first, 2 second) and its incoming arc's flight steps."""

    def __init__(self, cap: int = 256):
        self.n = 0
        self.pos = np.zeros((cap, 3))
        self.vel = np.zeros((cap, 3))
        self.j = np.zeros(cap, int)
        self.cost = np.zeros(cap)
        self.parent = np.full(cap, -1)
        self.dv = np.zeros((cap, 3))
        self.depth = np.zeros(cap, int)
        self.kind = np.zeros(cap, int)
        self.steps = np.zeros(cap, int)

    def add(self, pos, vel, j, cost, parent, dv, depth, kind, steps) -> int:
        if self.n == len(self.j):
            for name in ("pos", "vel", "j", "cost", "parent", "dv", "depth", "kind", "steps"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.zeros_like(arr)]))
        i = self.n
        self.pos[i], self.vel[i], self.j[i], self.cost[i] = pos, vel, j, cost
        self.parent[i], self.dv[i], self.depth[i] = parent, dv, depth
        self.kind[i], self.steps[i] = kind, steps
        self.n += 1
        return i

    def add_many(self, pos, vel, j, cost, parent, dv, depth, kind, steps) -> list[int]:
        """Append n milestones at once (arrays of n rows, as in :meth:`add`); returns
        their indices."""
        n = len(j)
        while self.n + n > len(self.j):
            for name in ("pos", "vel", "j", "cost", "parent", "dv", "depth", "kind", "steps"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.zeros_like(arr)]))
        sl = slice(self.n, self.n + n)
        self.pos[sl], self.vel[sl], self.j[sl], self.cost[sl] = pos, vel, j, cost
        self.parent[sl], self.dv[sl], self.depth[sl] = parent, dv, depth
        self.kind[sl], self.steps[sl] = kind, steps
        self.n += n
        return list(range(sl.start, sl.stop))

    def neighbours(self, point, k: int) -> np.ndarray:
        """Indices of the k nearest milestones to ``point`` (m) -- (3,) or (X,3) --
        nearest first: (k,) or (X, k). Exact squared distances to every milestone (the
        tree has at most a few hundred; faster than building a k-d tree every round)."""
        pts = np.asarray(point, float)
        one = pts.ndim == 1
        pts = pts.reshape(-1, 3)
        P = self.pos[:self.n]
        k = min(k, self.n)
        # squared distances component by component on (X, n) arrays (no (X, n, 3)
        # temporary)
        a = pts[:, 0:1] - P[:, 0]
        d2 = a * a
        for c in (1, 2):
            a = pts[:, c:c + 1] - P[:, c]
            a *= a
            d2 += a
        r_ = np.arange(len(d2))[:, None]
        if k < self.n:
            cand = d2.argpartition(k - 1, axis=1)[:, :k]
            cand.sort(axis=1)
        else:
            cand = np.broadcast_to(np.arange(self.n), d2.shape)
        # nearest first; equal distances by index (a stable sort of index-sorted ones)
        order = d2[r_, cand].argsort(axis=1, kind="stable")
        ids = cand[r_, order]
        return ids[0] if one else ids

    def path(self, i: int) -> list[int]:
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return out[::-1]


class _Rows:
    """Explicit-equation rows (see :meth:`_Search._add_rows`): per row, for Q flight
    times, K = Phi12^-1 (R,3,3,Q), Phi22
    (R,Q,3,3: one flight time's matrix contiguous, as the goal test gathers them),
    flight steps and singular flags (R,Q), count (R,); ``of_m`` maps a departure grid
    index to its shared row (-1: none yet). They depend only on the orbit, the grid (t0,
    dt, n_steps) and the flight-time range, not on the request's start, goal or
    keep-outs, so when every row is a shared one (each milestone's pool is every
    admissible flight time) :class:`Planner` keeps the table between requests."""

    def __init__(self, rcap: int, Q: int, n_grid: int):
        self.n_rows = 0
        # rows below n_rows are written whole by _add_rows before any read: no zeroing
        self.K = np.empty((rcap, 3, 3, Q))
        self.P22 = np.empty((rcap, Q, 3, 3))
        self.steps = np.empty((rcap, Q), int)
        self.sing = np.ones((rcap, Q), bool)
        self.n = np.zeros(rcap, int)
        # per row, what a milestone's first-milestone costs need and which depends only
        # on the row (see _Search._pool_costs): the flight steps as floats, the columns
        # that leave room for a goal connection and are not singular, and the count up
        # to the last such column
        self.steps_f = np.empty((rcap, Q))
        self.fm_keep = np.zeros((rcap, Q), bool)
        self.fm_n = np.zeros(rcap, int)
        self.of_m = np.full(n_grid, -1)

    def grow(self, need: int) -> None:
        if need > len(self.K):
            extra = max(need, 2 * len(self.K)) - len(self.K)
            for name in ("K", "P22", "steps", "sing", "n", "steps_f", "fm_keep", "fm_n"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate(
                    [arr, np.zeros((extra,) + arr.shape[1:], arr.dtype)]))


class _PackedBurns:
    """Candidate burns dV (m/s, LVLH) of (group g, neighbour n, flight column q), stored
    per (g, n) pair as a (3, span) block at ``buf[off:]`` (component-major), for columns
    q < span (:meth:`_Search._first_candidates`); ``at`` gathers (m,3) rows."""

    def __init__(self, buf: np.ndarray, off: np.ndarray, span: np.ndarray, k: int):
        self.buf, self.off, self.span, self.k = buf, off, span, k

    def at(self, g, n, q) -> np.ndarray:
        p = np.asarray(g) * self.k + np.asarray(n)
        first = self.off[p] + np.asarray(q)
        return self.buf[first[:, None] + self.span[p][:, None] * np.arange(3)]


class _GoalBurns:
    """Departure burns dV^- = K r_goal + c - v (m/s, LVLH) of a goal test's candidates
    (group g = node ``nodes[g]`` with explicit-equation row ``rows[g]``, flight column
    q), computed where read -- :meth:`_Search._pick_batch` and the solutions read only
    the few with finite J; ``at`` returns (m,3) rows (n: the one parent column, 0)."""

    def __init__(self, row_Kg: np.ndarray, rows: np.ndarray, pool_cv: np.ndarray,
                 nodes: np.ndarray):
        self.row_Kg, self.rows, self.pool_cv, self.nodes = row_Kg, rows, pool_cv, nodes

    def at(self, g, n, q) -> np.ndarray:
        g = np.asarray(g)
        return self.row_Kg[self.rows[g], :, q] + self.pool_cv[self.nodes[g], :, q]


@dataclass
class _Solution:
    node: int
    steps: int
    dv_depart: np.ndarray
    dv_final: np.ndarray
    cost_j: float


class _Search:
    """One planning request: the tree search of Tables 1-4 on a :class:`PlanGrid`."""

    def __init__(self, grid: PlanGrid, options: PlannerOptions, start, goal, rng,
                 deadline: float, max_iterations: int, workspace, rows: _Rows | None = None):
        self.g = grid
        self.o = options
        self.start = start
        self.goal = goal
        self.rng = rng
        self.deadline = deadline
        self.max_iterations = max_iterations
        self.tree = _Tree()
        self.tree.add(start[:3], start[3:], 0, 0.0, -1, np.zeros(3), 0, 0, 0)
        self.solutions: list[_Solution] = []
        self.feasible_count = 0
        self.iterations = 0
        self.n_first = 0
        self.n_second = 0
        self.p_min = max(1, int(math.ceil(options.t_edge_min_s / grid.dt - 1e-9)))
        edge_max = options.t_edge_max_s or options.t_max_s
        self.p_edge_max = max(self.p_min, int(math.floor(edge_max / grid.dt + 1e-9)))
        self.lo, self.hi = workspace
        self.stop_reason = ""
        self.pool_q = int(min(options.n_flight_times,
                              max(1, self.p_edge_max - self.p_min + 1)))
        Q = self.pool_q
        # Pools in component-major ("structure of arrays") layout, flight times last, so
        # the batched products below run over contiguous memory. Per milestone: its
        # pool's flight steps, singular flags, cv = c - v_i and u (see _pool) (N,3,Q),
        # the part of a first-milestone cost J that does not depend on x_rand (N,Q) (inf
        # where the flight time is excluded) and the row of the shared
        # explicit-equation table holding its K, Phi22.
        cap = options.max_first_milestones * (1 + options.n_second) + 1
        self.pool_n = np.full(cap, -1)
        # (a pool's rows are written when it is computed, pool_n >= 0 -- cv and u only up
        # to its chunk's longest pool_n, the columns beyond unset: no zeroing)
        self.pool_steps = np.empty((cap, Q), int)
        self.pool_cv = np.empty((cap, 3, Q))
        self.pool_base = np.full((cap, Q), np.inf)
        # per milestone: its pool's first-milestone columns end here (pool_base is inf
        # from this column on: later flight times leave no room for a goal connection --
        # pools are sorted by flight time -- or the tree is at its depth limit)
        self.pool_nfm = np.zeros(cap, int)
        self.pool_u = np.empty((cap, 3, Q))
        self.pool_sing = np.ones((cap, Q), bool)
        self.pool_row = np.full(cap, -1)
        # per milestone (with its pool): no body within plume reach of it at its grid
        # time, so every departure burn there passes eq. 14 (PlanGrid.plume_free_around);
        # likewise per grid index for the final burn at the goal (set at the first goal
        # test)
        self.pool_free = np.zeros(cap, bool)
        self.goal_free = None
        # explicit-equation rows (one per departure grid index m when the pool is every
        # flight time, else one per milestone): K = Phi12^-1, Phi22 (:class:`_Rows`,
        # shared between requests when ``rows`` is given) and, per request, K r_goal
        # (R,3,Q) with a flag per row whether it is computed yet
        self.shared_rows = self.p_edge_max - self.p_min + 1 <= Q
        rcap = min(cap, grid.n_steps + 1) if self.shared_rows else cap
        if rows is None or not self.shared_rows:
            rows = _Rows(rcap, Q, grid.n_steps + 1)
        self.rows = rows
        self.row_Kg = np.empty((len(rows.K), 3, Q))            # read where row_has_Kg
        self.row_has_Kg = np.zeros(len(rows.K), bool)
        self.stride = max(1, int(round(_SCREEN_STRIDE_S / grid.dt)))

    # ----------------------------------------------------------------- helpers
    def _out_of_time(self) -> bool:
        return time.perf_counter() > self.deadline

    def _pool(self, i: int) -> int:
        """RandomTime() of milestone i: its N_s flight times (grid steps uniform in
        [p_min, min(p_edge_max, n_steps - j_i)], without repetition; all of them when
        fewer), drawn once when the milestone is first used as a parent, with the
        explicit-equation terms of each (eqs. 9-10, ``Phi = Phi(t_j, t_i)`` =
        ``G[j] Ginv[i]``): ``v_depart = K r1 + c`` with K = Phi12^-1, c = -K Phi11 r_i,
        and ``v_arrive = u + Phi22 v_depart`` with u = Phi21 r_i. Phi11 r_i and Phi21 r_i
        are the grid-table rows ``G[j] (Ginv[i][:, :3] r_i)`` -- one matrix-vector
        product for all flight times -- and K, Phi22 depend only on (i's grid index,
        flight time), so they are shared by milestones at the same grid time. Every
        query against this parent (each x_rand, the goal) then evaluates all N_s arcs
        with one small matrix product. Stored in per-tree arrays (row i); returns the
        number of flight times (0: none fits in T_max).
        """
        self._ensure_pools(np.array([i]))
        return int(self.pool_n[i])

    def _ensure_pools(self, nodes) -> None:
        """Compute the missing pools of ``nodes`` (see :meth:`_pool`), all in one batch.

        The matrices K, Phi22 of a flight time depend only on the departure grid index
        m and the flight steps, not on the milestone: when a milestone's pool is every
        admissible flight time (no random draw) its row is shared by all milestones at
        the same m and computed once per request."""
        g, t = self.g, self.tree
        nodes = np.asarray(nodes)
        top = int(nodes.max()) + 1 if len(nodes) else 0
        Q = self.pool_q
        if top > len(self.pool_n):                              # (rarely) grow
            extra = max(top, 2 * len(self.pool_n)) - len(self.pool_n)
            self.pool_n = np.concatenate([self.pool_n, np.full(extra, -1)])
            self.pool_steps = np.concatenate([self.pool_steps, np.zeros((extra, Q), int)])
            self.pool_cv = np.concatenate([self.pool_cv, np.zeros((extra, 3, Q))])
            self.pool_base = np.concatenate([self.pool_base, np.full((extra, Q), np.inf)])
            self.pool_nfm = np.concatenate([self.pool_nfm, np.zeros(extra, int)])
            self.pool_u = np.concatenate([self.pool_u, np.zeros((extra, 3, Q))])
            self.pool_sing = np.concatenate([self.pool_sing, np.ones((extra, Q), bool)])
            self.pool_row = np.concatenate([self.pool_row, np.full(extra, -1)])
            self.pool_free = np.concatenate([self.pool_free, np.zeros(extra, bool)])
        nodes = nodes[self.pool_n[nodes] < 0]
        if len(nodes) == 0:
            return
        nodes = np.sort(nodes)                                  # sorted: RandomTime order
        nodes = nodes[_run_starts(nodes)]                       # (np.unique, cheaper)
        jn = t.j[nodes]
        self.pool_free[nodes] = g.plume_free_around(t.pos[nodes], jn)
        if self.shared_rows:
            # every milestone's pool is every admissible flight time: rows by grid index
            rows = self.rows.of_m[jn]
            miss = rows < 0
            if miss.any():
                # rows for whole aligned blocks of _ROW_BLOCK grid indices (fewer, larger
                # batches; most of a block's grid times get milestones soon anyway)
                blk = np.unique(jn[miss] // _ROW_BLOCK)
                new_m = (blk[:, None] * _ROW_BLOCK + np.arange(_ROW_BLOCK)).ravel()
                new_m = new_m[new_m <= g.n_steps]
                new_m = new_m[self.rows.of_m[new_m] < 0]
                self.rows.of_m[new_m] = self.rows.n_rows + np.arange(len(new_m))
                his = np.minimum(self.p_edge_max, g.n_steps - new_m)
                self._add_rows(new_m, [np.arange(self.p_min, h + 1) for h in his.tolist()],
                               np.maximum(his - self.p_min + 1, 0))
                rows = self.rows.of_m[jn]
        else:
            new_m, new_steps, new_n = [], [], []                # rows to compute
            rows = np.zeros(len(nodes), int)
            for r, i in enumerate(nodes):                       # RandomTime draws
                m = int(t.j[i])
                hi = min(self.p_edge_max, g.n_steps - m)
                count = hi - self.p_min + 1
                if count <= Q:                                  # every flight time
                    row = int(self.rows.of_m[m])
                    if row < 0:
                        row = self.rows.n_rows + len(new_m)
                        self.rows.of_m[m] = row
                        new_m.append(m)
                        new_steps.append(np.arange(self.p_min, hi + 1) if count > 0
                                         else np.zeros(0, int))
                        new_n.append(max(count, 0))
                else:
                    row = self.rows.n_rows + len(new_m)
                    new_m.append(m)
                    new_steps.append(np.sort(self.p_min
                                             + self.rng.choice(count, Q, replace=False)))
                    new_n.append(Q)
                rows[r] = row
            if new_m:
                self._add_rows(np.array(new_m, int), new_steps, np.array(new_n, int))
        self.pool_row[nodes] = rows
        st = self.rows.steps.take(rows, axis=0)             # (n,Q)
        pn = self.rows.n.take(rows)
        self.pool_steps[nodes] = st
        self.pool_sing[nodes] = self.rows.sing.take(rows, axis=0)
        self.pool_n[nodes] = pn
        # w = Phi11 r_i and u = Phi21 r_i for all flight times: G[m+p] (Ginv[m][:, :3] r_i)
        a = np.einsum("nij,nj->ni", g.Ginv[jn, :, :3], t.pos[nodes])   # (n,6)
        n_grid = g.n_steps + 1
        vel = t.vel[nodes][:, :, None]
        if n_grid <= 3 * Q:
            # few grid times: G[j] a_r for every grid time j and node r as one matrix
            # product (component-major: M[r, i, j]), then each node's flight times taken --
            # only up to its chunk's longest pool_n (nodes sorted by that count in
            # _FM_CHUNKS chunks, as the candidates); columns beyond stay unset: they are
            # excluded everywhere (pool_base inf, pool_sing true) and their reads are
            # NaN-safe (_first_candidates, connect_goals)
            M = a @ g.G_cm                                                 # (n, 6 n_grid)
            for part, L in _chunks_by(pn):
                nd = nodes[part]
                # (a node's columns from its pool_n on index past its flights -- clipped;
                # K = 0 there, so cv = -v exactly, and u is never read there)
                flat = ((part * (6 * n_grid))[:, None, None] + (np.arange(6) * n_grid)[:, None]
                        + (jn[part, None] + st[part, :L])[:, None, :])       # (c,6,L)
                wu = M.take(flat, mode="clip")                              # (c,6,L)
                self.pool_cv[nd, :, :L] = (-np.einsum("nijq,njq->niq",
                                                      self.rows.K[rows[part], :, :, :L],
                                                      wu[:, :3]) - vel[part])
                self.pool_u[nd, :, :L] = wu[:, 3:]
                self._pool_costs(nd, rows[part], L)
        else:
            wu = np.empty((len(nodes), Q, 6))
            for r, i in enumerate(nodes):
                n_i = int(self.pool_n[i])
                if n_i == 0:
                    wu[r] = 0.0
                    continue
                st_i = self.pool_steps[i, :n_i]
                j0 = int(t.j[i])
                Gs = (g.G[j0 + st_i[0]:j0 + st_i[0] + n_i] if st_i[-1] - st_i[0] == n_i - 1
                      else g.G[j0 + st_i])
                wu[r, :n_i] = (Gs.reshape(-1, 6) @ a[r]).reshape(n_i, 6)
                wu[r, n_i:] = 0.0
            wu = wu.transpose(0, 2, 1)                          # (n,6,Q)
            self.pool_cv[nodes] = (-np.einsum("nijq,njq->niq", self.rows.K.take(rows, axis=0),
                                              wu[:, :3]) - vel)
            self.pool_u[nodes] = wu[:, 3:]
            self._pool_costs(nodes, rows, Q)

    def _pool_costs(self, nodes, rows, L: int) -> None:
        """pool_base and pool_nfm of ``nodes`` (explicit-equation rows ``rows``) from
        their first L pool columns (pool_base stays inf beyond, as allocated): the
        first-milestone cost without the burn, cost-to-come + k * flight time, for flight
        times that leave room for a goal connection and are not singular (Table 3, eq.
        15; the row's ``fm_keep``), else inf -- and inf for all of a milestone at the
        depth limit. The row-level parts come precomputed from _add_rows (the same
        values as computing them here per milestone; several milestones share a row)."""
        t, rt = self.tree, self.rows
        base = rt.steps_f[rows, :L]
        base *= self.o.k_weight * self.g.dt
        base += t.cost[nodes][:, None]
        np.copyto(base, np.inf, where=~rt.fm_keep[rows, :L])
        deep = t.depth[nodes] + 3 > self.o.max_impulses
        if deep.any():
            base[deep] = np.inf
        self.pool_base[nodes, :L] = base
        self.pool_nfm[nodes] = np.where(deep, 0, np.minimum(rt.fm_n[rows], L))

    def _add_rows(self, m: np.ndarray, steps: list, n: np.ndarray) -> None:
        """Explicit-equation rows for departure grid indices m (R,) and flight steps
        (list of R arrays, <= Q each): ``[Phi12; Phi22] = G[m+p] Ginv[m] [0; I]`` (one
        stacked matrix product per block of rows), K = Phi12^-1 (3x3 cofactor inverse,
        vectorised); Phi12 with |det| < 1e-10 (|Phi12|_F/sqrt 3)^3 is marked singular
        (K = 0)."""
        g, Q = self.g, self.pool_q
        R = len(m)
        rt = self.rows
        need = rt.n_rows + R
        rt.grow(need)
        filler = np.eye(6, 3)                                   # harmless (masked below)
        # rows in chunks of _ROW_BLOCK, each over the flight columns its longest row has
        # (a late departure leaves few: the table is nearly triangular); beyond them K = 0,
        # steps = p_min, singular (Phi22 there is never read)
        for c0 in range(0, R, _ROW_BLOCK):
            c1 = min(R, c0 + _ROW_BLOCK)
            rs = slice(rt.n_rows + c0, rt.n_rows + c1)
            L = max(len(s_) for s_ in steps[c0:c1])
            if L < Q:
                rt.K[rs, :, :, L:] = 0.0
                rt.steps[rs, L:] = self.p_min
                rt.sing[rs, L:] = True
            if L == 0:
                continue
            st = rt.steps[rs, :L]                               # (view: written below)
            st[...] = self.p_min
            ks = n[c0:c1]
            pad = np.arange(L) >= ks[:, None]                   # (r, L) past a row's count
            for r, s_ in enumerate(steps[c0:c1]):
                st[r, :len(s_)] = s_
            # [Phi12; Phi22] of every (row, flight time) of the block: one gather of the
            # grid table at m + p and one stacked product with Ginv[m] B (padding
            # columns: clipped indices, replaced by the filler)
            mb = m[c0:c1]
            pb = np.matmul(g.G.take(mb[:, None] + st, axis=0, mode="clip").reshape(-1, 6 * L, 6),
                           g.GinvB.take(mb, axis=0)).reshape(-1, L, 6, 3)
            pb[pad] = filler
            P = pb.transpose(2, 3, 0, 1)                        # (6,3,r,L) view
            p12 = np.ascontiguousarray(P[:3])                   # component-major
            K, det = _inv3(p12)                                 # (3,3,r,L)
            scale = (np.sqrt(np.einsum("ijrq,ijrq->rq", p12, p12)) / np.sqrt(3.0)) ** 3
            sing = ~(np.abs(det) > 1e-10 * scale) | (np.arange(L)[None, :] >= n[c0:c1, None])
            np.copyto(K, 0.0, where=sing)
            rt.K[rs, :, :, :L] = K.transpose(2, 0, 1, 3)        # (3,3,r,L) -> (r,3,3,L)
            rt.P22[rs, :L] = pb[:, :, 3:]
            rt.sing[rs, :L] = sing
        sl = slice(rt.n_rows, need)
        rt.n[sl] = n
        # a flight of p steps from grid index m leaves room for the goal connection after
        # the new milestone when m + p <= n_steps - p_min (Table 3); columns past a row's
        # count are singular, hence excluded
        st = rt.steps[sl]
        keep = (m[:, None] + st <= g.n_steps - self.p_min) & ~rt.sing[sl]
        rt.steps_f[sl] = st
        rt.fm_keep[sl] = keep
        rt.fm_n[sl] = np.where(keep.any(axis=1), Q - np.argmax(keep[:, ::-1], axis=1), 0)
        rt.n_rows = need

    def _goal_rows(self, rows: np.ndarray) -> None:
        """K r_goal (3,Q) of explicit-equation rows ``rows`` not computed yet for this
        request's goal."""
        if len(self.row_Kg) < len(self.rows.K):
            extra = len(self.rows.K) - len(self.row_Kg)
            self.row_Kg = np.concatenate([self.row_Kg, np.zeros((extra,) + self.row_Kg.shape[1:])])
            self.row_has_Kg = np.concatenate([self.row_has_Kg, np.zeros(extra, bool)])
        r = np.unique(rows[~self.row_has_Kg[rows]])
        if len(r) == 0:
            return
        # only each row's first n flight columns (the only ones connect_goals reads), rows
        # sorted by that count in _FM_CHUNKS chunks
        gl = self.goal[:3]
        for part, L in _chunks_by(self.rows.n[r]):
            rr = r[part]
            K = self.rows.K[rr, :, :, :L]                       # (n,3,3,L)
            self.row_Kg[rr, :, :L] = K[:, :, 0] * gl[0] + K[:, :, 1] * gl[1] + K[:, :, 2] * gl[2]
        self.row_has_Kg[r] = True

    def _pick_batch(self, J, par, dv, end_pos, final_dv=None) -> np.ndarray:
        """Per group (one x_rand, or one milestone's goal connection) the column of its
        least-J candidate whose arc and burns satisfy eqs. 13-14, or -1.

        Candidates as dense (G, C) arrays: cost J (inf = excluded, e.g. eq. 12 failed),
        parent milestones ``par`` (G, k) (flight steps: the parents' pools); departure
        burn ``dv`` at the parent as (G, k, 3, Q), :class:`_PackedBurns` or
        :class:`_GoalBurns`, with C = k Q (column c = neighbour c // Q, flight time c % Q);
        arrival points ``end_pos`` (G,3) and, for goal connections, the final burn
        ``final_dv`` (G, k, 3, Q) whose plume is checked at the arrival (end_pos is then
        the goal: plume tests are skipped at the grid indices ``goal_free`` marks, as at
        the milestones ``pool_free`` marks). Each group's
        candidates are checked lazily in J order: a first window of ``check_chunk``
        (default 1: the least-J candidate, by a min reduction; else a partial sort), then
        all the rest for the groups without a feasible one -- all groups' windows in one
        vectorised batch; within a window the plume-free arcs are screened by rank in
        their group (first window: the least-J one, then ranks 1-63, 64-4095, ...; second
        window: ranks 0-31, 32-255, ...), each pass only for groups still without a
        feasible arc (in a goal test's second window the ranks are over all its candidates
        and only the arcs that pass get their plumes tested: there nearly every arc fails
        and few plumes touch a body). The answer equals checking every candidate and
        taking the least-J feasible one per group."""
        g, t = self.g, self.tree
        G, C = J.shape
        Q = C // par.shape[1]                  # flight columns per parent
        best = np.full(G, -1)
        if G == 0 or C == 0:
            return best
        open_ = np.isfinite(J).any(axis=1)
        lo, hi = 0, self.o.check_chunk
        while lo < C:
            rows = open_.nonzero()[0]
            if len(rows) == 0 or self._out_of_time():
                return best
            Jr = J if len(rows) == G else J[rows]
            r_ = np.arange(len(Jr))[:, None]          # (row index for 2-D gathers)
            if hi == 1:
                # the least-J candidate alone (the usual first window): a min reduction,
                # several times cheaper than a partial sort of the whole row
                cols = Jr.argmin(axis=1)[:, None]
            elif hi < C:
                part = Jr.argpartition(hi - 1, axis=1)[:, :hi]
                o = Jr[r_, part].argsort(axis=1, kind="stable")
                cols = part[r_, o][:, lo:hi]
            else:
                cols = Jr.argsort(axis=1, kind="stable")[:, lo:hi]
            live = np.isfinite(Jr[r_, cols])
            # a window reaching an excluded candidate ends its group after this round
            open_[rows[~live.all(axis=1)]] = False
            gi = np.repeat(rows, live.sum(axis=1))            # group of each candidate
            ci = cols[live]
            cn, cq = np.divmod(ci, Q)
            pn = par[gi, cn]
            jp = t.j[pn]
            stp = self.pool_steps[pn, cq]
            dsel = dv[gi, cn, :, cq] if isinstance(dv, np.ndarray) else dv.at(gi, cn, cq)
            # eq. 14 before the arc screen -- except in a goal test's second window, where
            # nearly every candidate fails its arc (its group's least-J arc already did)
            # and few plumes touch a body: there only arcs that pass get the plume test
            arcs_first = lo > 0 and final_dv is not None
            ok = (np.ones(len(gi), bool) if arcs_first else
                  self._plumes_clear(pn, dsel, jp, gi, cn, cq, stp, end_pos, final_dv))
            # screen the window's candidates (plume-free ones; in a goal test's second
            # window all, their plumes after their arcs) in passes by their rank in
            # their group -- first window: rank 0, then 1-63, 64-4095, ...; the second
            # (the rest): ranks 0-31, 32-255, 256-2047, ... -- each pass only for the
            # groups without a feasible arc yet: later candidates of a group with one
            # cannot change its answer, and most groups' least-J arc passes (98 % for
            # first milestones), so most candidates are never screened (the first window
            # of fewer than _SPLIT_GROUPS groups: one pass)
            k = ok.nonzero()[0]
            ok[k] = False
            if len(k):
                head = _run_starts(gi[k])
                starts = head.nonzero()[0]
                rank = np.arange(len(k)) - starts[np.cumsum(head) - 1]
                top = int(rank.max())
                resolved = np.zeros(G, bool)
                r_lo, r_hi, step = 0, 1, 64
                if lo:
                    # after a failed least-J arc the next feasible one is rarely among
                    # the next 30 (runs of one parent's neighbouring flight times fail
                    # together: a first milestone's is at rank ~100 in the median; a goal
                    # connection rarely succeeds past its least-J arc at all)
                    r_hi, step = _LATE_PASS, 8
                elif len(rows) < _SPLIT_GROUPS:
                    r_hi = top + 1          # few groups, first window: one call for all
                while r_lo <= top:
                    kk = k[(rank >= r_lo) & (rank < r_hi)] if r_lo or top else k
                    if r_lo:
                        kk = kk[~resolved[gi[kk]]]
                    if len(kk):
                        x_post = np.concatenate([t.pos[pn[kk]],
                                                 t.vel[pn[kk]] + dsel[kk]], axis=1)
                        res = g.arcs_clear_screened(jp[kk], x_post, stp[kk], self.stride)
                        if arcs_first and res.any():
                            a_ = kk[res]
                            res[res] = self._plumes_clear(pn[a_], dsel[a_], jp[a_], gi[a_],
                                                          cn[a_], cq[a_], stp[a_], end_pos,
                                                          final_dv)
                        ok[kk] = res
                        resolved[gi[kk[res]]] = True
                    r_lo, r_hi = r_hi, step * r_hi
            # first feasible per group in J order (gi is by group, then by J)
            hit = ok.nonzero()[0]
            if len(hit):
                hg = gi[hit]
                first = _run_starts(hg).nonzero()[0]      # (hg is sorted by group)
                best[hg[first]] = ci[hit[first]]
                open_[hg[first]] = False
            # then one window of all the rest (one sort of the few groups left; rank
            # passes keep the screening lazy)
            lo, hi = hi, C
        return best

    def _plumes_clear(self, pn, dsel, jp, gi, cn, cq, stp, end_pos, final_dv) -> np.ndarray:
        """Eq. 14 for candidates of :meth:`_pick_batch` (parents ``pn``, departure burns
        ``dsel`` (n,3) at grid indices ``jp``; groups ``gi``, columns ``cn``/``cq``, flight
        steps ``stp``): the departure plume, and for goal connections (``final_dv`` given)
        the final burn's at the goal. Only burns with a body within plume reach are tested
        (most milestones and arrival times have none: PlanGrid.plume_free_around)."""
        g, t = self.g, self.tree
        ok = np.ones(len(pn), bool)
        w = (~self.pool_free[pn]).nonzero()[0]             # departures near a body
        if final_dv is None:
            if len(w):
                ok[w] = g.plume_ok(t.pos[pn[w]], dsel[w], jp[w])
            return ok
        jf = jp + stp
        f = (~self.goal_free[jf]).nonzero()[0]
        if len(w) or len(f):
            both = g.plume_ok(np.concatenate([t.pos[pn[w]], end_pos[gi[f]]]),
                              np.concatenate([dsel[w], final_dv[gi[f], cn[f], :, cq[f]]]),
                              np.concatenate([jp[w], jf[f]]))
            ok[w] = both[:len(w)]
            ok[f] &= both[len(w):]
        return ok

    # ------------------------------------------------------------ goal connection
    def connect_goals(self, nodes) -> dict:
        """Is x_end reachable from each milestone (Build_Tree's loop test)? Per node N_s
        flight times from its pool (RandomTime), eq. 12 on both burns, then the least-J
        feasible arc (departure + final velocity-matching burn); one batch for all
        nodes. Returns {node: :class:`_Solution`} for the nodes with a connection."""
        o, g, t = self.o, self.g, self.tree
        nodes = np.asarray(nodes, int)
        nodes = nodes[t.depth[nodes] + 2 <= o.max_impulses]
        out = {}
        if len(nodes) == 0:
            return out
        self._ensure_pools(nodes)
        nodes = nodes[self.pool_n[nodes] > 0]
        if len(nodes) == 0:
            return out
        rows = self.pool_row[nodes]
        self._goal_rows(rows)
        if self.goal_free is None:
            n1 = g.n_steps + 1
            self.goal_free = g.plume_free_around(np.broadcast_to(self.goal[:3], (n1, 3)),
                                                 np.arange(n1))
        N, Q = len(nodes), self.pool_q
        lim = o.delta_v_max_mps ** 2
        # departure burns (eq. 9) on each node's first pool_n flight columns (the others
        # reach beyond T_max), nodes sorted by that count in _FM_CHUNKS chunks, for eq. 12
        # only: they are read again only where J is finite (a few per cent), recomputed
        # there by _GoalBurns (the same sum), not stored. Eq. 12 on the departure burn
        # first: only the flight times that pass it get their arrival velocity (eq. 10)
        # and final burn.
        pn = self.pool_n[nodes]
        hits = []
        for part, L in _chunks_by(pn):
            # (columns past a node's own pool_n are unset -- any value, NaN or huge --
            # and singular: excluded below; no floating-point warnings from them)
            with np.errstate(over="ignore", invalid="ignore"):
                d = self.row_Kg[rows[part], :, :L] + self.pool_cv[nodes[part], :, :L]
                good = np.einsum("niq,niq->nq", d, d) <= lim
            good &= ~self.pool_sing[nodes[part], :L]
            ni, qi = good.nonzero()
            hits.append((part[ni], qi))
        if not hits:
            return out
        n_i = np.concatenate([h[0] for h in hits])
        q_i = np.concatenate([h[1] for h in hits])
        dv_dep = _GoalBurns(self.row_Kg, rows, self.pool_cv, nodes)
        dvd = dv_dep.at(n_i, 0, q_i)                                        # (P,3)
        v_arr = self.pool_u[nodes[n_i], :, q_i] + np.einsum(
            "pij,pj->pi", self.rows.P22[rows[n_i], q_i], dvd + t.vel[nodes[n_i]])
        dvf = self.goal[3:] - v_arr
        fin_ok = np.einsum("pi,pi->p", dvf, dvf) <= lim                    # eq. 12, final
        n_i, q_i, dvd, dvf = n_i[fin_ok], q_i[fin_ok], dvd[fin_ok], dvf[fin_ok]
        J = np.full((N, Q), np.inf)
        J[n_i, q_i] = (t.cost[nodes[n_i]] + np.abs(dvd).sum(1) + np.abs(dvf).sum(1)
                       + (o.k_weight * g.dt) * self.pool_steps[nodes[n_i], q_i])
        # final burns where J is finite (_pick_batch reads no other entry)
        dv_fin = np.empty((N, 3, Q))
        dv_fin[n_i, :, q_i] = dvf
        end = np.broadcast_to(self.goal[:3], (N, 3))
        best = self._pick_batch(J, nodes[:, None], dv_dep, end,
                                final_dv=dv_fin[:, None])
        gi = (best >= 0).nonzero()[0]
        c = best[gi]
        # (gathered once: rows of fresh arrays, no per-solution numpy indexing)
        steps = self.pool_steps[nodes[gi], c].tolist()
        for n_, st_, dd, df, j_ in zip(nodes[gi].tolist(), steps, dv_dep.at(gi, 0, c),
                                       dv_fin[gi, :, c], J[gi, c].tolist()):
            out[n_] = _Solution(n_, st_, dd, df, j_)
        return out

    def _try_goals(self, nodes) -> None:
        sols = self.connect_goals(nodes)            # (in the order of ``nodes``)
        self.feasible_count += len(sols)
        self.solutions.extend(sols.values())

    # --------------------------------------------------------------- milestones
    def _random_states(self, n: int) -> np.ndarray:
        """RandomState(), n times: positions uniform in the workspace box and in X_free
        (static keep-outs, and moving ones at t0 with the grid's motion pad, as the
        search's checks see them); resampled up to 100 times."""
        out = np.zeros((0, 3))
        for _ in range(100):
            p = self.lo + (self.hi - self.lo) * self.rng.random((n - len(out), 3))
            if not self.g.keepouts.empty:
                p = p[self.g.grid.clearance(p, 0, cutoff=self.g.r_req + 1.0) >= self.g.r_req]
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
        "sample a new x_rand"). Every x_rand counts as one iteration."""
        o, t = self.o, self.tree
        self.iterations += n
        xr = self._random_states(n)
        if len(xr) == 0:
            return []
        nb = t.neighbours(xr, o.n_neighbors).reshape(len(xr), -1)       # N_n (X, k)
        X, k = nb.shape
        self._ensure_pools(nb.reshape(-1))
        # t_p: the pools (Q flight columns; the candidates keep Q' <= Q of them)
        # Explicit_Equation: dV^- = v_depart - v_parent = K x_rand + c - v_parent (eq. 9)
        # K x_rand as one matrix product per run of (x_rand, neighbour) pairs sharing a
        # row of K (BLAS; see _first_candidates), only on the flight times that can give
        # a first milestone: a neighbour's pool columns from pool_nfm on have J = inf
        # whatever x_rand is (about two thirds of them: late parents leave little time).
        # Pairs sorted by that count are done in _FM_CHUNKS chunks, each over the columns
        # its longest pair needs; J = inf and dv unset (never read) elsewhere.
        J, dv = self._first_candidates(xr, nb)
        Q = J.shape[2]                           # (columns beyond every pair's dropped)
        J = J.reshape(X, k * Q)
        best = self._pick_batch(J, nb, dv, xr)
        sel = (best >= 0).nonzero()[0]                          # V_pn empty: dropped
        if len(sel) == 0:
            return []
        c = best[sel]
        kk, q = np.divmod(c, Q)
        pn = nb[sel, kk]                                                # x_pn
        st = self.pool_steps[pn, q]
        dvs = dv.at(sel, kk, q)                                         # (n,3)
        v_arr = self.pool_u[pn, :, q] + np.einsum(                      # dV^+ eq. 10
            "nij,nj->ni", self.rows.P22[self.pool_row[pn], q], dvs + t.vel[pn])
        self.n_first += len(sel)
        return t.add_many(xr[sel], v_arr, t.j[pn] + st, J[sel, c], pn, dvs,
                          t.depth[pn] + 1, 1, st)

    def _first_candidates(self, xr, nb) -> tuple[np.ndarray, _PackedBurns]:
        """(J (X, k, Q' <= Q), dV^-) of First_Milestone for samples ``xr`` (X,3) and their
        neighbours ``nb`` (X, k): J = cost-to-come + |dV^-|_1 + k t (eq. 15) where eq. 12
        holds and the flight leaves room for the goal connection after the new milestone
        (pool_base), else inf; dV^- (m/s) packed chunk by chunk, read where J is finite."""
        X, k = nb.shape
        lim = self.o.delta_v_max_mps ** 2
        pairs = nb.reshape(-1)
        n_fm = self.pool_nfm[pairs]
        chunks = list(_chunks_by(n_fm))
        sizes = [3 * len(q) * L for q, L in chunks]
        buf = np.empty(sum(sizes))
        off = np.zeros(X * k, int)
        span = np.zeros(X * k, int)
        # columns from the longest pair's length on are inf for every pair: not stored
        # (the column order, hence every tie-break by column, is unchanged)
        J = np.full((X * k, max((L for _, L in chunks), default=1)), np.inf)
        rows_p = self.pool_row[pairs]
        K, cv, base = self.rows.K, self.pool_cv, self.pool_base
        at = 0
        # (a pair's columns past its own node's pool_n are unset -- any value, NaN or huge
        # -- with base = inf: J = inf there; no floating-point warnings from them)
        with np.errstate(over="ignore", invalid="ignore"):
            for (part, L), size in zip(chunks, sizes):
                # the chunk's pairs ordered by explicit-equation row (stable: ties keep
                # their order), so that each run of pairs sharing a row -- ~6-8 on
                # average: a neighbour of several x_rand, milestones at one grid time --
                # gets K x_rand as one product x_rand (m,3) @ K^T (3, 3L) written
                # straight into the pairs' (3, L) blocks. Gathering K for every pair
                # instead moved 3x more memory than the products compute (paired, same
                # process: -7 % / -3 % CPU per Table 7 row at dt 1 / 2 s, though +6 % in
                # instructions: ~1,000 small products per row)
                part = part[np.argsort(rows_p[part], kind="stable")]
                n = len(part)
                p_nb, p_row = pairs[part], rows_p[part]
                off[part] = at + 3 * L * np.arange(n)
                span[part] = L
                d2 = buf[at:at + size].reshape(n, 3 * L)
                xs = xr.take(part // k, axis=0)
                cut = _run_starts(p_row).nonzero()[0].tolist() + [n]
                for s0, s1 in zip(cut[:-1], cut[1:]):
                    np.dot(xs[s0:s1], K[p_row[s0], :, :, :L].transpose(1, 0, 2).reshape(3, 3 * L),
                           out=d2[s0:s1])
                d = d2.reshape(n, 3, L)
                np.add(d, cv[p_nb, :, :L], out=d)
                ad = np.abs(d)
                l1 = np.add(ad[:, 0], ad[:, 1])
                l1 += ad[:, 2]
                Jc = base[p_nb, :L]
                Jc += l1
                sq = np.multiply(ad, ad, out=ad)                # |dV^-|^2 (eq. 12)
                n2 = np.add(sq[:, 0], sq[:, 1])
                n2 += sq[:, 2]
                # (not <=: a neighbour's unset pool columns may hold NaN; J = inf there)
                np.copyto(Jc, np.inf, where=~(n2 <= lim))
                J[part, :L] = Jc
                at += size
        return J.reshape(X, k, -1), _PackedBurns(buf, off, span, k)

    def second_milestone(self, f: int) -> list[int]:
        """Second_Milestone(x_fms, dV_fms, t_fms) (Table 4): n_s splits of the verified
        edge x_pn -> x_fms at t_rand in (0, t_fms - t_pn)."""
        return self.second_milestones([f])

    def second_milestones(self, fs) -> list[int]:
        """Second_Milestone (Table 4) for several first milestones ``fs`` at once: per
        x_fms, n_s splits of its verified edge x_pn -> x_fms at t_rand uniform in the
        grid steps (0, t_fms - t_pn); the coasting state there is x_sms (same departure
        burn at x_pn)."""
        o, g, t = self.o, self.g, self.tree
        fs = np.asarray(fs, int)
        fs = fs[t.steps[fs] >= 2]                   # (an edge of one step has no inner time)
        if len(fs) == 0 or o.n_second == 0:
            return []
        fs = np.repeat(fs, o.n_second)
        pn, p = t.parent[fs], t.steps[fs]
        t_rand = self.rng.integers(1, p)                                    # grid steps
        x_post = np.concatenate([t.pos[pn], t.vel[pn] + t.dv[fs]], axis=1)
        jp = t.j[pn]
        m = jp + t_rand
        x = np.einsum("nij,nj->ni", g.G[m], np.einsum("nij,nj->ni", g.Ginv[jp], x_post))
        cost = t.cost[pn] + np.abs(t.dv[fs]).sum(1) + o.k_weight * t_rand * g.dt
        self.n_second += len(fs)
        return t.add_many(x[:, :3], x[:, 3:], m, cost, pn, t.dv[fs], t.depth[pn] + 1, 2,
                          t_rand)

    def build_tree(self) -> None:
        """Build_Tree (Table 2), repeated until I solutions (Table 1) or a budget ends.

        The root x_init is tried first (its goal test deferred like the others' when I >
        1); then rounds of First_Milestone (a batch of x_rand, 1, g, g^2, ... up to
        ``milestone_batch``, g = ``milestone_growth``; g = 1 with batch 1 is the paper's
        one x_rand at a time), Second_Milestone for each new x_fms, and the goal test from
        every new milestone (one batch). Each x_rand of a round sees the tree as it stood
        before the round: larger rounds mean fewer, larger numpy batches and a staler
        tree for their samples."""
        o = self.o
        self._ensure_pools(np.array([0]))           # the root's RandomTime draw comes first
        if o.n_solutions <= 1:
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
            while len(self.solutions) < o.n_solutions:
                if self.n_first >= o.max_first_milestones:
                    self.stop_reason = self.stop_reason or "milestones_exhausted"
                    return
                if self._out_of_time():
                    self.stop_reason = "budget_exhausted"
                    return
                if self.iterations >= self.max_iterations:
                    self.stop_reason = "iterations_exhausted"
                    return
                n = min(batch, o.max_first_milestones - self.n_first,
                        self.max_iterations - self.iterations)
                firsts = self.first_milestones(n)
                new = firsts + self.second_milestones(firsts)
                if new:
                    self._ensure_pools(np.asarray(new))
                    pending += new
                if (len(self.solutions) + len(pending) >= o.n_solutions
                        or len(pending) >= _GOAL_BATCH
                        or time.perf_counter() - flushed >= wait):
                    self._try_goals(pending)
                    pending = []
                    flushed = time.perf_counter()
                if self._out_of_time() and len(self.solutions) < o.n_solutions:
                    self.stop_reason = "budget_exhausted"
                    return
                batch = min(o.milestone_growth * batch, o.milestone_batch)
        finally:
            if pending:                 # (past the deadline _pick_batch stops at once)
                self._try_goals(pending)

    def solution_plan(self, sol: _Solution) -> tuple[np.ndarray, np.ndarray, int]:
        """(impulse grid indices, impulses (n,3), end index) of a solution: the burns at
        each milestone of the path, the departure at the last one and the final burn."""
        t = self.tree
        path = t.path(sol.node)
        idx, dvs = [], []
        for n in path[1:]:
            idx.append(int(t.j[t.parent[n]]))
            dvs.append(t.dv[n])
        j_last = int(t.j[sol.node])
        idx += [j_last, j_last + sol.steps]
        dvs += [sol.dv_depart, sol.dv_final]
        idx = np.array(idx, int)
        dvs = np.array(dvs, float)
        # merge burns at the same grid index (second milestones share their parent's burn
        # index only through distinct nodes, so this only happens for zero-length edges)
        uniq, inv = np.unique(idx, return_inverse=True)
        merged = np.zeros((len(uniq), 3))
        np.add.at(merged, inv, dvs)
        return uniq, merged, j_last + sol.steps


class Planner:
    """Impulsive transfer planner (paper §4). ``Planner(options[, orbit]).plan(...)``.

    ``orbit``: the target's :class:`Orbit`; default ``Orbit(options.orbit_a_m,
    options.orbit_e, options.orbit_mu)``.
    """

    #: requests' grids whose STM tables and explicit-equation rows are kept (LRU)
    CACHE_ENTRIES = 4

    def __init__(self, options: PlannerOptions | None = None, orbit: Orbit | None = None):
        self.options = options or PlannerOptions()
        o = self.options
        self.orbit = orbit or Orbit(o.orbit_a_m, o.orbit_e, o.orbit_mu)
        # Orbit-only quantities shared by requests on the same grid (same t0, dt, number
        # of steps and flight-time range): the STM tables G, Ginv of PlanGrid and the
        # explicit-equation rows K = Phi12^-1, Phi22 of _Search (when every milestone's
        # pool is every admissible flight time, i.e. they do not depend on random draws).
        # A planner process serves many requests (e.g. the robots of one cell planned at
        # the same t0); the cache holds at most CACHE_ENTRIES grids (least recently used
        # dropped; ~15 MB per grid at dt = 1 s, T_max = 250 s). Same answers as without it
        # (the rows are computed elementwise, independent of which request adds them).
        self._cache: OrderedDict = OrderedDict()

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
        o = self.options
        changes = {}
        if t_max_s:
            changes["t_max_s"] = float(t_max_s)
        if delta_v_max_mps:
            changes["delta_v_max_mps"] = float(delta_v_max_mps)
        if time_budget_s:
            changes["time_budget_s"] = float(time_budget_s)
        if changes:
            problem = _override_problem(o, changes)
            if problem:
                return PlanResult(success=False, reason="invalid_request", detail=problem,
                                  t0=float(t0) if np.isfinite(t0) else float("nan"),
                                  start=np.asarray(start_state, float).reshape(-1),
                                  goal=np.asarray(goal_state, float).reshape(-1),
                                  planning_time_s=time.perf_counter() - t_start)
            o = o.replace(**changes)
        budget = o.time_budget_s
        max_it = int(max_iterations) if max_iterations else o.max_iterations
        rng = rng if rng is not None else np.random.default_rng(0)
        keepouts = keepouts if keepouts is not None else KeepOuts()
        start = np.asarray(start_state, dtype=float).reshape(-1)
        goal = np.asarray(goal_state, dtype=float).reshape(-1)
        base = dict(t0=float(t0) if np.isfinite(t0) else float("nan"), start=start, goal=goal,
                    k_weight=o.k_weight, dt_s=o.dt_s)

        def fail(reason, **extra):
            return PlanResult(success=False, reason=reason,
                              planning_time_s=time.perf_counter() - t_start, **base, **extra)

        if start.shape != (6,) or goal.shape != (6,):
            return fail("invalid_request", detail=f"start_state and goal_state must have 6 "
                        f"entries, got {start.size} and {goal.size}")
        for name, v in (("start_state", start), ("goal_state", goal)):
            if not np.all(np.isfinite(v)):
                return fail("invalid_request", detail=f"{name} must be finite")
        if not np.isfinite(t0):
            return fail("invalid_request", detail=f"t0 must be finite, got {t0!r}")
        if not keepouts.empty:
            r_req = o.required_clearance_m
            if keepouts.clearance(start[:3], t0) < r_req:
                return fail("start_in_keepout")
        n_steps = int(math.floor(o.t_max_s / o.dt_s + 1e-9))
        entry = self._cached((float(t0), float(o.dt_s), n_steps, o.t_edge_min_s,
                              o.t_edge_max_s, o.n_flight_times))
        if "tables" not in entry:
            entry["tables"] = PlanGrid.stm_tables(self.orbit, t0, o.dt_s, n_steps)
        grid = PlanGrid(self.orbit, o, t0, keepouts, n_steps, tables=entry["tables"])
        if not keepouts.empty:
            # the goal must be free over the whole window in which the robot may arrive
            jj = np.arange(min(n_steps, int(math.ceil(o.t_edge_min_s / o.dt_s))), n_steps + 1)
            gc = grid.grid.clearance(np.broadcast_to(goal[:3], (len(jj), 3)), jj)
            if np.all(gc < grid.r_req):
                return fail("goal_in_keepout")
        if not reachable_within(self.orbit, start, goal, t0, o, grid=grid):
            return fail("unreachable")
        if workspace is None:
            lo = np.minimum(start[:3], goal[:3])
            hi = np.maximum(start[:3], goal[:3])
            widen = o.workspace_margin_m + 0.5 * np.linalg.norm(goal[:3] - start[:3])
            workspace = (lo - widen, hi + widen)
        workspace = (np.asarray(workspace[0], float), np.asarray(workspace[1], float))
        search = _Search(grid, o, start, goal, rng, t_start + budget, max_it, workspace,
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
        T = j_end * o.dt_s
        dv0 = float(np.abs(dvs).sum())
        steps = 0
        lb = grid.lower_bound(start, goal, j_end, o.lower_bound_grid).value
        t_refine = time.perf_counter()
        if o.refine and dv0 > lb * (1.0 + 1e-3):
            idx, dvs, ver, steps = refine_plan(grid, start, goal, idx, dvs, j_end, ver,
                                               deadline=t_start + budget)
        refine_s = time.perf_counter() - t_refine
        dv = float(np.abs(dvs).sum())
        states = ver.states                     # (the verified plan's, = plan_states)
        return PlanResult(
            success=True, reason="", impulse_times=grid.times[idx], impulse_dvs=dvs,
            flight_time_s=T, delta_v=dv, delta_v_max_used=ver.max_dv_mps,
            cost_j=dv + o.k_weight * T, lower_bound_delta_v=lb, unrefined_delta_v=dv0,
            unrefined_cost_j=dv0 + o.k_weight * T, sample_times=grid.times[:j_end + 1],
            sample_states=states, refine_steps=steps, refine_time_s=refine_s,
            planning_time_s=time.perf_counter() - t_start, feasible=ver.feasible,
            delta_v_ok=ver.delta_v_ok, collision_free=ver.collision_free,
            plume_free=ver.plume_free, min_clearance_m=ver.min_clearance_m, **stats, **base)
