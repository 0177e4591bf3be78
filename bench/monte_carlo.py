"""Monte Carlo of seeded in-process cell runs, each checked by the independent verifier.

Each run: a random mission (orbit a/e, start time, 2-5 robots at random depots, 2-8
struts with installation sites, static obstacles, some in the way) executed by
``CellExecutor`` with the core planner, then every committed transfer re-propagated with
the nonlinear two-body model and checked (collision, separation, plume, delta-v, goal
miss) by ``truss_assembly.core.verify``. See ``truss_assembly/core/montecarlo.py``.
Frame: target LVLH; SI units.

    python bench/monte_carlo.py [--runs N] [--quick] [--first-seed S] [--jobs J] [--dispersed]
                                [--out DIR] [--scheduler tcp://HOST:PORT]

A thin wrapper over the campaign (``truss-cell campaign``, docs/campaign.md): the runs
are the cases of a ``mode: scenario`` spec with an empty grid (seeds first-seed ..
first-seed + N - 1), run on a LocalCluster of ``--jobs`` workers (or ``--scheduler``);
``--out`` keeps results.csv and summary.md there (and resumes); by default a temporary
folder. Prints Markdown tables for docs/benchmarks.md (method: docs/reliability.md)
from the rows. ``--quick``: 30 runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.campaign.cases import FLOWN_COLUMNS  # noqa: E402
from truss_assembly.campaign.runner import run_campaign  # noqa: E402
from truss_assembly.campaign.spec import spec_from_mapping  # noqa: E402
from truss_assembly.core.verify import KINDS  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402


def _f(row: dict, column: str) -> float:
    return float(row[column]) if row.get(column) else float("nan")


def _kinds(row: dict) -> Counter:
    return Counter({k: int(n) for k, _, n in (p.partition(":") for p in
                                               row["violation_kinds"].split(";") if p)})


def print_tables(rows: list[dict], workers: str, wall_s: float) -> None:
    """The Markdown tables of docs/benchmarks.md from campaign rows (results.csv)."""
    kinds = sum((_kinds(r) for r in rows), Counter())
    bad_runs = [r for r in rows if int(r["violations"] or 0)]
    failed = [r for r in rows if r["completed"] != "true"]
    robots = Counter(int(r["robots"]) for r in rows if r["robots"])
    print(f"Machine: {cpu_name()}, {os.cpu_count()} logical CPUs (shared), Python "
          f"{platform.python_version()}, numpy {np.__version__}; {workers}.\n")
    print("| runs | robots 2/3/4/5 | struts | transfers | burns | runs with violations | "
          "violations | missions failed | wall time |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    total = {c: sum(int(r[c] or 0) for r in rows) for c in ("struts_total", "transfers",
                                                             "burns")}
    print(f"| {len(rows)} | {'/'.join(str(robots.get(k, 0)) for k in (2, 3, 4, 5))} | "
          f"{total['struts_total']} | {total['transfers']} | {total['burns']} | "
          f"{len(bad_runs)} | {sum(kinds.values())} | {len(failed)} | {wall_s:.1f} s |")
    print("\n| violation kind | count |\n|---|---:|")
    for k in KINDS:
        print(f"| {k} | {kinds.get(k, 0)} |")
    print("\n| per run (s) | median | p95 | max | seed of the max |\n|---|---:|---:|---:|---:|")
    for name, column in (("cell run (planning + scheduling)", "plan_wall_s"),
                         ("verification", "verify_wall_s")):
        a = np.array([_f(r, column) for r in rows])
        print(f"| {name} | {np.nanmedian(a):.2f} | {np.nanpercentile(a, 95):.2f} | "
              f"{np.nanmax(a):.2f} | {rows[int(np.nanargmax(a))]['seed']} |")
    # Delta V per transfer (sum |dv|_1, m/s): the plans' quality, to compare code versions
    moved = [r for r in rows if int(r["transfers"] or 0)]
    if moved:
        per = np.array([_f(r, "delta_v_mps") / int(r["transfers"]) for r in moved])
        dv = sum(_f(r, "delta_v_mps") for r in moved)
        print(f"\nDelta V (sum |dv|_1) over all {total['transfers']} transfers: {dv:.2f} m/s, "
              f"{dv / total['transfers']:.4f} m/s per transfer; per run's mean transfer: "
              f"median {np.median(per):.4f}, p95 {np.percentile(per, 95):.4f} m/s.")
    checked = [r for r in rows if r["burns"]]
    if checked:
        m = np.array([(_f(r, "min_clearance_m"), _f(r, "min_separation_m"),
                       _f(r, "min_plume_gap_m"), -_f(r, "max_goal_miss_m")) for r in checked])
        worst = [checked[int(i)]["seed"] for i in np.nanargmin(m, axis=0)]
        print("\n| worst over all runs | value | seed |\n|---|---:|---:|")
        print(f"| min body clearance to a keep-out (m) | {np.nanmin(m[:, 0]):.3f} | {worst[0]} |")
        print(f"| min robot separation (m, required 2.0) | {np.nanmin(m[:, 1]):.3f} | "
              f"{worst[1]} |")
        # (a gap down to -tol_m is within the verifier's tolerance, not a violation)
        print(f"| min plume gap (m) | {np.nanmin(m[:, 2]):.2e} | {worst[2]} |")
        print(f"| max goal miss, truth vs commanded (m) | {-np.nanmin(m[:, 3]):.2e} | "
              f"{worst[3]} |")
    if bad_runs:
        print("\nRuns with violations (seed: first violations):\n")
        for r in bad_runs:
            print(f"- seed {r['seed']} ({r['robots']} robots, {r['struts_total']} struts): "
                  f"{r['violation_details']}")
    if failed:
        print("\nFailed missions (seed: message):\n")
        for r in failed:
            print(f"- seed {r['seed']}: {(r['error'] or r['message'])[:200]}")
    flown = [r for r in rows if r.get("nominal_delta_v_mps")]
    if flown:
        print_dispersed(flown, len(failed))


def print_dispersed(rows: list[dict], n_failed: int) -> None:
    """The flown missions' table: completion, the GNC's Delta-V against the nominal, the
    true arrival misses before correction and the site errors during installations."""
    extra = np.array([(_f(r, "correction_delta_v_mps") + _f(r, "station_keeping_delta_v_mps"))
                      / _f(r, "nominal_delta_v_mps") for r in rows])
    corr = np.array([_f(r, "correction_delta_v_mps") / _f(r, "nominal_delta_v_mps")
                     for r in rows])
    sk = np.array([_f(r, "station_keeping_delta_v_mps") / _f(r, "nominal_delta_v_mps")
                   for r in rows])
    miss = np.array([_f(r, "max_arrival_miss_m") for r in rows])
    site = np.array([_f(r, "max_site_error_m") for r in rows])
    replans = sum(int(r["replans_from_here"] or 0) for r in rows)
    print(f"\nFlown missions (execution: flown): {len(rows)}, completed "
          f"{len(rows) - n_failed} ({100.0 * (len(rows) - n_failed) / len(rows):.1f} %), "
          f"re-plans from where the robots held: {replans}; uncertainty pad "
          f"{_f(rows[0], 'uncertainty_pad_m'):.3f} m.\n")
    # what the missions flew with, read back from each one's Simulation (its row)
    flown = {c.removeprefix("flown_"): sorted({r.get(c, "") for r in rows})
             for c in FLOWN_COLUMNS if c != "flown_dispersion_seed"}
    seeds = sum(r.get("flown_dispersion_seed") == r["seed"] for r in rows)
    print("Flown with (read back from every mission's Simulation): " + ", ".join(
        f"{name} {' / '.join(v or '-' for v in values)}" for name, values in flown.items())
        + f"; dispersions drawn from the case's own seed in {seeds} of {len(rows)}.\n")
    print("| per mission | median | p95 | max |\n|---|---:|---:|---:|")
    for label, a in (("correction + station-keeping Delta-V / nominal", extra),
                     ("correction Delta-V / nominal", corr),
                     ("station-keeping Delta-V / nominal", sk),
                     ("largest true arrival miss, before correction (m)", miss),
                     ("largest site error during an installation (m)", site)):
        print(f"| {label} | {np.nanmedian(a):.3f} | {np.nanpercentile(a, 95):.3f} | "
              f"{np.nanmax(a):.3f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200, help="number of seeded runs (200)")
    ap.add_argument("--quick", action="store_true", help="30 runs")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="LocalCluster workers (1)")
    ap.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of a Dask scheduler")
    ap.add_argument("--dispersed", action="store_true",
                    help="fly each mission in a Simulation: Basilisk + J2, the issue's "
                         "dispersions (2 %% magnitude, 1 deg pointing, 5 cm / 1 mm/s "
                         "navigation, 1 sigma) from the case's seed, guidance, station "
                         "keeping; checked from the flown truth")
    ap.add_argument("--out", type=Path, default=None,
                    help="campaign folder (results.csv, summary.md; resumes); default: a "
                    "new temporary folder")
    args = ap.parse_args(argv)
    runs = 30 if args.quick else args.runs
    spec = spec_from_mapping({"mode": "scenario",
                              "seeds": {"first": args.first_seed, "count": runs},
                              "grid": {"execution": ["flown"]} if args.dispersed else {}},
                             "bench/monte_carlo.py", ROOT)
    out = args.out or Path(tempfile.mkdtemp(prefix="monte_carlo_"))
    with open(os.devnull, "w") as quiet:
        outcome = run_campaign(spec, out, workers=None if args.scheduler else args.jobs,
                               scheduler=args.scheduler, stream=quiet)
    rows = [outcome.rows[c.case_id] for c in spec.cases() if c.case_id in outcome.rows]
    workers = f"scheduler {args.scheduler}" if args.scheduler else \
        f"{args.jobs} worker(s)"
    print_tables(rows, workers, outcome.wall_s)
    print(f"\n(rows: {out / 'results.csv'}; summary: {outcome.summary})")
    return 0 if len(rows) == runs else 1


if __name__ == "__main__":
    sys.exit(main())
