"""RViz markers: struts installed vs pending, robots, keep-outs, trajectories, plume cones."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("truss_assembly_interfaces.msg")

pytestmark = pytest.mark.ros


def _inputs():
    from geometry_msgs.msg import Point, Vector3
    from truss_assembly_interfaces.msg import (
        AssemblyStatus,
        Impulse,
        KeepOut,
        RobotState,
        Trajectory,
        Truss,
    )

    truss = Truss(name="t", node_ids=[1, 2, 3], strut_ids=[1, 2, 3], strut_node_a=[1, 2, 3],
                  strut_node_b=[2, 3, 1], strut_radius_m=0.1)
    truss.node_positions = [Point(x=0.0), Point(x=4.0), Point(y=3.0)]
    status = AssemblyStatus(assembled_strut_ids=[1], active_strut=2, struts_total=3)
    states = []
    for rid, y in ((1, -5.0), (2, 5.0)):
        s = RobotState(robot_id=rid)
        s.state = [1.0, y, 0.0, 0.0, 0.0, 0.0]
        states.append(s)
    traj = Trajectory(robot_id=2, t_start_s=100.0, t_end_s=110.0)
    traj.sample_times_s = [100.0, 105.0, 110.0]
    traj.sample_states = [0.0, 0, 0, 0, 0, 0, 1.0, 1, 0, 0, 0, 0, 2.0, 2, 0, 0, 0, 0]
    traj.impulses = [Impulse(t_s=100.0, delta_v=Vector3(x=0.1)),
                     Impulse(t_s=110.0, delta_v=Vector3(x=-0.1))]
    static = KeepOut(label="obstacle_1", radius_m=1.5, centers=[Point(x=-4.0, z=4.0)])
    moving = KeepOut(label="robot_3", radius_m=2.0, times_s=[100.0, 110.0],
                     centers=[Point(x=0.0), Point(x=10.0)])
    return truss, status, states, [traj], [static, moving]


def _by_ns(arr):
    out = {}
    for m in arr.markers:
        out.setdefault(m.ns, []).append(m)
    return out


def test_markers_content_and_frame():
    from visualization_msgs.msg import Marker

    from truss_assembly.nodes.markers import MarkerOptions, build_markers

    truss, status, states, trajs, kos = _inputs()
    arr = build_markers(truss, status=status, robot_states=states, trajectories=trajs,
                        keep_outs=kos, now_s=102.0, options=MarkerOptions(plume_show_s=3.0))
    assert arr.markers[0].action == Marker.DELETEALL
    assert all(m.header.frame_id == "lvlh" for m in arr.markers)
    ns = _by_ns(arr)
    installed, pending, active = (ns["struts_installed"][0], ns["struts_pending"][0],
                                  ns["strut_active"][0])
    assert [(p.x, p.y) for p in installed.points] == [(0.0, 0.0), (4.0, 0.0)]  # strut 1
    assert [(p.x, p.y) for p in active.points] == [(4.0, 0.0), (0.0, 3.0)]  # strut 2
    assert [(p.x, p.y) for p in pending.points] == [(0.0, 3.0), (0.0, 0.0)]  # strut 3
    assert installed.scale.x == pytest.approx(0.2)
    assert sorted(m.id for m in ns["robots"]) == [1, 2]
    assert {m.text for m in ns["robot_labels"]} == {"robot_1", "robot_2"}
    keep = {m.text: m for m in ns["keep_outs"]}
    assert keep["obstacle_1"].scale.x == pytest.approx(3.0)
    assert keep["robot_3"].pose.position.x == pytest.approx(2.0)  # moving: interpolated
    assert len(ns["trajectories"][0].points) == 3
    # only the burn at 100 s is within 3 s of now = 102 s; its cone opens along -dv (-x)
    (cone,) = ns["plumes"]
    pts = np.array([[p.x, p.y, p.z] for p in cone.points])
    assert len(pts) % 3 == 0 and len(pts) == 6 * MarkerOptions().cone_segments
    apex = pts[0]
    np.testing.assert_allclose(apex, [0.0, 0.0, 0.0], atol=1e-12)
    axis = pts[1:].mean(axis=0) - apex
    assert axis[0] < 0 and abs(axis[1]) < 1e-9 and abs(axis[2]) < 1e-9
    half = max(math.atan2(np.hypot(p[1], p[2]), -p[0]) for p in pts[1:] if p[0] < -1e-9)
    assert half == pytest.approx(MarkerOptions().plume_half_angle_rad, rel=1e-6)


def test_no_plume_far_from_burns_and_empty_inputs():
    from truss_assembly.nodes.markers import MarkerOptions, build_markers

    truss, status, states, trajs, kos = _inputs()
    arr = build_markers(truss, status=status, robot_states=states, trajectories=trajs,
                        keep_outs=kos, now_s=105.0, options=MarkerOptions(plume_show_s=2.0))
    assert "plumes" not in _by_ns(arr)
    arr = build_markers(None)
    assert len(arr.markers) == 1  # only DELETEALL


def test_markers_node_publishes(monkeypatch, tmp_path):
    """The markers node subscribes to the cell's topics and publishes the array -- once sim
    time runs (nothing before the first /clock), with the keep-outs of its parameters."""
    import os
    import time

    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from truss_assembly_interfaces.msg import AssemblyStatus, RobotState, Truss
    from visualization_msgs.msg import MarkerArray
    from viz_support import ros_env

    from truss_assembly.nodes.markers import MarkersNode

    env = ros_env(60 + (os.getpid() + 13) % 100, str(tmp_path))
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = MarkersNode(context=ctx, parameter_overrides=[
            Parameter("markers.rate_hz", value=20.0), Parameter("use_sim_time", value=True),
            Parameter("keep_outs.centers_m", value=[-4.0, 1.0, 4.0]),
            Parameter("keep_outs.radii_m", value=[1.5])])
        peer = rclpy.create_node("markers_peer", context=ctx)
        truss, status, states, _t, _k = _inputs()
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        peer.create_publisher(Truss, "/truss/model", latched).publish(truss)
        st_pub = peer.create_publisher(AssemblyStatus, "/assembly/status", 10)
        rs_pub = peer.create_publisher(RobotState, "/robot_2/state", 10)
        got = []
        peer.create_subscription(MarkerArray, "/visualization/markers", got.append, 10)
        clock = peer.create_publisher(Clock, "/clock", 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(peer)
        quiet = time.monotonic() + 0.5           # 10 periods without sim time: nothing
        while time.monotonic() < quiet:
            st_pub.publish(status)
            ex.spin_once(timeout_sec=0.05)
        assert got == []
        deadline = time.monotonic() + 10
        t_sim = 100.0
        while time.monotonic() < deadline:
            t_sim += 1.0
            clock.publish(Clock(clock=Time(sec=int(t_sim))))
            st_pub.publish(status)
            rs_pub.publish(states[1])
            ex.spin_once(timeout_sec=0.05)
            if got and {"robots", "struts_installed", "keep_outs"} <= set(_by_ns(got[-1])):
                break
        ns = _by_ns(got[-1])
        assert got[-1].markers[0].header.stamp.sec > 100     # stamped with sim time
        assert [m.id for m in ns["robots"]] == [2]
        assert ns["keep_outs"][0].scale.x == pytest.approx(3.0)
        assert len(ns["struts_installed"][0].points) == 2
        node.destroy_node()
        peer.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
