"""Does the live view slow the cell? The paper case's wall time with ``--view --save`` vs
without, runs alternating.

    python bench/viewer.py [--runs N] [--seed S] [--config config/cell.yaml]

Each run is the real main job (``truss-cell run``, every node its own process over DDS on
loopback); with the view, one more process (``viewer``) converts the cell's messages into
Rerun entities and writes them to an ``.rrd`` file. The runs alternate (without, with,
without, ...) so that a drift of the shared machine's load falls on both alike. Prints a
Markdown table per run -- wall time (``summary.json``: start to the cell stopped), exit,
struts, the viewer's CPU seconds and what it received / dropped -- then the medians and the
ratio with / without. Issue 27 asks for the view's wall time within 10 % of the run without
it. The machine and its load average before and after are printed: on a busy 2-core host the
numbers move with the other jobs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from truss_assembly.machine import cpu_name

ROOT = Path(__file__).resolve().parents[1]
VIEWER_LINE = re.compile(r"viewer: received (\d+), converted (\d+), dropped (\d+) messages")


def machine() -> str:
    return (f"{cpu_name()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, "
            f"load average {os.getloadavg()[0]:.1f}")


def one_run(out: Path, seed: int, config: Path, view: bool) -> dict:
    argv = [sys.executable, "-m", "truss_assembly.cli", "run", "--config", str(config),
            "--out", str(out), "--seed", str(seed), "--quiet", "--no-report"]
    if view:
        argv += ["--view", "--save", str(out.parent / f"{out.name}.rrd")]
    t0 = time.monotonic()
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=900)
    command_s = time.monotonic() - t0
    s = json.loads((out / "summary.json").read_text())
    row = {"view": view, "exit": proc.returncode, "wall": s["wall_time_s"],
           "command": command_s, "struts": f"{s['struts_assembled']}/{s['struts_total']}",
           "viewer_cpu": s.get("cpu_time_s", {}).get("viewer"), "received": "-",
           "dropped": "-", "rrd_mb": "-"}
    if view:
        m = VIEWER_LINE.search((out / "logs" / "viewer.log").read_text())
        if m:
            row["received"], row["dropped"] = m.group(1), m.group(3)
        rrd = out.parent / f"{out.name}.rrd"
        if rrd.exists():
            row["rrd_mb"] = f"{rrd.stat().st_size / 1e6:.1f}"
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="runs of each kind (default 3)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "cell.yaml")
    args = ap.parse_args()
    print(f"Machine: {machine()} (before the runs)\n")
    rows = []
    with tempfile.TemporaryDirectory(prefix="viewer_bench_") as tmp:
        for k in range(args.runs):
            for view in (False, True):
                rows.append(one_run(Path(tmp) / f"run{k}{'v' if view else ''}", args.seed,
                                    args.config, view))
    print("| run | view | exit | struts | wall (s) | command (s) | viewer CPU (s) "
          "| received | dropped | .rrd (MB) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for k, r in enumerate(rows, 1):
        cpu = "-" if r["viewer_cpu"] is None else f"{r['viewer_cpu']:.1f}"
        print(f"| {k} | {'yes' if r['view'] else 'no'} | {r['exit']} | {r['struts']} "
              f"| {r['wall']:.1f} | {r['command']:.1f} | {cpu} | {r['received']} "
              f"| {r['dropped']} | {r['rrd_mb']} |")
    without = [r["wall"] for r in rows if not r["view"]]
    with_view = [r["wall"] for r in rows if r["view"]]
    a, b = statistics.median(without), statistics.median(with_view)
    print(f"\nmedian wall: {a:.1f} s without, {b:.1f} s with --view --save: "
          f"{100 * (b / a - 1):+.1f} % (issue 27: within 10 %)")
    print(f"mean wall: {statistics.mean(without):.1f} s without, "
          f"{statistics.mean(with_view):.1f} s with")
    print(f"\nMachine: {machine()} (after the runs)")
    return 0 if all(r["exit"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
