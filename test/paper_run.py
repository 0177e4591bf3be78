"""The session's one real paper-case run (``paper_run`` fixture, registered in conftest.py).

``truss-cell run`` on the paper case with 3 robots, real processes over DDS (isolated
domain, localhost discovery). The cell config is copied without the orbit and the plume
cone (every node must complete them from the same defaults), with the Zenoh bridge enabled
on a free loopback port (a separate Zenoh client process listens to the cell's status while
the run goes on) and the live Rerun view on (``--view --save OUT/view.rrd``). One run serves
the end-to-end checks (test_e2e_cell.py) and the viewer's (test_viewer_run.py): a run costs
~15-20 s, so it is made once per session.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
ZENOH_CLIENT = Path(__file__).with_name("zenoh_client.py")


@dataclass
class PaperRun:
    proc: subprocess.CompletedProcess
    out: Path
    config: Path
    zenoh_events: list

    @property
    def rrd(self) -> Path:
        """The live view's recording (``--view --save``)."""
        return self.out / "view.rrd"


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory) -> PaperRun:
    pytest.importorskip("rclpy")
    pytest.importorskip("rosbags")
    pytest.importorskip("truss_assembly_interfaces")
    base = tmp_path_factory.mktemp("run")
    cfg_dir = base / "config"
    shutil.copytree(ROOT / "config", cfg_dir)
    config = cfg_dir / "cell.yaml"
    port = _free_port()
    raw = yaml.safe_load(config.read_text())
    # a config that leaves out the orbit and the plume cone: every node must complete them
    # from the same defaults (core/spec.py) -- planners and simulator on different orbits
    # made every robot miss every site by 6-23 cm, which the bag checks would catch
    shared = raw["/**"]["ros__parameters"]
    del shared["orbit"]
    for key in ("plume_half_angle_rad", "plume_length_m"):
        del shared["robots"][key]
    zb = raw["zenoh_bridge"]["ros__parameters"]
    zb["enabled"] = True
    zb["zenoh"]["listen"] = [f"tcp/127.0.0.1:{port}"]
    config.write_text(yaml.safe_dump(raw, sort_keys=False))
    out = base / "paper"
    out.mkdir()
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(1 + (os.getpid() * 7) % 100)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    run = subprocess.Popen(
        [sys.executable, "-m", "truss_assembly.cli", "run", "--config", str(config),
         "--out", str(out), "--seed", "1", "--timeout", "240",
         "--view", "--save", str(out / "view.rrd")],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = subprocess.Popen(
        [sys.executable, str(ZENOH_CLIENT), "--connect", f"tcp/127.0.0.1:{port}",
         "--sub", "truss/paper_case/status", "--until", "phase=done", "--timeout", "240"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = run.communicate(timeout=300)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    try:
        zout, _ = client.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        client.kill()
        zout, _ = client.communicate()
    events = [json.loads(line) for line in zout.splitlines() if line.startswith("{")]
    proc = subprocess.CompletedProcess(run.args, run.returncode, stdout, stderr)
    return PaperRun(proc, out, config, events)
