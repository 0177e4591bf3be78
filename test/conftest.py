"""Shared fixtures. ROS isolation fixtures: see ``test/ros_helpers.py`` for the details.

``ros_env``        dict of the isolated environment (own ROS_DOMAIN_ID, LOCALHOST
                   discovery, temporary ROS_LOG_DIR), also applied to ``os.environ``.
``ros_processes``  start processes in that environment; all are ended at teardown.
``rclpy_context``  an initialised rclpy context in that environment, shut down after.
``repo_root``      the source tree (folder holding setup.py).
``paper_run``      the session's one real ``truss-cell run`` of the paper case (with the
                   Zenoh bridge and the live view on): test/paper_run.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from paper_run import paper_run  # noqa: F401  (session fixture)
from ros_helpers import (
    ROS_VARIABLES_REMOVED,
    Processes,
    allocate_domain_id,
    isolated_ros_env,
    require_ros,
)

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture
def ros_env(tmp_path, monkeypatch) -> dict[str, str]:
    log_dir = tmp_path / "ros_log"
    log_dir.mkdir()
    with allocate_domain_id() as domain:
        env = isolated_ros_env(domain, log_dir)
        for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
            monkeypatch.setenv(name, env[name])
        for name in ROS_VARIABLES_REMOVED:
            monkeypatch.delenv(name, raising=False)
        yield env


@pytest.fixture
def ros_processes(ros_env, tmp_path) -> Processes:
    procs = Processes(ros_env, tmp_path)
    try:
        yield procs
    finally:
        procs.close()


@pytest.fixture
def rclpy_context(ros_env):
    rclpy = require_ros()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
