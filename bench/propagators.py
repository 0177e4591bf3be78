"""Propagator backends: accuracy against the two-body truth and cost per tick / mission.

Frame and units: relative states in the target's LVLH frame (x radial out, y along-track,
z orbit normal), m, m/s; times in s since the target's periapsis.

Usage: ``python bench/propagators.py [--orbits 2] [--tick 10] [--mission-s 4000]``.
Prints, for the paper's orbit (a = 7.2e6 m, e = 0.1) and the cell's three depots (two of
them moving):

* the largest relative-state difference of ``basilisk`` (no J2, no drag) and ``stm``
  from ``nonlinear`` after ``--orbits`` orbits;
* the J2 effect: basilisk with J2 minus without, after the same time and after one
  400 s transfer;
* the CPU time per tick of each backend (3 robots, ``--tick`` s ticks) and per mission of
  ``--mission-s`` s of sim time (the paper case runs ~4,000 s).

Numbers of a run are in docs/execution.md; CPU times depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.propagators import make_propagator
from truss_assembly.machine import cpu_name

STARTS = {1: np.array([-8.0, -8.0, 0.0, 0.0, 0.0, 0.0]),
          2: np.array([8.0, -8.0, 0.0, 0.001, -0.002, 0.0]),
          3: np.array([0.0, -10.0, 6.0, 0.0, 0.0, 0.001])}


def fly(name: str, orbit: Orbit, t_end: float, tick: float, **kw) -> tuple[np.ndarray, float]:
    """States (3, 6) at ``t_end`` and CPU seconds per tick of backend ``name``."""
    prop = make_propagator(name, orbit, 0.0, **kw)
    for robot_id, x in STARTS.items():
        prop.set_state(robot_id, 0.0, x)
    ticks = np.arange(tick, t_end, tick)
    start = time.process_time()
    for t in ticks:
        prop.advance_all(t)
    prop.advance_all(t_end)
    cpu = time.process_time() - start
    return np.array([prop.state(r, t_end) for r in STARTS]), cpu / max(len(ticks), 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--orbits", type=float, default=2.0)
    ap.add_argument("--tick", type=float, default=10.0, help="s of sim time per tick")
    ap.add_argument("--mission-s", type=float, default=4000.0)
    args = ap.parse_args(argv)
    orbit = Orbit(7.2e6, 0.1)
    t_end = args.orbits * orbit.period
    print(f"Machine: {cpu_name()}")
    print(f"orbit a = {orbit.a:.0f} m, e = {orbit.e}, period {orbit.period:.0f} s; "
          f"{len(STARTS)} robots, {args.tick:g} s ticks, {args.orbits:g} orbits")
    truth, cpu_nl = fly("nonlinear", orbit, t_end, args.tick)
    rows = [("nonlinear", {}, truth, cpu_nl)]
    for name, kw in (("stm", {}), ("basilisk", {}), ("basilisk", {"j2": True}),
                     ("basilisk", {"drag": True})):
        states, cpu = fly(name, orbit, t_end, args.tick, **kw)
        rows.append((name, kw, states, cpu))
    print(f"{'backend':<22} {'max |dr| vs nonlinear':>22} {'max |dv|':>11} "
          f"{'ms CPU/tick':>12} {'s CPU/mission':>14}")
    ticks_per_mission = args.mission_s / args.tick
    for name, kw, states, cpu in rows:
        label = name + "".join(f"+{k}" for k in kw)
        dr = np.linalg.norm(states[:, :3] - truth[:, :3], axis=1).max()
        dv = np.linalg.norm(states[:, 3:] - truth[:, 3:], axis=1).max()
        print(f"{label:<22} {dr:>20.3e} m {dv:>7.1e} m/s {1e3 * cpu:>12.3f} "
              f"{cpu * ticks_per_mission:>14.3f}")
    off = fly("basilisk", orbit, 400.0, args.tick)[0]
    on = fly("basilisk", orbit, 400.0, args.tick, j2=True)[0]
    print(f"J2 on - off after one 400 s transfer: "
          f"{np.linalg.norm(on[:, :3] - off[:, :3], axis=1).max():.3e} m (largest robot)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
