"""Seeded Monte Carlo of in-process cell runs, each checked by the independent verifier.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal), SI units
(m, m/s, s); times in s since the target's periapsis passage.

One *case* (:func:`generate_case`, everything drawn from ``np.random.default_rng(seed)``):

* target orbit: semi-major axis ``a`` in [6.9e6, 7.5e6] m, eccentricity in [0, e_max];
  mission start time ``t0`` anywhere in the first orbit (so the true anomaly varies);
* 2-5 robots resting at depots on a ring 22-32 m around the truss (random angles and
  heights, at least ``depot_spacing_m`` apart): the initial states;
* ``n_struts`` struts (segments of ``strut_length_m``) at random positions and directions
  near the origin; each strut's installation site is ``site_standoff_m`` from its
  midpoint, perpendicular to it; strut k is assigned to a random robot;
* 1-3 static spherical obstacles (radius 1-2.5 m) at random positions, plus up to two
  near the middle of a depot->site line (so the direct transfer is blocked), all clear of
  depots, sites and struts.

The mission runs through :class:`truss_assembly.core.inprocess.CellExecutor` with the
core :class:`truss_assembly.core.planning.Planner` (the same scheduler the ROS coordinator
drives: serial installation, other robots as keep-outs, struts as capsules once
committed). Every committed transfer (including evacuations) is then re-propagated by
:class:`truss_assembly.core.verify.Verifier` with the nonlinear two-body model against the
obstacles, the struts (each present from its install start) and the other robots.

A *failure* is a mission the scheduler could not complete (a task with no verified plan):
not unsafe, but reported. A *violation* is a verified constraint broken in the truth.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from truss_assembly.core.cell_config import padded_planner_options
from truss_assembly.core.cell_run import (
    committed_plans,
    delta_v_of,
    verifier_options_for,
    verify_schedule,
)
from truss_assembly.core.coordination import (
    CoordinationOptions,
    planner_plan_function,
)
from truss_assembly.core.dispersions import DispersionOptions
from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.guidance import GuidanceOptions
from truss_assembly.core.inprocess import CellExecutor
from truss_assembly.core.planning import Planner, PlannerOptions
from truss_assembly.core.scene import Scene
from truss_assembly.core.simulation import Simulation, SimulationOptions
from truss_assembly.core.spec import RobotSpec
from truss_assembly.core.station_keeping import StationKeepingOptions
from truss_assembly.core.tasks import Task
from truss_assembly.core.uncertainty import (
    UncertaintyOptions,
    commanded_burn_limit_mps,
    guided_legs,
    hold_pad_m,
    uncertainty_pad_m,
)
from truss_assembly.core.verify import Scene as TruthScene
from truss_assembly.core.verify import (
    VerificationResult,
    Verifier,
    VerifierOptions,
    segment_point_distance,
)

__all__ = ["MonteCarloOptions", "Case", "CaseResult", "generate_case", "run_case"]


@dataclass(frozen=True)
class MonteCarloOptions:
    """Variation ranges and solver settings (SI units).

    robots_min/robots_max: robot count range (inclusive); struts_min/struts_max: struts per
    mission; e_max: largest eccentricity; obstacles_max: static obstacles at random
    places (1..this); blocking_max: extra obstacles near depot->site lines (70 % each);
    strut_length_m, strut_radius_m, site_standoff_m: strut geometry; depot_spacing_m:
    least distance between depots; install_s: (lo, hi) install time range (s);
    planner_time_budget_s: wall time per plan (s); planner_t_max_s: longest transfer (s);
    min_separation_m: inter-robot separation (m); verify_step_s: truth re-propagation
    step (s). execution: ``"schedule"`` or ``"flown"`` (module doc); for flown missions
    the simulation's propagator (``propagator``, ``j2``), the 1-sigma dispersions
    (``burn_magnitude_sigma`` fraction, ``burn_pointing_sigma_rad``, ``min_impulse_bit_mps``,
    ``nav_position_sigma_m``, ``nav_velocity_sigma_mps``), ``guidance`` on or off, the
    site tolerance (m) and the uncertainty pad's ``k_sigma``.
    """

    robots_min: int = 2
    robots_max: int = 5
    struts_min: int = 2
    struts_max: int = 8
    e_max: float = 0.3
    obstacles_max: int = 3
    blocking_max: int = 2
    strut_length_m: float = 4.0
    strut_radius_m: float = 0.1
    site_standoff_m: float = 1.5
    depot_spacing_m: float = 8.0
    install_s: tuple = (20.0, 60.0)
    planner_time_budget_s: float = 1.0
    planner_t_max_s: float = 300.0
    min_separation_m: float = 2.0
    verify_step_s: float = 0.2
    # how a mission is executed: "schedule" (the committed schedule is the execution, as
    # always) or "flown" (flown in a Simulation: the propagator below, the dispersions
    # drawn from the case's seed, guidance and station keeping; checked from its truth)
    execution: str = "schedule"
    propagator: str = "basilisk"
    j2: bool = True
    burn_magnitude_sigma: float = 0.02
    burn_pointing_sigma_rad: float = 0.0174533
    min_impulse_bit_mps: float = 0.0
    nav_position_sigma_m: float = 0.05
    nav_velocity_sigma_mps: float = 0.001
    guidance: bool = True
    site_tolerance_m: float = 0.5
    depot_dead_band_m: float = 1.0
    k_sigma: float = 3.0

    def __post_init__(self):
        def number(name, value, integer=False):
            kinds = (int,) if integer else (int, float)
            if isinstance(value, bool) or not isinstance(value, kinds) or \
                    not math.isfinite(value):
                raise ValueError(f"MonteCarloOptions.{name} must be a finite "
                                 f"{'integer' if integer else 'number'}, got {value!r}")
        for name in ("robots_min", "robots_max", "struts_min", "struts_max",
                     "obstacles_max", "blocking_max"):
            number(name, getattr(self, name), integer=True)
        for name in ("e_max", "strut_length_m", "strut_radius_m", "site_standoff_m",
                     "depot_spacing_m", "planner_time_budget_s", "planner_t_max_s",
                     "min_separation_m", "verify_step_s"):
            number(name, getattr(self, name))
        if self.execution not in ("schedule", "flown"):
            raise ValueError(f"MonteCarloOptions.execution must be schedule or flown, got "
                             f"{self.execution!r}")
        for name in ("burn_magnitude_sigma", "burn_pointing_sigma_rad", "min_impulse_bit_mps",
                     "nav_position_sigma_m", "nav_velocity_sigma_mps", "site_tolerance_m",
                     "depot_dead_band_m", "k_sigma"):
            number(name, getattr(self, name))
        install = tuple(self.install_s)
        if len(install) != 2:
            raise ValueError(f"MonteCarloOptions.install_s must be (lo, hi), got {install!r}")
        for value in install:
            number("install_s", value)
        object.__setattr__(self, "install_s", tuple(float(v) for v in install))
        rules = (("robots_min", 1 <= self.robots_min <= self.robots_max,
                  "1 <= robots_min <= robots_max"),
                 ("struts_min", 1 <= self.struts_min <= self.struts_max,
                  "1 <= struts_min <= struts_max"),
                 ("obstacles_max", self.obstacles_max >= 1, "obstacles_max >= 1"),
                 ("blocking_max", self.blocking_max >= 0, "blocking_max >= 0"),
                 ("e_max", 0.0 <= self.e_max < 1.0, "0 <= e_max < 1"),
                 ("install_s", 0.0 < install[0] <= install[1], "0 < install_s lo <= hi"),
                 # depots are drawn until they fit (no try limit): keep the spacing easy to meet
                 ("depot_spacing_m", 0.0 <= self.depot_spacing_m <= 15.0,
                  "0 <= depot_spacing_m <= 15 (robots_max depots drawn on a 22-32 m ring)"))
        for name, ok, text in rules:
            if not ok:
                raise ValueError(f"MonteCarloOptions.{name}: need {text}")
        for name in ("strut_length_m", "strut_radius_m", "site_standoff_m",
                     "planner_time_budget_s", "planner_t_max_s", "min_separation_m",
                     "verify_step_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"MonteCarloOptions.{name} must be > 0")


@dataclass
class Case:
    """One generated mission (see module doc); positions in m, LVLH; times in s."""

    seed: int
    orbit: Orbit
    t0: float
    depots: dict
    tasks: list
    obstacles: list            # [(centre (3,), radius)]
    struts: dict               # strut id -> (a (3,), b (3,))


@dataclass
class CaseResult:
    """Outcome of :func:`run_case`: mission success/message, the verification, timing (s)
    and the mission's figures (struts assembled, min separation m, makespan s, Delta V =
    sum |dv|_1 over every committed transfer's burns, m/s)."""

    seed: int
    n_robots: int
    n_struts: int
    e: float
    success: bool
    message: str
    struts_assembled: int
    verification: VerificationResult | None
    plan_wall_s: float
    verify_wall_s: float
    makespan_s: float = math.nan
    n_transfers: int = 0
    delta_v_mps: float = 0.0
    decisions: list = field(default_factory=list)
    # what the run used (read back by truss-cell campaign): the options, the target orbit,
    # the start time (s), the planner's and coordinator's options, the obstacle count
    options: MonteCarloOptions | None = None
    orbit: Orbit | None = None
    t0_s: float = math.nan
    planner_options: PlannerOptions | None = None
    coordination_options: CoordinationOptions | None = None
    n_obstacles: int = 0
    # flown missions: executed Delta-V by purpose (m/s, sum |dv|_1), the true arrival
    # misses before correction and site errors during installations (m), re-plans from
    # where the robots held, the uncertainty pad the nodes used (m)
    nominal_delta_v_mps: float = math.nan
    correction_delta_v_mps: float = math.nan
    station_keeping_delta_v_mps: float = math.nan
    max_arrival_miss_m: float = math.nan
    max_site_error_m: float = math.nan
    replans_from_here: int = 0
    uncertainty_pad_m: float = 0.0
    # the options the flown mission's Simulation ran with (propagator, J2, dispersions)
    simulation_options: SimulationOptions | None = None

    @property
    def violations(self) -> list:
        return [] if self.verification is None else self.verification.violations


