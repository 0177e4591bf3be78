"""``truss-cell plan SCENARIO.yaml [--seed N] [--json] [--config CELL.yaml]``.

Plans every robot of a motion-planning scenario with the impulsive planner of paper §4
(:mod:`truss_assembly.core.planning`) and prints each robot's plan. Robots are planned in
file order (prioritized planning): a robot avoids the earlier robots' plans as moving
keep-outs and the later robots as spheres holding at their start positions.

Scenario file (SI units, LVLH: x radial out, y along-track, z orbit normal; times in s
since the target's periapsis)::

    name: paper_fig2
    orbit: {a_m: 7100000.0, e: 0.05, mu: 3.986004418e14}
    t0_s: 600.0
    planner: {delta_v_max_mps: 0.5, ...}      # PlannerOptions fields, over config/cell.yaml
    obstacles: [{center: [x, y, z], radius_m: r}, ...]
    struts: [{a: [x, y, z], b: [x, y, z], radius_m: r}, ...]      # optional capsules
    robots: [{name: robot_1, start: [6 numbers], goal: [6 numbers]}, ...]

``--json`` prints one object: ``orbit`` (a, e, mu), ``obstacles`` (center, radius),
``delta_v_max``, ``plume`` (half_angle_rad, length_m) and ``plans`` (per robot: robot,
success, reason, t0, start, goal, impulses [{t, dv}], flight_time_s, delta_v_mps,
cost_j, lower_bound_delta_v_mps, planning_time_s, feasible_count, ...).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from truss_assembly.core.cell_config import planner_options, planner_options_from_mapping
from truss_assembly.core.config import (
    check_type,
    default_config_path,
    load_cell_config,
    load_yaml,
)
from truss_assembly.core.dynamics import MU_EARTH, Orbit
from truss_assembly.core.errors import UserError
from truss_assembly.core.geometry import KeepOuts, SphereKeepOut
from truss_assembly.core.planning import Planner, PlannerOptions, PlanResult


@dataclass
class Scenario:
    """A parsed scenario (SI, LVLH)."""

    name: str
    orbit: Orbit
    t0: float
    options: PlannerOptions
    obstacles: list            # [(centre (3,), radius)]
    struts: list               # [(a (3,), b (3,), radius)]
    robots: list               # [(name, start (6,), goal (6,))]


def _vector(source, field, value, n) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise UserError(source, field, f"expected a list of {n} numbers, got {value!r}")
    return np.array([check_type(source, f"{field}.{i}", v, float) for i, v in enumerate(value)])


def load_scenario(path, config_path=None) -> Scenario:
    """Read a scenario file; errors are :class:`UserError` naming the file and field."""
    path = Path(path)
    raw = load_yaml(path)
    if not isinstance(raw, dict):
        raise UserError(path, "file", "expected a mapping")
    cfg = load_cell_config(config_path or default_config_path())
    base = planner_options(cfg)
    orbit_raw = raw.get("orbit")
    if not isinstance(orbit_raw, dict):
        raise UserError(path, "orbit", "expected a mapping with a_m, e (and mu)")
    a = check_type(path, "orbit.a_m", orbit_raw.get("a_m"), float)
    e = check_type(path, "orbit.e", orbit_raw.get("e", 0.0), float)
    mu = check_type(path, "orbit.mu", orbit_raw.get("mu", MU_EARTH), float)
    try:
        orbit = Orbit(a, e, mu)
    except ValueError as exc:
        raise UserError(path, "orbit", str(exc)) from None
    over = raw.get("planner") or {}
    if not isinstance(over, dict):
        raise UserError(path, "planner", "expected a mapping of planner options")
    options = planner_options_from_mapping(over, path, base=base.replace(
        orbit_a_m=a, orbit_e=e, orbit_mu=mu))
    t0 = check_type(path, "t0_s", raw.get("t0_s", 0.0), float)
    obstacles = []
    for i, ob in enumerate(raw.get("obstacles") or []):
        if not isinstance(ob, dict):
            raise UserError(path, f"obstacles.{i}", "expected {center, radius_m}")
        r = check_type(path, f"obstacles.{i}.radius_m", ob.get("radius_m"), float)
        if r <= 0:
            raise UserError(path, f"obstacles.{i}.radius_m", "must be > 0")
        obstacles.append((_vector(path, f"obstacles.{i}.center", ob.get("center"), 3), r))
    struts = []
    for i, st in enumerate(raw.get("struts") or []):
        if not isinstance(st, dict):
            raise UserError(path, f"struts.{i}", "expected {a, b, radius_m}")
        r = check_type(path, f"struts.{i}.radius_m", st.get("radius_m"), float)
        struts.append((_vector(path, f"struts.{i}.a", st.get("a"), 3),
                       _vector(path, f"struts.{i}.b", st.get("b"), 3), r))
    robots = []
    rl = raw.get("robots")
    if not isinstance(rl, list) or not rl:
        raise UserError(path, "robots", "expected a non-empty list of {name, start, goal}")
    for i, rb in enumerate(rl):
        if not isinstance(rb, dict):
            raise UserError(path, f"robots.{i}", "expected {name, start, goal}")
        robots.append((str(rb.get("name", f"robot_{i + 1}")),
                       _vector(path, f"robots.{i}.start", rb.get("start"), 6),
                       _vector(path, f"robots.{i}.goal", rb.get("goal"), 6)))
    return Scenario(str(raw.get("name", path.stem)), orbit, t0, options, obstacles, struts,
                    robots)


def plan_scenario(sc: Scenario, seed: int = 1, options: PlannerOptions | None = None,
                  ) -> list[PlanResult]:
    """Plan all robots in order (module doc); robot i uses ``default_rng([seed, i])``."""
    options = options or sc.options
    planner = Planner(options, sc.orbit)
    body = options.robot_radius_m
    results: list[PlanResult] = []
    for i, (_, start, goal) in enumerate(sc.robots):
        moving = []
        for (_, s_other, _), res in zip(sc.robots, results):
            if res.success:
                moving.append(SphereKeepOut.along(res.sample_times, res.sample_states[:, :3], body))
            else:
                moving.append(SphereKeepOut.along([sc.t0], [s_other[:3]], body))
        spheres = list(sc.obstacles)
        spheres += [(s_other[:3], body) for _, s_other, _ in sc.robots[i + 1:]]
        ko = KeepOuts.build(spheres=spheres, capsules=sc.struts, moving=moving)
        results.append(planner.plan(start, goal, sc.t0, keepouts=ko,
                                    rng=np.random.default_rng([seed, i])))
    return results


def scenario_json(sc: Scenario, results: list[PlanResult]) -> dict:
    o = sc.options
    plans = []
    for (name, _, _), r in zip(sc.robots, results):
        d = {"robot": name}
        d.update(r.to_dict())
        plans.append(d)
    return {
        "scenario": sc.name,
        "orbit": {"a": sc.orbit.a, "e": sc.orbit.e, "mu": sc.orbit.mu},
        "obstacles": [{"center": [float(v) for v in c], "radius": float(r)}
                      for c, r in sc.obstacles],
        "struts": [{"a": [float(v) for v in a], "b": [float(v) for v in b],
                    "radius": float(r)} for a, b, r in sc.struts],
        "delta_v_max": o.delta_v_max_mps,
        "plume": {"half_angle_rad": o.plume_half_angle_rad, "length_m": o.plume_length_m},
        "k_weight": o.k_weight,
        "dt_s": o.dt_s,
        "plans": plans,
    }


def _fmt(x, spec=".4f"):
    return format(x, spec) if isinstance(x, float) and math.isfinite(x) else "-"


def handler(args) -> int:
    sc = load_scenario(args.scenario, args.config)
    results = plan_scenario(sc, seed=args.seed)
    if args.json:
        print(json.dumps(scenario_json(sc, results), indent=1))
        return 0 if all(r.success for r in results) else 1
    print(f"scenario {sc.name}: orbit a={sc.orbit.a:.0f} m e={sc.orbit.e}, t0={sc.t0} s, "
          f"dv_max={sc.options.delta_v_max_mps} m/s, k={sc.options.k_weight}, "
          f"dt={sc.options.dt_s} s, seed={args.seed}")
    print("| robot | ok | flight time (s) | dV (m/s) | J | LP bound (m/s) | impulses | "
          "feasible | plan time (s) | reason |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (name, _, _), r in zip(sc.robots, results):
        print(f"| {name} | {'yes' if r.success else 'no'} | {_fmt(r.flight_time_s, '.1f')} | "
              f"{_fmt(r.delta_v)} | {_fmt(r.cost_j)} | {_fmt(r.lower_bound_delta_v)} | "
              f"{len(r.impulse_times)} | {r.feasible_count} | {_fmt(r.planning_time_s, '.3f')} "
              f"| {r.reason or '-'} |")
    for (name, _, _), r in zip(sc.robots, results):
        if not r.success:
            continue
        print(f"{name} impulses (t s since periapsis: dv m/s LVLH):")
        for t, dv in r.impulses:
            print(f"  t={t:9.2f}  dv=[{dv[0]:+.4f}, {dv[1]:+.4f}, {dv[2]:+.4f}]")
    return 0 if all(r.success for r in results) else 1


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "plan", help="plan robot transfers of a scenario (paper sec. 4)",
        description="Plan every robot of a motion-planning scenario with the impulsive "
                    "planner of paper section 4 and print each robot's plan.")
    p.add_argument("scenario", help="scenario YAML file (e.g. config/scenarios/paper_fig2.yaml)")
    p.add_argument("--seed", type=int, default=1, help="random seed (same seed, same plans)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--config", default=None, help="cell config (default config/cell.yaml)")
    p.set_defaults(func=handler)
