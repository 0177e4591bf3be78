"""Round trips of truss_assembly.nodes.conversions (needs the ROS message packages)."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from ros_helpers import require_ros  # noqa: E402

require_ros()

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut  # noqa: E402
from truss_assembly.core.tasks import Task  # noqa: E402
from truss_assembly.core.trajectory import Trajectory  # noqa: E402
from truss_assembly.nodes import conversions as cv  # noqa: E402

pytestmark = pytest.mark.ros


def _wire(msg):
    """Serialize to CDR and back: what a subscriber sees."""
    return deserialize_message(serialize_message(msg), type(msg))


def test_names_and_qos():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    assert cv.robot_topic(3, "plan_trajectory") == "/robot_3/plan_trajectory"
    assert cv.robot_frame(2) == "robot_2"
    with pytest.raises(ValueError, match="numbered from 1"):
        cv.robot_ns(0)
    q = cv.latched_qos()
    assert q.depth == 1 and q.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert q.reliability == ReliabilityPolicy.RELIABLE


@pytest.mark.parametrize("t", [0.0, 1.5, 123456.000000001, 7.9999999999])
def test_stamp_round_trip(t):
    s = cv.to_stamp(t)
    assert 0 <= s.nanosec < 1_000_000_000
    assert abs(cv.from_stamp(s) - t) < 1e-9


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_stamp_rejects(bad):
    with pytest.raises(ValueError, match="t_s"):
        cv.to_stamp(bad)


def test_odometry_round_trip():
    x = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    msg = _wire(cv.odometry_msg(2, 10.25, x))
    assert msg.header.frame_id == "lvlh" and msg.child_frame_id == "robot_2"
    t, s = cv.odometry_state(msg)
    assert t == pytest.approx(10.25)
    assert_allclose(s, x)
    with pytest.raises(ValueError, match="finite"):
        cv.odometry_msg(1, 0.0, [np.nan, 0, 0, 0, 0, 0])


def test_robot_state_round_trip():
    d = cv.RobotStateData(robot_id=3, t_s=5.0, state=np.arange(6.0), mode=2,
                          current_task=4, current_strut=17, delta_v_spent_mps=0.5,
                          impulses_applied=3)
    back = cv.robot_state_from_msg(_wire(cv.robot_state_msg(d)))
    assert (back.robot_id, back.mode, back.current_task, back.current_strut) == (3, 2, 4, 17)
    assert_allclose(back.state, d.state)
    assert back.t_s == 5.0 and back.impulses_applied == 3


def test_keep_out_moving_interpolation_and_round_trip():
    k = SphereKeepOut("robot_2", 1.5, centers=[[0, 0, 0], [10, 0, 0]], times=[0, 10])
    assert_allclose(k.centers_at(2.5), [2.5, 0, 0])
    assert_allclose(k.centers_at([-1.0, 20.0]), [[0, 0, 0], [10, 0, 0]])
    back = cv.keep_out_from_msg(_wire(cv.keep_out_msg(k)))
    assert back.label == "robot_2" and back.radius_m == 1.5
    assert_allclose(back.centers, k.centers)
    assert_allclose(back.times, k.times)
    s = SphereKeepOut("obstacle_1", 2.0, centers=[[1, 2, 3]])
    assert not s.moving
    assert_allclose(s.centers_at(np.zeros(4)), np.tile([1, 2, 3], (4, 1)))


@pytest.mark.parametrize("kw,match", [
    (dict(centers=[[0, 0, 0], [1, 0, 0]], times=[0.0]), "times for"),
    (dict(centers=[[0, 0, 0], [1, 0, 0]]), "static keep-out has one centre"),
    (dict(centers=[[np.nan, 0, 0]]), "finite"),
    (dict(centers=[[0, 0, 0]], radius_m=-1.0), "radius_m"),
    (dict(centers=[[0, 0, 0], [1, 0, 0]], times=[1.0, 0.0]), "non-decreasing"),
    (dict(centers=np.zeros((0, 3))), "at least one"),
])
def test_keep_out_rejects(kw, match):
    kw.setdefault("radius_m", 1.0)
    with pytest.raises(ValueError, match=match):
        SphereKeepOut("k", **kw)


def _trajectory():
    ts = np.linspace(100.0, 200.0, 11)
    states = np.column_stack([np.linspace(0, 10, 11), np.zeros((11, 2)),
                              np.full(11, 0.1), np.zeros((11, 2))])
    return Trajectory(
        robot_id=2, task_index=5, t_start_s=100.0, t_end_s=200.0,
        start_state=[0, 0, 0, 0, 0, 0], goal_state=[10, 0, 0, 0, 0, 0],
        impulse_times_s=[100.0, 200.0], impulse_dv=[[0.1, 0, 0], [-0.1, 0.02, 0]],
        sample_times_s=ts, sample_states=states, k_weight=0.001, min_clearance_m=2.0,
        feasible=True, delta_v_ok=True, collision_free=True, plume_free=True)


def test_trajectory_defaults_and_round_trip():
    d = _trajectory()
    assert d.flight_time_s == 100.0
    assert d.delta_v_mps == pytest.approx(0.22)
    assert d.delta_v_max_used_mps == pytest.approx(math.hypot(0.1, 0.02))
    assert d.cost_j == pytest.approx(0.22 + 0.1)
    back = cv.trajectory_from_msg(_wire(cv.trajectory_msg(d)))
    for name in ("start_state", "goal_state", "impulse_times_s", "impulse_dv",
                 "sample_times_s", "sample_states"):
        assert_allclose(getattr(back, name), getattr(d, name), err_msg=name)
    assert back.feasible and back.task_index == 5 and back.cost_j == pytest.approx(d.cost_j)
    assert_allclose(back.position_at(150.0), [5, 0, 0])
    ko = back.to_keep_out(1.0)
    assert ko.label == "robot_2" and len(ko.centers) == 11
    path = cv.path_msg(back)
    assert len(path.poses) == 11 and path.header.frame_id == "lvlh"
    assert cv.from_stamp(path.poses[-1].header.stamp) == pytest.approx(200.0)


def test_trajectory_rejects_bad_sample_states():
    msg = cv.trajectory_msg(_trajectory())
    msg.sample_states = msg.sample_states[:-1]
    with pytest.raises(ValueError, match="6 per sample"):
        cv.trajectory_from_msg(msg)


def test_plan_request_round_trip():
    d = cv.PlanRequestData(
        robot_id=1, start_state=np.zeros(6), goal_state=[5, 5, 0, 0, 0, 0],
        start_time_s=50.0, keep_outs=[SphereKeepOut("obstacle_1", 3.0, [[2, 2, 0]])],
        struts=[CapsuleKeepOut(np.zeros(3), np.ones(3), 0.2)], time_budget_s=0.5, seed=7)
    back = cv.plan_request_from_msg(_wire(cv.plan_request(d)))
    assert back.robot_id == 1 and back.seed == 7 and back.time_budget_s == 0.5
    assert_allclose(back.goal_state, d.goal_state)
    assert back.keep_outs[0].label == "obstacle_1"
    a, b, r = cv.capsules_to_arrays(cv.plan_request(d).struts)
    assert_allclose(b, [[1, 1, 1]])
    assert r[0] == 0.2


def test_commands():
    traj = cv.trajectory_msg(_trajectory())
    c = cv.transfer_command(2, traj, 5)
    assert c.command == c.COMMAND_TRANSFER and c.trajectory.robot_id == 2
    i = _wire(cv.install_command(2, 17, 300.0, 60.0, 5))
    assert (i.command, i.strut_id, i.start_time_s, i.duration_s) == (i.COMMAND_INSTALL, 17,
                                                                      300.0, 60.0)
    assert cv.hold_command(1).command == c.COMMAND_HOLD


def _truss():
    return cv.TrussData(
        name="tiny", node_ids=[1, 2, 3], node_positions=[[0, 0, 0], [1, 0, 0], [0, 1, 0]],
        strut_ids=[1, 2, 3], strut_nodes=[[1, 2], [2, 3], [3, 1]],
        strut_sites=[[0.5, -1, 0], [1, 1, 0], [-1, 0.5, 0]], strut_radius_m=0.1,
        sves=[cv.SveData("a", "triangle", (1, 2, 3), 2)], crew={"triangle": 2, "pyramid": 3},
        stamp_s=1.0)


def test_truss_round_trip_and_helpers():
    back = cv.truss_from_msg(_wire(cv.truss_msg(_truss())))
    assert back.name == "tiny" and back.crew == {"pyramid": 3, "triangle": 2}
    assert_allclose(back.strut_nodes, [[1, 2], [2, 3], [3, 1]])
    assert back.sves[0].strut_ids == (1, 2, 3) and back.sves[0].crew_size == 2
    assert_allclose(back.site_of(2), [1, 1, 0])
    a, b = back.strut_endpoints([2, 3])
    assert_allclose(a, [[1, 0, 0], [0, 1, 0]])
    assert_allclose(b, [[0, 1, 0], [0, 0, 0]])
    caps = back.capsules([1])
    assert caps[0].radius_m == 0.1
    assert_allclose(caps[0].b, [1, 0, 0])


def test_truss_rejects_unknown_node():
    with pytest.raises(ValueError, match="unknown nodes"):
        cv.TrussData(name="x", node_ids=[1, 2], node_positions=np.zeros((2, 3)),
                     strut_ids=[1], strut_nodes=[[1, 9]], strut_sites=np.zeros((1, 3)),
                     strut_radius_m=0.1)


def test_sequence_and_status_round_trip():
    tasks = [Task(index=i, strut_id=s, robot_id=r, site=[i, 0, 0], install_s=5.0,
                  sve_id="c", direction=d, planned_start_s=10.0 * i)
             for i, (s, r, d) in enumerate([(11, 1, 1), (5, 2, -1)])]
    seq = cv.SequenceData(sequence_id=2, truss_name="paper_case", solver="aco", seed=1,
                          sve_order=["c", "f"], tasks=tasks, robot_ids=[1, 2, 3],
                          assembled_strut_ids=[8], assembly_time_s=99.0, iterations=100,
                          best_iteration=40, best_cost_s=99.0, evaluations=1500,
                          runtime_s=0.3, stamp_s=2.0)
    back = cv.sequence_from_msg(_wire(cv.sequence_msg(seq)))
    assert back.sequence_id == 2 and back.robot_ids == [1, 2, 3]
    assert [t.strut_id for t in back.tasks] == [11, 5] and back.tasks[1].direction == -1
    assert_allclose(back.tasks[1].site, [1, 0, 0])
    assert back.assembled_strut_ids == [8] and back.evaluations == 1500
    with pytest.raises(ValueError, match="direction"):
        cv.task_msg(Task(0, 1, 1, [0, 0, 0], 5.0, sve_id="a", direction=0))
    st = cv.StatusData(t_s=3.0, phase="executing", struts_total=24,
                       assembled_strut_ids=[11, 5], active_task=2, active_strut=7,
                       active_robot=3, min_separation_m=4.0, total_delta_v_mps=0.7)
    sb = cv.status_from_msg(_wire(cv.status_msg(st)))
    assert sb.assembled_strut_ids == [11, 5] and sb.active_strut == 7
    assert sb.min_obstacle_clearance_m == math.inf
