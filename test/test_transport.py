"""A ``PlanTrajectory`` call between two separate processes over DDS.

The server is test/plan_trajectory_server.py started as its own process in an isolated
ROS domain (``ros_processes``); the client runs in this process in its own rclpy context
(``rclpy_context``). The expected answer is recomputed here from the request fields.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from ros_helpers import require_ros, spin_until_done

pytestmark = pytest.mark.ros
require_ros()

SERVER = Path(__file__).with_name("plan_trajectory_server.py")
SERVICE = "/robot_2/plan_trajectory"


def _request(delta_v_max_mps: float):
    from geometry_msgs.msg import Point
    from truss_assembly_interfaces.msg import Capsule, KeepOut
    from truss_assembly_interfaces.srv import PlanTrajectory

    return PlanTrajectory.Request(
        robot_id=2,
        start_state=[10.0, -5.0, 2.0, 0.01, -0.02, 0.0],
        goal_state=[-4.0, 25.0, 3.5, 0.0, 0.0, 0.0],
        start_time_s=1234.5,
        max_flight_time_s=800.0,
        delta_v_max_mps=delta_v_max_mps,
        keep_outs=[KeepOut(label="obstacle_1", radius_m=1.5, times_s=[],
                           centers=[Point(x=30.0, y=30.0, z=30.0)]),
                   KeepOut(label="robot_3", radius_m=2.0, times_s=[1234.5, 1300.0],
                           centers=[Point(x=-20.0, y=0.0, z=0.0),
                                    Point(x=-21.0, y=0.0, z=0.0)])],
        struts=[Capsule(a=Point(x=0.0, y=40.0, z=0.0), b=Point(x=5.0, y=40.0, z=0.0),
                        radius_m=0.1)],
        time_budget_s=2.0,
        seed=77,
    )


def _expected(req):
    start, goal = np.array(req.start_state), np.array(req.goal_state)
    T = req.max_flight_time_s
    v = (goal[:3] - start[:3]) / T
    dv = np.array([v - start[3:], goal[3:] - v])
    times = req.start_time_s + np.linspace(0.0, T, 5)
    pos = start[:3] + np.outer(times - req.start_time_s, v)
    clear = [np.linalg.norm(pos - [30.0, 30.0, 30.0], axis=1).min() - 1.5,
             np.linalg.norm(pos - [-20.0, 0.0, 0.0], axis=1).min() - 2.0]
    s = np.clip((pos[:, 0] - 0.0) / 5.0, 0.0, 1.0)  # strut along x at y=40, z=0
    clear.append(np.linalg.norm(pos - np.column_stack([5.0 * s, np.full(5, 40.0),
                                                       np.zeros(5)]), axis=1).min() - 0.1)
    return dv, times, np.hstack([pos, np.tile(v, (5, 1))]), min(clear)


def _check(resp, req, feasible: bool):
    dv, times, states, clearance = _expected(req)
    traj = resp.trajectory
    assert resp.success is feasible and traj.feasible is feasible
    assert resp.reason == ("" if feasible else "delta-v limit exceeded")
    assert traj.robot_id == 2 and traj.header.frame_id == "lvlh"
    assert_allclose(traj.start_state, req.start_state)
    assert_allclose(traj.goal_state, req.goal_state)
    assert_allclose([traj.t_start_s, traj.t_end_s], [1234.5, 2034.5])
    assert [i.t_s for i in traj.impulses] == [1234.5, 2034.5]
    assert_allclose([[i.delta_v.x, i.delta_v.y, i.delta_v.z] for i in traj.impulses], dv,
                    rtol=1e-12)
    assert_allclose(traj.sample_times_s, times)
    assert_allclose(np.reshape(traj.sample_states, (-1, 6)), states, rtol=1e-12, atol=1e-12)
    assert traj.delta_v_mps == pytest.approx(np.abs(dv).sum(), rel=1e-12)
    assert traj.delta_v_max_used_mps == pytest.approx(np.linalg.norm(dv, axis=1).max())
    assert traj.cost_j == pytest.approx(traj.delta_v_mps + 1e-3 * 800.0)
    assert traj.min_clearance_m == pytest.approx(clearance)
    assert traj.delta_v_ok is feasible
    assert traj.collision_free is True
    assert resp.feasible_count == 3  # two keep-outs + one strut arrived
    assert resp.lower_bound_delta_v_mps == 77.0  # the seed, echoed
    assert resp.planning_time_s >= 0.0


def test_plan_trajectory_between_processes(ros_processes, rclpy_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from truss_assembly_interfaces.srv import PlanTrajectory

    server = ros_processes.start([sys.executable, str(SERVER), SERVICE], name="server")
    assert server.wait_for_output("READY", timeout_s=60), server.output()

    node = rclpy.create_node("test_plan_trajectory_client", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    try:
        client = node.create_client(PlanTrajectory, SERVICE)
        assert client.wait_for_service(timeout_sec=60), \
            "service not discovered\n" + server.output()
        for limit, feasible in ((1.0, True), (0.01, False)):
            req = _request(limit)
            resp = spin_until_done(executor, client.call_async(req), timeout_s=30)
            _check(resp, req, feasible)
        assert server.poll() is None, server.output()
    finally:
        executor.shutdown()
        node.destroy_node()
