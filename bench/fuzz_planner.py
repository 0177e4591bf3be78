"""Fuzz a live planner process with randomized PlanTrajectory requests.

Starts ``truss_assembly.nodes.planner`` (robot 1) in an isolated DDS domain (localhost
discovery), sends ``--requests`` requests drawn from ``np.random.default_rng(--seed)``
(~30 % valid short transfers, the rest with NaN/inf, out-of-range values, unknown robot
ids, empty/huge/malformed keep-out lists, wild struts; see ``test/fuzz_support.py``) one
at a time, and checks each answer (well-formed, consistent, round trip bounded). Prints
Markdown tables for docs/benchmarks.md (method: docs/reliability.md). States in m, m/s, LVLH.

    python bench/fuzz_planner.py [--requests 10000] [--quick] [--seed 0]

``--quick``: 1000 requests (start times up to 1e300 s included: the node refuses those
beyond ``request.max_start_time_s``). Needs the ROS
venv (``make install interfaces``).
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parent / "test"))

import fuzz_support as fz  # noqa: E402
from ros_helpers import Processes, allocate_domain_id, isolated_ros_env  # noqa: E402

from truss_assembly.machine import cpu_name  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=10000)
    ap.add_argument("--quick", action="store_true", help="1000 requests")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    n = 1000 if args.quick else args.requests
    import rclpy

    rng = np.random.default_rng(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix="fuzz_planner_"))
    (tmp / "ros_log").mkdir()
    problems: list[str] = []
    lat = []
    outcome = Counter()
    reasons = Counter()
    crashed = ""
    with allocate_domain_id(random.Random(os.getpid()).randint(0, 100)) as domain:
        env = fz.planner_env(isolated_ros_env(domain, tmp / "ros_log"))
        for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
            os.environ[k] = env[k]
        procs = Processes(env, tmp)
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        client = None
        t_start = time.perf_counter()
        try:
            proc = procs.start(fz.planner_argv(), name="planner")
            client = fz.Client(ctx)
            if not client.wait(60.0):
                print("planner did not come up:\n" + proc.output(), file=sys.stderr)
                return 1
            for i in range(n):
                spec = fz.random_spec(rng)
                res, latency = client.call(fz.build_request(spec), timeout_s=30.0)
                if proc.poll() is not None:
                    crashed = f"request {i}: planner exited ({proc.poll()})"
                    break
                if res is None:
                    problems.append(f"request {i}: no answer in 30 s")
                    continue
                lat.append(latency)
                outcome["success" if res.success else "refused"] += 1
                if not res.success:
                    reasons[res.reason.split(":")[0]] += 1
                for p in fz.check_response(spec, res, latency):
                    problems.append(f"request {i}: {p}")
        finally:
            wall = time.perf_counter() - t_start
            if client is not None:
                client.close()
            ctx.try_shutdown()
            procs.close()
    lat = np.array(lat) if lat else np.zeros(1)
    print(f"Machine: {cpu_name()}, {os.cpu_count()} logical CPUs (shared), Python "
          f"{platform.python_version()}; planner.time_budget_s = {fz.CONFIGURED_BUDGET_S} s, "
          f"valid requests' budgets 0.02-0.08 s; seed {args.seed}.\n")
    print("| requests sent | answered | success | refused | ill-formed/inconsistent | "
          "crashes | wall time |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    answered = outcome["success"] + outcome["refused"]
    print(f"| {n if not crashed else answered + 1} | {answered} | {outcome['success']} | "
          f"{outcome['refused']} | {len(problems)} | {1 if crashed else 0} | {wall:.1f} s |")
    print("\n| round trip (s) | median | p99 | max |\n|---|---:|---:|---:|")
    print(f"| all requests | {np.median(lat):.4f} | {np.percentile(lat, 99):.4f} | "
          f"{lat.max():.4f} |")
    print("\n| refusal reason | count |\n|---|---:|")
    for r, c in reasons.most_common():
        print(f"| {r or '(empty)'} | {c} |")
    if crashed:
        print(f"\nCRASH: {crashed}")
    for p in problems[:20]:
        print(f"- {p}")
    return 1 if (problems or crashed) else 0


if __name__ == "__main__":
    sys.exit(main())
