"""Shared pieces of the planner fuzz test (test/test_fuzz_planner.py) and bench
(bench/fuzz_planner.py): request specs, the live planner process, response checks.

A *spec* is a plain dict describing one PlanTrajectory request (states in m and m/s,
target LVLH; times in s since periapsis): ``robot_id``, ``start`` (6), ``goal`` (6),
``t0``, ``t_max``, ``dv_max``, ``budget``, ``seed``, ``keep_outs`` [(label, radius,
times, centres)], ``struts`` [(a, b, radius)] -- any float may be NaN/inf or out of range.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ROBOT_ID = 1
#: planner.time_budget_s of the fuzzed planner (s): the budget of requests that send 0
CONFIGURED_BUDGET_S = 0.2
#: round-trip bound (s) = LATENCY_FACTOR * effective budget + LATENCY_SLACK_S
LATENCY_FACTOR = 2.0
LATENCY_SLACK_S = 2.0


def planner_argv() -> list[str]:
    return [sys.executable, "-m", "truss_assembly.nodes.planner", "--ros-args",
            "-p", f"robot_id:={ROBOT_ID}", "-r", f"__ns:=/robot_{ROBOT_ID}",
            "-p", f"planner.time_budget_s:={CONFIGURED_BUDGET_S}"]


def planner_env(base: dict) -> dict:
    env = dict(base)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    return env


def build_request(spec: dict):
    from geometry_msgs.msg import Point
    from truss_assembly_interfaces.msg import Capsule, KeepOut
    from truss_assembly_interfaces.srv import PlanTrajectory

    def pt(v):
        return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    return PlanTrajectory.Request(
        robot_id=int(spec["robot_id"]),
        start_state=np.asarray(spec["start"], dtype=np.float64),
        goal_state=np.asarray(spec["goal"], dtype=np.float64),
        start_time_s=float(spec["t0"]), max_flight_time_s=float(spec["t_max"]),
        delta_v_max_mps=float(spec["dv_max"]),
        keep_outs=[KeepOut(label=str(lab), radius_m=float(r), times_s=[float(t) for t in ts],
                           centers=[pt(c) for c in cs]) for lab, r, ts, cs in spec["keep_outs"]],
        struts=[Capsule(a=pt(a), b=pt(b), radius_m=float(r)) for a, b, r in spec["struts"]],
        time_budget_s=float(spec["budget"]), seed=int(spec["seed"]))


def obviously_invalid(spec: dict) -> str:
    """Why the request must be refused whatever the planner does ('' if not obvious)."""
    if spec["robot_id"] != ROBOT_ID:
        return "robot id"
    vals = list(spec["start"]) + list(spec["goal"]) + [spec["t0"], spec["t_max"],
                                                       spec["dv_max"], spec["budget"]]
    if not all(math.isfinite(v) for v in vals):
        return "non-finite"
    if min(spec["t_max"], spec["dv_max"], spec["budget"]) < 0:
        return "negative limit"
    for _, r, ts, cs in spec["keep_outs"]:
        if not math.isfinite(r) or r < 0 or (ts and len(ts) != len(cs)) or not cs:
            return "bad keep-out"
    return ""


def effective_budget(spec: dict) -> float:
    b = spec["budget"]
    return b if (math.isfinite(b) and 0 < b <= 60.0) else CONFIGURED_BUDGET_S


def check_response(spec: dict, res, latency_s: float) -> list[str]:
    """Problems with one answer (empty = well-formed, in time, consistent)."""
    bad = []
    if not isinstance(res.success, bool) or not isinstance(res.reason, str):
        return ["success/reason of the wrong type"]
    bound = LATENCY_FACTOR * effective_budget(spec) + LATENCY_SLACK_S
    if not latency_s <= bound:
        bad.append(f"round trip {latency_s:.2f} s > {bound:.2f} s")
    if not (math.isfinite(res.planning_time_s) and res.planning_time_s >= 0):
        bad.append(f"planning_time_s {res.planning_time_s}")
    why = obviously_invalid(spec)
    tr = res.trajectory
    if res.success:
        if why:
            bad.append(f"accepted an invalid request ({why})")
        if res.reason != "":
            bad.append("success with a reason")
        if len(tr.impulses) < 1 or tr.robot_id != ROBOT_ID or not tr.feasible:
            bad.append("success without a feasible trajectory of this robot")
        nums = [tr.t_start_s, tr.t_end_s, tr.flight_time_s, tr.delta_v_mps, tr.cost_j,
                *tr.start_state, *tr.goal_state, *tr.sample_times_s, *tr.sample_states]
        nums += [v for im in tr.impulses for v in (im.t_s, im.delta_v.x, im.delta_v.y,
                                                   im.delta_v.z)]
        if not all(math.isfinite(v) for v in nums):
            bad.append("non-finite numbers in a successful trajectory")
        if len(tr.sample_states) != 6 * len(tr.sample_times_s):
            bad.append("sample_states not 6 per sample time")
        if abs(tr.t_start_s - spec["t0"]) > 1e-6:
            bad.append("trajectory does not start at start_time_s")
        lim = spec["dv_max"] if spec["dv_max"] > 0 else 0.5
        for im in tr.impulses:
            if math.sqrt(im.delta_v.x ** 2 + im.delta_v.y ** 2 + im.delta_v.z ** 2) > lim + 1e-9:
                bad.append("impulse above delta_v_max")
                break
    else:
        if not res.reason:
            bad.append("failure without a reason")
        if why and not res.reason.startswith("invalid_request"):
            bad.append(f"invalid request ({why}) refused with reason {res.reason[:60]!r}")
    return bad


def valid_spec(rng: np.random.Generator) -> dict:
    """A request the planner should normally solve (short transfer, few keep-outs)."""
    start = np.r_[rng.uniform(-30, 30, 3), 0, 0, 0]
    goal = np.r_[start[:3] + rng.uniform(-20, 20, 3), 0, 0, 0]
    kos = []
    for i in range(int(rng.integers(0, 3))):
        c = 0.5 * (start[:3] + goal[:3]) + rng.uniform(-6, 6, 3)
        if min(np.linalg.norm(c - start[:3]), np.linalg.norm(c - goal[:3])) > 4.0:
            kos.append((f"obstacle_{i}", float(rng.uniform(0.5, 2.0)), [], [c]))
    return dict(robot_id=ROBOT_ID, start=start, goal=goal, t0=float(rng.uniform(0, 6000)),
                t_max=0.0, dv_max=0.0, budget=float(rng.uniform(0.02, 0.08)),
                seed=int(rng.integers(0, 2**32)), keep_outs=kos, struts=[])


SPECIAL = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -0.0, 1e-300, -1.0, 5e3, -5e3]


def random_spec(rng: np.random.Generator) -> dict:
    """A random request: ~30 % valid, the rest with one or more bad parts."""
    spec = valid_spec(rng)
    if rng.random() < 0.3:
        return spec

    def wild():
        return float(rng.choice(SPECIAL)) if rng.random() < 0.5 else float(rng.normal(0, 1e3))

    for _ in range(int(rng.integers(1, 4))):
        part = rng.integers(0, 9)
        if part == 0:
            spec["robot_id"] = int(rng.choice([0, 2, 7, 2**32 - 1]))
        elif part == 1:
            spec["start"] = spec["start"].copy()
            spec["start"][rng.integers(0, 6)] = wild()
        elif part == 2:
            spec["goal"] = spec["goal"].copy()
            spec["goal"][rng.integers(0, 6)] = wild()
        elif part == 3:
            key = str(rng.choice(["t0", "t_max", "dv_max", "budget"]))
            spec[key] = wild()
        elif part == 4:   # huge keep-out list
            n = int(rng.choice([65, 500, 5000]))
            spec["keep_outs"] = [("k", 1.0, [], [[100.0, 100.0, 100.0]])] * n
        elif part == 5:   # malformed keep-out
            spec["keep_outs"] = spec["keep_outs"] + [(
                "bad", wild(), [float(t) for t in rng.uniform(0, 10, rng.integers(0, 4))],
                [rng.uniform(-10, 10, 3) for _ in range(int(rng.integers(0, 4)))])]
        elif part == 6:   # struts, some degenerate or wild
            spec["struts"] = [(rng.uniform(-20, 20, 3), rng.uniform(-20, 20, 3),
                               wild() if rng.random() < 0.3 else 0.05)
                              for _ in range(int(rng.choice([1, 3, 2001])))]
        elif part == 7:   # goal inside a keep-out / start inside
            spec["keep_outs"] = [("on_goal", 3.0, [], [spec["goal"][:3]])]
        else:             # moving keep-out crossing the path
            spec["keep_outs"] = [("robot_2", 2.25, [spec["t0"], spec["t0"] + 200.0],
                                  [spec["start"][:3] + 3.0, spec["goal"][:3] - 3.0])]
    return spec


class Client:
    """An rclpy client of /robot_<ROBOT_ID>/plan_trajectory in ``context``; calls spin an
    executor with ``spin_once`` until the future is done (not spin_until_future_complete,
    which slows down call after call in rclpy 7.1.6)."""

    def __init__(self, context):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from truss_assembly_interfaces.srv import PlanTrajectory

        self.node = rclpy.create_node("fuzz_client", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.cli = self.node.create_client(PlanTrajectory,
                                           f"/robot_{ROBOT_ID}/plan_trajectory")

    def wait(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not self.cli.service_is_ready():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def call(self, request, timeout_s: float):
        """(response or None on timeout, round-trip seconds)."""
        t = time.perf_counter()
        fut = self.cli.call_async(request)
        deadline = time.monotonic() + timeout_s
        while not fut.done():
            if time.monotonic() > deadline:
                self.cli.remove_pending_request(fut)
                return None, time.perf_counter() - t
            self.executor.spin_once(timeout_sec=0.05)
        return fut.result(), time.perf_counter() - t

    def call_resending(self, request, timeout_s: float, resend_s: float = 5.0):
        """Like :meth:`call`, but the (idempotent) request is sent again every
        ``resend_s`` until an answer arrives (``nodes.action_goal.call_idempotent``): right
        after discovery a server's response can be lost (it has not matched this client's
        response reader yet, though the client sees the service as ready)."""
        from truss_assembly.nodes.action_goal import call_idempotent

        def spin(pred, what):
            while not pred():
                self.executor.spin_once(timeout_sec=0.05)

        t = time.perf_counter()
        try:
            res = call_idempotent(self.cli, request, spin, "the planner", timeout_s=timeout_s,
                                  resend_s=resend_s)
        except TimeoutError:
            res = None
        return res, time.perf_counter() - t

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
