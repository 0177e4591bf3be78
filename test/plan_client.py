"""Client process for network tests: one PlanTrajectory call to a live planner.

Usage: ``python plan_client.py ROBOT_ID [TIMEOUT_S]``. Waits for
``/robot_<ROBOT_ID>/plan_trajectory``, sends a valid request (a short transfer in the
target LVLH frame, m and m/s, around a 1 m obstacle), spins with ``spin_once`` until the
answer arrives and prints ``RESULT success=<bool> reason=<text> impulses=<n>``. Exit status
0 when the call was answered with success, 1 when answered without, 2 on timeout.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from truss_assembly_interfaces.srv import PlanTrajectory

from truss_assembly.core.geometry import SphereKeepOut
from truss_assembly.nodes import conversions as cv


def main() -> int:
    robot = int(sys.argv[1])
    timeout = float(sys.argv[2]) if len(sys.argv) > 2 else 30.0
    rclpy.init()
    node = rclpy.create_node("plan_client")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        cli = node.create_client(PlanTrajectory, f"/robot_{robot}/plan_trajectory")
        deadline = time.monotonic() + timeout
        while not cli.service_is_ready():
            if time.monotonic() > deadline:
                print("RESULT timeout waiting for the service", flush=True)
                return 2
            ex.spin_once(timeout_sec=0.1)
        req = cv.plan_request(cv.PlanRequestData(
            robot_id=robot, start_state=np.array([-8.0, -8.0, 0, 0, 0, 0]),
            goal_state=np.array([-2.0, -1.0, 0.5, 0, 0, 0]), start_time_s=10.0,
            keep_outs=[SphereKeepOut("obstacle_1", 1.0, [[-5.0, -4.5, 0.0]])], seed=3))
        fut = cli.call_async(req)
        while not fut.done():
            if time.monotonic() > deadline:
                print("RESULT timeout waiting for the answer", flush=True)
                return 2
            ex.spin_once(timeout_sec=0.1)
        res = fut.result()
        print(f"RESULT success={res.success} reason={res.reason!r} "
              f"impulses={len(res.trajectory.impulses)}", flush=True)
        return 0 if res.success else 1
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
