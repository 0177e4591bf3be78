"""Monte Carlo of seeded in-process cell runs, each checked by the independent verifier.

Each run: a random mission (orbit a/e, start time, 2-5 robots at random depots, 2-8
struts with installation sites, static obstacles, some in the way) executed by
``CellExecutor`` with the core planner, then every committed transfer re-propagated with
the nonlinear two-body model and checked (collision, separation, plume, delta-v, goal
miss) by ``truss_assembly.core.verify``. See ``truss_assembly/core/montecarlo.py``.
Frame: target LVLH; SI units.

    python bench/monte_carlo.py [--runs N] [--quick] [--first-seed S] [--jobs J]

Prints Markdown tables for README.md (section "Reliability"). ``--quick``: 30 runs.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from truss_assembly.core.montecarlo import run_case  # noqa: E402
from truss_assembly.core.verify import KINDS  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200, help="number of seeded runs (200)")
    ap.add_argument("--quick", action="store_true", help="30 runs")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (1)")
    args = ap.parse_args(argv)
    runs = 30 if args.quick else args.runs
    seeds = list(range(args.first_seed, args.first_seed + runs))
    t0 = time.perf_counter()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            results = list(pool.map(run_case, seeds))
    else:
        results = [run_case(s) for s in seeds]
    wall = time.perf_counter() - t0
    kinds = Counter(v.kind for r in results for v in r.violations)
    bad_runs = [r for r in results if r.violations]
    failed = [r for r in results if not r.success]
    robots = Counter(r.n_robots for r in results)
    print(f"Machine: {cpu_name()}, {os.cpu_count()} logical CPUs (shared), Python "
          f"{platform.python_version()}, numpy {np.__version__}; {args.jobs} worker(s).\n")
    print("| runs | robots 2/3/4/5 | struts | transfers | burns | runs with violations | "
          "violations | missions failed | wall time |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    print(f"| {len(results)} | {'/'.join(str(robots.get(k, 0)) for k in (2, 3, 4, 5))} | "
          f"{sum(r.n_struts for r in results)} | {sum(r.n_transfers for r in results)} | "
          f"{sum(r.verification.n_burns for r in results)} | {len(bad_runs)} | "
          f"{sum(kinds.values())} | {len(failed)} | {wall:.1f} s |")
    print("\n| violation kind | count |\n|---|---:|")
    for k in KINDS:
        print(f"| {k} | {kinds.get(k, 0)} |")
    plan = np.array([r.plan_wall_s for r in results])
    ver = np.array([r.verify_wall_s for r in results])
    print("\n| per run (s) | median | p95 | max | seed of the max |\n|---|---:|---:|---:|---:|")
    for name, a in (("cell run (planning + scheduling)", plan), ("verification", ver)):
        print(f"| {name} | {np.median(a):.2f} | {np.percentile(a, 95):.2f} | {a.max():.2f} | "
              f"{results[int(a.argmax())].seed} |")
    # Delta V per transfer (sum |dv|_1, m/s): the plans' quality, to compare code versions
    per = np.array([r.delta_v_mps / r.n_transfers for r in results if r.n_transfers])
    if len(per):
        total = sum(r.delta_v_mps for r in results)
        n_tr = sum(r.n_transfers for r in results)
        print(f"\nDelta V (sum |dv|_1) over all {n_tr} transfers: {total:.2f} m/s, "
              f"{total / n_tr:.4f} m/s per transfer; per run's mean transfer: median "
              f"{np.median(per):.4f}, p95 {np.percentile(per, 95):.4f} m/s.")
    checked = [r for r in results if r.verification is not None]
    if checked:
        m = np.array([(r.verification.min_clearance_m, r.verification.min_separation_m,
                       r.verification.min_plume_gap_m, -r.verification.max_goal_miss_m)
                      for r in checked])
        worst = [checked[int(i)].seed for i in m.argmin(axis=0)]
        print("\n| worst over all runs | value | seed |\n|---|---:|---:|")
        print(f"| min body clearance to a keep-out (m) | {m[:, 0].min():.3f} | {worst[0]} |")
        print(f"| min robot separation (m, required 2.0) | {m[:, 1].min():.3f} | {worst[1]} |")
        # (a gap down to -tol_m is within the verifier's tolerance, not a violation)
        print(f"| min plume gap (m) | {m[:, 2].min():.2e} | {worst[2]} |")
        print(f"| max goal miss, truth vs commanded (m) | {-m[:, 3].min():.2e} | {worst[3]} |")
    if bad_runs:
        print("\nRuns with violations (seed: first violations):\n")
        for r in bad_runs:
            print(f"- seed {r.seed} ({r.n_robots} robots, {r.n_struts} struts): "
                  + "; ".join(str(v) for v in r.violations[:3]))
    if failed:
        print("\nFailed missions (seed: message):\n")
        for r in failed:
            print(f"- seed {r.seed}: {r.message[:200]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
