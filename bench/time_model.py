"""Does the sequencer's time model predict execution? Predicted vs executed makespan.

    python bench/time_model.py [--config config/cell.yaml] [--seeds 1 2 3 4 5]
                               [--calibration-seeds 11 12 13 14 15]

For each seed: the cell's mission in-process (:func:`truss_assembly.core.cell_run.
prepare_cell` -- the sequencer node's options, sequence, the core planner, the
coordinator's serial rules on the committed schedule, no ROS, no clock), then

* the executed makespan (s, sim time from t0 to the last installation's end);
* the sequencer's time model (``assembly_time_s``: distance / speed transfers);
* :func:`truss_assembly.core.sequencing.execution.predict_execution` on the same sequence:
  planner-surrogate transfer times (:class:`SurrogateTransferCost`, ``overhead + factor *
  T*``) and the coordinator's turnaround and make-room moves.

The surrogate's line (overhead, factor) is fitted by least squares to the flight times of
every transfer the planners committed in the *calibration* seeds' runs (their start and
goal from the plans), which are not the seeds of the table; ``clear_s`` is the
rules' default. Prints the fit, a Markdown table per seed and the median |error|.
Frame: LVLH, m; times s. Wall times depend on the load: the planners have a wall-time
budget, so the executed flights, and the makespans, vary a little with it.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from truss_assembly.core.cell_run import cell_sequence, mission_tasks, prepare_cell  # noqa: E402
from truss_assembly.core.config import load_cell_config  # noqa: E402
from truss_assembly.core.coordination import planner_plan_function  # noqa: E402
from truss_assembly.core.inprocess import CellExecutor  # noqa: E402
from truss_assembly.core.planning import Planner  # noqa: E402
from truss_assembly.core.sequencing import Sequencer  # noqa: E402
from truss_assembly.core.sequencing.execution import (  # noqa: E402
    FITTED_FACTOR,
    FITTED_OVERHEAD_S,
    ExecutionRules,
    SurrogateTransferCost,
    predict_execution,
)
from truss_assembly.machine import cpu_name  # noqa: E402


def run(cfg, seed: int):
    """One in-process mission of ``cfg`` with ``seed``: (setup, sequence, LVLH tasks,
    executor, mission result)."""
    setup = prepare_cell(cfg, seed)
    seq = cell_sequence(setup)          # as the sequencer node: ties by the execution model
    tasks = mission_tasks(setup.truss, seq, setup.origin_m)
    ex = CellExecutor(setup.coordination_options, setup.depots,
                      planner_plan_function(Planner(setup.planner_options, setup.orbit)),
                      t0_s=setup.t0_s, static_keep_outs=setup.static_keep_outs)
    return setup, seq, tasks, ex, ex.run(tasks)


def flights(ex) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every committed transfer: start (M, 3) m, goal (M, 3) m, flight time (M,) s."""
    a = np.array([ct.plan.trajectory.start_state[:3] for ct in ex.scheduler.transfers])
    b = np.array([ct.plan.trajectory.goal_state[:3] for ct in ex.scheduler.transfers])
    t = np.array([ct.t_end_s - ct.t_start_s for ct in ex.scheduler.transfers])
    return a, b, t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "config" / "cell.yaml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--calibration-seeds", type=int, nargs="*",
                    default=[11, 12, 13, 14, 15],
                    help="none: the line fitted on the paper case (execution.FITTED_*)")
    ap.add_argument("--orders", action="store_true",
                    help="also: every optimal SVE order of the exact solver (the distance "
                    "model's), predicted and executed (plan seed: the first of --seeds)")
    args = ap.parse_args(argv)
    cfg = load_cell_config(args.config)
    wall = time.perf_counter()
    load = os.getloadavg()[0]
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores (shared, load average "
          f"{load:.1f} at start), python {platform.python_version()}, numpy "
          f"{np.__version__}; config {args.config}")
    starts, goals, times = [], [], []
    for seed in args.calibration_seeds:
        setup, _seq, _tasks, ex, m = run(cfg, seed)
        a, b, t = flights(ex)
        starts.append(a)
        goals.append(b)
        times.append(t)
        print(f"calibration seed {seed}: {m.struts_assembled}/{m.struts_total} struts, "
              f"{len(t)} transfers, makespan {m.makespan_s:.0f} s", flush=True)
    if starts:
        unit = SurrogateTransferCost.of_planner(setup.planner_options)
        t_star = unit.flight_time(np.vstack(starts), np.vstack(goals))
        flown = np.concatenate(times)
        design = np.column_stack([np.ones_like(t_star), t_star])
        (overhead, factor), *_ = np.linalg.lstsq(design, flown, rcond=None)
        rms = float(np.sqrt(np.mean((flown - design @ np.array([overhead, factor])) ** 2)))
        print(f"\nsurrogate fit over {len(flown)} planned transfers: flight = {overhead:.1f} s"
              f" + {factor:.3f} x T*  (T* {t_star.min():.0f}-{t_star.max():.0f} s, flown "
              f"{flown.min():.0f}-{flown.max():.0f} s, residual rms {rms:.0f} s)")
    else:
        setup = prepare_cell(cfg, args.seeds[0])
        overhead, factor = FITTED_OVERHEAD_S, FITTED_FACTOR
        print(f"\nsurrogate line of the paper case: flight = {overhead} s + {factor} x T*")
    cost = SurrogateTransferCost.of_planner(setup.planner_options, factor=max(factor, 0.0),
                                            overhead_s=max(overhead, 0.0))
    rules = ExecutionRules.of_coordination(setup.coordination_options)
    print(f"rules: turnaround {rules.turnaround_s} s, room {rules.room_m} m, standby "
          f"+{rules.standby_m} m, clear {rules.clear_s} s, park after "
          f"{rules.park_after_installs} installs, park lead {rules.park_lead_s} s\n")
    print("| seed | SVE order | executed makespan s | time model (distance) s | error | "
          "predicted (surrogate + rules) s | error | make-room moves predicted / executed |")
    print("| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    err_old, err_new = [], []
    for seed in args.seeds:
        setup, seq, tasks, ex, m = run(cfg, seed)
        pred = predict_execution([t.robot_id for t in tasks], [t.site for t in tasks],
                                 [t.install_s for t in tasks], setup.depots, cost, rules)
        executed = m.makespan_s
        e_old = (seq.assembly_time_s - executed) / executed
        e_new = (pred.makespan_s - executed) / executed
        err_old.append(abs(e_old))
        err_new.append(abs(e_new))
        evac = sum(len(rec.evacuations) for rec in ex.scheduler.records)
        order = " ".join(seq.sve_order[:8]) + (" ..." if len(seq.sve_order) > 8 else "")
        done = "" if m.success else f" ({m.struts_assembled}/{m.struts_total} struts)"
        print(f"| {seed} | {order} | {executed:.0f}{done} | "
              f"{seq.assembly_time_s:.1f} | {100 * e_old:+.1f} % | {pred.makespan_s:.1f} | "
              f"{100 * e_new:+.1f} % | {pred.make_room_moves} / {evac} |", flush=True)
    print(f"\nmedian |error|: time model {100 * statistics.median(err_old):.1f} %, "
          f"prediction {100 * statistics.median(err_new):.1f} %  "
          f"({time.perf_counter() - wall:.0f} s wall)")
    if args.orders:
        optimal_orders(cfg, args.seeds[0], cost, rules)
    return 0


def optimal_orders(cfg, seed: int, cost, rules) -> None:
    """Every optimal SVE order of the exact solver (distance model), each decoded with the
    sequencer's lower level, predicted and executed in-process with plan seed ``seed``."""
    from truss_assembly.core.sequencing.costs import DistanceTransferCost
    from truss_assembly.core.sequencing.decoding import decode
    from truss_assembly.core.sequencing.model import Problem
    from truss_assembly.core.sequencing.replay import build_result

    setup = prepare_cell(cfg, seed)
    opts = setup.sequencer_options
    exact = Sequencer(opts).solve(setup.truss, setup.fleet, solver="exact")
    prob = Problem(setup.truss, setup.fleet, opts, DistanceTransferCost(
        opts.time.robot_speed_mps, opts.time.transfer_overhead_s), ())
    print(f"\nexact optimum {exact.assembly_time_s:.2f} s, {len(exact.optimal_orders)} "
          f"optimal SVE orders; each decoded, predicted and executed (plan seed {seed})\n")
    print("| SVE order | time model s | predicted s | executed makespan s | error |")
    print("| --- | ---: | ---: | ---: | ---: |")
    rows = []
    for order in exact.optimal_orders:
        times, plans = decode(prob, [[setup.truss.sve_index(v) for v in order]])
        seq = build_result(prob, plans[0], "exact", None, 0.0,
                           dict(iterations=1, best_iteration=1, evaluations=1))
        tasks = mission_tasks(setup.truss, seq, setup.origin_m)
        pred = predict_execution([t.robot_id for t in tasks], [t.site for t in tasks],
                                 [t.install_s for t in tasks], setup.depots, cost, rules)
        ex = CellExecutor(setup.coordination_options, setup.depots,
                          planner_plan_function(Planner(setup.planner_options, setup.orbit)),
                          t0_s=setup.t0_s, static_keep_outs=setup.static_keep_outs)
        m = ex.run(tasks)
        rows.append((pred.makespan_s, m.makespan_s))
        err = (pred.makespan_s - m.makespan_s) / m.makespan_s
        print(f"| {' '.join(order)} | {float(times[0]):.2f} | {pred.makespan_s:.1f} | "
              f"{m.makespan_s:.0f} | {100 * err:+.1f} % |", flush=True)
    p, e = np.array(rows).T
    rank = np.corrcoef(np.argsort(np.argsort(p)), np.argsort(np.argsort(e)))[0, 1]
    best = int(np.argmin(p))
    print(f"\nexecuted {e.min():.0f}-{e.max():.0f} s; rank correlation predicted/executed "
          f"{rank:.2f}; the order predicted best executes in {e[best]:.0f} s (median of all "
          f"{np.median(e):.0f} s)")


if __name__ == "__main__":
    sys.exit(main())
