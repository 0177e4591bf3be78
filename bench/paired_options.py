"""Paired timing of two planner settings on Table 7 rows, in one process.

    python bench/paired_options.py --set milestone_growth=4 [--base k=v ...] [--dt 2.0]
                                   [--rounds 20] [--seed 1] [--seeds N]

Plans one Table 7 row (the three robots of ``config/scenarios/paper_fig2.yaml``) with the
scenario's options (plus ``--base`` changes) and with the ``--set`` changes, alternating
A/B, B/A, ... row by row in the same process, and prints the median CPU time of each, the
median and quartiles of the paired ratios B/A, and whether the two settings gave the same
plans (ΔV of every robot bit for bit). With ``--seeds N`` it plans seeds 1..N once per
setting instead (A/B order alternating by seed) and also prints the mean J difference with
its standard error -- the check that a faster setting does not buy its speed with worse
plans.

Why paired and in one process: on a shared machine the core's speed changes for minutes
at a time (docs/performance-history.md, Table 7 rounds nine to twelve), so two settings
timed minutes apart are not comparable, and instruction counts (callgrind) miss memory
traffic. Times are CPU seconds of this process with one BLAS thread; frame LVLH, SI units.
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

from truss_assembly.commands.plan import load_scenario, plan_scenario  # noqa: E402
from truss_assembly.machine import keep_freed_memory  # noqa: E402

SCENARIO = ROOT / "config" / "scenarios" / "paper_fig2.yaml"


def parse_changes(items) -> dict:
    """``["name=value", ...]`` -> {name: value} with ints, floats and booleans parsed."""
    out = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise SystemExit(f"expected name=value, got {item!r}")
        low = text.strip().lower()
        if low in ("true", "false"):
            out[name] = low == "true"
            continue
        try:
            out[name] = int(text)
        except ValueError:
            try:
                out[name] = float(text)
            except ValueError:
                raise SystemExit(f"{name}: not a number or boolean: {text!r}") from None
    return out


def row(sc, options, seed: int):
    c0 = time.process_time()
    res = plan_scenario(sc, seed=seed, options=options)
    return time.process_time() - c0, res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", nargs="+", required=True, metavar="NAME=VALUE",
                    help="PlannerOptions changes of setting B")
    ap.add_argument("--base", nargs="*", default=[], metavar="NAME=VALUE",
                    help="changes applied to both settings (after the scenario's)")
    ap.add_argument("--dt", type=float, default=2.0, help="simulation step dt (s)")
    ap.add_argument("--rounds", type=int, default=20, help="row pairs (one seed)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--seeds", type=int, default=0,
                    help="plan seeds 1..N once per setting instead of one seed repeatedly")
    args = ap.parse_args(argv)
    keep_freed_memory()
    sc = load_scenario(SCENARIO)
    base = sc.options.replace(dt_s=args.dt, time_budget_s=600.0, **parse_changes(args.base))
    try:
        opt = {"A": base, "B": base.replace(**parse_changes(args.set))}
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"--set: {exc}") from None
    row(sc, opt["A"], args.seed)                 # warm-up: imports, caches, allocator
    row(sc, opt["B"], args.seed)
    times = {"A": [], "B": []}
    if args.seeds:
        J = {"A": [], "B": []}
        for s in range(1, args.seeds + 1):
            for k in ("AB" if s % 2 else "BA"):
                t, res = row(sc, opt[k], s)
                times[k].append(t)
                J[k].append([r.cost_j for r in res])
    else:
        dv = {}
        for i in range(max(1, args.rounds)):
            for k in ("AB" if i % 2 == 0 else "BA"):
                t, res = row(sc, opt[k], args.seed)
                times[k].append(t)
                dv[k] = [r.delta_v for r in res]
    a, b = np.array(times["A"]), np.array(times["B"])
    r = b / a
    print(f"dt = {args.dt} s, B = A + {' '.join(args.set)}"
          + (f", seeds 1..{args.seeds}" if args.seeds else f", seed {args.seed}, "
             f"{len(a)} pairs"))
    print(f"CPU per row (s): A median {np.median(a):.4f} (min {a.min():.4f}), "
          f"B median {np.median(b):.4f} (min {b.min():.4f})")
    print(f"paired B/A: median {np.median(r):.3f}, quartiles {np.quantile(r, 0.25):.3f} - "
          f"{np.quantile(r, 0.75):.3f}" + (f"; sums {b.sum() / a.sum():.3f}" if args.seeds
                                            else ""))
    if args.seeds:
        d = (np.array(J["B"]) - np.array(J["A"])).ravel()
        print(f"mean J: A {np.mean(J['A']):.4f}, B {np.mean(J['B']):.4f}, paired B - A "
              f"{d.mean():+.4f} +- {d.std(ddof=1) / np.sqrt(len(d)):.4f} (1 SE, "
              f"{len(d)} robot plans)")
    else:
        print("same plans (dV of every robot bit for bit): "
              + ("yes" if dv["A"] == dv["B"] else "no"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
