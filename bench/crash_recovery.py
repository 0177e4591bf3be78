"""Crash recovery of the cell: the paper case run by ``truss-cell run`` with one process
SIGKILLed mid-mission per run (a planner while it answers a request, the simulator, the
coordinator); every outcome read back from the run's bag (``core/runlog`` checks) and its
``summary.json`` (recovery times, s of wall time).

    python bench/crash_recovery.py [--quick] [--seed N] [--out DIR]

Prints a Markdown table (node killed, kill time, recovery time, struts installed, doubles,
lost, checks) for docs/benchmarks.md (method: docs/reliability.md). ``--quick``: the three runs
once (the default repeats each with 3 seeds). Times are wall clock on a shared 2-core
machine: noisy.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("planner_1", "simulator", "coordinator", "planner_2:lost")


def crash_config(dest: Path, rate: float = 200.0, answer_delay_s: float = 0.2) -> Path:
    """A copy of ``config/`` for crash runs: sim rate ``rate`` (sim s per wall s), plan
    timeout 3 s, a robot lost after 6 s without its planner, lead time 400 s and dispatch
    margin 150 s (sim), every planner delaying its answers by ``answer_delay_s`` (wall) so
    that a kill 0.1 s after a request arrives hits a planner that is answering it."""
    shutil.copytree(ROOT / "config", dest / "config")
    path = dest / "config" / "cell.yaml"
    raw = yaml.safe_load(path.read_text())
    raw["simulator"]["ros__parameters"]["sim"]["rate"] = float(rate)
    co = raw["coordinator"]["ros__parameters"]["coordination"]
    co["plan_timeout_s"] = 3.0
    co["robot_lost_after_s"] = 6.0      # s wall: a planner down this long = robot lost
    co["lead_time_s"] = 400.0           # s sim: 2 s wall at rate 200 (the shared machine
    co["dispatch_margin_s"] = 150.0     # is loaded; commands must beat their departures)
    raw["/**/planner"]["ros__parameters"].setdefault("debug", {})["answer_delay_s"] = \
        float(answer_delay_s)
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def kill_spec(node: str, rng: np.random.Generator) -> str:
    """A seeded kill moment (s of wall time after the goal) for ``node``: planners while
    answering (``:busy``; ``planner_<i>:lost``: and never restarted), the others
    mid-mission."""
    if node.endswith(":lost"):
        return f"{node.split(':')[0]}@{rng.uniform(0.5, 3.0):.2f}:busy+lost"
    if node.startswith("planner"):
        return f"{node}@{rng.uniform(0.5, 3.0):.2f}:busy"
    return f"{node}@{rng.uniform(2.0, 6.0):.2f}"


def crash_run(config: Path, out: Path, node: str, seed: int, timeout_s: float = 240.0):
    """One run with ``node`` killed; returns (process, summary dict or None, kill spec)."""
    spec = kill_spec(node, np.random.default_rng(seed))
    proc = subprocess.run(
        [sys.executable, "-m", "truss_assembly.cli", "run", "--config", str(config),
         "--out", str(out), "--seed", "1", "--timeout", str(timeout_s), "--no-report",
         "--kill", spec], capture_output=True, text=True, timeout=timeout_s + 60)
    path = out / "summary.json"
    summary = json.loads(path.read_text()) if path.exists() else None
    return proc, summary, spec


def outcome(out: Path) -> dict:
    """From the bag: struts installed, doubles, lost (the runlog record)."""
    from truss_assembly.core.runlog import read_run

    log = read_run(out / "bag")
    done = [i.strut_id for i in log.installs if np.isfinite(i.end_s)]
    lost = sorted(set(log.strut_nodes) - set(done) - set(log.pre_assembled))
    doubles = sorted({s for s in done if done.count(s) > 1})
    return {"installed": len(set(done)), "total": len(log.strut_nodes),
            "doubles": doubles, "lost": lost}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one run per killed node")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    base = args.out or Path(tempfile.mkdtemp(prefix="crash_recovery_"))
    base.mkdir(parents=True, exist_ok=True)
    config = crash_config(base)
    seeds = [args.seed] if args.quick else [args.seed + k for k in range(3)]
    rows = []
    for node in SCENARIOS:
        for seed in seeds:
            out = base / f"{node.replace(':', '-')}-{seed}"
            proc, summary, spec = crash_run(config, out, node, seed)
            o = outcome(out) if (out / "bag" / "metadata.yaml").exists() else None
            rec = (summary or {}).get("recoveries", [])
            rows.append((node, spec, proc.returncode, rec, o, summary))
            print(f"{node} seed {seed}: exit {proc.returncode}", file=sys.stderr, flush=True)
    print("| node killed | kill (s after goal) | exit | recovery time (s wall) | struts "
          "installed | doubles | lost | bag checks | wall time (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for node, spec, rc, rec, o, summary in rows:
        rt = ", ".join(f"{r['recovery_s']:.2f}" for r in rec) or "-"
        if node.endswith(":lost") and summary:
            reps = [q for q in summary.get("sequences", [])][1:]
            rt = (f"not restarted; {len(reps)} replan(s)"
                  + (f": {reps[0]['assembled']} struts kept, {reps[0]['tasks']} "
                     "replanned for the others" if reps else ""))
        inst = f"{o['installed']}/{o['total']}" if o else "-"
        print(f"| {node} | {spec.split('@')[1]} | {rc} | {rt} | {inst} | "
              f"{len(o['doubles']) if o else '-'} | {len(o['lost']) if o else '-'} | "
              f"{'pass' if summary and summary.get('checks_passed') else 'FAIL'} | "
              f"{summary['wall_time_s']:.1f} |" if summary else "- |")
    print(f"\n(runs in {base}; machine: shared 2-core VM)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
