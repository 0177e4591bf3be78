"""The Rerun view of a REAL run: the session's paper-case run (test/paper_run.py) streamed
live with ``--view --save``, and its bag replayed by ``truss-cell view --web`` into Rerun's
web viewer, opened in headless Chromium (Debian's package; test/browser_support.py).

Frame LVLH (x radial, y along-track, z normal), m; timeline ``sim_time`` (s).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from browser_support import capture, console_errors, require_browser

pytest.importorskip("rerun")

from truss_assembly.bag import bag_info  # noqa: E402
from truss_assembly.nodes.viewer import CONVERTED_PREFIX  # noqa: E402
from truss_assembly.viewer.live import is_frame  # noqa: E402
from truss_assembly.viewer.recording import read_rrd  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
ROBOT_ENTITIES = {"body": "Ellipsoids3D", "track": "LineStrips3D",
                  "committed": "LineStrips3D", "burn": "Arrows3D", "plume": "Mesh3D"}


def _ok(run) -> None:
    assert run.proc.returncode == 0, run.proc.stderr[-3000:] + run.proc.stdout[-2000:]


def test_live_view_rrd_holds_every_strut_and_robot(paper_run):
    """``truss-cell run --view --save`` wrote an .rrd the SDK reads back: all 24 struts
    (faint, then installed), the 3 robots' bodies, tracks, commits, burns and plumes, the
    distances with the limit, status, tasks and events -- and the viewer dropped none of
    the messages it must never drop."""
    _ok(paper_run)
    assert f"live view: writing {paper_run.rrd}" in paper_run.proc.stdout
    held = read_rrd(paper_run.rrd)
    struts = sorted(p for p in held if p.startswith("/world/truss/struts/"))
    assert struts == sorted(f"/world/truss/struts/strut_{i}" for i in range(1, 25))
    for path in struts:
        assert held[path]["rows"] >= 2 and not held[path]["static"], path   # faint, then
        assert held[path]["archetypes"] == {"rerun.archetypes.Capsules3D"}  # installed
    for r in (1, 2, 3):
        for leaf, kind in ROBOT_ENTITIES.items():
            entry = held[f"/world/robots/robot_{r}/{leaf}"]
            assert f"rerun.archetypes.{kind}" in entry["archetypes"], (r, leaf)
        assert held[f"/world/robots/robot_{r}/body"]["rows"] > 100
    for a, b in ((1, 2), (1, 3), (2, 3)):
        assert held[f"/plots/distance/robot_{a}-robot_{b}"]["rows"] > 100
    assert held["/plots/distance/separation_limit"]["rows"] > 100
    assert held["/world/keep_outs"]["static"] and held["/world/lvlh_axes"]["static"]
    for path in ("/text/status", "/text/tasks", "/text/events"):
        assert held[path]["rows"] > 10, path
    log = (paper_run.out / "logs" / "viewer.log").read_text()
    line = next(x for x in log.splitlines() if x.startswith(CONVERTED_PREFIX))
    converted = json.loads(line[len(CONVERTED_PREFIX):])
    info = bag_info(paper_run.out / "bag")
    for topic, count in converted.items():
        recorded = info.topics[topic].count
        if is_frame(topic):
            assert count <= recorded, topic
        else:
            assert count == recorded, topic                  # never dropped
    summary = json.loads((paper_run.out / "summary.json").read_text())
    assert "viewer" in summary["cpu_time_s"]


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_viewer_in_headless_chromium_shows_the_run(paper_run, tmp_path):
    """``truss-cell view RUN_DIR --web`` on the recorded run, opened in headless Chromium:
    the page loads without console errors (BENIGN aside) and the 3-D view is not blank."""
    require_browser()
    _ok(paper_run)
    port, grpc = _free_port(), _free_port()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])), PYTHONUNBUFFERED="1")
    server = subprocess.Popen(
        [sys.executable, "-m", "truss_assembly.cli", "view", str(paper_run.out), "--web",
         "--port", str(port), "--grpc-port", str(grpc)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(server.stdout), daemon=True)
    reader.start()
    try:
        url = None
        deadline = time.monotonic() + 90
        while url is None and time.monotonic() < deadline and server.poll() is None:
            time.sleep(0.1)
            url = next((x.split(": ", 1)[1].strip() for x in list(lines)
                        if x.startswith("web viewer: ")), None)
        assert url, "".join(lines)
        assert url.startswith(f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1"
                              f"%3A{grpc}%2F")
        shot = capture(url)
        (tmp_path / "viewer.png").write_bytes(shot.png)
        assert shot.settled, (f"the viewer did not settle in {shot.load_s:.0f} s: "
                              f"{shot.stats}; screenshot {tmp_path / 'viewer.png'}")
        errors = console_errors(shot)
        assert not errors, errors
        # not blank: coloured data (robots, tracks, installed struts, keep-out) in the
        # 3-D view, far more than the LVLH axes alone would give
        assert shot.stats["saturated"] >= 0.004, shot.stats
        assert shot.stats["colours"] >= 300 and shot.stats["std"] > 10, shot.stats
        assert any(kind == "info" and "wgpu adapter" in text
                   for kind, text, _url in shot.console), "no WebGL renderer started"
    finally:
        if server.poll() is None:
            os.killpg(server.pid, signal.SIGINT)
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(server.pid, signal.SIGKILL)
                server.wait()
        reader.join(timeout=5)
        server.stdout.close()
    assert server.returncode == 0, "".join(lines)

