"""In-process tests of the sequencer node on the paper case (isolated DDS domain)."""

import numpy as np
import pytest
from ros_helpers import require_ros

require_ros()
pytest_plugins = ["node_harness"]      # the `ros` fixture

from numpy.testing import assert_allclose  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from truss_assembly_interfaces.msg import MissionSequence, RobotState, Truss  # noqa: E402
from truss_assembly_interfaces.srv import ReplanSequence  # noqa: E402

from truss_assembly.core.config import default_config_path  # noqa: E402
from truss_assembly.core.errors import UserError  # noqa: E402
from truss_assembly.core.truss import load_truss  # noqa: E402
from truss_assembly.nodes import conversions as cv  # noqa: E402
from truss_assembly.nodes.sequencer import SequencerNode  # noqa: E402

pytestmark = pytest.mark.ros

ORIGIN = [1.0, 2.0, -3.0]
PAPER = load_truss(default_config_path().parent / "trusses" / "paper_case.yaml")


def _sequencer(ros, **params):
    params.setdefault("aco.iterations", 5)
    params.setdefault("cell.truss_origin_m", ORIGIN)
    over = [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(SequencerNode(context=ros.context, parameter_overrides=over))


def _check_sequence(seq: cv.SequenceData, truss: cv.TrussData, struts, robots):
    assert sorted(t.strut_id for t in seq.tasks) == sorted(struts)       # each strut once
    # indices count the mission's execution order: after the assembled struts
    first = len(seq.assembled_strut_ids)
    assert [t.index for t in seq.tasks] == list(range(first, first + len(seq.tasks)))
    assert {t.robot_id for t in seq.tasks} <= set(robots)
    for t in seq.tasks:
        assert_allclose(t.site, truss.site_of(t.strut_id), atol=1e-9)      # LVLH sites
        assert t.direction in (1, -1) and t.install_s == 60.0
    starts = [t.planned_start_s for t in seq.tasks]
    assert all(b >= a + 60.0 - 1e-9 for a, b in zip(starts, starts[1:]))  # serial
    assert seq.assembly_time_s == pytest.approx(starts[-1] + 60.0)


def test_latched_truss_and_sequence_reach_a_late_subscriber(ros):
    node = _sequencer(ros)
    node.initial.join(timeout=30.0)
    assert node.sequence is not None
    late = ros.node("late_joiner")
    got = {}
    late.create_subscription(Truss, cv.TOPIC_TRUSS, lambda m: got.setdefault("truss", m),
                             cv.latched_qos())
    late.create_subscription(MissionSequence, cv.TOPIC_SEQUENCE,
                             lambda m: got.setdefault("seq", m), cv.latched_qos())
    assert ros.spin_until(lambda: len(got) == 2, 10.0)
    truss = cv.truss_from_msg(got["truss"])
    assert truss.name == "paper_case" and len(truss.node_ids) == 10
    assert len(truss.strut_ids) == 24 and len(truss.sves) == 7
    assert_allclose(truss.node_positions, PAPER.nodes + ORIGIN)
    assert_allclose(truss.strut_sites, PAPER.strut_sites() + ORIGIN)
    assert truss.crew["pyramid"] == 3 and truss.crew["tetrahedron"] == 2
    assert {s.type: s.crew_size for s in truss.sves} == {"pyramid": 3, "tetrahedron": 2}
    seq = cv.sequence_from_msg(got["seq"])
    assert seq.sequence_id == 1 and seq.solver == "aco" and seq.seed == 1
    assert seq.truss_name == "paper_case" and seq.robot_ids == [1, 2, 3]
    assert seq.iterations == 5 and sorted(seq.sve_order) == sorted(PAPER.sve_ids)
    _check_sequence(seq, truss, truss.strut_ids.tolist(), [1, 2, 3])


def test_replan_publishes_a_new_sequence(ros):
    node = _sequencer(ros)
    node.initial.join(timeout=30.0)
    probe = ros.node("replan_probe")
    seqs = []
    probe.create_subscription(MissionSequence, cv.TOPIC_SEQUENCE,
                              lambda m: seqs.append(cv.sequence_from_msg(m)), cv.latched_qos())
    pub = probe.create_publisher(RobotState, cv.robot_topic(3, "state"), cv.reliable_qos(10))
    cli = probe.create_client(ReplanSequence, cv.SERVICE_REPLAN)
    assert ros.spin_until(lambda: seqs and seqs[-1].sequence_id == 1, 10.0)
    # robot 3 reports a position: the replan starts it there
    where = np.array(node.truss_data.site_of(int(node.truss_data.strut_ids[0])))
    pub.publish(cv.robot_state_msg(cv.RobotStateData(3, 0.0, np.r_[where, 0, 0, 0])))
    assert ros.spin_until(lambda: node.states[3].get() is not None, 5.0)
    done = [t.strut_id for t in node.sequence.tasks[:5]]
    req = ReplanSequence.Request(robot_ids=[1, 3], assembled_strut_ids=done, solver="greedy",
                                 seed=0)
    res = ros.call(cli, req)
    assert res.success, res.message
    seq = cv.sequence_from_msg(res.sequence)
    assert seq.sequence_id == 2 and seq.solver == "greedy" and seq.robot_ids == [1, 3]
    # the execution model's prediction of it (robot 3 from where it reported, LVLH)
    from truss_assembly.core.cell_config import execution_model
    from truss_assembly.core.sequencing.execution import predict_execution

    model = execution_model(node.cell_config)
    starts = {1: node.depots[0], 3: where}
    by_hand = predict_execution([t.robot_id for t in seq.tasks], [t.site for t in seq.tasks],
                                [t.install_s for t in seq.tasks], starts, model.cost,
                                model.rules).makespan_s
    assert node.last_predicted_s == pytest.approx(by_hand, rel=1e-9)
    assert f"predicted makespan {by_hand:.1f} s" in res.message, res.message
    assert seq.assembled_strut_ids == done
    rest = sorted(set(node.truss_data.strut_ids.tolist()) - set(done))
    _check_sequence(seq, node.truss_data, rest, [1, 3])
    assert ros.spin_until(lambda: seqs[-1].sequence_id == 2, 10.0)
    # the ACO again, with all robots (empty list = the current set [1, 3])
    res = ros.call(cli, ReplanSequence.Request(seed=7))
    assert res.success and res.sequence.sequence_id == 3 and list(res.sequence.robot_ids) == [1, 3]
    assert res.sequence.seed == 7


@pytest.mark.parametrize("req,match", [
    (dict(robot_ids=[1, 9]), "robots \\[9\\]: no depot"),
    (dict(assembled_strut_ids=[1, 99]), "struts \\[99\\]: not in truss"),
    (dict(solver="simplex"), "solver 'simplex'"),
])
def test_bad_replan_refused_and_still_serving(ros, req, match):
    import re
    node = _sequencer(ros)
    node.initial.join(timeout=30.0)
    cli = ros.node("bad_replan").create_client(ReplanSequence, cv.SERVICE_REPLAN)
    res = ros.call(cli, ReplanSequence.Request(**req))
    assert not res.success and re.search(match, res.message), res.message
    assert node.sequence.sequence_id == 1                   # nothing published
    assert ros.call(cli, ReplanSequence.Request(solver="greedy")).success


def test_parameter_validation(ros, tmp_path):
    node = _sequencer(ros)
    node.initial.join(timeout=30.0)
    r = node.set_parameters([Parameter("aco.ants", value=0)])[0]
    assert not r.successful and "ants" in r.reason
    r = node.set_parameters([Parameter("crew.pyramid", value=0)])[0]
    assert not r.successful and "crew.pyramid" in r.reason
    r = node.set_parameters([Parameter("time.install_time_s", value=-1.0)])[0]
    assert not r.successful and "install_time_s" in r.reason
    assert not node.set_parameters([Parameter("cell.truss_file", value="x.yaml")])[0].successful
    assert node.set_parameters([Parameter("aco.ants", value=4)])[0].successful
    # access.* updates are checked by AccessOptions (the one the sequencer builds)
    r = node.set_parameters([Parameter("access.corridor_m", value=-1.0)])[0]
    assert not r.successful and "corridor_m" in r.reason
    assert node.set_parameters([Parameter("access.corridor_m", value=1.2)])[0].successful
    assert node._access_options().corridor_m == 1.2
    with pytest.raises(UserError, match="sequencer.solver"):
        _sequencer(ros, **{"sequencer.solver": "simplex"})
    missing = str(tmp_path / "none.yaml")
    with pytest.raises(UserError, match="not found"):
        _sequencer(ros, **{"cell.truss_file": missing})


TETRA = """
name: one_tetrahedron
strut_radius_m: 0.05
site_standoff_m: 1.0
nodes:
  1: [0.0, 0.0, 0.0]
  2: [2.0, 0.0, 0.0]
  3: [1.0, 1.7320508075688772, 0.0]
  4: [1.0, 0.5773502691896257, 1.632993161855452]
struts: {1: [1, 2], 2: [2, 3], 3: [3, 1], 4: [1, 4], 5: [2, 4], 6: [3, 4]}
sves: {a: {type: tetrahedron, struts: [1, 2, 3, 4, 5, 6]}}
"""


def test_transfer_costs_from_the_planners(ros, tmp_path):
    from truss_assembly.nodes.planner import PlannerNode
    truss_file = tmp_path / "tetra.yaml"
    truss_file.write_text(TETRA)
    for r in (1, 2):
        ros.add(PlannerNode(context=ros.context, namespace=f"robot_{r}", parameter_overrides=[
            Parameter("robot_id", value=r)]))
    node = _sequencer(ros, **{"cell.truss_file": str(truss_file), "cell.num_robots": 2,
                              "cell.truss_origin_m": [0.0, 0.0, 0.0],
                              "sequencer.transfer_costs": "planner",
                              # correctness, not speed: no budget a loaded machine misses
                              "sequencer.cost_time_budget_s": 5.0})
    # the initial sequence runs in a thread whose cost queries need the executor spinning
    assert ros.spin_until(lambda: node.sequence is not None, 60.0), node.last_cost_report
    assert node.last_cost_report.startswith("planner costs: 42 of 42 moves planned")
    seq = node.sequence
    assert sorted(t.strut_id for t in seq.tasks) == [1, 2, 3, 4, 5, 6]
    moved = [t for t in seq.tasks if t.planned_transfer_s > 0]
    assert moved
    for t in moved:        # overhead 10 s + a planned flight time (a multiple of dt = 1 s)
        flight = t.planned_transfer_s - 10.0
        assert flight == pytest.approx(round(flight)) and flight >= 10.0
    # and not the distance estimate 10 s + distance / 0.05 m/s
    first = seq.tasks[0]
    depot = np.array([-8.0, -8.0, 0.0]) if first.robot_id == 1 else np.array([8.0, -8.0, 0.0])
    estimate = 10.0 + np.linalg.norm(first.site - depot) / 0.05
    assert abs(first.planned_transfer_s - estimate) > 1.0


def test_planner_costs_wait_for_a_late_planner_and_go_on_without_a_missing_one(ros,
                                                                              tmp_path):
    """The cell's processes come up in any order: a costing waits for all the planners
    together (sequencer.cost_wait_s), so one that starts 3 s late still plans its robot's
    moves (a fixed 2 s wait per planner left it out); a replan while one planner is down
    waits no longer than that, and the others plan its moves."""
    import time

    from truss_assembly.nodes.planner import PlannerNode
    truss_file = tmp_path / "tetra.yaml"
    truss_file.write_text(TETRA)

    def planner(r):
        return PlannerNode(context=ros.context, namespace=f"robot_{r}", parameter_overrides=[
            Parameter("robot_id", value=r)])

    for r in (1, 2):
        ros.add(planner(r))
    node = _sequencer(ros, **{"cell.truss_file": str(truss_file), "cell.num_robots": 3,
                              "cell.truss_origin_m": [0.0, 0.0, 0.0],
                              "sequencer.transfer_costs": "planner",
                              "sequencer.cost_time_budget_s": 5.0,
                              "sequencer.cost_wait_s": 30.0})
    t0 = time.monotonic()
    late = []

    def started_late():
        if not late and time.monotonic() - t0 > 3.0:
            late.append(ros.add(planner(3)))
        return node.sequence is not None

    assert ros.spin_until(started_late, 90.0), node.last_cost_report
    assert late, "the sequence did not wait for the third planner"
    # 3 x 6 depot moves + 6 x 5 strut-to-strut moves, robot 3's by its own planner
    assert node.last_cost_report.startswith(
        "planner costs: 48 of 48 moves planned by robots [1, 2, 3]"), node.last_cost_report

    ros.remove(late[0])
    assert ros.spin_until(lambda: not node.plan_clients[3].service_is_ready(), 10.0)
    node.set_parameters([Parameter("sequencer.cost_wait_s", value=0.5)])
    cli = ros.node("replan_probe").create_client(ReplanSequence, cv.SERVICE_REPLAN)
    res = ros.call(cli, ReplanSequence.Request(seed=3), timeout_s=60.0)
    assert res.success, res.message
    assert "planner costs: 48 of 48 moves planned by robots [1, 2] " in res.message, res.message


def test_planner_costed_replan_with_one_executor_thread(ros, tmp_path):
    """As `ros2 run` spins it (run_node: a SingleThreadedExecutor), a replan with
    sequencer.transfer_costs: planner blocks the node's only executor thread while its
    cost queries are in flight: their answers must still arrive (the plan clients have
    their own executor), so every move is planner-costed, not the distance fallback."""
    import threading

    from rclpy.executors import SingleThreadedExecutor

    from truss_assembly.nodes.planner import PlannerNode
    truss_file = tmp_path / "tetra.yaml"
    truss_file.write_text(TETRA)
    for r in (1, 2):                       # the planners spin in the harness's executor
        ros.add(PlannerNode(context=ros.context, namespace=f"robot_{r}", parameter_overrides=[
            Parameter("robot_id", value=r)]))
    over = {"aco.iterations": 5, "cell.truss_file": str(truss_file), "cell.num_robots": 2,
            "cell.truss_origin_m": [0.0, 0.0, 0.0], "sequencer.transfer_costs": "planner",
            "sequencer.cost_time_budget_s": 5.0,
            # bounded: a blocked executor would end in the fallback after this
            "sequencer.cost_timeout_s": 30.0}
    node = SequencerNode(context=ros.context,
                         parameter_overrides=[Parameter(k, value=v) for k, v in over.items()])
    executor = SingleThreadedExecutor(context=ros.context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        probe = ros.node("replan_probe")
        cli = probe.create_client(ReplanSequence, cv.SERVICE_REPLAN)
        assert ros.spin_until(lambda: node.sequence is not None, 60.0), node.last_cost_report
        res = ros.call(cli, ReplanSequence.Request(seed=3), timeout_s=60.0)
        assert res.success, res.message
        assert "planner costs: 42 of 42 moves planned" in res.message, res.message
        assert res.sequence.sequence_id == 2
        assert sorted(t.strut_id for t in res.sequence.tasks) == [1, 2, 3, 4, 5, 6]
    finally:
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=5.0)
        node.destroy_node()


def test_ties_are_broken_by_the_cells_execution_model(ros):
    """The cell's own origin and ACO (seed 1): the colony's optimal order c b g e d f a
    (7 make-room moves) ties c a g e d f b (4); the node flies the latter unless
    aco.tie_break is none (test_tie_break.py has the in-process check)."""
    node = _sequencer(ros, **{"aco.iterations": 100, "cell.truss_origin_m": [0.0, 0.0, 0.0]})
    node.initial.join(timeout=60.0)
    assert "".join(node.sequence.sve_order) == "cagedfb"
    assert node.sequence.assembly_time_s == pytest.approx(1754.68, abs=0.01)
    assert node.last_predicted_s == pytest.approx(2634.2, abs=0.1)
    r = node.set_parameters([Parameter("aco.tie_break", value="fastest")])[0]
    assert not r.successful and "tie_break" in r.reason
    assert node.set_parameters([Parameter("aco.tie_break", value="none")])[0].successful
    seq = node.solve([1, 2, 3], [], "", 1)
    assert "".join(seq.sve_order) == "cbgedfa"
    assert seq.assembly_time_s == pytest.approx(1754.68, abs=0.01)
    assert node.last_predicted_s == pytest.approx(2947.2, abs=0.1)
