"""Ablations of the motion planner's search at the paper's settings (paper §4, Tables 1-4)
-- prints Markdown tables for docs/benchmarks.md.

    python bench/ablations.py [--seeds N] [--dt S] [--only second,neighbours,batch]

The problem is ``config/scenarios/paper_fig2.yaml`` (three robots around the 6 m sphere,
T_max = 250 s), the search ``bench/planner.py --settings paper`` (N_n = V, N_s = 256,
200 first + 200 second milestones, the whole tree), dt = 1 s unless ``--dt``; each variant
changes one setting and plans the three robots for seeds 1..N (default 20):

* ``second``: second milestones on (n_s = 1, the paper) and off (n_s = 0);
* ``neighbours``: N_n in {12, 50, V} (nearest milestones tried as parents);
* ``batch``: x_rand per round -- one at a time (the paper's Table 3), or rounds of 1, 2,
  4, ... up to 8, 32 or 128 (the paper setting's).

Per variant: feasible goal connections per robot (mean over the seeds and robots; the
paper reports 194 from 200 + 200 milestones), the tree's best J before refinement and J
after it (m/s, eq. 15; mean over seeds and robots), the paired difference of the tree's
J to the paper setting (mean +- standard error over the 3N (seed, robot) pairs), plans
found, and the CPU time per row (median, s; this process, one BLAS thread).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")          # one core, as the goals are stated

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from planner import SCENARIO, machine, search_options  # noqa: E402

from truss_assembly.commands.plan import load_scenario, plan_scenario  # noqa: E402
from truss_assembly.machine import keep_freed_memory  # noqa: E402

PAPER_V = "V"
ABLATIONS = {
    "second": ("Second milestones", [("n_s = 1 (paper)", {}),
                                     ("n_s = 0 (no second milestones)", {"n_second": 0})]),
    "neighbours": ("Neighbours tried as parents", [
        ("N_n = V (paper)", {}), ("N_n = 50", {"n_neighbors": 50}),
        ("N_n = 12 (the cell's)", {"n_neighbors": 12})]),
    "batch": ("x_rand per round", [
        ("rounds up to 128 (paper setting)", {}),
        ("rounds up to 32", {"milestone_batch": 32}),
        ("rounds up to 8", {"milestone_batch": 8}),
        ("one at a time (the paper's Table 3)", {"milestone_batch": 1,
                                                 "milestone_growth": 1})]),
}


def run_variant(scenario, options, seeds) -> dict:
    """Plans of the three robots per seed: arrays (seeds, robots) of feasible counts,
    tree J, refined J, success; CPU time per row (s)."""
    feasible, tree_j, refined_j, ok, cpu = [], [], [], [], []
    for seed in seeds:
        c0 = time.process_time()
        res = plan_scenario(scenario, seed=seed, options=options)
        cpu.append(time.process_time() - c0)
        feasible.append([r.feasible_count for r in res])
        tree_j.append([r.unrefined_cost_j if r.success else np.nan for r in res])
        refined_j.append([r.cost_j if r.success else np.nan for r in res])
        ok.append([r.success for r in res])
    return {"feasible": np.array(feasible, float), "tree_j": np.array(tree_j),
            "refined_j": np.array(refined_j), "ok": np.array(ok), "cpu": np.array(cpu)}


def print_table(title: str, variants, results, seeds, dt: float) -> None:
    print(f"### Ablation: {title}\n")
    print(f"Paper settings (`bench/planner.py --settings paper`), dt = {dt:g} s, seeds "
          f"{seeds[0]}-{seeds[-1]} ({len(seeds)} seeds x 3 robots); one setting changed per "
          "row. Δ J = paired difference of the tree's best J to the first row (mean ± "
          "standard error).\n")
    print("| variant | feasible per robot (mean; robots 1 / 2 / 3) | tree's J (mean) | "
          "J after refinement (mean) | Δ tree's J vs first row | plans found | "
          "CPU per row (s, median) |")
    print("|---|---|---|---|---|---|---|")
    ref = results[0]["tree_j"].ravel()
    for (name, _), r in zip(variants, results):
        f = r["feasible"]
        d = r["tree_j"].ravel() - ref
        d = d[np.isfinite(d)]
        delta = ("-" if r is results[0] else
                 f"{d.mean():+.4f} ± {d.std(ddof=1) / np.sqrt(len(d)):.4f}")
        print(f"| {name} | {f.mean():.1f} ({' / '.join(f'{v:.1f}' for v in f.mean(0))}) | "
              f"{np.nanmean(r['tree_j']):.4f} | {np.nanmean(r['refined_j']):.4f} | {delta} | "
              f"{int(r['ok'].sum())}/{r['ok'].size} | {np.median(r['cpu']):.3f} |")
    print()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--dt", type=float, default=1.0)
    ap.add_argument("--only", default="second,neighbours,batch",
                    help="comma-separated ablations: " + ", ".join(ABLATIONS))
    args = ap.parse_args(argv)
    print(f"Machine: {machine(keep_freed_memory())}\n")
    scenario = load_scenario(SCENARIO)
    base = search_options("paper", scenario).replace(dt_s=args.dt)
    seeds = list(range(1, args.seeds + 1))
    for key in args.only.split(","):
        title, variants = ABLATIONS[key]
        results = [run_variant(scenario, base.replace(**change), seeds)
                   for _, change in variants]
        print_table(title, variants, results, seeds, args.dt)
        sys.stdout.flush()
    print(f"Load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
