"""Crash recovery, end to end: ``truss-cell run`` on the paper case with one process
SIGKILLed mid-mission per run -- a planner while it answers a request, the simulator, the
coordinator (``--kill LABEL@S``, the moment drawn from a seeded generator) -- and the
outcome checked FROM THE BAG: the run exits 0, every strut installed exactly once (none
lost, none doubled) in the sequence's order, installations never overlapping, robots at
their sites, separation and clearance (:func:`truss_assembly.core.runlog.check_run`, run
here again on the bag, independently of the run's own summary), ``/clock`` never going
backwards, and ``summary.json`` reporting the recovery (node, death, recovery time).

The runs use ``bench/crash_recovery.py``'s config (sim rate 200, plan timeout 3 s, more
lead time, planners delaying each answer by 0.2 s so that a kill 0.1 s after a request
arrives hits a planner while it answers)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("truss_assembly_interfaces")

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("crash_recovery",
                                               ROOT / "bench" / "crash_recovery.py")
crash = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(crash)


@pytest.fixture(scope="module")
def crash_config(tmp_path_factory) -> Path:
    return crash.crash_config(tmp_path_factory.mktemp("crash"))


def _clock_stamps(bag: Path) -> np.ndarray:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        conns = [c for c in rd.connections if c.topic == "/clock"]
        for conn, _ts, raw in rd.messages(connections=conns):
            c = rd.deserialize(raw, conn.msgtype).clock
            out.append(c.sec + 1e-9 * c.nanosec)
    return np.array(out)


@pytest.mark.parametrize("node,seed", [("planner_1", 11), ("simulator", 12),
                                       ("coordinator", 13)])
def test_cell_recovers_from_a_killed_process(crash_config, tmp_path, node, seed):
    from truss_assembly.core.cell_config import run_limits
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.core.runlog import check_run, read_run

    out = tmp_path / "run"
    proc, summary, spec = crash.crash_run(crash_config, out, node, seed)
    assert proc.returncode == 0, f"{spec}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert f"crash test: SIGKILL {node}" in proc.stdout

    # the run noticed, restarted and reported the recovery
    recs = [r for r in summary["recoveries"] if r["node"] == node]
    assert len(recs) == 1, summary["recoveries"]
    r = recs[0]
    assert 0 < r["recovery_s"] < 60 and r["recovered_wall_s"] > r["died_wall_s"]

    # outcome from the bag, checked here again
    bag = out / "bag"
    log = read_run(bag)
    lim = run_limits(load_cell_config(crash_config))
    check = check_run(log, lim.min_separation_m, lim.keep_outs,
                      site_tolerance_m=lim.site_tolerance_m, robot_radius_m=lim.robot_radius_m)
    assert check.ok, check.problems
    done = [i.strut_id for i in log.installs if np.isfinite(i.end_s)]
    assert sorted(done) == sorted(log.strut_nodes) == list(range(1, 25))   # once each
    assert done == [t["strut"] for t in log.tasks]                         # in order
    assert log.installed_order == done
    clock = _clock_stamps(bag)
    assert len(clock) > 10 and np.all(np.diff(clock) >= 0), "sim time went backwards"

    logs = out / "logs"
    if node.startswith("planner"):
        # killed while answering: the coordinator's request timed out
        assert "no answer within" in (logs / "coordinator.log").read_text()
    if node == "coordinator":
        text = (logs / "coordinator.log").read_text()
        assert "resuming sequence" in text          # from the state file, not from scratch
    if node == "simulator":
        assert "restored from" in (logs / "simulator.log").read_text()
    import json

    state = json.loads((out / "coordinator_state.json").read_text())
    assert state["phase"] == "done" and sorted(state["installed_strut_ids"]) == \
        list(range(1, 25))


def test_a_robot_whose_planner_stays_down_is_replanned_away(crash_config, tmp_path):
    """planner_2 SIGKILLed while answering and never restarted: the coordinator retires
    robot 2 after ``robot_lost_after_s``, parks it, and has the sequencer replan the rest
    for robots 1 and 3. From the bag: two sequences, every strut installed exactly once,
    the first sequence's committed prefix then the replanned order, robot 2 installing
    nothing after the replan, separation and clearance held."""
    import json

    from truss_assembly.core.cell_config import run_limits
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.core.runlog import check_run, read_run

    out = tmp_path / "run"
    proc, summary, spec = crash.crash_run(crash_config, out, "planner_2:lost", 21)
    assert proc.returncode == 0, f"{spec}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert "crash test: SIGKILL planner_2 (for good)" in proc.stdout
    assert [x["node"] for x in summary["lost"]] == ["planner_2"]
    assert not [r for r in summary["recoveries"] if r["node"] == "planner_2"]  # no restart

    log = read_run(out / "bag")
    assert len(log.sequences) == 2, [q["sequence_id"] for q in log.sequences]
    first, second = log.sequences
    assert {t["robot"] for t in second["tasks"]} <= {1, 3}
    lim = run_limits(load_cell_config(crash_config))
    check = check_run(log, lim.min_separation_m, lim.keep_outs,
                      site_tolerance_m=lim.site_tolerance_m, robot_radius_m=lim.robot_radius_m)
    assert check.ok, check.problems
    done = [i.strut_id for i in log.installs if np.isfinite(i.end_s)]
    assert sorted(done) == list(range(1, 25))                                # once each
    prefix = second["assembled_strut_ids"]
    assert done[:len(prefix)] == prefix
    assert done[len(prefix):] == [t["strut"] for t in second["tasks"]]
    after = [i for i in log.installs[len(prefix):]]
    assert all(i.robot_id != 2 for i in after)
    assert [t["strut"] for t in first["tasks"]][:len(prefix)] == prefix

    state = json.loads((out / "coordinator_state.json").read_text())
    assert state["phase"] == "done" and state["lost_robots"] == [2]
    assert [r["robot"] for r in state["replans"]] == [2]
    text = (out / "logs" / "coordinator.log").read_text()
    assert "replanned without robot 2" in text
    from truss_assembly.report import load_run, table5  # Table 5 of both sequences

    t5 = table5(load_run(out / "bag"))
    assert f"replanned for robots 1, 3 after {len(prefix)} struts" in t5
    assert t5.count("| Level | SVE |") == 2
