"""Ablation of the mission sequencer's ACO (paper section 3, eqs. 2-7): the paper's
equations only against the project's extensions -- prints Markdown tables for
docs/benchmarks.md.

    python bench/aco_ablation.py [--seeds N] [--quick]

The paper case (config/trusses/paper_case.yaml: 7 SVEs, 24 struts; robots, crews, time
model and ACO parameters from config/cell.yaml) at the cell's install-site standoff
(1.5 m, the file's) and at 0.75 m. Its exact optimum (the exact solver), then per ACO
variant over seeds 0..N-1 (default 20): runs at the optimum, mean and worst gap to it (%
of the optimum), mean assembly time, evaluations and CPU time per run (s, this process).

Variants (``AcoOptions``, see the sequencer's module doc):

* paper's equations only -- ``time_beta = 0`` (eq. 2 without the time heuristic eta),
  ``elitist_weight = 0``, ``seed_with_greedy = False``, ``local_search_ants = 0``,
  ``lower_level_labels = 1`` (greedy per-SVE direction, start strut and crew),
  ``candidates = 0`` (every allowed SVE), ``polish_orders = 0`` (no exact lower level
  after the colony);
* that plus one extension each: the lower-level beam (the default's labels), eta
  (time_beta 4), the elitist deposit (weight 1), the greedy seed; and the beam with the
  polish (which needs the beam's decoded orders);
* every extension but local search, and the project's default (config/cell.yaml: every
  extension).

Times in s (assembly times: from the sequence's start); CPU times on one core.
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
sys.path.insert(0, str(ROOT / "bench"))

from sequencing import at_standoff  # noqa: E402  (bench/sequencing.py)

from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.sequencing import Sequencer  # noqa: E402
from truss_assembly.core.truss import load_truss  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402

#: AcoOptions of the paper's equations alone
PAPER_ONLY = dict(time_beta=0.0, elitist_weight=0.0, seed_with_greedy=False,
                  local_search_ants=0, lower_level_labels=1, candidates=0, polish_orders=0)


def variants(default) -> list[tuple[str, object]]:
    """(name, AcoOptions) of the ablation, from the configured ``default``."""
    paper = replace(default, **PAPER_ONLY)
    beam = default.lower_level_labels
    return [
        ("paper's equations only", paper),
        (f"+ lower-level beam ({beam} labels)", replace(paper, lower_level_labels=beam)),
        (f"+ beam and polish ({default.polish_orders} orders)",
         replace(paper, lower_level_labels=beam, polish_orders=default.polish_orders)),
        ("+ time heuristic eta (time_beta 4)", replace(paper, time_beta=default.time_beta)),
        ("+ elitist deposit (weight 1)", replace(paper, elitist_weight=default.elitist_weight)),
        ("+ greedy seed", replace(paper, seed_with_greedy=True)),
        ("every extension but local search", replace(default, local_search_ants=0)),
        ("project default (every extension)", default),
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="5 seeds, the cell's standoff only")
    args = ap.parse_args(argv)
    cfg = load_cell_config(ROOT / "config" / "cell.yaml")
    opts = sequencer_options(cfg)
    fleet = fleet_of_cell(cfg)
    seeds = range(5 if args.quick else args.seeds)
    print(f"Machine: {cpu_name()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, numpy {np.__version__}, load average "
          f"{os.getloadavg()[0]:.1f} at the start\n")
    path = ROOT / "config" / "trusses" / "paper_case.yaml"
    cell_standoff = load_truss(path).site_standoff_m
    for standoff in [cell_standoff] + ([] if args.quick else [0.75]):
        truss = at_standoff(path, standoff)
        exact = Sequencer(opts).solve(truss, fleet, solver="exact")
        best = exact.assembly_time_s
        print(f"### ACO ablation, install sites {standoff:g} m off the struts"
              f"{' (the cell)' if standoff == cell_standoff else ''}\n")
        print(f"Paper case (7 SVEs, 24 struts, 3 robots), exact optimum {best:.2f} s; "
              f"{len(seeds)} seeds per variant; gap = (assembly time - optimum) / optimum.\n")
        print("| variant | runs at the optimum | mean gap | worst gap | mean assembly "
              "time (s) | evaluations per run | CPU per run (s) |")
        print("|---|---|---|---|---|---|---|")
        for name, aco in variants(opts.aco):
            seq = Sequencer(replace(opts, aco=aco))
            values, cpu, evals = [], [], []
            for seed in seeds:
                c0 = time.process_time()
                res = seq.solve(truss, fleet, solver="aco", seed=seed)
                cpu.append(time.process_time() - c0)
                values.append(res.assembly_time_s)
                evals.append(res.evaluations)
            values = np.array(values)
            gap = 100.0 * (values - best) / best
            hits = int(np.sum(np.abs(values - best) < 1e-6))
            print(f"| {name} | {hits}/{len(values)} | {gap.mean():.2f} % | {gap.max():.2f} % | "
                  f"{values.mean():.2f} | {np.mean(evals):.0f} | {np.mean(cpu):.3f} |",
                  flush=True)
        print()
    print(f"Load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
