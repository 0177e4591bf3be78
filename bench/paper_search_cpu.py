"""CPU time of the tree searches of Table 7 rows at the paper's search settings -- the
unit of the paper-settings speed-up measurements (docs/benchmarks.md).

    python bench/paper_search_cpu.py [DT ...] [--n N] [--seed S] [--profile OUT]
    python bench/paper_search_cpu.py --ab BASE_TREE [DT ...] [--n N]

Plans the Table 7 row (three robots of ``config/scenarios/paper_fig2.yaml``, the search
settings of ``bench/planner.py --settings paper``) at each dt (default 1 and 2 s) ``N``
times after a warm-up plan, the rows taking turns, and prints per dt the median and
least CPU time (s, this process, one BLAS thread; ``time.process_time``) and wall time of
the three ``TreeSearch.build_tree`` calls, the feasible counts and the load average.
``--profile OUT``: cProfile (on CPU time) of the runs into OUT. ``--ab BASE_TREE``: runs
this tree and BASE_TREE (another checkout) in alternating processes, ``N`` rounds of 3
runs per dt each, and prints the medians of both and their ratio (on a shared machine
only interleaved runs compare). Times in s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def run(dts, n: int, seed: int, profile: str | None) -> dict:
    sys.path.insert(0, str(ROOT))
    from truss_assembly.commands.plan import load_scenario, plan_scenario
    from truss_assembly.core.planning import Planner, PlannerOptions, paper_search
    from truss_assembly.core.planning import search as plan_search
    from truss_assembly.machine import keep_freed_memory

    keep_freed_memory()
    sc = load_scenario(ROOT / "config" / "scenarios" / "paper_fig2.yaml")
    Planner(PlannerOptions()).plan([0, -10, 0, 0, 0, 0], [0, 10, 0, 0, 0, 0], 0.0)
    options = paper_search(sc.options).replace(time_budget_s=600.0)
    # (a short paper-settings search: loads the compiled pick, pick_kernel, if numba is
    # installed -- its import and on-disk cache are a once-per-process cost)
    Planner(options.replace(max_first_milestones=8)).plan([0, -10, 0, 0, 0, 0],
                                                          [0, 10, 0, 0, 0, 0], 0.0)
    spent = []
    real = plan_search.TreeSearch.build_tree

    def build_tree(self):
        c0, w0 = time.process_time(), time.perf_counter()
        try:
            return real(self)
        finally:
            spent.append((time.process_time() - c0, time.perf_counter() - w0))

    plan_search.TreeSearch.build_tree = build_tree
    prof = None
    if profile:
        import cProfile
        prof = cProfile.Profile(time.process_time)
    out = {dt: {"cpu": [], "wall": [], "feasible": None} for dt in dts}
    load0 = os.getloadavg()[0]
    for _ in range(n):
        for dt in dts:
            spent.clear()
            if prof:
                prof.enable()
            res = plan_scenario(sc, seed=seed, options=options.replace(dt_s=dt))
            if prof:
                prof.disable()
            out[dt]["cpu"].append(sum(c for c, _ in spent))
            out[dt]["wall"].append(sum(w for _, w in spent))
            out[dt]["feasible"] = [int(r.feasible_count) for r in res]
    if prof:
        prof.dump_stats(profile)
    import truss_assembly
    return {"rows": {str(dt): v for dt, v in out.items()},
            "load": [load0, os.getloadavg()[0]], "package": truss_assembly.__file__}


def summary(rows: dict) -> str:
    lines = []
    for dt, v in rows.items():
        cpu, wall = np.array(v["cpu"]), np.array(v["wall"])
        lines.append(f"dt {dt} s: search CPU median {np.median(cpu):.4f} s, least "
                     f"{cpu.min():.4f} s; wall median {np.median(wall):.4f} s, least "
                     f"{wall.min():.4f} s; feasible {v['feasible']} ({len(cpu)} runs)")
    return "\n".join(lines)


def ab(base: str, dts, rounds: int, seed: int, per_process: int = 3) -> None:
    trees = {"this": str(ROOT), "base": str(Path(base).resolve())}
    got = {name: {str(dt): [] for dt in dts} for name in trees}
    feasible = {}
    load0 = os.getloadavg()[0]
    for _ in range(rounds):
        for name, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=tree)
            cmd = [sys.executable, str(Path(tree) / "bench" / "paper_search_cpu.py"),
                   *map(str, dts), "--n", str(per_process), "--seed", str(seed), "--json"]
            if not (Path(tree) / "bench" / "paper_search_cpu.py").exists():
                cmd[1] = str(Path(__file__).resolve())
            env["PAPER_SEARCH_ROOT"] = tree
            r = json.loads(subprocess.run(cmd, env=env, capture_output=True, text=True,
                                          check=True).stdout)
            assert r["package"].startswith(tree), (r["package"], tree)
            for dt, v in r["rows"].items():
                got[name][dt] += v["cpu"]
                feasible.setdefault(dt, {})[name] = v["feasible"]
    print(f"load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end; "
          f"{rounds} alternating processes each, {per_process} runs per dt in each")
    for dt in map(str, dts):
        a, b = np.median(got["this"][dt]), np.median(got["base"][dt])
        print(f"dt {dt} s: search CPU median this {a:.4f} s, base {b:.4f} s, this/base "
              f"{a / b:.3f}; feasible this {feasible[dt]['this']} base "
              f"{feasible[dt]['base']}")


def main(argv=None) -> int:
    global ROOT
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dts", type=float, nargs="*", default=[1.0, 2.0])
    ap.add_argument("--n", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--profile", default=None)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--ab", default=None, metavar="BASE_TREE")
    args = ap.parse_args(argv)
    if os.environ.get("PAPER_SEARCH_ROOT"):
        ROOT = Path(os.environ["PAPER_SEARCH_ROOT"])
    if args.ab:
        ab(args.ab, args.dts, args.n, args.seed)
        return 0
    r = run(args.dts, args.n, args.seed, args.profile)
    if args.json:
        print(json.dumps(r))
    else:
        print(summary(r["rows"]))
        print(f"load average {r['load'][0]:.1f} at the start, {r['load'][1]:.1f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
