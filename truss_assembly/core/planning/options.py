"""Options of the impulsive motion planner: a frozen, validated dataclass.

Units SI (m, m/s, s, rad), frame LVLH (x radial outward, y along-track, z orbit normal).
Each field names the paper's symbol where it has one (eqs. 12-15, Tables 1-4). See
docs/planning.md.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from truss_assembly.core.spec import DEFAULT_ORBIT, DEFAULT_ROBOT

__all__ = ["PlannerOptions", "CELL_PARAMETERS", "override_problem", "paper_search"]

#: PlannerOptions fields that come from the cell's shared specs (``/**`` of the cell
#: config: :class:`~truss_assembly.core.spec.OrbitSpec` and ``RobotSpec``), field ->
#: parameter name (one source with the coordinator and the simulator)
CELL_PARAMETERS = {"orbit_a_m": "orbit.semi_major_axis_m", "orbit_e": "orbit.eccentricity",
                   "orbit_mu": "orbit.mu_m3ps2", "robot_radius_m": "robots.radius_m",
                   "safety_margin_m": "robots.safety_margin_m",
                   "plume_half_angle_rad": "robots.plume_half_angle_rad",
                   "plume_length_m": "robots.plume_length_m",
                   "delta_v_max_mps": "robots.delta_v_max_mps"}


@dataclass(frozen=True)
class PlannerOptions:
    """Options of :class:`Planner` (SI units; frame LVLH).

    Orbit of the target (used when no :class:`Orbit` is passed to :class:`Planner`):
    ``orbit_a_m`` semi-major axis (m), ``orbit_e`` eccentricity, ``orbit_mu`` (m^3/s^2).
    The orbit and robot fields default to the cell's specs (core/spec.py).
    """

    orbit_a_m: float = DEFAULT_ORBIT.semi_major_axis_m
    orbit_e: float = DEFAULT_ORBIT.eccentricity
    orbit_mu: float = DEFAULT_ORBIT.mu_m3ps2
    # eq. 12, per impulse, |dv|_2 (m/s). Deviation: the paper bounds its Delta V^+/- symbols
    # (velocities); the evident intent for thrusters is the impulse
    delta_v_max_mps: float = DEFAULT_ROBOT.delta_v_max_mps
    plume_half_angle_rad: float = DEFAULT_ROBOT.plume_half_angle_rad  # eq. 14, cone half-angle
    plume_length_m: float = DEFAULT_ROBOT.plume_length_m  # eq. 14, cone slant length (m)
    plume_margin_m: float = 0.0           # extra gap (m) between plume and bodies
    k_weight: float = 2.0e-3              # eq. 15, k, (m/s)/s weight of flight time
    n_flight_times: int = 256             # N_s, flight times sampled per neighbour
    n_second: int = 1                     # n_s, second milestones per first milestone
    # n_n nearest milestones tried as parents (the paper's "N_n = V in general" is
    # n_neighbors >= |V|)
    n_neighbors: int = 12
    n_solutions: int = 1                  # I, solutions to collect before stopping
    dt_s: float = 1.0                     # delta t, sampling/simulation step (s)
    t_max_s: float = 400.0                # T_max, total flight time limit (s)
    t_edge_min_s: float = 10.0            # shortest flight time of one arc (s)
    t_edge_max_s: float = 0.0             # longest flight time of one arc (s); 0 = T_max
    robot_radius_m: float = DEFAULT_ROBOT.radius_m   # radius of the robot body (m)
    # extra keep-out margin (m): absorbs the linearised-vs-nonlinear motion difference
    safety_margin_m: float = DEFAULT_ROBOT.safety_margin_m
    # how far (m) a start may be inside robot radius + safety margin: a robot that holds
    # or stops under navigation and execution errors can truly stand inside the margin's
    # uncertainty pad (the cell sets it to that pad, core/cell_config.py); such a start is
    # planned with both margins lowered by this much (Planner.plan). 0: refused
    start_tolerance_m: float = 0.0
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
                  "safety_margin_m", "start_tolerance_m", "t_edge_max_s",
                  "workspace_margin_m", "refine_active_m"]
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
        if self.start_tolerance_m > self.safety_margin_m:
            raise ValueError(f"PlannerOptions.start_tolerance_m must be <= safety_margin_m "
                             f"({self.safety_margin_m!r}), got {self.start_tolerance_m!r}")
        if self.t_edge_min_s > self.t_max_s:
            raise ValueError("PlannerOptions.t_edge_min_s must be <= t_max_s")

    @property
    def required_clearance_m(self) -> float:
        """Centre-to-keep-out-surface distance (m) the robot keeps (before sampling pad)."""
        return self.robot_radius_m + self.safety_margin_m

    def replace(self, **changes) -> PlannerOptions:
        values = asdict(self)
        values.update(changes)
        return PlannerOptions(**values)


def override_problem(options: PlannerOptions, changes: dict) -> str:
    """Why the per-request overrides ``changes`` (t_max_s, delta_v_max_mps, time_budget_s)
    of :meth:`Planner.plan` cannot be applied to ``options`` ("" if they can), naming the
    argument: each must be a finite number > 0, and t_max_s must leave room for the
    shortest arc (>= ``options.t_edge_min_s``)."""
    for name, v in changes.items():
        if not (math.isfinite(v) and v > 0):
            return f"{name} must be a finite number > 0 (or 0/None: configured value), got {v!r}"
    if "t_max_s" in changes and changes["t_max_s"] < options.t_edge_min_s:
        return (f"t_max_s = {changes['t_max_s']:g} s is below t_edge_min_s = "
                f"{options.t_edge_min_s:g} s, the shortest arc the planner flies")
    try:
        options.replace(**changes)
    except ValueError as exc:
        return str(exc)
    return ""


def paper_search(options: PlannerOptions) -> PlannerOptions:
    """``options`` with the search settings of the paper (Tables 1-4, section 5): every
    milestone a candidate parent (N_n = V: ``n_neighbors`` = the largest tree, 200 first +
    200 second milestones and the root), N_s = 256 flight times, n_s = 1 second milestone
    per first one, the whole tree built (no early stop at I solutions: I is never
    reached) and every milestone tested for a goal connection (as always). The problem
    (orbit, limits, k, dt, T_max, keep-outs) and the x_rand batch stay as given."""
    first, second = 200, 1
    return options.replace(n_neighbors=first * (1 + second) + 1, n_flight_times=256,
                           n_second=second, max_first_milestones=first,
                           n_solutions=first * (1 + second) + 2)
