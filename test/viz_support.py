"""Helpers of the replay/report/markers/zenoh tests: a run bag built from real rclpy messages,
and an isolated environment for ROS subprocesses.

:func:`write_run_bag` writes the bag a cell run leaves behind (same topics, types and QoS as
the recorder), from real ``rclpy`` messages serialized with ``rclpy.serialization``: a
two-SVE truss (two tetrahedra sharing a face, 5 nodes, 9 struts), a mission sequence, three
robots that transfer along committed impulsive trajectories and install struts one at a time
(serial strategy), ``/clock``, odometry, robot states, status and paths. Motion between
impulses is a smooth interpolated arc (not orbital dynamics: these tests check recording,
replay and plotting, not physics). Positions in m, LVLH (x radial out, y along-track,
z orbit normal); times in s since the target's periapsis passage.
"""

from __future__ import annotations

import os
import socket
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

T0 = 1000.0  # s since periapsis at which the run starts
NODES = {1: (0.0, 0.0, 0.0), 2: (4.0, 0.0, 0.0), 3: (2.0, 3.4641, 0.0), 4: (2.0, 1.1547, 3.266),
         5: (2.0, 1.1547, -3.266)}
STRUTS = {1: (1, 2), 2: (2, 3), 3: (3, 1), 4: (1, 4), 5: (2, 4), 6: (3, 4), 7: (1, 5),
          8: (2, 5), 9: (3, 5)}
SVES = [("a", "tetrahedron", [1, 2, 3, 4, 5, 6]), ("b", "tetrahedron", [7, 8, 9])]
# (strut, robot) in execution order, SVE a then b
TASKS = [(1, 1), (2, 2), (3, 1), (4, 3), (5, 2), (6, 3), (7, 1), (8, 2), (9, 3)]
DEPOTS = {1: (-10.0, -6.0, 0.0), 2: (-10.0, 0.0, 0.0), 3: (-10.0, 6.0, 0.0)}
OBSTACLE = ((-4.0, 1.0, 4.0), 1.5)  # centre m, radius m
SEPARATION_M = 2.0
INSTALL_S = 20.0
TRANSFER_S = 40.0


def site_of(strut: int) -> np.ndarray:
    a, b = STRUTS[strut]
    mid = (np.array(NODES[a]) + np.array(NODES[b])) / 2
    centre = np.mean([NODES[n] for n in NODES], axis=0)
    out = mid - centre
    return mid + 1.5 * out / np.linalg.norm(out)


@dataclass
class RunPlan:
    """Times (s) of every transfer and install of the synthetic run."""

    transfers: list = field(default_factory=list)  # (robot, task, t0, t1, p0, p1)
    installs: list = field(default_factory=list)  # (robot, task, strut, t0, t1)
    end_s: float = 0.0


def plan_run() -> RunPlan:
    """Serial installs: a robot transfers (40 s) while the previous strut is installed, then
    installs (20 s) after the previous install ends."""
    plan = RunPlan()
    pos = {r: np.array(p) for r, p in DEPOTS.items()}
    free = dict.fromkeys(DEPOTS, T0)
    install_end = T0
    for index, (strut, robot) in enumerate(TASKS):
        t0 = free[robot]
        t1 = t0 + TRANSFER_S
        goal = site_of(strut)
        plan.transfers.append((robot, index, t0, t1, pos[robot].copy(), goal))
        start = max(t1, install_end)
        plan.installs.append((robot, index, strut, start, start + INSTALL_S))
        install_end = start + INSTALL_S
        free[robot] = install_end
        pos[robot] = goal
    plan.end_s = install_end + 5.0
    return plan


def arc(p0, p1, t0, t1, t):
    """Position on a bulged arc from p0 (t0) to p1 (t1), m; constant outside."""
    s = np.clip((np.asarray(t) - t0) / (t1 - t0), 0.0, 1.0)[..., None]
    smooth = s * s * (3 - 2 * s)
    bulge = np.array([0.0, 0.0, 2.5]) * np.sin(np.pi * smooth)
    return p0 + (p1 - p0) * smooth + bulge


