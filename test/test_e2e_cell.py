"""End to end: ``truss-cell run`` on the paper case with 3 robots, real processes over DDS
(isolated domain, localhost discovery), checked FROM THE BAG with rosbags -- not from the
nodes' own claims (the run's summary is compared against the independent check).

One run per session (the ``paper_run`` fixture of test/paper_run.py, shared with the
viewer's tests), with the cell config copied and the Zenoh bridge enabled on a free
loopback port: a separate Zenoh client process listens to the cell's status while the run
goes on; the live Rerun view is on too (``--view --save``)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from run_checks import (
    check_bag_assembly,
    check_published_equals_recorded,
    check_third_party_readers,
    published_and_recorded,
)

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("truss_assembly_interfaces")

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
COMPLETED = ["orbit.semi_major_axis_m", "orbit.eccentricity", "orbit.mu_m3ps2",
             "robots.plume_half_angle_rad", "robots.plume_length_m"]


def _ok(run) -> None:
    assert run.proc.returncode == 0, run.proc.stderr[-3000:] + run.proc.stdout[-2000:]


def test_run_exits_zero_and_writes_summary(paper_run):
    _ok(paper_run)
    lines = paper_run.proc.stdout.splitlines()
    assert lines[0] == f"config: {paper_run.config}"
    assert any(line.startswith("[ 24/24]") for line in lines), paper_run.proc.stdout
    s = json.loads((paper_run.out / "summary.json").read_text())
    for key in ("truss", "robots", "struts_total", "struts_assembled", "task_log",
                "min_separation_m", "min_obstacle_clearance_m", "total_delta_v_mps",
                "makespan_s", "wall_time_s"):
        assert key in s
    assert s["truss"] == "paper_case" and s["robots"] == [1, 2, 3]
    assert s["struts_total"] == s["struts_assembled"] == 24
    assert len(s["task_log"]) == 24 and s["checks_passed"] and not s["problems"]
    for e in s["task_log"]:
        assert set(e) >= {"strut", "sve", "robot", "transfer_start_s", "arrive_s",
                          "install_end_s", "delta_v_mps"}
    assert s["total_delta_v_mps"] > 0 and s["makespan_s"] > 0 and s["wall_time_s"] > 0
    # beside the executed makespan: the sequencer's time model (the paper case's ACO
    # optimum, docs/benchmarks.md "Mission sequencing") and the execution model's
    # prediction of the bag's sequence from the config's planners and coordinator
    from truss_assembly.core.cell_config import execution_model
    from truss_assembly.core.cell_run import depots_from_config
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.core.runlog import predicted_makespan, read_run

    assert s["model_makespan_s"] == pytest.approx(1754.68, abs=0.01)
    assert [q["assembly_time_s"] for q in s["sequences"]] == [s["model_makespan_s"]]
    cfg = load_cell_config(paper_run.config)
    again = predicted_makespan(read_run(paper_run.out / "bag"), execution_model(cfg),
                               depots_from_config(cfg))
    assert s["predicted_makespan_s"] == pytest.approx(again, rel=1e-12)
    assert s["predicted_makespan_s"] > s["model_makespan_s"]
    assert set(s["cpu_time_s"]) >= {"simulator", "coordinator", "recorder", "markers",
                                    "sequencer", "planner_1", "planner_2", "planner_3"}


def test_summary_splits_delta_v_by_purpose_and_reports_arrival_and_site_errors(paper_run):
    """An exact world (stm, no dispersions): every executed burn is a planned one (the
    summary's Delta-V by purpose, read from /robot_<i>/burns, adds up to the robots' own
    count), every robot truly arrives at its committed goal and stays on its site."""
    _ok(paper_run)
    s = json.loads((paper_run.out / "summary.json").read_text())
    assert s["correction_delta_v_mps"] == 0.0 and s["station_keeping_delta_v_mps"] == 0.0
    assert s["nominal_delta_v_mps"] == pytest.approx(s["total_delta_v_mps"], rel=1e-9)
    assert s["cell_spec"]["dispersions"]["enabled"] is False
    misses = [e["arrival_miss_m"] for e in s["task_log"] if e["arrival_miss_m"] is not None]
    assert misses and max(misses) < 1e-3
    assert s["max_site_error_m"] is not None and s["max_site_error_m"] < 1e-3


def test_values_left_out_of_the_config_are_completed_alike_for_every_node(paper_run):
    """The fixture's config has no orbit and no plume cone: the run says so and every node
    ran with the spec's defaults -- the bag checks (every robot within the site tolerance
    at every install, separation, clearance) pass only when the planners and the simulator
    flew the same orbit."""
    from truss_assembly.core.spec import DEFAULT_ORBIT, DEFAULT_ROBOT

    _ok(paper_run)
    assert "not in the config, every node uses the default: " + ", ".join(COMPLETED) in \
        paper_run.proc.stdout
    s = json.loads((paper_run.out / "summary.json").read_text())
    spec = s["cell_spec"]
    assert spec["completed_from_defaults"] == COMPLETED
    assert spec["orbit"] == {"semi_major_axis_m": DEFAULT_ORBIT.semi_major_axis_m,
                             "eccentricity": DEFAULT_ORBIT.eccentricity,
                             "mu_m3ps2": DEFAULT_ORBIT.mu_m3ps2}
    assert spec["robot"]["plume_length_m"] == DEFAULT_ROBOT.plume_length_m
    assert s["checks_passed"] and not s["problems"]


def test_bag_shows_a_correct_assembly(paper_run):
    """Independent of the summary: decode the bag and check every property again."""
    _ok(paper_run)
    check_bag_assembly(paper_run.out, paper_run.config, [1, 2, 3], 24)


def test_runlog_checks_pass_on_the_run_and_catch_broken_records(paper_run):
    """core.runlog's checks on the real bag pass -- and fail on doctored copies of it."""
    from truss_assembly.core.cell_config import run_limits
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.core.runlog import check_run, read_run

    _ok(paper_run)
    log = read_run(paper_run.out / "bag")
    lim = run_limits(load_cell_config(paper_run.config))

    def check(lg):
        return check_run(lg, lim.min_separation_m, lim.keep_outs,
                         site_tolerance_m=lim.site_tolerance_m,
                         robot_radius_m=lim.robot_radius_m)

    good = check(log)
    assert good.ok, good.problems
    assert good.struts_installed == 24 and good.min_separation_m >= 2.0
    assert good.min_obstacle_clearance_m >= 0.0

    swapped = replace(log, installs=[log.installs[1], log.installs[0], *log.installs[2:]])
    assert any("differs from the sequence" in p for p in check(swapped).problems)
    first = log.installs[0]
    overlap = replace(first, end_s=log.installs[1].start_s + 1.0)
    assert any("overlap" in p for p in
               check(replace(log, installs=[overlap, *log.installs[1:]])).problems)
    dropped = replace(log, installs=log.installs[:-1])
    assert any("never installed" in p for p in check(dropped).problems)
    t, p = log.odom[first.robot_id]
    off = p.copy()
    off[(t >= first.start_s) & (t <= first.end_s)] += [0.2, 0.0, 0.0]
    moved = replace(log, odom={**log.odom, first.robot_id: (t, off)})
    assert any("from strut" in q for q in check(moved).problems)
    # a robot put where another one is: separation broken
    a, b = log.robots[:2]
    ta, pa = log.odom[a]
    tb, pb = log.odom[b]
    clash = replace(log, odom={**log.odom, b: (ta, pa + [0.5, 0.0, 0.0])})
    assert any("came" in q and "close" in q for q in check(clash).problems)
    # a static keep-out around a robot's depot: clearance broken
    from truss_assembly.core.geometry import SphereKeepOut

    ko = SphereKeepOut("x", 1.0, pb[:1].copy())
    bad = check_run(log, lim.min_separation_m, [ko], robot_radius_m=lim.robot_radius_m)
    assert any("keep-out" in q for q in bad.problems)


