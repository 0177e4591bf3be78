"""Round-trip overhead of ``/robot_<i>/plan_trajectory`` above the planner's own time.

Starts a planner node as its own process (``python -m truss_assembly.nodes.planner``,
isolated ROS_DOMAIN_ID, localhost discovery, temporary log dir) and calls it from this
process. overhead = client round trip - ``planning_time_s`` reported by the node (the
node's whole handling time), i.e. DDS transport, (de)serialization and executor dispatch
both ways. Two client styles:

* ``spin_once``: ``call_async`` then ``executor.spin_once`` until the future is done
  (what the project's clients do);
* ``spin_until_future_complete``: rclpy 7.1.6's helper, which slows down call after call
  (done-callbacks pile up; see ../shared/notes/ros2-from-pypi.md).

Requests: a *rejected* one (wrong robot id: answered after validation only, planning time
~0.1 ms) and a *valid* paper-like transfer (depot to a site around a spherical obstacle).
Prints a Markdown table. ``--quick`` runs fewer calls.

    PYTHONPATH=. .venv/bin/python bench/plan_service_overhead.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from truss_assembly_interfaces.srv import PlanTrajectory

from truss_assembly.core.geometry import SphereKeepOut
from truss_assembly.nodes import conversions as cv

START = np.array([-8.0, -8.0, 0.0, 0, 0, 0])
GOAL = np.array([-2.0, -1.0, 0.5, 0, 0, 0])


def request(robot_id: int, seed: int) -> PlanTrajectory.Request:
    return cv.plan_request(cv.PlanRequestData(
        robot_id=robot_id, start_state=START, goal_state=GOAL, start_time_s=10.0,
        keep_outs=[SphereKeepOut("obstacle_1", 1.0, [[-5.0, -4.5, 0.0]])], seed=seed))


def measure(node, executor, client, n: int, style: str, valid: bool) -> dict:
    rtt, plan = [], []
    for k in range(n):
        req = request(1 if valid else 99, k)
        t = time.perf_counter()
        future = client.call_async(req)
        if style == "spin_once":
            while not future.done():
                executor.spin_once(timeout_sec=0.1)
        else:
            rclpy.spin_until_future_complete(node, future, executor=executor, timeout_sec=30)
        rtt.append(time.perf_counter() - t)
        res = future.result()
        assert res.success == valid, res.reason
        plan.append(res.planning_time_s)
    rtt, plan = np.array(rtt), np.array(plan)
    over = (rtt - plan) * 1e3
    tail = over[-max(1, n // 10):]
    return dict(n=n, rtt_ms=np.median(rtt) * 1e3, plan_ms=np.median(plan) * 1e3,
                over_med=np.median(over), over_p90=np.percentile(over, 90),
                over_last=np.median(tail))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer calls (CI smoke run)")
    args = ap.parse_args(argv)
    n_rej, n_val = (50, 5) if args.quick else (1000, 30)

    logdir = tempfile.mkdtemp(prefix="bench_plan_")
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_LOG_DIR=logdir)
    env.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                           "ROS_LOG_DIR")})
    proc = subprocess.Popen([sys.executable, "-m", "truss_assembly.nodes.planner", "--ros-args",
                             "-r", "__ns:=/robot_1", "-p", "robot_id:=1"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    ctx = Context()
    rclpy.init(context=ctx)
    rows = []
    try:
        node = rclpy.create_node("bench_client", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        client = node.create_client(PlanTrajectory, "/robot_1/plan_trajectory")
        if not client.wait_for_service(timeout_sec=30.0):
            raise SystemExit("planner did not come up: " + proc.stderr.read1().decode())
        measure(node, executor, client, 5, "spin_once", False)          # warm-up
        for style in ("spin_once", "spin_until_future_complete"):
            rows.append((style, "rejected", measure(node, executor, client, n_rej, style,
                                                    False)))
        rows.append(("spin_once", "valid plan", measure(node, executor, client, n_val,
                                                        "spin_once", True)))
        executor.remove_node(node)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    print(f"Planner service round trip above planning time ({platform.machine()}, "
          f"{os.cpu_count()} cores, planner in its own process, Fast DDS on loopback)\n")
    print("| client | request | calls | round trip (median) | planning_time_s (median) "
          "| overhead median | overhead p90 | overhead, last 10% of calls |")
    print("|---|---|---|---|---|---|---|---|")
    for style, kind, m in rows:
        print(f"| {style} | {kind} | {m['n']} | {m['rtt_ms']:.2f} ms | {m['plan_ms']:.2f} ms "
              f"| {m['over_med']:.2f} ms | {m['over_p90']:.2f} ms | {m['over_last']:.2f} ms |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
