"""The paper-case cell under uncertainty, as separate ROS processes, checked from the bag.

``truss-cell run`` with the simulator on Basilisk with J2 (``sim.propagator: basilisk``,
``sim.j2: true``), the issue's dispersions on (2 % burn magnitude, 1 deg pointing, 5 cm and
1 mm/s navigation, all 1 sigma), the robots' guidance correcting and station keeping their
holds, and every node padding for it (core/uncertainty.py). The checks read the truth from
the bag -- the simulator's odometry and burns -- not from any node's claims: every strut
installed once, each robot within the site tolerance during its install, separation and
clearance held; the odometry differs measurably from the committed plans (the errors
act) and the correction Delta-V is reported.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from run_checks import check_bag_assembly

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("truss_assembly_interfaces")
pytest.importorskip("Basilisk")

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def dispersed_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("dispersed")
    shutil.copytree(ROOT / "config", base / "config")
    config = base / "config" / "cell.yaml"
    raw = yaml.safe_load(config.read_text())
    raw["/**"]["ros__parameters"]["dispersions"]["enabled"] = True
    sim = raw["simulator"]["ros__parameters"]
    sim["sim"]["propagator"] = "basilisk"
    sim["sim"]["j2"] = True
    sim["guidance"]["enabled"] = True
    config.write_text(yaml.safe_dump(raw, sort_keys=False))
    out = base / "run"
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(1 + (os.getpid() * 11 + 3) % 100)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    proc = subprocess.run(
        [sys.executable, "-m", "truss_assembly.cli", "run", "--config", str(config),
         "--out", str(out), "--seed", "1", "--timeout", "400", "--no-report"],
        env=env, capture_output=True, text=True, timeout=480)
    return proc, out, config


def test_a_dispersed_basilisk_j2_cell_assembles_the_paper_case(dispersed_run):
    proc, out, config = dispersed_run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["struts_assembled"] == s["struts_total"] == 24
    assert s["checks_passed"] and not s["problems"]
    assert s["cell_spec"]["dispersions"]["enabled"] is True
    # independently of the summary: the bag's truth, the configured site tolerance
    check_bag_assembly(out, config, [1, 2, 3], 24)
    # the errors act: the robots truly miss their committed goals, and correct for it
    misses = [e["arrival_miss_m"] for e in s["task_log"] if e["arrival_miss_m"] is not None]
    assert misses and max(misses) > 0.01
    assert s["correction_delta_v_mps"] > 0.0 and s["station_keeping_delta_v_mps"] > 0.0
    assert 0.0 < s["max_site_error_m"] <= 0.5
    assert s["nominal_delta_v_mps"] > s["correction_delta_v_mps"]
