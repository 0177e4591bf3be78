"""Checks of a real ``truss-cell run`` FROM ITS BAG (rosbags), shared by the end-to-end
tests (``test_e2e_cell.py``: the paper case on one host; ``test_network_isolation.py``:
the same run spread over two network namespaces; ``test_scale.py``: many robots).

Import as ``from run_checks import ...`` (pytest puts ``test/`` on ``sys.path``). Frame:
target LVLH; SI units; times in s of sim time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest


def check_bag_assembly(out: Path, config: Path, robots: list[int], n_struts: int) -> None:
    """Decode ``out/bag`` independently of the run's summary and check: self-describing
    (standard typestore only), every strut installed exactly once in the sequence's
    order, no overlapping installations, each robot at its strut's site while
    installing, separation over all recorded states, keep-out clearance of the body
    (static spheres all along, installed struts after their installation), and the
    summary agreeing with the bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from truss_assembly.core.cell_config import run_limits
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.core.coordination import min_separation, path_clearance
    from truss_assembly.core.runlog import read_run

    bag = Path(out) / "bag"
    assert (bag / "metadata.yaml").exists() and list(bag.glob("*.mcap"))
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        types = {c.topic: c.msgtype for c in rd.connections}
    assert types["/assembly/sequence"] == "truss_assembly_interfaces/msg/MissionSequence"
    assert types["/visualization/markers"] == "visualization_msgs/msg/MarkerArray"
    for r in robots:
        assert types[f"/robot_{r}/odom"] == "nav_msgs/msg/Odometry"

    log = read_run(bag)
    lim = run_limits(load_cell_config(config))
    seq = [t["strut"] for t in log.tasks]
    assert len(seq) == n_struts
    assert sorted(seq) == sorted(log.strut_sites) == list(range(1, n_struts + 1))

    done = [i for i in log.installs if np.isfinite(i.end_s)]
    assert [i.strut_id for i in done] == seq                 # once each, in order
    assert len(log.installs) == n_struts
    for a, b in zip(done, done[1:]):                         # serial: never overlapping
        assert b.start_s >= a.end_s - 1e-6, (a, b)
    by_strut = {t["strut"]: t for t in log.tasks}
    for ins in done:                                         # at the site (odometry)
        task = by_strut[ins.strut_id]
        assert ins.robot_id == task["robot"]
        assert ins.end_s - ins.start_s == pytest.approx(task["duration_s"])
        t, p = log.odom[ins.robot_id]
        inside = (t >= ins.start_s) & (t <= ins.end_s)
        assert inside.sum() >= 2
        # (5 cm in an exact world, the simulator's site tolerance with dispersions on)
        assert np.linalg.norm(p[inside] - task["site"], axis=1).max() < lim.site_tolerance_m
    tracks = {r: log.track(r) for r in log.robots}
    assert sorted(tracks) == sorted(robots)
    assert all(len(tr.times) > 10 for tr in tracks.values())
    seps = []
    for a in log.robots:
        for b in log.robots:
            if a < b:
                d, _ = min_separation(tracks[a], tracks[b])
                seps.append(d)
                assert d >= lim.min_separation_m - 1e-9, (a, b, d)
    for r in log.robots:
        c = path_clearance(tracks[r], lim.keep_outs, []) - lim.robot_radius_m
        assert c >= 0.0, (r, c)
        for ins in done:
            c = path_clearance(tracks[r], [], [log.capsule(ins.strut_id)], ins.end_s)
            assert c - lim.robot_radius_m >= 0.0, (r, ins.strut_id, c)
    s = json.loads((Path(out) / "summary.json").read_text())
    assert s["min_separation_m"] == pytest.approx(min(seps))
    assert [e["strut"] for e in s["task_log"]] == seq
    assert s["struts_total"] == s["struts_assembled"] == n_struts and s["checks_passed"]


def published_and_recorded(out: Path) -> tuple[dict[str, int], dict[str, int], dict]:
    """(messages published per topic summed over the nodes' own counters in
    ``out/logs/*.log``, messages per topic in the bag read with rosbags, per-node counts).
    Every node log but the zenoh bridge's must hold exactly one counter line."""
    from rosbags.highlevel import AnyReader

    published: dict[str, int] = {}
    per_node = {}
    for log in sorted((Path(out) / "logs").glob("*.log")):
        lines = [ln for ln in log.read_text().splitlines()
                 if ln.startswith("published message counts: ")]
        if log.stem != "zenoh_bridge":           # a plain Node: no counters, publishes none
            assert len(lines) == 1, f"{log.name}: no publish counts (did it end cleanly?)"
        for ln in lines:
            counts = json.loads(ln.split(": ", 1)[1])
            per_node[log.stem] = counts
            for topic, n in counts.items():
                published[topic] = published.get(topic, 0) + n
    with AnyReader([Path(out) / "bag"]) as rd:
        recorded = {c.topic: 0 for c in rd.connections}
        for conn, _t, _raw in rd.messages():
            recorded[conn.topic] += 1
    return published, recorded, per_node


def check_published_equals_recorded(out: Path, truss_messages: int = 1) -> dict:
    """Per topic, messages published == messages recorded; returns the per-node counts.
    ``truss_messages``: /truss/model messages expected (2 with ``sequencer.sites:
    access``: the model again with the sequence's access sites)."""
    published, recorded, per_node = published_and_recorded(out)
    assert set(recorded) == set(published), (set(recorded) ^ set(published))
    for topic in sorted(published):
        assert recorded[topic] == published[topic], (topic, published[topic], recorded[topic])
    assert published["/assembly/sequence"] == 1
    assert published["/truss/model"] == truss_messages
    return per_node


STANDALONE = Path(__file__).with_name("bag_readers_standalone.py")


def check_third_party_readers(out: Path, n_struts: int) -> dict:
    """``bag_readers_standalone.py`` in a fresh interpreter with the project's packages,
    rclpy and rosidl blocked: rosbags (EMPTY typestore) and the mcap reader both decode
    every message; their per-topic counts equal the bag's (rosbags here, with the
    project installed) and the decoded sequence / installed struts agree."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, str(STANDALONE), str(Path(out) / "bag")],
                          capture_output=True, text=True, timeout=180, cwd="/")
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout)
    _, recorded, _ = published_and_recorded(out)
    assert got["rosbags"] == recorded and got["mcap"] == recorded
    assert got["blocked_modules_loaded"] == []
    assert got["rosbags_sequence"] == got["mcap_sequence"]
    assert sorted(got["mcap_sequence"]) == list(range(1, n_struts + 1))
    assert got["rosbags_installed"] == got["mcap_installed"] == got["mcap_sequence"]
    return got