def test_every_published_message_is_in_the_bag(paper_run):
    """The nodes' own publish counters (printed when each process ended) against the bag's
    message counts, read here with rosbags."""
    _ok(paper_run)
    per_node = check_published_equals_recorded(paper_run.out)
    published, _, _ = published_and_recorded(paper_run.out)
    assert published["/clock"] > 100 and published["/visualization/markers"] > 5
    assert per_node["simulator"]["/robot_1/odom"] == published["/robot_1/odom"]


def test_third_party_readers_decode_the_run_without_the_project(paper_run):
    """rosbags (empty typestore) and mcap + mcap_ros2 decode every message of the REAL
    run's bag in an interpreter where this project, rclpy and rosidl cannot be imported."""
    _ok(paper_run)
    check_third_party_readers(paper_run.out, 24)


def test_report_of_the_real_run_has_nontrivial_figures(paper_run, tmp_path):
    import matplotlib.image as mpimg

    _ok(paper_run)
    assert (paper_run.out / "report" / "report.md").is_file()      # written by the run
    out = tmp_path / "report"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "truss_assembly.cli", "report",
                           str(paper_run.out), "--out", str(out)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    md = (out / "report.md").read_text()
    assert "paper_case" in md and "| struts assembled | 24 |" in md
    pngs = sorted(out.glob("*.png"))
    assert {p.name for p in pngs} >= {"trajectories.png", "distances.png", "gantt.png",
                                      "delta_v.png"}
    for png in pngs:
        img = mpimg.imread(png)
        assert img.shape[0] >= 300 and img.shape[1] >= 300, png.name
        rgb = img[..., :3].reshape(-1, 3)
        colours = np.unique((rgb * 255).astype(np.uint8), axis=0)
        assert len(colours) > 50, (png.name, len(colours))         # more than axes
        assert float(rgb.std()) > 0.05, png.name


def test_zenoh_bridge_served_the_run(paper_run):
    _ok(paper_run)
    assert (paper_run.out / "logs" / "zenoh_bridge.log").is_file()
    samples = [e for e in paper_run.zenoh_events if e["event"] == "sample"]
    assert all(e["key"] == "truss/paper_case/status" for e in samples)
    running = [e["value"] for e in samples if e["value"]["phase"] == "executing"]
    assert len(running) >= 3, paper_run.zenoh_events      # the mission as it went on
    assert all(v["struts_total"] == 24 for v in running)
    done = [len(v["assembled_strut_ids"]) for v in running]
    assert done == sorted(done) and done[-1] > done[0]    # struts installed meanwhile
    stamps = [e["value"]["header"]["stamp"]["sec"] for e in samples]
    assert all(math.isfinite(t) for t in stamps) and stamps == sorted(stamps)
    last = samples[-1]["value"]
    if last["phase"] == "done":                 # the client stops there when it gets it
        assert sorted(last["assembled_strut_ids"]) == list(range(1, 25))