def _unit(v):
    return v / np.linalg.norm(v)


def generate_case(seed: int, options: MonteCarloOptions | None = None) -> Case:
    """Draw one mission from ``np.random.default_rng(seed)`` (module doc)."""
    o = options or MonteCarloOptions()
    rng = np.random.default_rng(seed)
    orbit = Orbit(float(rng.uniform(6.9e6, 7.5e6)), float(rng.uniform(0.0, o.e_max)))
    t0 = float(rng.uniform(0.0, orbit.period))
    n_rob = int(rng.integers(o.robots_min, o.robots_max + 1))
    depots: dict[int, np.ndarray] = {}
    while len(depots) < n_rob:
        ang = rng.uniform(0, 2 * math.pi)
        rad = rng.uniform(22.0, 32.0)
        p = np.array([rad * math.cos(ang), rad * math.sin(ang), rng.uniform(-6.0, 6.0)])
        if all(np.linalg.norm(p - q) >= o.depot_spacing_m for q in depots.values()):
            depots[len(depots) + 1] = p
    n_str = int(rng.integers(o.struts_min, o.struts_max + 1))
    struts: dict[int, tuple] = {}
    sites: dict[int, np.ndarray] = {}
    tries = 0
    while len(struts) < n_str and tries < 10000:
        tries += 1
        mid = rng.uniform(-9.0, 9.0, 3)
        d = _unit(rng.normal(size=3))
        perp = _unit(np.cross(d, rng.normal(size=3)))
        a, b = mid - 0.5 * o.strut_length_m * d, mid + 0.5 * o.strut_length_m * d
        site = mid + o.site_standoff_m * perp
        # sites keep the separation from each other and from every strut
        if any(np.linalg.norm(site - s) < o.min_separation_m + 1.0 for s in sites.values()):
            continue
        if any(np.linalg.norm(mid - 0.5 * (sa + sb)) < o.strut_length_m + 1.0
               for sa, sb in struts.values()):
            continue
        sid = len(struts) + 1
        struts[sid] = (a, b)
        sites[sid] = site
    # a site must stay clear of the other struts (the robot holds there while they exist)
    for sid, site in sites.items():
        for tid, (a, b) in struts.items():
            if tid != sid:
                if float(segment_point_distance(a, b, site)) < 1.5:
                    return generate_case(seed + 10_000_019, o)
    obstacles = []
    tries = 0
    n_obs = int(rng.integers(1, o.obstacles_max + 1))
    while len(obstacles) < n_obs and tries < 10000:
        tries += 1
        c = rng.uniform(-18.0, 18.0, 3)
        r = float(rng.uniform(1.0, 2.5))
        near = [np.linalg.norm(c - p) < r + 5.0 for p in depots.values()]
        near += [np.linalg.norm(c - s) < r + 4.0 for s in sites.values()]
        near += [np.linalg.norm(c - 0.5 * (a + b)) < r + 0.5 * o.strut_length_m + 2.0
                 for a, b in struts.values()]
        near += [np.linalg.norm(c - oc) < r + orr + 2.0 for oc, orr in obstacles]
        if not any(near):
            obstacles.append((c, r))
    robot_of = {sid: int(rng.integers(1, n_rob + 1)) for sid in struts}
    # obstacles in the way: near the middle of depot -> site lines, off by up to 2 m
    for sid in list(robot_of)[:o.blocking_max]:
        if rng.random() < 0.3:
            continue
        p, q = depots[robot_of[sid]], sites[sid]
        c = 0.5 * (p + q) + rng.uniform(-2.0, 2.0, 3)
        r = float(rng.uniform(1.0, 2.5))
        near = [np.linalg.norm(c - x) < r + 5.0 for x in depots.values()]
        near += [np.linalg.norm(c - x) < r + 4.0 for x in sites.values()]
        near += [float(segment_point_distance(a, b, c)) < r + 2.0 for a, b in struts.values()]
        near += [np.linalg.norm(c - oc) < r + orr + 2.0 for oc, orr in obstacles]
        if not any(near):
            obstacles.append((c, r))
    order = list(rng.permutation(sorted(struts)))
    tasks = []
    for i, sid in enumerate(order):
        sid = int(sid)
        a, b = struts[sid]
        tasks.append(Task(i, sid, robot_of[sid], sites[sid],
                          float(rng.uniform(*o.install_s)),
                          strut=CapsuleKeepOut(a, b, o.strut_radius_m, f"strut_{sid}")))
    return Case(seed, orbit, t0, depots, tasks, obstacles, struts)


