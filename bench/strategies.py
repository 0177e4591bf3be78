"""Serial against concurrent assembly, in-process: struts, robots, makespan, prediction.

    python bench/strategies.py [--config config/cell_scale.yaml]
                               [--concurrent config/cell_scale_concurrent.yaml]
                               [--seeds 1] [--only serial|concurrent]

For each config and seed: the cell's mission in-process as :func:`truss_assembly.core.
cell_run.run_cell` runs it (the sequencer node's options -- their strategy is the
config's ``coordination.strategy`` --, its sequence with ties by the execution model, the
core planner, the coordinator's rules on the committed schedule, no ROS, no clock), then:

* struts installed of the truss's, and the robots that installed struts;
* the executed makespan (s of sim time, t0 to the last installation's end), the
  sequencer's own time model (``assembly_time_s``) and the execution model's predicted
  makespan (:class:`~truss_assembly.core.sequencing.execution.ExecutionModel` of the cell,
  the shipped line) with its error;
* the checks, independent of the scheduler: every strut of the truss installed once, in
  the sequence's order of starts; two installations in progress together only under the
  concurrent strategy and only when :func:`~truss_assembly.core.tasks.installs_conflict`
  says they may (sites ``concurrent_separation_m`` apart, no shared node); and the
  :class:`~truss_assembly.core.verify.Verifier` of every committed transfer (nonlinear
  truth: keep-outs, struts, separation, plumes), as ``run_cell`` does.

Prints one Markdown row per run, the concurrent / serial makespan ratio of each seed, and
the median |error| of the prediction per strategy. Frame: LVLH, m; times s. The planners
have a wall-time budget, so flights, and makespans, vary a little with the machine's load.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.cell_run import (  # noqa: E402
    cell_sequence,
    committed_plans,
    mission_tasks,
    prepare_cell,
    verifier_options_for,
    verify_schedule,
)
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.coordination import planner_plan_function  # noqa: E402
from truss_assembly.core.inprocess import CellExecutor  # noqa: E402
from truss_assembly.core.planning import Planner  # noqa: E402
from truss_assembly.core.sequencing.execution import ExecutionModel  # noqa: E402
from truss_assembly.core.tasks import installs_conflict  # noqa: E402
from truss_assembly.machine import cpu_name  # noqa: E402


def install_problems(records, truss, strategy: str, separation_m: float) -> list[str]:
    """The installation checks of executed ``records`` (module docstring)."""
    problems = []
    struts = [rec.task.strut_id for rec in records]
    if sorted(struts) != sorted(int(s) for s in truss.strut_ids):
        problems.append(f"{len(set(struts))} distinct of {truss.n_struts} struts installed, "
                        f"{len(struts)} installations")
    starts = [rec.install_start_s for rec in records]
    if any(b < a - 1e-9 for a, b in zip(starts, starts[1:])):
        problems.append("installations do not start in sequence order")
    for i, a in enumerate(records):
        for b in records[i + 1:]:
            if b.install_start_s >= a.install_end_s - 1e-6 or \
                    a.install_start_s >= b.install_end_s - 1e-6:
                continue
            ends = [np.array([r.task.strut.a, r.task.strut.b]) for r in (a, b)]
            if strategy != "concurrent" or installs_conflict(
                    np.asarray(a.task.site), np.asarray(b.task.site), ends[0], ends[1],
                    separation_m):
                problems.append(f"installations of struts {a.task.strut_id} and "
                                f"{b.task.strut_id} overlap")
    return problems


def run(path: Path, seed: int) -> dict:
    """One in-process mission of the config at ``path`` with ``seed`` (module docstring)."""
    cfg = load_cell_config(path)
    setup = prepare_cell(cfg, seed)
    model = ExecutionModel.of_cell(setup.planner_options, setup.coordination_options)
    wall = time.perf_counter()
    seq = cell_sequence(setup, model)
    sequence_wall = time.perf_counter() - wall
    tasks = mission_tasks(setup.truss, seq, setup.origin_m)
    predicted = model.predict(tasks, setup.depots)
    wall = time.perf_counter()
    ex = CellExecutor(setup.coordination_options, setup.depots,
                      planner_plan_function(Planner(setup.planner_options, setup.orbit)),
                      t0_s=setup.t0_s, static_keep_outs=setup.static_keep_outs)
    mission = ex.run(tasks)
    run_wall = time.perf_counter() - wall
    copts = setup.coordination_options
    records = ex.scheduler.records
    problems = install_problems([r for r in records if r.task.strut is not None],
                                setup.truss, copts.strategy, copts.concurrent_separation_m)
    verification = verify_schedule(
        ex.scheduler, committed_plans(ex.scheduler), setup.orbit, setup.static_keep_outs,
        setup.depots, setup.t0_s,
        verifier_options_for(setup.planner_options, copts.min_separation_m, 0.5))
    problems += [str(v) for v in verification.violations][:5]
    executed = mission.makespan_s if mission.records else math.nan
    return dict(config=path.name, strategy=copts.strategy, seed=seed,
                struts=mission.struts_assembled, total=setup.truss.n_struts,
                robots_tasked=len({t.robot_id for t in seq.tasks}),
                robots_installed=len({r.task.robot_id for r in records}),
                model_s=seq.assembly_time_s, predicted_s=predicted.makespan_s,
                executed_s=executed, error=predicted.makespan_s / executed - 1.0,
                problems=problems, message=mission.message, sequence_wall_s=sequence_wall,
                run_wall_s=run_wall)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "cell_scale.yaml",
                    help="the serial cell")
    ap.add_argument("--concurrent", type=Path,
                    default=ROOT / "config" / "cell_scale_concurrent.yaml",
                    help="the concurrent cell")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--only", choices=("serial", "concurrent"))
    args = ap.parse_args(argv)
    print(f"Machine: {cpu_name()}, {os.cpu_count()} logical CPUs, Python "
          f"{platform.python_version()}, load average {os.getloadavg()[0]:.1f} at the start")
    print("| config | strategy | seed | struts | robots installing | model (s) | predicted (s) "
          "| executed (s) | error | checks | wall: sequence + run (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for seed in args.seeds:
        for name, path in (("serial", args.config), ("concurrent", args.concurrent)):
            if args.only and args.only != name:
                continue
            row = run(path, seed)
            rows.append(row)
            checks = "pass" if not row["problems"] and row["struts"] == row["total"] else \
                "; ".join([row["message"]] + row["problems"][:3])
            print(f"| {row['config']} | {row['strategy']} | {seed} | {row['struts']}/"
                  f"{row['total']} | {row['robots_installed']} | {row['model_s']:.1f} | "
                  f"{row['predicted_s']:.1f} | {row['executed_s']:.1f} | "
                  f"{100 * row['error']:+.1f} % | {checks} | {row['sequence_wall_s']:.0f} + "
                  f"{row['run_wall_s']:.0f} |", flush=True)
    for seed in args.seeds:
        pair = {r["strategy"]: r["executed_s"] for r in rows if r["seed"] == seed}
        if len(pair) == 2:
            print(f"seed {seed}: concurrent / serial makespan "
                  f"{pair['concurrent'] / pair['serial']:.3f}")
    for strategy in ("serial", "concurrent"):
        errors = [abs(r["error"]) for r in rows if r["strategy"] == strategy
                  and math.isfinite(r["error"])]
        if errors:
            print(f"{strategy}: median |error| {100 * statistics.median(errors):.1f} % over "
                  f"{len(errors)} seeds")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
