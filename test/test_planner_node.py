"""In-process tests of the planner node (isolated DDS domain, localhost discovery)."""

import math
import time

import numpy as np
import pytest
from ros_helpers import require_ros  # noqa: E402

require_ros()
pytest_plugins = ["node_harness"]      # the `ros` fixture

from rclpy.parameter import Parameter  # noqa: E402
from truss_assembly_interfaces.msg import KeepOut  # noqa: E402
from truss_assembly_interfaces.srv import PlanTrajectory  # noqa: E402

from truss_assembly.core.dynamics import Orbit  # noqa: E402
from truss_assembly.core.errors import UserError  # noqa: E402
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut  # noqa: E402
from truss_assembly.nodes import conversions as cv  # noqa: E402
from truss_assembly.nodes.planner import PlannerNode  # noqa: E402

pytestmark = pytest.mark.ros

START = np.array([-8.0, -8.0, 0.0, 0, 0, 0])
GOAL = np.array([-2.0, -1.0, 0.5, 0, 0, 0])


def _planner(ros, robot_id=2, namespace="robot_2", **params):
    over = [Parameter("robot_id", value=robot_id)]
    over += [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(PlannerNode(context=ros.context, namespace=namespace,
                               parameter_overrides=over))


def _request(**kw):
    base = dict(robot_id=2, start_state=START, goal_state=GOAL, start_time_s=10.0,
                keep_outs=[SphereKeepOut("obstacle_1", 1.0, [[-5.0, -4.5, 0.0]])],
                struts=[CapsuleKeepOut([-3, -1, -1.0], [-1, -1, -1.0], 0.05)], seed=3)
    base.update(kw)
    return cv.plan_request(cv.PlanRequestData(**base))


@pytest.fixture
def client(ros):
    node = _planner(ros)
    probe = ros.node("plan_probe")
    return node, probe.create_client(PlanTrajectory, "/robot_2/plan_trajectory")


def test_valid_request_gives_feasible_trajectory(ros, client):
    node, cli = client
    res = ros.call(cli, _request())
    assert res.success and res.reason == ""
    tr = cv.trajectory_from_msg(res.trajectory)
    assert tr.feasible and tr.delta_v_ok and tr.collision_free and tr.plume_free
    assert tr.robot_id == 2 and tr.t_start_s == 10.0
    assert tr.t_end_s == pytest.approx(10.0 + tr.flight_time_s)
    assert len(tr.impulse_times_s) >= 2 and tr.impulse_times_s[0] == pytest.approx(10.0)
    assert np.linalg.norm(tr.impulse_dv, axis=1).max() <= 0.5 + 1e-9      # eq. 12
    # the sampled path ends at the goal, and propagating the impulses reaches it too
    np.testing.assert_allclose(tr.sample_states[-1], GOAL, atol=1e-6)
    orbit = Orbit(7200000.0, 0.1)
    x, t = START.copy(), tr.impulse_times_s[0]
    for ti, dv in zip(tr.impulse_times_s, tr.impulse_dv):
        x = orbit.propagate(x, t, ti)
        x[3:] += dv
        t = ti
    np.testing.assert_allclose(x, GOAL, atol=1e-6)
    # centre clear of the obstacle by robot radius + safety margin (0.5 + 0.2 m);
    # min_clearance_m is the core's robot-body gap (robot radius subtracted)
    d = np.linalg.norm(tr.sample_states[:, :3] - [-5.0, -4.5, 0.0], axis=1) - 1.0
    assert d.min() >= 0.7 - 1e-9
    assert 0.2 - 1e-9 <= tr.min_clearance_m <= d.min() - 0.5 + 1e-6
    assert 0 < res.lower_bound_delta_v_mps <= tr.delta_v_mps + 1e-9
    assert res.feasible_count >= 1 and res.planning_time_s > 0
    assert tr.cost_j == pytest.approx(tr.delta_v_mps + 0.002 * tr.flight_time_s)
    again = cv.trajectory_from_msg(ros.call(cli, _request()).trajectory)
    np.testing.assert_array_equal(again.impulse_dv, tr.impulse_dv)      # same seed


def _huge():
    k = cv.keep_out_msg(SphereKeepOut("x", 1.0, [[50.0, 50.0, 50.0]]))
    return [k] * 65


@pytest.mark.parametrize("kw,match", [
    (dict(robot_id=3), "robot_id 3 sent to robot 2"),
    (dict(start_state=[np.nan, 0, 0, 0, 0, 0]), "start_state must be finite"),
    (dict(goal_state=[1e6, 0, 0, 0, 0, 0]), "goal_state position beyond"),
    (dict(start_time_s=-5.0), "start_time_s"),
    (dict(time_budget_s=1e9), "time_budget_s"),
    (dict(delta_v_max_mps=math.inf), "delta_v_max_mps"),
    (dict(keep_outs=_huge()), "65 keep-outs"),
    (dict(max_flight_time_s=5.0), "max_flight_time_s = 5 s is below planner.t_edge_min_s"),
])
def test_malformed_requests_refused_and_node_keeps_serving(ros, client, kw, match):
    node, cli = client
    res = ros.call(cli, _request(**kw))
    assert not res.success and match in res.reason and res.reason.startswith("invalid_request")
    assert len(res.trajectory.impulses) == 0
    assert ros.call(cli, _request()).success


def test_inconsistent_keep_out_refused(ros, client):
    node, cli = client
    req = _request()
    req.keep_outs.append(KeepOut(label="bad", radius_m=1.0, times_s=[0.0, 1.0],
                                 centers=[cv.to_point([0, 0, 0])]))
    res = ros.call(cli, req)
    assert not res.success and "2 times for 1 centres" in res.reason


def test_infeasible_request_reason_and_time_budget(ros, client):
    node, cli = client
    # the goal is inside an obstacle: the core answers with its reason code
    res = ros.call(cli, _request(keep_outs=[SphereKeepOut("o", 2.0, [GOAL[:3]])]))
    assert not res.success and res.reason.startswith("goal_in_keepout")
    # a plan that cannot finish (many solutions wanted) stops at the request's budget
    node.set_parameters([Parameter("planner.n_solutions", value=100000),
                         Parameter("planner.max_first_milestones", value=100000),
                         Parameter("planner.max_iterations", value=10**9)])
    t = time.monotonic()
    res = ros.call(cli, _request(time_budget_s=0.4))
    # the planner's own clock (planning_time_s) shows it stopped at its budget: it checks
    # the budget between steps, and a step overran by up to ~2 s on a 2-core machine at
    # load 20; the round trip only guards against a hang
    assert time.monotonic() - t < 8.0
    assert 0.3 < res.planning_time_s < 3.0


def test_executor_not_blocked_while_planning(ros, client):
    node, cli = client
    node.set_parameters([Parameter("planner.n_solutions", value=100000),
                         Parameter("planner.max_first_milestones", value=100000),
                         Parameter("planner.max_iterations", value=10**9)])
    assert cli.wait_for_service(timeout_sec=5.0)
    slow = cli.call_async(_request(time_budget_s=1.5))
    t0 = time.monotonic()
    ros.spin_until(lambda: node.requests >= 1, 5.0)
    quick = cli.call_async(_request(robot_id=7))
    assert ros.spin_until(quick.done, 5.0)
    t_quick = time.monotonic() - t0
    assert not quick.result().success and not slow.done()
    assert t_quick < 1.0
    assert ros.spin_until(slow.done, 10.0)


def test_parameter_validation(ros):
    node = _planner(ros)
    r = node.set_parameters([Parameter("planner.dt_s", value=-1.0)])[0]
    assert not r.successful and "dt_s" in r.reason
    r = node.set_parameters([Parameter("planner.t_edge_min_s", value=1000.0)])[0]
    assert not r.successful and "t_edge_min_s" in r.reason
    r = node.set_parameters([Parameter("planner.dt_s", value="fast")])[0]
    assert not r.successful
    assert not node.set_parameters([Parameter("robot_id", value=3)])[0].successful
    assert node.set_parameters([Parameter("planner.dt_s", value=0.5)])[0].successful
    assert node.planner.options.dt_s == 0.5
    with pytest.raises(UserError, match="robot_id 1 in namespace /robot_2"):
        _planner(ros, robot_id=1, namespace="robot_2")
    with pytest.raises(UserError, match="planner.*t_max_s"):
        _planner(ros, robot_id=3, namespace="robot_3", **{"planner.t_max_s": 1.0})
    with pytest.raises(UserError, match="planner.delta_v_max_mps"):
        _planner(ros, robot_id=3, namespace="robot_3", **{"planner.delta_v_max_mps": 1})


def test_body_size_and_plume_come_from_the_shared_robots_section(ros, tmp_path):
    """robots.radius_m / safety_margin_m / plume_* (/** of the config, one source with the
    coordinator and markers) set the planner's options; planner.<that field> is refused."""
    import yaml

    from truss_assembly.core.config import DEFAULT_CONFIG

    node = _planner(ros, **{"robots.radius_m": 0.8, "robots.safety_margin_m": 0.1})
    o = node.planner.options
    assert (o.robot_radius_m, o.safety_margin_m) == (0.8, 0.1)
    assert o.plume_length_m == 8.0 and o.plume_half_angle_rad == pytest.approx(0.2618)
    raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
    raw["/**/planner"]["ros__parameters"]["planner"]["robot_radius_m"] = 0.8
    bad = tmp_path / "cell.yaml"
    bad.write_text(yaml.safe_dump(raw))
    (tmp_path / "trusses").symlink_to(DEFAULT_CONFIG.parent / "trusses")
    with pytest.raises(UserError, match="planner.robot_radius_m: set robots.radius_m"):
        _planner(ros, robot_id=3, namespace="robot_3", config_file=str(bad))
