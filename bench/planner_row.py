"""Plan one Table 7 row (3 robots of ``config/scenarios/paper_fig2.yaml``) n times after
the imports and a warm-up plan -- the unit of the planner's instruction-count
measurements (docs/performance-history.md, performance rounds four and five).

    python bench/planner_row.py DT [N] [--seed S]

Prints one Markdown table row per robot (feasible count, first/second milestones,
Delta V (m/s), Delta V before refinement, J, flight time T (s)) -- identical plans give
identical rows -- and the CPU time (s, this process, one BLAS thread) of each of the N
runs. Instructions per row, deterministic on a shared machine: run it under callgrind
with N = 1 and N = 2 and take the difference of the two totals, e.g.

    valgrind --tool=callgrind --callgrind-out-file=cg1 python bench/planner_row.py 1.0 1
    valgrind --tool=callgrind --callgrind-out-file=cg2 python bench/planner_row.py 1.0 2
    # instructions of one row = (summary of cg2) - (summary of cg1)

Times in s since the target's periapsis, LVLH frame, SI units throughout.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")          # one core, as the goals are stated


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.commands.plan import load_scenario, plan_scenario  # noqa: E402
from truss_assembly.core.planning import Planner, PlannerOptions  # noqa: E402
from truss_assembly.machine import keep_freed_memory  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dt", type=float, help="simulation step dt (s)")
    ap.add_argument("n", type=int, nargs="?", default=1, help="rows planned (default 1)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    keep_freed_memory()                     # as the planner node runs (TRUSS_ASSEMBLY_MALLOC)
    sc = load_scenario(ROOT / "config" / "scenarios" / "paper_fig2.yaml")
    Planner(PlannerOptions()).plan([0, -10, 0, 0, 0, 0], [0, 10, 0, 0, 0, 0], 0.0)  # warm-up
    o = sc.options.replace(dt_s=args.dt, time_budget_s=600.0)
    cpus, res = [], []
    for _ in range(max(1, args.n)):
        c0 = time.process_time()
        res = plan_scenario(sc, seed=args.seed, options=o)
        cpus.append(time.process_time() - c0)
    print("| robot | feasible | first | second | dV (m/s) | dV unrefined | J | T (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for (name, _, _), r in zip(sc.robots, res):
        print(f"| {name} | {r.feasible_count} | {r.n_first} | {r.n_second} | {r.delta_v:.10f} | "
              f"{r.unrefined_delta_v:.10f} | {r.cost_j:.10f} | {r.flight_time_s:g} |")
    print("\nCPU per row (s): " + " ".join(f"{c:.3f}" for c in cpus))
    return 0


if __name__ == "__main__":
    sys.exit(main())
