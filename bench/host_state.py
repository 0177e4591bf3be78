"""How often the Table 7 rows at dt = 1 and 2 s clear the paper's time by 100x on this
machine, and what the host's slow state is made of.

    python bench/host_state.py [--minutes M] [--seed S]

For M minutes (default 20) it plans the dt = 1 s and dt = 2 s rows of ``bench/planner.py``'s
Table 7 (3 robots of ``config/scenarios/paper_fig2.yaml``, same seed, same plans) in
turns, in one process, each pair after four probes of the core's speed: an interpreter
loop, a numpy sum of an L2-resident array, small numpy calls and a sum streaming 64 MB
from memory. It prints, per row, the share of rows and of medians of 7 consecutive rows
(what a bench run takes) that are >= 100x faster than the paper, their range, two-minute
medians, and the correlation of the row times with each probe (logs, over 10-pair
medians): a probe that tracks the rows closely names what slows them. Wall times in s;
one BLAS thread.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from planner import PAPER_T7, SCENARIO  # noqa: E402

from truss_assembly.commands.plan import load_scenario, plan_scenario  # noqa: E402
from truss_assembly.machine import cpu_name, keep_freed_memory  # noqa: E402

DTS = (1.0, 2.0)
_L2 = np.random.default_rng(0).random(40_000)           # 320 KB
_MEM = np.random.default_rng(1).random(8_000_000)       # 64 MB
_SMALL = _L2[:8]


def _share(ok: np.ndarray) -> str:
    """'99.9 % (3,291 of 3,294)': the share and the counts (a rounded 100.0 % can hide a
    miss)."""
    return f"{100 * np.mean(ok):.1f} % ({int(ok.sum()):,} of {len(ok):,})"


def probes() -> dict:
    """Wall times (s) of the four reference workloads."""
    out = {}
    t = time.perf_counter()
    s = 0
    for i in range(100_000):
        s += i
    out["interpreter loop"] = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(50):
        _L2.sum()
    out["L2 numpy sum"] = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(2000):
        np.add(_SMALL, 1.0)
    out["small numpy calls"] = time.perf_counter() - t
    t = time.perf_counter()
    _MEM.sum()
    _MEM.sum()
    out["memory stream"] = time.perf_counter() - t
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    keep_freed_memory()
    sc = load_scenario(SCENARIO)
    opts = {dt: sc.options.replace(dt_s=dt, time_budget_s=600.0) for dt in DTS}
    for o in opts.values():                             # warm-up: imports, caches
        plan_scenario(sc, seed=args.seed, options=o)
    t0 = time.time()
    stamps, rows, probe = [], {dt: [] for dt in DTS}, []
    while time.time() - t0 < 60.0 * args.minutes:
        probe.append(probes())
        stamps.append(time.time() - t0)
        for dt, o in opts.items():
            t = time.perf_counter()
            plan_scenario(sc, seed=args.seed, options=o)
            rows[dt].append(time.perf_counter() - t)
    stamps = np.array(stamps)
    print(f"Machine: {cpu_name()}, {os.cpu_count()} cores; {len(stamps)} pairs of rows in "
          f"{stamps[-1] / 60:.1f} min\n")
    print("| dt (s) | paper time (s) | row median (s) | ratio (median) | rows >= 100x | "
          "medians of 7 >= 100x | lowest / highest median of 7 | 2-minute medians | "
          "slowest row |")
    print("|---|---|---|---|---|---|---|---|---|")
    for dt in DTS:
        v = np.array(rows[dt])
        paper = PAPER_T7[dt][2]
        n7 = len(v) // 7 * 7
        m7 = np.median(v[:n7].reshape(-1, 7), axis=1) if n7 else np.median(v, keepdims=True)
        mins = [paper / np.median(v[(stamps >= s) & (stamps < s + 120)])
                for s in range(0, int(stamps[-1]) + 1, 120)
                if np.any((stamps >= s) & (stamps < s + 120))]
        print(f"| {dt} | {paper} | {np.median(v):.3f} | {paper / np.median(v):.0f}x | "
              f"{_share(paper / v >= 100)} | {_share(paper / m7 >= 100)} | "
              f"{paper / m7.max():.0f}x / {paper / m7.min():.0f}x | "
              f"{min(mins):.0f}-{max(mins):.0f}x | {paper / v.max():.0f}x |")
    # what the rows follow: correlation of log times over 10-pair medians
    n10 = len(stamps) // 10 * 10
    if n10 >= 30:
        def blocks(x):
            return np.log(np.median(np.asarray(x)[:n10].reshape(-1, 10), axis=1))
        row = blocks(np.array(rows[2.0]) + np.array(rows[1.0]))
        print("\n| probe | median (ms) | max / min | correlation with the rows' time |")
        print("|---|---|---|---|")
        for name in probe[0]:
            p = np.array([q[name] for q in probe])
            print(f"| {name} | {1e3 * np.median(p):.2f} | {p.max() / p.min():.2f} | "
                  f"{np.corrcoef(blocks(p), row)[0, 1]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
