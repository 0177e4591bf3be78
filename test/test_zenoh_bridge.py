"""zenoh_bridge: a separate Zenoh client process sees the cell's state as JSON, gets the
current sequence and status, and can plan only when plan requests are enabled."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("zenoh")
pytest.importorskip("rclpy")
pytest.importorskip("truss_assembly_interfaces.msg")

from viz_support import free_port, ros_env  # noqa: E402

pytestmark = pytest.mark.ros
CLIENT = Path(__file__).with_name("zenoh_client.py")
P = "truss/test_cell"


@pytest.fixture
def cell(monkeypatch, tmp_path, request):
    """A running bridge + cell-side publishers + a PlanTrajectory server, one context."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from truss_assembly_interfaces.msg import (
        AssemblyStatus,
        AssemblyTask,
        MissionSequence,
        RobotState,
    )
    from truss_assembly_interfaces.srv import PlanTrajectory

    from truss_assembly.nodes.zenoh_bridge import ZenohBridge

    allow = request.param
    env = ros_env(60 + (os.getpid() + (21 if allow else 29)) % 100, str(tmp_path))
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    port = free_port()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    bridge = ZenohBridge(context=ctx, parameter_overrides=[
        Parameter("cell.name", value="test_cell"), Parameter("cell.num_robots", value=2),
        Parameter("zenoh.listen", value=[f"tcp/127.0.0.1:{port}"]),
        Parameter("allow_plan_requests", value=allow)])
    peer = rclpy.create_node("cell_side", context=ctx)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    seq = MissionSequence(sequence_id=4, truss_name="test_truss", sve_order=["a", "b"],
                          tasks=[AssemblyTask(index=0, strut_id=11, robot_id=1, sve_id="a")])
    peer.create_publisher(MissionSequence, "/assembly/sequence", latched).publish(seq)
    status_pub = peer.create_publisher(AssemblyStatus, "/assembly/status", 10)
    state_pub = peer.create_publisher(RobotState, "/robot_2/state", 10)
    calls = []

    def plan(req, resp):
        calls.append(req)
        resp.success = True
        resp.trajectory.robot_id = req.robot_id
        resp.trajectory.delta_v_mps = 0.5
        resp.trajectory.t_start_s = req.start_time_s
        return resp

    peer.create_service(PlanTrajectory, "/robot_2/plan_trajectory", plan)
    executor = MultiThreadedExecutor(num_threads=3, context=ctx)
    executor.add_node(bridge)
    executor.add_node(peer)
    stop = threading.Event()

    def spin_and_publish():
        k = 0
        n_status = 0
        while not stop.is_set():
            if k % 10 == 0:
                for _ in range(4):          # bursts: the bridge must keep their order
                    status_pub.publish(AssemblyStatus(sequence_id=4, phase="executing",
                                                      total_delta_v_mps=float(n_status),
                                                      struts_total=24,
                                                      assembled_strut_ids=[11]))
                    n_status += 1
                st = RobotState(robot_id=2, mode=RobotState.MODE_TRANSFERRING)
                st.state = [1.0, 2.0, 3.0, 0.0, 0.1, 0.0]
                state_pub.publish(st)
            executor.spin_once(timeout_sec=0.005)
            k += 1

    thread = threading.Thread(target=spin_and_publish, daemon=True)
    thread.start()
    yield {"endpoint": f"tcp/127.0.0.1:{port}", "calls": calls, "env": env}
    stop.set()
    thread.join()
    bridge.close()
    bridge.destroy_node()
    peer.destroy_node()
    rclpy.shutdown(context=ctx)


def run_client(endpoint, *args, timeout=40):
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, str(CLIENT), "--connect", endpoint, *args],
                          capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, proc.stderr
    events = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert events[-1]["event"] == "done"
    return events


