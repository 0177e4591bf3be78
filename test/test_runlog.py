"""check_run on hand-made run logs (no bag): the strategies' overlap rules. LVLH, m, s."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from truss_assembly.core.runlog import Install, RunLog, check_run

ROOT = Path(__file__).resolve().parents[1]


def _log(node_b_of_2: int = 4) -> RunLog:
    """Two robots installing struts 1 and 2 at sites 12 m apart, 30-90 s and 60-120 s."""
    log = RunLog(truss_name="t")
    log.node_pos = {1: np.zeros(3), 2: np.array([1.0, 0, 0]), 3: np.array([12.0, 0, 0]),
                    4: np.array([13.0, 0, 0])}
    log.strut_nodes = {1: (1, 2), 2: (3, node_b_of_2)}
    log.tasks = [{"index": 0, "strut": 1, "sve": "a", "robot": 1, "site": np.array([0.5, 2, 0]),
                  "duration_s": 60.0},
                 {"index": 1, "strut": 2, "sve": "a", "robot": 2,
                  "site": np.array([12.5, 2, 0]), "duration_s": 60.0}]
    t = np.linspace(0.0, 150.0, 16)
    log.odom = {1: (t, np.tile([0.5, 2, 0], (16, 1))), 2: (t, np.tile([12.5, 2, 0], (16, 1)))}
    log.installs = [Install(1, 1, 30.0, 90.0, 0), Install(2, 2, 60.0, 120.0, 1)]
    return log


def test_overlaps_break_the_serial_strategy_not_a_concurrent_one_far_apart():
    serial = check_run(_log(), 2.0)
    assert any("overlap" in p for p in serial.problems)
    assert check_run(_log(), 2.0, concurrent_separation_m=10.0).ok
    near = check_run(_log(), 2.0, concurrent_separation_m=15.0)
    assert any("12.000 m apart" in p for p in near.problems)
    shared = check_run(_log(node_b_of_2=2), 2.0, concurrent_separation_m=10.0)
    assert any("share node(s) [2]" in p for p in shared.problems)


def test_summary_puts_the_predicted_makespan_beside_the_executed_one():
    """summary.json: ``makespan_s`` from the recorded installations (first start to the
    last end: 30-120 s here), ``predicted_makespan_s`` the execution model's prediction
    of the first sequence (robots from their depots), ``model_makespan_s`` the
    sequencer's own; null when missing."""
    from truss_assembly.core.cell_config import execution_model
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.core.runlog import model_makespan, predicted_makespan, summary
    from truss_assembly.core.sequencing.execution import predict_execution

    log = _log()
    check = check_run(log, 2.0, concurrent_separation_m=10.0)
    empty = summary(log, check, 1.0)
    assert empty["makespan_s"] == 90.0
    assert empty["predicted_makespan_s"] is None and empty["model_makespan_s"] is None
    log.sequences = [{"sequence_id": 1, "assembled_strut_ids": [], "tasks": log.tasks,
                      "assembly_time_s": 117.5},
                     {"sequence_id": 2, "assembled_strut_ids": [1], "tasks": log.tasks[1:],
                      "assembly_time_s": 64.0}]
    model = execution_model(load_cell_config(ROOT / "config" / "cell.yaml"))
    depots = {1: np.array([0.5, -6.0, 0.0]), 2: np.array([12.5, -6.0, 0.0]),
              3: np.array([30.0, 0.0, 0.0])}                 # robot 3: no task
    predicted = predicted_makespan(log, model, depots)
    by_hand = predict_execution([1, 2], [t["site"] for t in log.tasks], [60.0, 60.0],
                                {1: depots[1], 2: depots[2]}, model.cost, model.rules)
    assert predicted == by_hand.makespan_s > 120.0
    s = summary(log, check, 1.0, predicted)
    assert s["predicted_makespan_s"] == predicted
    assert s["model_makespan_s"] == model_makespan(log) == 117.5
    assert s["makespan_s"] == 90.0
