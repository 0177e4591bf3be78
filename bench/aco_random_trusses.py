"""Does the ACO reach the optimum on trusses it was not tuned on? (issue 25)

The set: ``random_octet_set()`` of ``test/aco_random_support.py`` -- 20 random rigid octet
trusses of 5-10 SVEs (``random_octet_truss(np.random.default_rng(k), 5 + k % 6)``,
k = 0..19, 2 m struts, install sites 1.5 m off the struts as in the paper case), with the
robots and time model of ``config/cell.yaml``. Per truss: the exact solver's optimum and
its CPU time, then the ACO (the cell's settings) on seeds 0-9: how many reach the optimum
and the CPU time per run. Then the paper case (``config/trusses/paper_case.yaml``, 20
seeds): seeds at the optimum and CPU time per run, of this tree and -- with
``--baseline TREE`` (e.g. ``/work/main``) -- of another checkout, run in a subprocess
with that tree first on the path (same seeds, same process settings).

``--write-optima`` also writes the exact optima to ``test/data/aco_random_optima.json``
(what ``test/test_aco_random_trusses.py`` checks the ACO against; the exact solver takes
minutes on the 10-SVE trusses, too long for a test). ``--quick``: the trusses of <= 8 SVEs
and 5 paper seeds. ``--paper-only``: the paper case alone (no random trusses), its number
of seeds ``--paper-seeds`` (default 20, 5 with ``--quick``), for the time per run against
``--baseline``; ``--rounds R`` runs each tree's seeds R times, the trees in alternating
order (A B, B A, ...: on a shared machine the load drifts within minutes), pooled.
Times: CPU seconds of this process (``time.process_time``, one BLAS thread). Run:
``python bench/aco_random_trusses.py [--quick] [--baseline /work/main] [--write-optima]
[--paper-only] [--paper-seeds N] [--rounds R]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")          # one core, as the sequencing goals are stated

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

from aco_random_support import (  # noqa: E402
    OPTIMA_PATH,
    cell_setting,
    paper_case,
    random_octet_set,
)

from truss_assembly.core.sequencing import Sequencer  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402

#: the paper-case timing loop, run in this process or in another tree's (``--baseline``)
PAPER_LOOP = """
import json, sys, time
from pathlib import Path
from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options
from truss_assembly.core.config import load_cell_config
from truss_assembly.core.sequencing import Sequencer
from truss_assembly.core.truss import load_truss
root = Path(sys.argv[1])
cfg = load_cell_config(root / "config" / "cell.yaml")
opts, fleet = sequencer_options(cfg), fleet_of_cell(cfg)
truss = load_truss(root / "config" / "trusses" / "paper_case.yaml")
out = []
for seed in range(int(sys.argv[2])):
    c0 = time.process_time()
    r = Sequencer(opts).solve(truss, fleet, solver="aco", seed=seed)
    out.append((r.assembly_time_s, time.process_time() - c0, "".join(r.sve_order)))
