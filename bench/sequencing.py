"""Benchmark of the mission sequencer; prints Markdown tables for docs/benchmarks.md.

1. Paper case (config/trusses/paper_case.yaml, robots and time model from
   config/cell.yaml), at the cell's install-site standoff (1.5 m, the file) and at 0.75 m:
   the exact optimum, then how many of 20 ACO seeds reach it -- the ACO alone
   (``local_search_ants = 0``), ACO + local search (the config default) and the same with
   the greedy lower level (``lower_level_labels = 1``) -- and the time per run.
2. Generated octet beams of 10, 100 and 1,000 SVEs: ACO time and assembly time against
   greedy and random restarts (random gets the ACO's ants x iterations evaluations). "ants"
   is the best sequence the ants built themselves (not the greedy seed).

Times: CPU seconds of this process (``time.process_time``; numpy runs single-threaded
here) -- the machine is shared, wall times are noisier and shown for the paper case.
``--quick``: 5 seeds and no 1,000-SVE row. Run: ``python bench/sequencing.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")          # one core, as the goals are stated

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.lattice import octet_truss  # noqa: E402
from truss_assembly.core.sequencing import (  # noqa: E402
    RobotFleet,
    Sequencer,
)
from truss_assembly.core.truss import Truss, load_truss  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402


def at_standoff(path: Path, standoff_m: float) -> Truss:
    import yaml
    d = yaml.safe_load(path.read_text())
    d["site_standoff_m"] = standoff_m
    return Truss.from_dict(d, f"{path.stem}@{standoff_m}m")


def timed(seq, *args, **kw):
    c0 = time.process_time()
    r = seq.solve(*args, **kw)
    return r, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    cfg = load_cell_config(ROOT / "config" / "cell.yaml")
    opts = sequencer_options(cfg)
    alone = replace(opts, aco=replace(opts.aco, local_search_ants=0))
    fleet = fleet_of_cell(cfg)
    seq = Sequencer(opts)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores "
          f"(shared, load average {load:.1f} at start), python {platform.python_version()}, "
          f"numpy {np.__version__}\n")

    path = ROOT / "config" / "trusses" / "paper_case.yaml"
    cell_standoff = load_truss(path).site_standoff_m
    seeds = range(5 if a.quick else 20)
    beam1 = replace(opts, aco=replace(opts.aco, lower_level_labels=1))
    for standoff in (cell_standoff, 0.75):
        paper = at_standoff(path, standoff)
        ex, t_ex = timed(seq, paper, fleet, solver="exact")
        g = seq.solve(paper, fleet, solver="greedy")
        print(f"### Paper case, install sites {standoff:g} m off the struts"
              f"{' (the cell)' if standoff == cell_standoff else ''} "
              f"(7 SVEs, 24 struts, 3 robots; {len(seeds)} seeds)\n")
        print(f"exact optimum {ex.assembly_time_s:.2f} s, {len(ex.optimal_orders)} optimal "
              f"SVE orders ({', '.join(''.join(o) for o in ex.optimal_orders)}), exact "
              f"solver {t_ex:.1f} s CPU; greedy {g.assembly_time_s:.2f} s.\n")
        print("| solver | seeds at the optimum | mean / worst (s) | evaluations per run "
              "| CPU per run (s) | wall per run (s) |")
        print("|---|---|---|---|---|---|")
        for name, o, solver in (
                ("ACO alone (paper eqs. 2-7 + documented extensions)", alone, "aco"),
                (f"ACO + local search (default, beam {opts.aco.lower_level_labels})", opts,
                 "aco"),
                ("ACO + local search, greedy lower level (beam 1)", beam1, "aco"),
                ("random restarts (m x N_max evaluations)", opts, "random")):
            s = Sequencer(o)
            runs = [timed(s, paper, fleet, solver=solver, seed=k) for k in seeds]
            vals = np.array([r.assembly_time_s for r, _ in runs])
            hits = int(np.sum(np.abs(vals - ex.assembly_time_s) < 1e-6))
            cpu = np.array([c for _, c in runs])
            wall = np.array([r.runtime_s for r, _ in runs])
            ev = np.mean([r.evaluations for r, _ in runs])
            print(f"| {name} | {hits}/{len(runs)} | {vals.mean():.2f} / {vals.max():.2f} | "
                  f"{ev:.0f} | {cpu.mean():.3f} (max {cpu.max():.3f}) | {wall.mean():.3f} |",
                  flush=True)
        print()

    print("### Generated octet beams (1 x 1 x L cells)\n")
    print("| SVEs | struts | ACO iterations x ants | ACO CPU (s) | ACO (s) | ants' own best (s) "
          "| greedy (s) | greedy CPU (s) | random, same evaluations (s) | random CPU (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for length in ([1, 10] if a.quick else [1, 10, 100]):
        t = octet_truss(1, 1, length)
        c = t.nodes.mean(axis=0)
        span = np.ptp(t.nodes, axis=0)
        fl = RobotFleet.at(c + np.array([[-span[0], 0, 0], [0, -span[1], 0],
                                         [0, span[1], 0]]) * 0.5 + [[-3, 0, 0], [0, -3, 0],
                                                                    [0, 3, 0]])
        aco, t_aco = timed(seq, t, fl, solver="aco", seed=1)
        gr, t_gr = timed(seq, t, fl, solver="greedy")
        rnd, t_rnd = timed(seq, t, fl, solver="random", seed=1)
        print(f"| {t.n_sves} | {t.n_struts} | {aco.iterations} x {opts.aco.ants} | "
              f"{t_aco:.2f} | {aco.assembly_time_s:.1f} | {aco.ants_best_s:.1f} | "
              f"{gr.assembly_time_s:.1f} | {t_gr:.2f} | {rnd.assembly_time_s:.1f} | "
              f"{t_rnd:.2f} |", flush=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nload average {load:.1f} at the end")


if __name__ == "__main__":
    main()
