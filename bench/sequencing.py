"""Benchmark of the mission sequencer; prints Markdown tables for the README.

1. Paper case (config/trusses/paper_case.yaml, robots and time model from
   config/cell.yaml): the exact optimum, then how many of 20 ACO seeds reach it and the
   ACO time per run.
2. Generated octet beams of 10, 100 and 1,000 SVEs: ACO time and assembly time against
   greedy and random restarts (random gets the ACO's number of evaluations).

``--quick``: 5 seeds and no 1,000-SVE row. Run: ``python bench/sequencing.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.lattice import octet_truss  # noqa: E402
from truss_assembly.core.sequencing import (  # noqa: E402
    RobotFleet,
    Sequencer,
    fleet_from_config,
    sequencer_options_from_config,
)
from truss_assembly.core.truss import load_truss  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    cfg = load_cell_config(ROOT / "config" / "cell.yaml")
    opts = sequencer_options_from_config(cfg)
    fleet = fleet_from_config(cfg)
    seq = Sequencer(opts)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores "
          f"(shared), python {platform.python_version()}, numpy {np.__version__}\n")

    paper = load_truss(ROOT / "config" / "trusses" / "paper_case.yaml")
    t0 = time.perf_counter()
    ex = seq.solve(paper, fleet, solver="exact")
    t_ex = time.perf_counter() - t0
    seeds = range(5 if a.quick else 20)
    runs = [seq.solve(paper, fleet, solver="aco", seed=s) for s in seeds]
    hits = sum(abs(r.assembly_time_s - ex.assembly_time_s) < 1e-6 for r in runs)
    times = np.array([r.runtime_s for r in runs])
    vals = np.array([r.assembly_time_s for r in runs])
    g = seq.solve(paper, fleet, solver="greedy")
    print("### Paper case (7 SVEs, 24 struts, 3 robots)\n")
    print("| exact optimum (s) | optimal SVE orders | exact runtime (s) | ACO seeds at optimum "
          "| ACO mean / worst (s) | ACO time per run (s) | greedy (s) |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {ex.assembly_time_s:.1f} | {len(ex.optimal_orders)} | {t_ex:.1f} | "
          f"{hits}/{len(runs)} | {vals.mean():.1f} / {vals.max():.1f} | "
          f"{times.mean():.3f} (max {times.max():.3f}) | {g.assembly_time_s:.1f} |\n")

    print("### Generated octet beams (1 x 1 x L cells)\n")
    print("| SVEs | struts | ACO iterations x ants | ACO time (s) | ACO (s) | greedy (s) "
          "| random, same evaluations (s) | random time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for length in ([1, 10] if a.quick else [1, 10, 100]):
        t = octet_truss(1, 1, length)
        c = t.nodes.mean(axis=0)
        span = np.ptp(t.nodes, axis=0)
        fl = RobotFleet.at(c + np.array([[-span[0], 0, 0], [0, -span[1], 0],
                                         [0, span[1], 0]]) * 0.5 + [[-3, 0, 0], [0, -3, 0],
                                                                    [0, 3, 0]])
        aco = seq.solve(t, fl, solver="aco", seed=1)
        gr = seq.solve(t, fl, solver="greedy")
        rnd = seq.solve(t, fl, solver="random", seed=1)
        print(f"| {t.n_sves} | {t.n_struts} | {aco.iterations} x {opts.aco.ants} | "
              f"{aco.runtime_s:.2f} | {aco.assembly_time_s:.1f} | {gr.assembly_time_s:.1f} | "
              f"{rnd.assembly_time_s:.1f} | {rnd.runtime_s:.2f} |", flush=True)


if __name__ == "__main__":
    main()
