"""End to end: ``truss-cell run`` on the paper case with 3 robots, real processes over DDS
(isolated domain, localhost discovery), checked FROM THE BAG with rosbags -- not from the
nodes' own claims (the run's summary is compared against the independent check)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("truss_assembly_interfaces")

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
NODES = ["sequencer", "planner", "coordinator", "simulator", "recorder"]


def _have_nodes() -> bool:
    return all((ROOT / "truss_assembly" / "nodes" / f"{n}.py").exists() for n in NODES) and \
        (ROOT / "config" / "trusses" / "paper_case.yaml").exists()


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    if not _have_nodes():
        pytest.skip("the node graph is not complete in this checkout")
    out = tmp_path_factory.mktemp("run") / "paper"
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(1 + (os.getpid() * 7) % 100)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run(
        [sys.executable, "-m", "truss_assembly.cli", "run", "--config",
         str(ROOT / "config" / "cell.yaml"), "--out", str(out), "--seed", "1", "--quiet",
         "--timeout", "240"],
        env=env, capture_output=True, text=True, timeout=300)
    return proc, out


def test_run_exits_zero_and_writes_summary(paper_run):
    proc, out = paper_run
    assert proc.returncode == 0, proc.stderr[-3000:] + proc.stdout[-2000:]
    s = json.loads((out / "summary.json").read_text())
    for key in ("truss", "robots", "struts_total", "struts_assembled", "task_log",
                "min_separation_m", "min_obstacle_clearance_m", "total_delta_v_mps",
                "makespan_s", "wall_time_s"):
        assert key in s
    assert s["truss"] == "paper_case" and s["robots"] == [1, 2, 3]
    assert s["struts_total"] == s["struts_assembled"] == 24
    assert len(s["task_log"]) == 24
    for e in s["task_log"]:
        assert set(e) >= {"strut", "sve", "robot", "transfer_start_s", "arrive_s",
                          "install_end_s", "delta_v_mps"}
    assert s["total_delta_v_mps"] > 0 and s["makespan_s"] > 0


def test_bag_shows_a_correct_assembly(paper_run):
    """Independent of the summary: decode the bag and check every property again."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from truss_assembly.commands.run import _static_keep_outs
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.core.coordination import SphereKeepOut, min_separation, path_clearance
    from truss_assembly.core.runlog import read_run

    proc, out = paper_run
    assert proc.returncode == 0, proc.stderr[-3000:]
    bag = out / "bag"
    assert (bag / "metadata.yaml").exists() and list(bag.glob("*.mcap"))
    # self-describing: a reader with only the standard types decodes the project's types
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        types = {c.topic: c.msgtype for c in rd.connections}
    assert types["/assembly/sequence"] == "truss_assembly_interfaces/msg/MissionSequence"
    for r in (1, 2, 3):
        assert types[f"/robot_{r}/odom"] == "nav_msgs/msg/Odometry"

    log = read_run(bag)
    cfg = load_cell_config(ROOT / "config" / "cell.yaml")
    min_sep = cfg.get("coordination.min_separation_m", 2.0, kind=float, node="coordinator")
    seq = [t["strut"] for t in log.tasks]
    assert len(seq) == 24 and sorted(seq) == sorted(log.strut_sites)

    # every strut installed exactly once, in the sequence's order
    done = [i for i in log.installs if np.isfinite(i.end_s)]
    assert [i.strut_id for i in done] == seq
    # never two installations overlapping
    for a, b in zip(done, done[1:]):
        assert b.start_s >= a.end_s - 1e-6, (a, b)
    # each robot at its strut's site during its installation (odometry)
    by_strut = {t["strut"]: t for t in log.tasks}
    for ins in done:
        task = by_strut[ins.strut_id]
        assert ins.robot_id == task["robot"]
        t, p = log.odom[ins.robot_id]
        inside = (t >= ins.start_s) & (t <= ins.end_s)
        assert inside.sum() >= 2
        assert np.linalg.norm(p[inside] - task["site"], axis=1).max() < 0.05
    # separation over all recorded states (piecewise-linear between odometry samples)
    tracks = {r: log.track(r) for r in log.robots}
    assert all(len(tr.times) > 10 for tr in tracks.values())
    for a in log.robots:
        for b in log.robots:
            if a < b:
                d, _ = min_separation(tracks[a], tracks[b])
                assert d >= min_sep - 1e-9, (a, b, d)
    # keep-out clearance: installed struts (after their installation) and static spheres
    spheres = [SphereKeepOut("obstacle", rad, np.array([c])) for c, rad in
               _static_keep_outs(cfg)]
    for r in log.robots:
        assert path_clearance(tracks[r], spheres, []) >= 0.0
        for ins in done:
            c = path_clearance(tracks[r], [], [log.capsule(ins.strut_id)], ins.end_s)
            assert c >= 0.0, (r, ins.strut_id, c)
    # the summary agrees with the bag
    s = json.loads((out / "summary.json").read_text())
    assert s["min_separation_m"] >= min_sep
    assert [e["strut"] for e in s["task_log"]] == seq
