"""``truss-cell replay``: a separate replay process republishes a bag; a subscriber in this
process records what it receives into a second bag, which must hold, per topic, the same
payload bytes in the same order. Latched topics must reach a late subscriber, and the
replay must keep the recorded timing (scaled by --rate)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("truss_assembly_interfaces.msg")

from viz_support import ROOT, ros_env, write_run_bag  # noqa: E402

from truss_assembly import bag as tbag  # noqa: E402

pytestmark = pytest.mark.ros

LATCHED = {"/truss/model", "/assembly/sequence"}


@pytest.fixture
def ros_domain(monkeypatch, tmp_path):
    domain = 60 + os.getpid() % 100
    env = ros_env(domain, str(tmp_path / "roslog"))
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    return env


def test_replay_reproduces_every_payload_latched_and_timed(tmp_path, ros_domain):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from truss_assembly_interfaces.msg import MissionSequence

    original = tmp_path / "run" / "bag"
    written = write_run_bag(original, dt=1.0)
    info = tbag.bag_info(original)
    rate = 100.0

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("replay_test_recorder", context=ctx)
    writer = tbag.BagWriter(tmp_path / "replayed").open()
    recorder = tbag.TopicRecorder(node, writer, {t.name: t.msgtype for t in info.topics.values()},
                                  latched=LATCHED)
    recorder.start()
    clock_wall: list[float] = []
    node.create_subscription(
        tbag.message_class("rosgraph_msgs/msg/Clock"), "/clock",
        lambda _m: clock_wall.append(time.monotonic()), QoSProfile(depth=1000))
    late: list = []
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    proc = subprocess.Popen(
        [sys.executable, "-m", "truss_assembly.cli", "replay", str(original.parent),
         "--rate", str(rate), "--wait-for-subscribers", "1", "--wait-timeout", "20"],
        cwd=ROOT, env=ros_domain, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # a subscriber that joins after the latched messages went out still gets them
        deadline = time.monotonic() + 30
        while len(clock_wall) < 60 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(clock_wall) >= 60, "replay did not start"
        node.create_subscription(
            MissionSequence, "/assembly/sequence", late.append,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        assert "replayed 2175 messages" in out
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(
                writer.counts.get(t, 0) < len(v) for t, v in written.items()):
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        stop.set()
        spinner.join()
        recorder.stop()
        writer.close()
        node.destroy_node()
        rclpy.shutdown(context=ctx)

    replayed: dict[str, list[bytes]] = {}
    for m in tbag.read_messages(tmp_path / "replayed"):
        replayed.setdefault(m.topic, []).append(m.data)
    assert set(replayed) == set(written)
    for topic, payloads in written.items():
        assert replayed[topic] == payloads, topic
    assert len(late) == 1 and late[0].sequence_id == 1 and len(late[0].tasks) == 9
    # timing: 265 s of recording at rate 100 -> about 2.65 s between first and last /clock
    span = clock_wall[-1] - clock_wall[0]
    assert 0.85 * 2.65 < span < 2.65 + 2.0, span


def test_replay_rejects_bad_rate_and_missing_bag(tmp_path):
    from truss_assembly.cli import main

    assert main(["replay", str(tmp_path / "nope")]) == 2
    write_run_bag(tmp_path / "bag", with_markers=False)
    assert main(["replay", str(tmp_path / "bag"), "--rate", "0"]) == 2
    assert main(["replay", str(tmp_path / "bag"), "--rate", "nan"]) == 2
