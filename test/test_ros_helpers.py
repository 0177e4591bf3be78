"""The isolation helpers other tests rely on (test/ros_helpers.py)."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest
from ros_helpers import Processes, allocate_domain_id, isolated_ros_env

SERVER = Path(__file__).with_name("plan_trajectory_server.py")


def test_domain_ids_are_exclusive_while_held():
    with allocate_domain_id(start=5) as a, allocate_domain_id(start=5) as b:
        assert a != b
        assert 1 <= a <= 101 and 1 <= b <= 101
    with allocate_domain_id(start=5) as c:  # released again
        assert c == a


def test_isolated_env(tmp_path):
    base = {"PATH": "/bin", "ROS_LOCALHOST_ONLY": "1", "ROS_DOMAIN_ID": "0"}
    env = isolated_ros_env(42, tmp_path, base=base)
    assert env["ROS_DOMAIN_ID"] == "42"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_LOG_DIR"] == str(tmp_path)
    assert "ROS_LOCALHOST_ONLY" not in env and env["PATH"] == "/bin"


def test_ros_env_fixture_sets_os_environ(ros_env):
    for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        assert os.environ[name] == ros_env[name]


def test_close_ends_every_process_including_ones_ignoring_sigint(tmp_path):
    procs = Processes(dict(os.environ), tmp_path)
    code = ("import signal, time\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            "print('up', flush=True)\n"
            "time.sleep(600)\n")
    stubborn = procs.start([sys.executable, "-c", code], name="stubborn")
    child = procs.start(["sh", "-c", "sleep 600 & echo $! ; wait"], name="group")
    assert stubborn.wait_for_output("up", 30) and child.wait_for_output("\n", 30)
    grandchild = int(child.output().split()[0])
    t0 = time.monotonic()
    procs.close(grace_s=0.5)
    assert time.monotonic() - t0 < 10
    assert stubborn.poll() is not None and child.poll() is not None
    deadline = time.monotonic() + 10  # killed at once; reaped by init a moment later
    while _alive(grandchild) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(grandchild)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"  # a zombie is dead
    except FileNotFoundError:
        return False


@pytest.mark.ros
def test_rclpy_process_shuts_down_cleanly_on_sigint(ros_processes):
    from ros_helpers import require_ros

    require_ros()
    server = ros_processes.start([sys.executable, str(SERVER), "/helpers/plan"], name="srv")
    assert server.wait_for_output("READY", timeout_s=60), server.output()
    ros_processes.close()
    assert server.poll() == 0, server.output()
