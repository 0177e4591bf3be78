"""A tiny ``PlanTrajectory`` server for the cross-process transport test (not a planner).

Usage: ``python plan_trajectory_server.py SERVICE_NAME``. Prints ``READY`` once the
service exists and serves until SIGINT/SIGTERM.

The answer is computed from the request fields so the test can check that every field
crossed the process boundary: a straight-line two-impulse transfer that ignores orbital
dynamics. States [x y z vx vy vz] in m and m/s, LVLH; times in s of sim time. With flight
time T (request's ``max_flight_time_s``, 600 s when 0), positions p0, p1 and velocities
v0, v1 of the start and goal states, and v = (p1 - p0) / T:

* impulses dv1 = v - v0 at ``start_time_s`` and dv2 = v1 - v at ``start_time_s + T``;
* 5 samples at equal times, position p0 + v (t - t0), velocity v;
* ``delta_v_mps`` = ||dv1||_1 + ||dv2||_1, ``cost_j`` = delta_v + k T with k = 1e-3;
* ``min_clearance_m``: smallest sample distance to a keep-out's first centre minus its
  radius, and to an installed strut's segment minus its radius (inf when none);
* ``delta_v_ok``: every ||dv||_2 <= ``delta_v_max_mps`` (no limit when 0);
* ``success`` = ``feasible`` = delta_v_ok and min_clearance_m > 0;
* ``feasible_count`` = len(keep_outs) + len(struts); ``lower_bound_delta_v_mps`` = the seed.
"""

from __future__ import annotations

import sys
import time

import numpy as np

K_WEIGHT = 1e-3  # (m/s)/s
DEFAULT_T = 600.0  # s
N_SAMPLES = 5


def straight_line(start, goal, t0: float, flight_time: float):
    """(impulse times, impulses (2, 3), sample times (N,), sample states (N, 6))."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    v = (goal[:3] - start[:3]) / flight_time
    dv = np.array([v - start[3:], goal[3:] - v])
    times = t0 + np.linspace(0.0, flight_time, N_SAMPLES)
    pos = start[:3] + np.outer(times - t0, v)
    states = np.hstack([pos, np.tile(v, (N_SAMPLES, 1))])
    return np.array([t0, t0 + flight_time]), dv, times, states


def segment_distance(points, a, b):
    """Distance (m) from each point (N, 3) to segment a-b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    denom = float(ab @ ab)
    s = np.zeros(len(points)) if denom == 0 else np.clip((points - a) @ ab / denom, 0, 1)
    return np.linalg.norm(points - (a + np.outer(s, ab)), axis=1)


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from geometry_msgs.msg import Vector3
    from rclpy.executors import ExternalShutdownException
    from truss_assembly_interfaces.msg import Impulse
    from truss_assembly_interfaces.srv import PlanTrajectory

    argv = sys.argv[1:] if argv is None else argv
    service_name = argv[0] if argv else "/robot_1/plan_trajectory"

    def handle(request, response):
        wall0 = time.perf_counter()
        t0 = request.start_time_s
        T = request.max_flight_time_s or DEFAULT_T
        t_imp, dv, times, states = straight_line(request.start_state, request.goal_state, t0, T)
        traj = response.trajectory
        traj.header.frame_id = "lvlh"
        traj.robot_id = request.robot_id
        traj.task_index = -1
        traj.t_start_s, traj.t_end_s = t0, t0 + T
        traj.start_state = request.start_state
        traj.goal_state = request.goal_state
        traj.impulses = [Impulse(t_s=float(t), delta_v=Vector3(x=d[0], y=d[1], z=d[2]))
                         for t, d in zip(t_imp, dv.tolist(), strict=True)]
        traj.sample_times_s = times.tolist()
        traj.sample_states = states.ravel().tolist()
        traj.flight_time_s = T
        traj.delta_v_mps = float(np.abs(dv).sum())
        traj.delta_v_max_used_mps = float(np.linalg.norm(dv, axis=1).max())
        traj.k_weight = K_WEIGHT
        traj.cost_j = traj.delta_v_mps + K_WEIGHT * T
        clear = [np.inf]
        for ko in request.keep_outs:
            c = np.array([ko.centers[0].x, ko.centers[0].y, ko.centers[0].z])
            clear.append(np.linalg.norm(states[:, :3] - c, axis=1).min() - ko.radius_m)
        for st in request.struts:
            d = segment_distance(states[:, :3], [st.a.x, st.a.y, st.a.z],
                                 [st.b.x, st.b.y, st.b.z])
            clear.append(d.min() - st.radius_m)
        traj.min_clearance_m = float(min(clear))
        limit = request.delta_v_max_mps
        traj.delta_v_ok = bool(limit <= 0 or traj.delta_v_max_used_mps <= limit)
        traj.collision_free = bool(traj.min_clearance_m > 0)
        traj.plume_free = True
        traj.feasible = traj.delta_v_ok and traj.collision_free
        response.success = traj.feasible
        response.reason = "" if traj.feasible else (
            "delta-v limit exceeded" if not traj.delta_v_ok else "collision")
        response.feasible_count = len(request.keep_outs) + len(request.struts)
        response.lower_bound_delta_v_mps = float(request.seed)
        response.planning_time_s = time.perf_counter() - wall0
        return response

    rclpy.init()
    node = rclpy.create_node("test_plan_trajectory_server")
    try:
        node.create_service(PlanTrajectory, service_name, handle)
        print("READY", flush=True)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