def robot_position(plan: RunPlan, robot: int, t: float) -> np.ndarray:
    pos = np.array(DEPOTS[robot])
    for r, _i, t0, t1, p0, p1 in plan.transfers:
        if r != robot or t < t0:
            continue
        pos = arc(p0, p1, t0, t1, min(t, t1))
    return pos


def write_run_bag(bag_dir: Path, *, dt: float = 1.0, cell_config_text: str | None = None,
                  with_markers: bool = True) -> dict:
    """Write the synthetic run into ``bag_dir`` (must not exist). Returns
    ``{topic: [cdr bytes, ...]}`` of what was written, in order."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Point, PoseStamped, Vector3
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from rosgraph_msgs.msg import Clock
    from truss_assembly_interfaces.msg import (
        AssemblyStatus,
        AssemblyTask,
        Impulse,
        MissionSequence,
        RobotState,
        Sve,
        Trajectory,
        Truss,
    )

    from truss_assembly import bag as tbag

    def stamp(t: float) -> Time:
        ns = int(round(t * 1e9))
        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    plan = plan_run()
    written: dict[str, list[bytes]] = {}
    custom = {tbag.CUSTOM_CELL_NAME: "test_cell"}
    if cell_config_text is not None:
        custom[tbag.CUSTOM_CELL_CONFIG] = cell_config_text
    writer = tbag.BagWriter(bag_dir, custom_data=custom)
    robots = sorted(DEPOTS)
    latched = tbag.latched_bag_qos()
    with writer:
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock", tbag.bag_qos(depth=1))
        writer.add_topic("/truss/model", "truss_assembly_interfaces/msg/Truss", latched)
        writer.add_topic("/assembly/sequence", "truss_assembly_interfaces/msg/MissionSequence",
                         latched)
        writer.add_topic("/assembly/status", "truss_assembly_interfaces/msg/AssemblyStatus",
                         tbag.bag_qos())
        for r in robots:
            writer.add_topic(f"/robot_{r}/odom", "nav_msgs/msg/Odometry", tbag.bag_qos())
            writer.add_topic(f"/robot_{r}/state", "truss_assembly_interfaces/msg/RobotState",
                             tbag.bag_qos())
            writer.add_topic(f"/robot_{r}/trajectory",
                             "truss_assembly_interfaces/msg/Trajectory", tbag.bag_qos())
            writer.add_topic(f"/robot_{r}/path", "nav_msgs/msg/Path", tbag.bag_qos())
        if with_markers:
            writer.add_topic("/visualization/markers", "visualization_msgs/msg/MarkerArray",
                             tbag.bag_qos())

        def put(topic: str, t: float, msg) -> None:
            data = writer.write_message(topic, int(round(t * 1e9)), msg)
            written.setdefault(topic, []).append(data)

        truss = Truss(name="test_truss", strut_radius_m=0.1)
        truss.header.frame_id = "lvlh"
        truss.header.stamp = stamp(T0)
        truss.node_ids = list(NODES)
        truss.node_positions = [Point(x=p[0], y=p[1], z=p[2]) for p in NODES.values()]
        truss.strut_ids = list(STRUTS)
        truss.strut_node_a = [a for a, _ in STRUTS.values()]
        truss.strut_node_b = [b for _, b in STRUTS.values()]
        truss.strut_sites = [Point(x=s[0], y=s[1], z=s[2]) for s in map(site_of, STRUTS)]
        truss.sves = [Sve(id=i, type=k, strut_ids=s, crew_size=2) for i, k, s in SVES]
        truss.crew_sve_types = ["tetrahedron", "pyramid"]
        truss.crew_sizes = [2, 3]
        put("/truss/model", T0, truss)

        seq = MissionSequence(sequence_id=1, truss_name="test_truss", solver="aco", seed=1,
                              sve_order=["a", "b"], robot_ids=robots, iterations=100,
                              best_iteration=42, evaluations=1500, runtime_s=0.8)
        seq.header.stamp = stamp(T0)
        sve_of = {s: i for i, _k, ss in SVES for s in ss}
        for (robot, index, t0, t1, _p0, _p1), (_r, _i, strut, s0, s1) in zip(
                plan.transfers, plan.installs):
            site = site_of(strut)
            seq.tasks.append(AssemblyTask(
                index=index, strut_id=strut, sve_id=sve_of[strut], robot_id=robot,
                direction=1 if index % 2 == 0 else -1,
                site=Point(x=site[0], y=site[1], z=site[2]), planned_start_s=s0 - T0,
                planned_transfer_s=t1 - t0, planned_duration_s=s1 - s0))
        seq.assembly_time_s = plan.installs[-1][4] - T0
        seq.best_cost_s = seq.assembly_time_s
        put("/assembly/sequence", T0, seq)

        # committed trajectories, 3 impulses each, published at departure
        events: list[tuple[float, str, object]] = []
        for n, (robot, index, t0, t1, p0, p1) in enumerate(plan.transfers):
            times = np.linspace(t0, t1, 21)
            pos = arc(p0, p1, t0, t1, times)
            vel = np.gradient(pos, times, axis=0)
            traj = Trajectory(robot_id=robot, task_index=index, t_start_s=t0, t_end_s=t1,
                              flight_time_s=t1 - t0, k_weight=0.001, feasible=True,
                              delta_v_ok=True, collision_free=True, plume_free=True,
                              min_clearance_m=0.8 + 0.05 * n)
            traj.header.frame_id = "lvlh"
            traj.header.stamp = stamp(t0)
            traj.start_state = [*p0, 0.0, 0.0, 0.0]
            traj.goal_state = [*p1, 0.0, 0.0, 0.0]
            burns = [(t0, vel[0]), (t0 + 0.5 * (t1 - t0), vel[10] - vel[9]), (t1, -vel[-1])]
            traj.impulses = [Impulse(t_s=t, delta_v=Vector3(x=float(d[0]), y=float(d[1]),
                                                             z=float(d[2])))
                             for t, d in burns]
            dv1 = [float(np.abs(d).sum()) for _, d in burns]
            traj.delta_v_mps = float(sum(dv1))
            traj.delta_v_max_used_mps = float(max(np.linalg.norm(d) for _, d in burns))
            traj.cost_j = traj.delta_v_mps + traj.k_weight * traj.flight_time_s
            traj.sample_times_s = times.tolist()
            traj.sample_states = np.hstack([pos, vel]).ravel().tolist()
            events.append((t0, f"/robot_{robot}/trajectory", traj))
            path = PathMsg()
            path.header.frame_id = "lvlh"
            path.header.stamp = stamp(t0)
            for t, p in zip(times, pos):
                ps = PoseStamped()
                ps.header.frame_id = "lvlh"
                ps.header.stamp = stamp(float(t))
                ps.pose.position = Point(x=p[0], y=p[1], z=p[2])
                ps.pose.orientation.w = 1.0
                path.poses.append(ps)
            events.append((t0, f"/robot_{robot}/path", path))

        spent = dict.fromkeys(robots, 0.0)
        nimp = dict.fromkeys(robots, 0)
        traj_by_robot = {}
        committed = []
        min_sep = np.inf
        ticks = np.arange(T0, plan.end_s + 1e-9, dt)
        ev = 0
        events.sort(key=lambda e: e[0])
        for t in ticks:
            while ev < len(events) and events[ev][0] <= t:
                _, topic, msg = events[ev]
                put(topic, t, msg)
                if isinstance(msg, Trajectory):
                    traj_by_robot[msg.robot_id] = msg
                    committed.append(msg)
                ev += 1
            put("/clock", t, Clock(clock=stamp(t)))
            positions = {}
            for r in robots:
                p = robot_position(plan, r, t)
                p_next = robot_position(plan, r, t + 1e-3)
                v = (p_next - p) / 1e-3
                positions[r] = p
                mode, task, strut = RobotState.MODE_IDLE, -1, 0
                for rr, i, t0, t1, _a, _b in plan.transfers:
                    if rr == r and t0 <= t < t1:
                        mode, task, strut = RobotState.MODE_TRANSFERRING, i, TASKS[i][0]
                for rr, i, s, s0, s1 in plan.installs:
                    if rr == r and s0 <= t < s1:
                        mode, task, strut = RobotState.MODE_ASSEMBLING, i, s
                    elif rr == r and mode == RobotState.MODE_IDLE and \
                            plan.transfers[i][3] <= t < s0:
                        mode, task, strut = RobotState.MODE_HOLDING, i, s
                spent[r] = sum(float(x.delta_v_mps) for x in committed if x.robot_id == r)
                nimp[r] = sum(len(x.impulses) for x in committed if x.robot_id == r)
                state = RobotState(robot_id=r, mode=mode, current_task=task,
                                   current_strut=strut, delta_v_spent_mps=spent[r],
                                   impulses_applied=nimp[r])
                state.header.frame_id = "lvlh"
                state.header.stamp = stamp(t)
                state.state = [*p, *v]
                put(f"/robot_{r}/state", t, state)
                odom = Odometry()
                odom.header.frame_id = "lvlh"
                odom.header.stamp = stamp(t)
                odom.child_frame_id = f"robot_{r}"
                odom.pose.pose.position = Point(x=p[0], y=p[1], z=p[2])
                odom.pose.pose.orientation.w = 1.0
                odom.twist.twist.linear = Vector3(x=v[0], y=v[1], z=v[2])
                put(f"/robot_{r}/odom", t, odom)
            for i in robots:
                for j in robots:
                    if i < j:
                        min_sep = min(min_sep, float(np.linalg.norm(positions[i] - positions[j])))
            done = [s for _r, _i, s, _s0, s1 in plan.installs if s1 <= t]
            active = [(r, i, s) for r, i, s, s0, s1 in plan.installs if s0 <= t < s1]
            status = AssemblyStatus(sequence_id=1, phase="done" if len(done) == len(TASKS)
                                    else "executing", struts_total=len(TASKS),
                                    assembled_strut_ids=done,
                                    active_task=active[0][1] if active else -1,
                                    active_strut=active[0][2] if active else 0,
                                    active_robot=active[0][0] if active else 0,
                                    min_separation_m=min_sep, min_obstacle_clearance_m=0.8,
                                    total_delta_v_mps=float(sum(spent.values())))
            status.header.stamp = stamp(t)
            put("/assembly/status", t, status)
            if with_markers and abs((t - T0) % 10.0) < 1e-9:
                from truss_assembly.nodes.markers import MarkerOptions, build_markers

                keep_outs = [_keep_out()]
                arr = build_markers(truss, status=status,
                                    robot_states=[_state_msg(r, positions[r], t)
                                                  for r in robots],
                                    trajectories=list(traj_by_robot.values()),
                                    keep_outs=keep_outs, now_s=float(t),
                                    options=MarkerOptions())
                put("/visualization/markers", t, arr)
    return written


def _keep_out():
    from geometry_msgs.msg import Point
    from truss_assembly_interfaces.msg import KeepOut

    (x, y, z), r = OBSTACLE
    return KeepOut(label="obstacle_1", radius_m=r, centers=[Point(x=x, y=y, z=z)])


def _state_msg(robot: int, p, t: float):
    from truss_assembly_interfaces.msg import RobotState

    s = RobotState(robot_id=robot)
    s.state = [float(p[0]), float(p[1]), float(p[2]), 0.0, 0.0, 0.0]
    s.header.frame_id = "lvlh"
    return s


CELL_CONFIG_TEXT = f"""\
/**:
  ros__parameters:
    cell:
      name: test_cell
      num_robots: 3
coordinator:
  ros__parameters:
    min_separation_m: {SEPARATION_M}
    obstacles:
      centers: [{OBSTACLE[0][0]}, {OBSTACLE[0][1]}, {OBSTACLE[0][2]}]
      radii: [{OBSTACLE[1]}]
"""


# --------------------------------------------------------------------------- ROS isolation


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ros_env(domain_id: int, log_dir: str | None = None) -> dict:
    """Environment for an isolated ROS subprocess: own domain, localhost discovery, temp
    log folder, this worktree on PYTHONPATH."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_LOG_DIR"] = log_dir or tempfile.mkdtemp(prefix="viz_roslog_")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["PYTHONUNBUFFERED"] = "1"
    return env
