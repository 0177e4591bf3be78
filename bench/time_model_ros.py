"""Does the prediction hold for the ROS cell? Predicted vs executed makespan, as processes.

    python bench/time_model_ros.py [--config config/cell.yaml] [--seeds 1 2 3 4 5]
                                   [--lockstep on|off|both]

For each seed, ``truss-cell run`` (every node its own process, isolated ROS domain,
localhost discovery; :func:`bench.scale.run_cell`) on a copy of the config with
``sim.lockstep`` set as asked, and from its ``summary.json``: the executed makespan (s of
sim time, from the bag), the execution model's ``predicted_makespan_s`` (the shipped
surrogate line; the same number ``truss-cell sequence --json`` prints), the error, the
struts installed, whether the bag checks passed, the late re-plans (a command that reached
the simulator too late) and the wall time. Prints a Markdown table per setting and the
median |error|. ``bench/time_model.py`` is the in-process counterpart (and fits the line).

Why lockstep matters: at ``sim.rate`` 400 every wall second spent planning is 400 s of sim
time. Without lockstep the ROS makespan also measures how fast this machine plans; with it
the simulator stops a lead time before the earliest departure still to be committed
(docs/architecture.md, Lockstep). Frame: LVLH; times s.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import re
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.machine import cpu_name  # noqa: E402


def _scale_bench():
    spec = importlib.util.spec_from_file_location("bench_scale", ROOT / "bench" / "scale.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def config_copy(config: Path, folder: Path, lockstep: bool) -> Path:
    """``config`` with ``sim.lockstep`` set, written into ``folder`` beside a copy of the
    files it names relative to itself (the truss file)."""
    raw = yaml.safe_load(config.read_text())
    raw["simulator"]["ros__parameters"]["sim"]["lockstep"] = bool(lockstep)
    for sub in ("trusses", "scenarios"):
        src = config.parent / sub
        if src.is_dir() and not (folder / sub).exists():
            (folder / sub).symlink_to(src.resolve())
    path = folder / f"{config.stem}_lockstep_{'on' if lockstep else 'off'}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "cell.yaml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--lockstep", choices=("on", "off", "both"), default="on")
    ap.add_argument("--timeout", type=float, default=900.0, help="s wall per run")
    args = ap.parse_args(argv)
    scale = _scale_bench()
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores (shared, load average "
          f"{os.getloadavg()[0]:.1f} at start), python {platform.python_version()}, numpy "
          f"{np.__version__}; config {args.config}")
    settings = {"on": [True], "off": [False], "both": [True, False]}[args.lockstep]
    with tempfile.TemporaryDirectory(prefix="time_model_ros_") as tmp:
        folder = Path(tmp)
        for lockstep in settings:
            config = config_copy(args.config.resolve(), folder, lockstep)
            print(f"\nsim.lockstep: {str(lockstep).lower()}\n")
            print("| seed | executed makespan s | predicted s | error | struts | checks | "
                  "late re-plans | wall s | load |")
            print("| ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: |")
            errors = []
            for seed in args.seeds:
                load = os.getloadavg()[0]
                out = folder / f"run_{'on' if lockstep else 'off'}_{seed}"
                s = scale.run_cell(config, out, seed, args.timeout)
                executed = s.get("makespan_s") or float("nan")
                predicted = s.get("predicted_makespan_s") or float("nan")
                error = (predicted - executed) / executed
                if np.isfinite(error):
                    errors.append(abs(error))
                message = (s.get("action_result") or {}).get("message", "")
                late = sum(int(n) for n in re.findall(r"(\d+) re-plan\(s\) after a command "
                                                      r"reached the simulator too late", message))
                print(f"| {seed} | {executed:.0f} | {predicted:.1f} | {100 * error:+.1f} % | "
                      f"{s.get('struts_assembled')}/{s.get('struts_total')} | "
                      f"{'pass' if s.get('checks_passed') else 'FAIL'} | {late} | "
                      f"{s.get('wall_time_s', float('nan')):.0f} | {load:.1f} |", flush=True)
            if errors:
                print(f"\nmedian |error| {100 * statistics.median(errors):.1f} % over "
                      f"{len(errors)} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