def planner_options(o: MonteCarloOptions, orbit: Orbit,
                    base: PlannerOptions | None = None) -> PlannerOptions:
    """The planner settings of the Monte Carlo: ``base`` (default the
    :class:`PlannerOptions` defaults = the paper case's; a cell config's planner and robot
    options with :meth:`PlannerOptions.from_cell_config`) with the case's orbit and the
    Monte Carlo's shorter budget and longest transfer."""
    return (base or PlannerOptions()).replace(
        orbit_a_m=orbit.a, orbit_e=orbit.e, orbit_mu=orbit.mu,
        time_budget_s=o.planner_time_budget_s, t_max_s=o.planner_t_max_s)


def coordination_options(o: MonteCarloOptions, popts: PlannerOptions, seed: int
                         ) -> CoordinationOptions:
    """The scheduler settings of case ``seed``: the planner's body and exhaust cone, the
    Monte Carlo's separation and budget."""
    # in-process: no command latency to cover (no lead time, no turnaround) and the other
    # robots' whole committed tracks sent to the planner (a 1e4 s horizon)
    return CoordinationOptions(lead_time_s=0.0, turnaround_s=0.0, keep_out_horizon_s=1.0e4,
                               min_separation_m=o.min_separation_m, base_seed=seed * 1000 + 1,
                               time_budget_s=o.planner_time_budget_s,
                               plume_half_angle_rad=popts.plume_half_angle_rad,
                               plume_length_m=popts.plume_length_m,
                               robot_radius_m=popts.robot_radius_m,
                               safety_margin_m=popts.safety_margin_m)


