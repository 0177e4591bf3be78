"""Hypothesis-driven fuzz of a live planner process: >= 1,000 randomized PlanTrajectory
requests (NaN/inf, out-of-range values, unknown robot ids, empty/huge/malformed keep-out
lists, valid ones). No crash, every response well-formed and consistent with the request,
round trip bounded (``fuzz_support.check_response``); the node still serves a valid
request afterwards. States in m and m/s, target LVLH; times in s since periapsis.
"""

from __future__ import annotations

import math
import os

import fuzz_support as fz
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ros_helpers import Processes, allocate_domain_id, isolated_ros_env, require_ros

require_ros()
pytestmark = pytest.mark.ros

N_REQUESTS = 1000
STATS = {"n": 0, "success": 0, "refused": 0, "max_latency": 0.0, "lost": 0}
#: answers allowed to go missing in transport (re-sent once, as the coordinator does after
#: plan_timeout_s); seen once in CI: request 12 unanswered for 30 s, its re-send answered
MAX_LOST = 3


@pytest.fixture(scope="module")
def planner_client(tmp_path_factory):
    """A planner process (robot 1) and an rclpy client in one isolated domain."""
    import rclpy

    tmp = tmp_path_factory.mktemp("fuzz")
    (tmp / "ros_log").mkdir()
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                            "ROS_LOG_DIR", "ROS_LOCALHOST_ONLY",
                                            "ROS_STATIC_PEERS")}
    with allocate_domain_id() as domain:
        env = fz.planner_env(isolated_ros_env(domain, tmp / "ros_log"))
        for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
            os.environ[k] = env[k]
        for k in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS"):
            os.environ.pop(k, None)
        procs = Processes(env, tmp)
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        client = None
        try:
            proc = procs.start(fz.planner_argv(), name="planner")
            client = fz.Client(ctx)
            assert client.wait(30.0), proc.output()
            yield proc, client
        finally:
            if client is not None:
                client.close()
            ctx.try_shutdown()
            procs.close()
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


wild = st.one_of(st.sampled_from(fz.SPECIAL),
                 st.floats(allow_nan=True, allow_infinity=True, width=64),
                 st.floats(-2e3, 2e3))
vec3 = st.lists(st.floats(-50, 50), min_size=3, max_size=3)


@st.composite
def specs(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    spec = fz.valid_spec(np.random.default_rng(seed))
    if draw(st.integers(0, 9)) < 3:          # ~30 % valid requests
        return spec
    for part in draw(st.lists(st.integers(0, 8), min_size=1, max_size=3)):
        if part == 0:
            spec["robot_id"] = draw(st.sampled_from([0, 2, 3, 99, 2**32 - 1]))
        elif part == 1:
            s = np.array(spec["start"], float)
            s[draw(st.integers(0, 5))] = draw(wild)
            spec["start"] = s
        elif part == 2:
            g = np.array(spec["goal"], float)
            g[draw(st.integers(0, 5))] = draw(wild)
            spec["goal"] = g
        elif part == 3:
            key = draw(st.sampled_from(["t0", "t_max", "dv_max", "budget"]))
            spec[key] = draw(wild)
        elif part == 4:                       # empty or huge keep-out lists
            n = draw(st.sampled_from([0, 64, 65, 300, 3000]))
            spec["keep_outs"] = [("k", 1.0, [], [[200.0, 200.0, 200.0]])] * n
        elif part == 5:                       # malformed keep-out
            n_c = draw(st.integers(0, 3))
            spec["keep_outs"] = spec["keep_outs"] + [(
                "bad", draw(wild), draw(st.lists(wild, max_size=3)),
                [draw(vec3) for _ in range(n_c)])]
        elif part == 6:                       # struts: wild radii, degenerate, too many
            n = draw(st.sampled_from([1, 2, 2001]))
            r = draw(wild)
            spec["struts"] = [(np.zeros(3), np.array([1.0, 0, 0]), r)] * n
        elif part == 7:                       # goal inside a keep-out
            spec["keep_outs"] = [("on_goal", 3.0, [], [list(spec["goal"][:3])])]
        else:                                 # wild moving keep-out
            spec["keep_outs"] = [("robot_2", 2.25, [spec["t0"], draw(wild)],
                                  [draw(vec3), draw(vec3)])]
    return spec


@settings(max_examples=N_REQUESTS, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(spec=specs())
def test_fuzz_plan_trajectory(planner_client, spec):
    proc, client = planner_client
    res, latency = client.call(fz.build_request(spec), timeout_s=30.0)
    assert proc.poll() is None, "planner died:\n" + proc.output()[-3000:]
    if res is None:        # a lost answer or a hung node: the re-sent request tells which
        STATS["lost"] += 1
        res, latency = client.call(fz.build_request(spec), timeout_s=30.0)
        assert res is not None, f"no answer within 30 s, twice, to {spec!r}"
        assert STATS["lost"] <= MAX_LOST, f"{STATS['lost']} answers lost: {STATS}"
    problems = fz.check_response(spec, res, latency)
    assert not problems, f"{problems} for {spec!r}: {res.reason!r}"
    STATS["n"] += 1
    STATS["success" if res.success else "refused"] += 1
    STATS["max_latency"] = max(STATS["max_latency"], latency)


def test_fuzz_ran_enough_and_node_still_serves(planner_client):
    """Runs after the fuzz test (file order): >= 1000 requests answered, a mix of
    successes and refusals, and a valid request still succeeds."""
    proc, client = planner_client
    assert STATS["n"] >= N_REQUESTS, STATS
    assert STATS["success"] > 50 and STATS["refused"] > 300, STATS
    spec = fz.valid_spec(np.random.default_rng(5))
    spec["keep_outs"], spec["budget"] = [], 1.0
    res, latency = client.call(fz.build_request(spec), timeout_s=30.0)
    assert res is not None and res.success, res and res.reason
    assert proc.poll() is None
    assert math.isfinite(STATS["max_latency"])


def test_regression_huge_start_time_does_not_kill_the_planner(ros_processes, rclpy_context):
    """Found by the fuzz test: a finite but huge start_time_s (1e300 s) was accepted and the
    answer's header stamp overflowed (int32 seconds), killing the node. Now refused."""
    proc = ros_processes.start(fz.planner_argv(), name="planner_t0")
    client = fz.Client(rclpy_context)
    try:
        assert client.wait(30.0), proc.output()
        spec = fz.valid_spec(np.random.default_rng(1))
        spec["t0"] = 1e300
        res, _ = client.call_resending(fz.build_request(spec), timeout_s=30.0)
        assert proc.poll() is None, "planner died:\n" + proc.output()[-2000:]
        assert res is not None and not res.success
        ok, _ = client.call_resending(fz.build_request(fz.valid_spec(np.random.default_rng(2))),
                                      timeout_s=30.0)
        assert ok is not None
    finally:
        client.close()
