"""Wall time of the paper case: ``truss-cell run`` end to end, one run after the other.

    python bench/cell_run.py [--runs N] [--quick] [--seed S] [--config config/cell.yaml]

Each run is the real main job (every node its own process over DDS on loopback, the bag,
the checks from the bag); this script reads each run's ``summary.json`` and the
coordinator's log and prints Markdown tables for docs/benchmarks.md: per run the wall time (start
to the cell stopped, report not included), makespan (s of sim time), total dV, planning
requests and their planning / round-trip wall time, and the CPU seconds of each process.
Runs are sequential (one cell at a time on a shared 2-core machine); the load average
before and after is printed with the machine, since the numbers move with it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from truss_assembly.machine import cpu_name

ROOT = Path(__file__).resolve().parents[1]
STATS = re.compile(r"plan requests: (\d+) \((\d+) failed, (\d+) rejected[^)]*\), planning "
                   r"([\d.]+) s, round trips ([\d.]+) s")


def machine() -> str:
    return (f"{cpu_name()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, "
            f"load average {os.getloadavg()[0]:.1f}")


def one_run(out: Path, seed: int, config: Path) -> dict:
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "truss_assembly.cli", "run", "--config",
                           str(config), "--out", str(out), "--seed", str(seed), "--quiet",
                           "--no-report"], capture_output=True, text=True, timeout=600)
    total = time.monotonic() - t0
    s = json.loads((out / "summary.json").read_text())
    log = (out / "logs" / "coordinator.log").read_text()
    m = STATS.search(log)
    req, failed, rejected, plan_s, rtt_s = m.groups() if m else ("-",) * 5
    return {"exit": proc.returncode, "wall": s["wall_time_s"], "command": total,
            "struts": f"{s['struts_assembled']}/{s['struts_total']}",
            "makespan": s["makespan_s"], "dv": s["total_delta_v_mps"],
            "sep": s["min_separation_m"], "requests": req, "failed": failed,
            "rejected": rejected, "plan_s": plan_s, "rtt_s": rtt_s,
            "cpu": s.get("cpu_time_s", {}),
            # commands that reached the simulator too late, re-planned (coordinator)
            "late": log.count("stopping the robots to plan the tasks left"),
            "why": "; ".join(filter(None, [s.get("error", "")] + s.get("problems", [])))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one run")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "cell.yaml")
    args = ap.parse_args()
    runs = 1 if args.quick else args.runs
    print(f"Machine: {machine()} (before the runs)\n")
    rows = []
    with tempfile.TemporaryDirectory(prefix="cell_run_") as tmp:
        for k in range(runs):
            rows.append(one_run(Path(tmp) / f"run{k}", args.seed, args.config))
    print("| run | exit | struts | wall (s) | command (s) | makespan (s sim) | total dV (m/s) "
          "| min separation (m) | plan requests (failed, rejected) | planning (s) "
          "| round trips (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for k, r in enumerate(rows, 1):
        sep = "-" if r["sep"] is None else f"{r['sep']:.3f}"
        print(f"| {k} | {r['exit']} | {r['struts']} | {r['wall']:.1f} | {r['command']:.1f} "
              f"| {r['makespan']:.0f} | {r['dv']:.2f} | {sep} | {r['requests']} "
              f"({r['failed']}, {r['rejected']}) | {r['plan_s']} | {r['rtt_s']} |")
    print("\nLate commands re-planned (the coordinator stopped the robots and planned the "
          "struts left again): " + " / ".join(str(r["late"]) for r in rows) + " (per run)")
    for k, r in enumerate(rows, 1):
        if r["exit"] != 0:
            print(f"\nRun {k} failed: {r['why'][:600]}")
    procs = sorted({p for r in rows for p in r["cpu"]})
    print("\nCPU time per process (s, user + system):\n")
    print("| run | " + " | ".join(procs) + " | total |")
    print("|---|" + "---|" * (len(procs) + 1))
    for k, r in enumerate(rows, 1):
        cells = [f"{r['cpu'].get(p, float('nan')):.1f}" for p in procs]
        print(f"| {k} | " + " | ".join(cells) + f" | {sum(r['cpu'].values()):.1f} |")
    print(f"\nLoad average after the runs: {os.getloadavg()[0]:.1f}")
    return 0 if all(r["exit"] == 0 for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
