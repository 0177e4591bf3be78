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

The mission runs through :class:`truss_assembly.core.coordination.CellExecutor` with the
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
from dataclasses import dataclass, field

import numpy as np

from truss_assembly.core.coordination import (
    CapsuleKeepOut,
    CellExecutor,
    CoordinationOptions,
    SphereKeepOut,
    Task,
    planner_plan_function,
)
from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.planning import Planner, PlannerOptions
from truss_assembly.core.verify import (
    Capsule,
    CommandedPlan,
    Scene,
    Sphere,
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
    step (s).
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


def planner_options(o: MonteCarloOptions, orbit: Orbit) -> PlannerOptions:
    """The planner settings of the Monte Carlo (the paper-case defaults, shorter budget)."""
    return PlannerOptions(orbit_a_m=orbit.a, orbit_e=orbit.e, orbit_mu=orbit.mu,
                          time_budget_s=o.planner_time_budget_s, t_max_s=o.planner_t_max_s)


def run_case(seed: int, options: MonteCarloOptions | None = None,
             verifier_options: VerifierOptions | None = None) -> CaseResult:
    """Generate case ``seed``, run it through :class:`CellExecutor` with the core planner
    and verify every committed transfer with the nonlinear truth."""
    o = options or MonteCarloOptions()
    case = generate_case(seed, o)
    popts = planner_options(o, case.orbit)
    planner = Planner(popts, case.orbit)
    copts = CoordinationOptions(min_separation_m=o.min_separation_m, base_seed=seed * 1000 + 1,
                                time_budget_s=o.planner_time_budget_s,
                                plume_half_angle_rad=popts.plume_half_angle_rad,
                                plume_length_m=popts.plume_length_m,
                                robot_radius_m=popts.robot_radius_m,
                                safety_margin_m=popts.safety_margin_m)
    static = [SphereKeepOut(f"obstacle_{i}", r, np.asarray(c, float)[None])
              for i, (c, r) in enumerate(case.obstacles)]
    t_wall = time.perf_counter()
    ex = CellExecutor(copts, case.depots, planner_plan_function(planner), t0_s=case.t0,
                      static_keep_outs=static)
    mission = ex.run(case.tasks)
    plan_wall = time.perf_counter() - t_wall
    sched = ex.scheduler
    plans = [CommandedPlan.from_result(ct.robot_id, ct.plan.raw,
                                       label=f"task{ct.task_index}:")
             for ct in sched.transfers]
    caps = []
    for rec in sched.records:
        s = rec.task.strut
        if s is not None:
            caps.append(Capsule(s.a, s.b, s.radius_m, rec.install_start_s, s.label))
    scene = Scene(spheres=tuple(Sphere(c, r, f"obstacle_{i}")
                                for i, (c, r) in enumerate(case.obstacles)),
                  capsules=tuple(caps))
    vopts = verifier_options or VerifierOptions(
        robot_radius_m=popts.robot_radius_m, min_separation_m=o.min_separation_m,
        delta_v_max_mps=popts.delta_v_max_mps, plume_half_angle_rad=popts.plume_half_angle_rad,
        plume_length_m=popts.plume_length_m, step_s=o.verify_step_s)
    t_end = max([case.t0] + [r.install_end_s for r in sched.records]
                + [p.t_end for p in plans])
    t_v = time.perf_counter()
    ver = Verifier(vopts, case.orbit).verify(plans, scene, initial_positions=case.depots,
                                             t_begin=case.t0, t_finish=t_end)
    verify_wall = time.perf_counter() - t_v
    return CaseResult(seed=seed, n_robots=len(case.depots), n_struts=len(case.tasks),
                      e=case.orbit.e, success=mission.success, message=mission.message,
                      struts_assembled=mission.struts_assembled, verification=ver,
                      plan_wall_s=plan_wall, verify_wall_s=verify_wall,
                      makespan_s=mission.makespan_s, n_transfers=len(plans),
                      delta_v_mps=float(sum(np.abs(dv).sum() for p in plans
                                            for _, dv in p.impulses)),
                      decisions=[d for r in sched.records for d in r.decisions])