print(json.dumps(out))
"""


def paper_runs(tree: Path, seeds: int) -> list:
    """(assembly time s, CPU s, SVE order) of the ACO on the paper case, seeds 0..seeds-1,
    with ``tree``'s code and config (a subprocess: that tree first on the path)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([sys.executable, "-c", PAPER_LOOP, str(tree), str(seeds)],
                          env=env, capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(done.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--baseline", type=Path, help="another checkout to time the paper case with")
    ap.add_argument("--write-optima", action="store_true")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--paper-only", action="store_true", help="the paper case only")
    ap.add_argument("--paper-seeds", type=int, help="paper seeds (default 20, --quick 5)")
    ap.add_argument("--rounds", type=int, default=1,
                    help="paper-case runs per tree, alternating the trees' order (pooled)")
    a = ap.parse_args()
    if a.write_optima and a.paper_only:
        raise SystemExit("--write-optima needs the full set (no --paper-only)")
    opts, fleet = cell_setting()
    seq = Sequencer(opts)
    load = os.getloadavg()[0]
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores (shared, load average {load:.1f} "
          f"at start), python {platform.python_version()}, numpy {np.__version__}, "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n")
    if not a.paper_only:
        print("| truss | SVEs (pyramids + tetrahedra) | struts | greedy (s) "
              "| exact optimum (s) | optimal orders | exact CPU (s) | ACO at the optimum "
              "| ACO worst (s) | ACO CPU per run (s) |")
        print("|---|---|---|---|---|---|---|---|---|---|")
    optima = []
    for k, truss in random_octet_set():
        if a.paper_only or (a.quick and truss.n_sves > 8):
            continue
        c0 = time.process_time()
        ex = seq.solve(truss, fleet, solver="exact")
        t_exact = time.process_time() - c0
        greedy = seq.solve(truss, fleet, solver="greedy").assembly_time_s
        values, cpu = [], []
        for seed in range(a.seeds):
            c0 = time.process_time()
            values.append(seq.solve(truss, fleet, solver="aco", seed=seed).assembly_time_s)
            cpu.append(time.process_time() - c0)
        values = np.array(values)
        hits = int(np.sum(np.abs(values - ex.assembly_time_s) <= 1e-6))
        pyramids = sum(t == "pyramid" for t in truss.sve_types)
        print(f"| {k} | {truss.n_sves} ({pyramids} + {truss.n_sves - pyramids}) "
              f"| {truss.n_struts} | {greedy:.2f} | {ex.assembly_time_s:.2f} "
              f"| {len(ex.optimal_orders)} | {t_exact:.1f} | {hits}/{a.seeds} "
              f"| {values.max():.2f} | {np.mean(cpu):.3f} |", flush=True)
        optima.append(dict(truss=k, n_sves=truss.n_sves, n_struts=truss.n_struts,
                           greedy_s=greedy, exact_s=ex.assembly_time_s,
                           optimal_orders=len(ex.optimal_orders), exact_cpu_s=round(t_exact, 1)))

    paper = paper_case()
    ex = seq.solve(paper, fleet, solver="exact")
    greedy = seq.solve(paper, fleet, solver="greedy").assembly_time_s
    optima.append(dict(truss="paper_case", n_sves=paper.n_sves, n_struts=paper.n_struts,
                       greedy_s=greedy, exact_s=ex.assembly_time_s,
                       optimal_orders=len(ex.optimal_orders)))
    seeds = a.paper_seeds or (5 if a.quick else 20)
    print(f"\nPaper case, exact optimum {ex.assembly_time_s:.2f} s, {seeds} seeds:\n")
    print("| code | seeds at the optimum | distinct SVE orders | CPU per run (s), mean "
          "| median | max |")
    print("|---|---|---|---|---|---|")
    trees = [("this tree", ROOT)] + ([("baseline " + str(a.baseline), a.baseline)]
                                     if a.baseline else [])
    pooled = {name: [] for name, _ in trees}
    for rnd in range(a.rounds):          # A B, B A, A B, ...: the load's drift shared
        for name, tree in (trees if rnd % 2 == 0 else trees[::-1]):
            pooled[name] += paper_runs(tree, seeds)
    for name, _ in trees:
        runs = pooled[name]
        values = np.array([r[0] for r in runs])
        cpu = np.array([r[1] for r in runs])
        hits = int(np.sum(np.abs(values - ex.assembly_time_s) <= 1e-6))
        print(f"| {name} | {hits}/{len(runs)} | {len({r[2] for r in runs})} | {cpu.mean():.3f} "
              f"| {np.median(cpu):.3f} | {cpu.max():.3f} |", flush=True)
    if a.baseline:
        this, base = (np.array([r[1] for r in pooled[name]]) for name, _ in trees)
        print(f"\nthis tree / baseline, CPU per run: mean {this.mean() / base.mean():.2f}x, "
              f"median {np.median(this) / np.median(base):.2f}x")
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")
    if a.write_optima:
        if a.quick:
            raise SystemExit("--write-optima needs the full set (no --quick)")
        OPTIMA_PATH.write_text(json.dumps(dict(
            note="exact optima of test/aco_random_support.random_octet_set() and the paper "
                 "case with config/cell.yaml's robots and time model; written by "
                 "bench/aco_random_trusses.py --write-optima",
            trusses=optima), indent=1) + "\n")
        print(f"wrote {OPTIMA_PATH.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
