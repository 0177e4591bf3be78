"""Helpers for tests that start DDS participants (rclpy contexts or node processes).

Import them in a test module as ``from ros_helpers import ...`` (pytest puts ``test/`` on
``sys.path``); the fixtures in ``test/conftest.py`` wrap them:

``ros_env`` (fixture) -> dict
    Isolates this test's DDS traffic. Allocates a ``ROS_DOMAIN_ID`` that no other
    cooperating test process on this machine holds (a lock file per id in
    ``$TMPDIR/truss_assembly_ros_domains``, so parallel pytest runs of several worktrees
    do not see each other), sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a temporary
    ``ROS_LOG_DIR`` and removes ``ROS_LOCALHOST_ONLY``/``ROS_STATIC_PEERS``. The variables
    are set in ``os.environ`` for the duration of the test (so an in-process
    ``rclpy.init()`` inside the test uses them) and the returned dict is the full
    environment to hand to subprocesses.

``ros_processes`` (fixture) -> :class:`Processes`
    ``ros_processes.start([sys.executable, script, ...], name="planner")`` starts a
    process in the isolated environment, in its own process group, with stdout+stderr
    in ``<tmp>/<name>.log``. At teardown every process started is ended: SIGINT (rclpy's
    clean shutdown), then SIGTERM, then SIGKILL of the whole group, each after a grace
    period. ``proc.output()`` returns the log so far (put it in assertion messages).

``rclpy_context`` (fixture) -> ``rclpy.Context``
    An initialised context in the isolated domain, shut down after the test. Create nodes
    with ``rclpy.create_node(name, context=ctx)`` and spin with an executor built with
    ``context=ctx``.

``spin_until(executor, predicate, timeout_s)``
    Spin with ``spin_once`` until ``predicate()`` is true. Use it (or
    :func:`spin_until_done`) instead of ``rclpy.spin_until_future_complete``, which gets
    slower call after call in rclpy 7.1.6 (done-callbacks pile up).

``require_ros()``
    Imports rclpy and truss_assembly_interfaces. In ``make test`` (environment variable
    ``TRUSS_ASSEMBLY_REQUIRE_ROS=1``) a missing import is a failure; in a venv without ROS
    (e.g. a core-only dev venv) the calling test module is skipped.

To run ROS tests by hand: ``make install interfaces`` once, then
``.venv/bin/python -m pytest test/test_x.py -q`` or ``make pytest PYTEST_ARGS=test/test_x.py``.
Nothing has to be sourced.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

#: ROS_DOMAIN_IDs handed out (1..101: safe on Linux with the default port mapping).
DOMAIN_RANGE = range(1, 102)
LOCK_DIR = Path(tempfile.gettempdir()) / "truss_assembly_ros_domains"

ROS_VARIABLES_REMOVED = ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER",
                         "FASTRTPS_DEFAULT_PROFILES_FILE")


def require_ros():
    """Import and return ``rclpy``; skip (dev venv) or fail (``make test``) without ROS."""
    import pytest

    strict = os.environ.get("TRUSS_ASSEMBLY_REQUIRE_ROS") == "1"
    try:
        import rclpy
        import truss_assembly_interfaces.msg  # noqa: F401
    except ImportError as exc:
        if strict:
            raise
        pytest.skip(f"ROS 2 or truss_assembly_interfaces not importable ({exc}); "
                    "run in .venv (make install interfaces)", allow_module_level=True)
    return rclpy


@contextlib.contextmanager
def allocate_domain_id(start: int | None = None) -> Iterator[int]:
    """Hold a ROS_DOMAIN_ID exclusively (flock on a per-id file) while the block runs.

    The search starts at ``start`` (default: derived from the pid) and wraps around
    :data:`DOMAIN_RANGE`. Raises ``RuntimeError`` if every id is held.
    """
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(DOMAIN_RANGE)
    first = (os.getpid() if start is None else start) % len(ids)
    for k in range(len(ids)):
        domain = ids[(first + k) % len(ids)]
        fh = open(LOCK_DIR / f"{domain}.lock", "a")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
        return
    raise RuntimeError(f"all ROS_DOMAIN_IDs in {DOMAIN_RANGE} are held ({LOCK_DIR})")


def isolated_ros_env(domain_id: int, log_dir: str | Path,
                     base: dict[str, str] | None = None) -> dict[str, str]:
    """A copy of ``base`` (default ``os.environ``) isolated to ``domain_id`` on localhost."""
    env = dict(os.environ if base is None else base)
    for name in ROS_VARIABLES_REMOVED:
        env.pop(name, None)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Process:
    """A started process with its log file (stdout and stderr together)."""

    def __init__(self, popen: subprocess.Popen, name: str, log_path: Path):
        self.popen = popen
        self.name = name
        self.log_path = log_path

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        return self.popen.poll()

    def output(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def wait_for_output(self, text: str, timeout_s: float) -> bool:
        """Wait until ``text`` appears in the log; False on timeout or process exit."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if self.poll() is not None:
                return text in self.output()
            time.sleep(0.05)
        return False


class Processes:
    """Starts processes in one environment and ends all of them in :meth:`close`."""

    def __init__(self, env: dict[str, str], log_dir: str | Path):
        self.env = env
        self.log_dir = Path(log_dir)
        self.started: list[Process] = []

    def start(self, argv: Sequence[str], name: str | None = None,
              cwd: str | Path | None = None, extra_env: dict[str, str] | None = None) -> Process:
        name = name or Path(argv[0]).name
        log_path = self.log_dir / f"{name}-{len(self.started)}.log"
        env = dict(self.env, **(extra_env or {}))
        with open(log_path, "wb") as log:
            popen = subprocess.Popen(list(argv), env=env, cwd=cwd, stdin=subprocess.DEVNULL,
                                     stdout=log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        proc = Process(popen, name, log_path)
        self.started.append(proc)
        return proc

    def close(self, grace_s: float = 5.0) -> None:
        """End every started process group: SIGINT, SIGTERM, SIGKILL (each after grace_s)."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.started if p.poll() is None]
            if not alive:
                break
            for p in alive:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(p.pid, sig)
            deadline = time.monotonic() + grace_s
            for p in alive:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
        for p in self.started:  # children left in a group whose leader exited
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.popen.wait(timeout=grace_s)


def spin_until(executor, predicate: Callable[[], bool], timeout_s: float,
               step_s: float = 0.05) -> bool:
    """``executor.spin_once`` until ``predicate()``; True if it held before ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        executor.spin_once(timeout_sec=min(step_s, remaining))
    return True


def spin_until_done(executor, future, timeout_s: float):
    """Spin until ``future`` is done and return its result; ``TimeoutError`` otherwise."""
    if not spin_until(executor, future.done, timeout_s):
        raise TimeoutError(f"future not done after {timeout_s} s")
    return future.result()