def run_case(seed: int, options: MonteCarloOptions | None = None,
             verifier_options: VerifierOptions | None = None,
             planner_base: PlannerOptions | None = None) -> CaseResult:
    """Generate case ``seed``, run it through :class:`CellExecutor` with the core planner
    (options: :func:`planner_options` of ``planner_base``) and verify every committed
    transfer with the nonlinear truth."""
    o = options or MonteCarloOptions()
    case = generate_case(seed, o)
    popts = planner_options(o, case.orbit, planner_base)
    copts = coordination_options(o, popts, seed)
    static = [SphereKeepOut(f"obstacle_{i}", r, np.asarray(c, float)[None])
              for i, (c, r) in enumerate(case.obstacles)]
    if o.execution == "flown":
        return _run_flown(seed, o, case, popts, copts, static)
    planner = Planner(popts, case.orbit)
    t_wall = time.perf_counter()
    ex = CellExecutor(copts, case.depots, planner_plan_function(planner), t0_s=case.t0,
                      static_keep_outs=static)
    mission = ex.run(case.tasks)
    plan_wall = time.perf_counter() - t_wall
    plans = committed_plans(ex.scheduler)
    vopts = verifier_options or verifier_options_for(popts, o.min_separation_m,
                                                     o.verify_step_s)
    t_v = time.perf_counter()
    ver = verify_schedule(ex.scheduler, plans, case.orbit, static, case.depots, case.t0,
                          vopts)
    verify_wall = time.perf_counter() - t_v
    sched = ex.scheduler
    return CaseResult(seed=seed, n_robots=len(case.depots), n_struts=len(case.tasks),
                      e=case.orbit.e, success=mission.success, message=mission.message,
                      struts_assembled=mission.struts_assembled, verification=ver,
                      plan_wall_s=plan_wall, verify_wall_s=verify_wall,
                      makespan_s=mission.makespan_s, n_transfers=len(plans),
                      delta_v_mps=delta_v_of(plans),
                      decisions=[d for r in sched.records for d in r.decisions],
                      options=o, orbit=case.orbit, t0_s=case.t0, planner_options=popts,
                      coordination_options=copts, n_obstacles=len(case.obstacles))