@pytest.mark.parametrize("cell", [False], indirect=True)
def test_publishes_and_answers_queries_plan_disabled(cell):
    events = run_client(cell["endpoint"], "--sub", f"{P}/**", "--count", "4",
                        "--get", f"{P}/status", "--get", f"{P}/sequence",
                        "--get", f"{P}/robot/*/state",
                        "--plan", f"{P}/robot/2/plan", json.dumps({"seed": 3}))
    samples = [e for e in events if e["event"] == "sample"]
    assert len(samples) == 4
    keys = {e["key"] for e in samples}
    assert keys <= {f"{P}/status", f"{P}/robot/2/state"} and keys
    replies = {e["key"]: e["value"] for e in events if e["event"] == "reply"}
    assert replies[f"{P}/status"]["phase"] == "executing"
    assert replies[f"{P}/status"]["assembled_strut_ids"] == [11]
    assert replies[f"{P}/sequence"]["sequence_id"] == 4
    assert replies[f"{P}/sequence"]["tasks"][0]["strut_id"] == 11
    assert replies[f"{P}/robot/2/state"]["state"] == [1.0, 2.0, 3.0, 0.0, 0.1, 0.0]
    # nothing writable: no answer to a plan request, and the planner was never called
    assert [e for e in events if e.get("key") == f"{P}/robot/2/plan"][0]["event"] == "noreply"
    assert cell["calls"] == []


@pytest.mark.parametrize("cell", [False], indirect=True)
def test_forwards_each_topic_in_order(cell, monkeypatch):
    """Statuses published in bursts reach a Zenoh subscriber in publication order, even
    when converting one takes a random while (as on a loaded machine: with callbacks of
    one topic run concurrently, a later status could overtake an earlier one)."""
    import random

    from truss_assembly.nodes import zenoh_bridge

    convert = zenoh_bridge.message_to_jsonable

    def slow(msg):
        time.sleep(random.uniform(0.0, 0.004))
        return convert(msg)

    monkeypatch.setattr(zenoh_bridge, "message_to_jsonable", slow)
    # (60 s for the 40 samples: on the host of 2026-12-24 the Zenoh subscriber got only
    # ~2-4 statuses/s of the fixture's flood -- ROS keeps the last 10, the bridge
    # forwards what it can -- and 20 s missed the 40th; the order is what is tested)
    events = run_client(cell["endpoint"], "--sub", f"{P}/status", "--count", "40",
                        "--timeout", "60", timeout=90)
    times = [e["value"]["total_delta_v_mps"] for e in events if e["event"] == "sample"]
    assert len(times) == 40
    assert all(b > a for a, b in zip(times, times[1:])), times


@pytest.mark.parametrize("cell", [True], indirect=True)
def test_forwards_plan_requests_when_enabled(cell):
    request = {"start_state": [1, 2, 3, 0, 0, 0], "goal_state": [4, 5, 6, 0, 0, 0],
               "start_time_s": 1234.5, "seed": 7,
               "keep_outs": [{"label": "obstacle_1", "radius_m": 1.5,
                              "centers": [{"x": 1.0, "y": 2.0, "z": 3.0}]}]}
    events = run_client(cell["endpoint"], "--plan", f"{P}/robot/2/plan", json.dumps(request),
                        "--plan", f"{P}/robot/2/plan", json.dumps({"no_such_field": 1}),
                        "--plan", f"{P}/robot/9/plan", "{}")
    plan = [e for e in events if e.get("key") == f"{P}/robot/2/plan"]
    assert plan[0]["event"] == "reply"
    assert plan[0]["value"]["success"] is True
    assert plan[0]["value"]["trajectory"]["delta_v_mps"] == 0.5
    assert plan[0]["value"]["trajectory"]["robot_id"] == 2
    assert plan[1]["event"] == "error" and "no_such_field" in plan[1]["value"]["error"]
    other = [e for e in events if e.get("key") == f"{P}/robot/9/plan"]
    assert other[0]["event"] == "error"
    (req,) = cell["calls"]
    assert req.robot_id == 2 and req.seed == 7 and req.start_time_s == 1234.5
    assert list(req.goal_state) == [4, 5, 6, 0, 0, 0]
    assert req.keep_outs[0].label == "obstacle_1" and req.keep_outs[0].centers[0].z == 3.0


def test_config_is_loopback_peer_without_scouting():
    from truss_assembly.nodes.zenoh_bridge import zenoh_config

    conf = zenoh_config("peer", ["tcp/127.0.0.1:7447"], [], False, False)
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("mode")) == "peer"
    with pytest.raises(ValueError):
        zenoh_config("router", [], [], False, False)
