"""Station keeping: delta-v per robot-hour and the largest true distance from the point.

Frame and units: LVLH (x radial out, y along-track, z orbit normal), m, m/s, s.

Usage: ``python bench/station_keeping.py [--seeds 3] [--hours 1] [--set key=value ...]``.
Holds one robot for ``--hours`` at each of three sites of the paper case, on Basilisk
with J2 on the paper's orbit (a = 7.2e6 m, e = 0.1), ``--seeds`` seeds each, with the
issue's dispersions (2 %, 1 deg, 5 cm, 1 mm/s, 1 sigma) and the navigation error as a
filter's output (tau 50 s), as white noise, and without errors; prints per case the
median and largest delta-v per robot-hour (L1), the largest and median worst true
distance from the point, and the burns per hour. ``--set`` overrides
StationKeepingOptions fields (e.g. ``--set dead_band_m=0.2``) for a tuning sweep.

Numbers of a run are in docs/execution.md (Station keeping).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from truss_assembly.core.dispersions import DispersionOptions
from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.simulation import Simulation, SimulationOptions
from truss_assembly.core.station_keeping import StationKeepingOptions

PAPER = Orbit(7.2e6, 0.1)
SITES = (np.array([-3.0, 2.0, 1.0]), np.array([2.1, 1.6, 1.6]), np.array([0.7, -2.9, -0.7]))


def hold(site, dispersions: DispersionOptions, keeping: StationKeepingOptions,
         hours: float) -> tuple[float, float, float]:
    """Delta-v per hour (m/s), largest true distance (m) and burns per hour of one hold."""
    sim = Simulation(PAPER, SimulationOptions(propagator="basilisk", j2=True,
                                              holds="station_keeping",
                                              dispersions=dispersions,
                                              station_keeping=keeping))
    sim.add_robot(1, np.r_[site, 0.0, 0.0, 0.0])
    worst = 0.0
    for t in np.arange(2.0, 3600.0 * hours + 1e-9, 2.0):
        sim.step_to(t)
        worst = max(worst, float(np.linalg.norm(sim.state(1)[:3] - site)))
    status = sim.status(1)
    return status.delta_v_spent_mps / hours, worst, status.impulses_applied / hours


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    keeping = StationKeepingOptions(**{k: float(v) for k, v in
                                       (item.split("=", 1) for item in args.set)})
    print(f"station keeping {keeping}")
    cases = {"filtered (tau 50 s)": 50.0, "white": 0.0, "no errors": None}
    for name, tau in cases.items():
        started = time.process_time()
        rows = []
        for seed in range(args.seeds if tau is not None else 1):
            disp = DispersionOptions() if tau is None else DispersionOptions(
                enabled=True, burn_magnitude_sigma=0.02,
                burn_pointing_sigma_rad=np.radians(1.0), nav_position_sigma_m=0.05,
                nav_velocity_sigma_mps=0.001, nav_correlation_s=tau, seed=seed)
            rows += [hold(site, disp, keeping, args.hours) for site in SITES]
        rows = np.array(rows)
        print(f"{name:20s} delta-v/h median {np.median(rows[:, 0]):.4f} max "
              f"{rows[:, 0].max():.4f} m/s | worst distance max {rows[:, 1].max():.3f} "
              f"median {np.median(rows[:, 1]):.3f} m | burns/h {np.median(rows[:, 2]):.0f} "
              f"| {len(rows)} holds, {time.process_time() - started:.0f} s CPU")


if __name__ == "__main__":
    main()