def flown_simulation(o: MonteCarloOptions, case: Case, seed: int, popts: PlannerOptions,
                     static) -> Simulation:
    """The Simulation a flown case runs in: the case's orbit and start, ``o``'s propagator
    and dispersions (drawn from the case's ``seed``), guidance, station-kept holds, the
    site tolerance; its scene holds the obstacles and every strut (installed ones become
    keep-outs for the robots' own burns), the robots at their depots."""
    dispersions = DispersionOptions(
        enabled=True, burn_magnitude_sigma=o.burn_magnitude_sigma,
        burn_pointing_sigma_rad=o.burn_pointing_sigma_rad,
        min_impulse_bit_mps=o.min_impulse_bit_mps,
        nav_position_sigma_m=o.nav_position_sigma_m,
        nav_velocity_sigma_mps=o.nav_velocity_sigma_mps, seed=int(seed))
    # corrections and station keeping command no more than the planners plan (their
    # execution errors must not carry a burn past eq. 12's limit)
    burn_limit = commanded_burn_limit_mps(popts.delta_v_max_mps, dispersions, o.k_sigma)
    robot = RobotSpec(radius_m=popts.robot_radius_m, safety_margin_m=popts.safety_margin_m,
                      plume_half_angle_rad=popts.plume_half_angle_rad,
                      plume_length_m=popts.plume_length_m,
                      delta_v_max_mps=popts.delta_v_max_mps)
    options = SimulationOptions(
        propagator=o.propagator, j2=o.j2 and o.propagator == "basilisk",
        holds="station_keeping", dispersions=dispersions,
        guidance=GuidanceOptions(enabled=o.guidance, delta_v_max_mps=burn_limit),
        station_keeping=StationKeepingOptions(delta_v_max_mps=burn_limit,
                                              depot_dead_band_m=o.depot_dead_band_m),
        site_tolerance_m=o.site_tolerance_m, install_wait_s=60.0)
    scene = Scene(robot, spheres=[(k.centers[0], k.radius_m) for k in static])
    scene.set_struts({sid: (a, b, o.strut_radius_m) for sid, (a, b) in case.struts.items()})
    sim = Simulation(case.orbit, options, t0=case.t0, scene=scene)
    for r, p in case.depots.items():
        sim.add_robot(r, np.r_[np.asarray(p, float), 0.0, 0.0, 0.0])
    return sim


def _run_flown(seed: int, o: MonteCarloOptions, case: Case, popts: PlannerOptions,
               copts: CoordinationOptions, static) -> CaseResult:
    """A case flown in a Simulation (module doc): the nodes pad for the dispersions
    (core/uncertainty.py), the mission loop stops the robots and plans the rest anew when
    execution leaves the schedule, the verifier checks the flown truth."""
    sim = flown_simulation(o, case, seed, popts, static)
    # the nodes plan for robots that correct (guidance on): flown with ``guidance`` off,
    # the same plans meet robots that do not -- the comparison the corrections are for
    legs = guided_legs(sim.options.guidance.first_check_s,
                       sim.options.guidance.correction_interval_s, 0.25, 0.01, True,
                       popts.t_max_s)
    unc = UncertaintyOptions(k_sigma=o.k_sigma)
    pad = max(uncertainty_pad_m(case.orbit, sim.options.dispersions, legs, unc),
              hold_pad_m(sim.options.station_keeping.dead_band_m, sim.options.dispersions,
                         unc))
    bare = popts
    popts = padded_planner_options(popts, pad, sim.options.guidance.delta_v_max_mps)
    copts = replace(copts, uncertainty_pad_m=pad)
    t_wall = time.perf_counter()
    ex = CellExecutor(copts, case.depots, planner_plan_function(Planner(popts, case.orbit)),
                      t0_s=case.t0, static_keep_outs=static, simulation=sim)
    mission = ex.run(case.tasks)
    ex.cell.finish(120.0)                        # the holds after the last installation
    plan_wall = time.perf_counter() - t_wall
    installed = {r.task.strut_id: r for r in mission.records}
    scene = TruthScene(spheres=tuple(static),
                   capsules=tuple(r.task.strut for r in installed.values()
                                  if r.task.strut is not None),
                   capsule_from_s=tuple(r.install_start_s for r in installed.values()
                                        if r.task.strut is not None))
    vopts = verifier_options_for(bare, o.min_separation_m, o.verify_step_s)
    t_v = time.perf_counter()
    ver = Verifier(vopts, case.orbit).verify_flown(ex.cell.flown(), ex.cell.burns, scene)
    verify_wall = time.perf_counter() - t_v
    by_purpose = ex.cell.delta_v_by_purpose()
    sites = {t.strut_id: np.asarray(t.site, float) for t in case.tasks}
    errors = ex.cell.site_errors(sites)
    return CaseResult(
        seed=seed, n_robots=len(case.depots), n_struts=len(case.tasks), e=case.orbit.e,
        success=mission.success, message=mission.message,
        struts_assembled=len(ex.cell.installed()), verification=ver, plan_wall_s=plan_wall,
        verify_wall_s=verify_wall, makespan_s=mission.makespan_s,
        n_transfers=sum(len(s.transfers) for s in [*ex.mission.history, ex.scheduler]),
        delta_v_mps=mission.total_delta_v_mps,
        decisions=[d for r in mission.records for d in r.decisions], options=o,
        orbit=case.orbit, t0_s=case.t0, planner_options=popts, coordination_options=copts,
        n_obstacles=len(case.obstacles),
        nominal_delta_v_mps=by_purpose.get("planned", 0.0),
        correction_delta_v_mps=by_purpose.get("correction", 0.0),
        station_keeping_delta_v_mps=by_purpose.get("station_keeping", 0.0),
        max_arrival_miss_m=max(ex.cell.arrival_misses, default=math.nan),
        max_site_error_m=max(errors, default=math.nan),
        replans_from_here=len(ex.mission.late_replans), uncertainty_pad_m=pad,
        simulation_options=sim.options)
