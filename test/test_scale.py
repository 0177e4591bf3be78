"""Scale (issue 8), the small version for ``make test``: ``truss-cell run`` with 10 robots
(16 processes) on a generated octet truss (1 x 1 x 1 cubic cell, 36 struts of 4 m, 10
SVEs), written by ``bench/scale.py``'s :func:`write_cell` (the bench runs the 240-strut
block) with access-aware sites, parking and the other scale settings of the bench.
Checked from the bag like the paper-case run; the summary has every node's CPU."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
from ros_helpers import require_ros
from run_checks import check_bag_assembly, check_published_equals_recorded

require_ros()
pytest.importorskip("rosbags")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("bench_scale", ROOT / "bench" / "scale.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_generated_scale_config_is_the_committed_one(tmp_path):
    """``bench/scale.py --generate`` writes what is committed in config/."""
    bench = _bench()
    path = bench.write_cell(tmp_path, (2, 2, 2), 10)
    assert path.read_text() == (ROOT / "config" / "cell_scale.yaml").read_text()
    name = "octet_2x2x2_4m.yaml"
    assert (tmp_path / "trusses" / name).read_text() == \
        (ROOT / "config" / "trusses" / name).read_text()
    truss = bench.scale_truss(2, 2, 2)
    assert truss.n_struts >= 200 and truss.n_sves == 92


@pytest.mark.parametrize("cells, config_name, struts", [
    ((5, 4, 2), "cell_scale_1k.yaml", 1112), ((2, 2, 2), "cell_scale_8m.yaml", 240)])
def test_generated_8m_cone_configs_are_the_committed_ones(tmp_path, cells, config_name,
                                                          struts):
    """``bench/scale.py --generate --cells ... --plume-length 8 --access-aware
    --solver disassembly --config-name ...``: the 1,112-strut block and the 240-strut
    block with the paper cell's 8 m exhaust cone, sequenced by disassembly."""
    bench = _bench()
    path = bench.write_cell(tmp_path, cells, 10, config_name=config_name,
                            plume_length_m=8.0, access_aware=True, solver="disassembly")
    assert path.read_text() == (ROOT / "config" / config_name).read_text()
    name = "octet_{}x{}x{}_4m.yaml".format(*cells)
    assert (tmp_path / "trusses" / name).read_text() == \
        (ROOT / "config" / "trusses" / name).read_text()
    assert bench.scale_truss(*cells).n_struts == struts


def test_ten_robots_complete_a_generated_truss(ros_env, tmp_path):
    bench = _bench()
    config = bench.write_cell(tmp_path / "config", (1, 1, 1), 10)
    out = tmp_path / "run"
    s = bench.run_cell(config, out, seed=1, timeout_s=150.0, env=ros_env)
    assert s["exit"] == 0, s["stderr_tail"]
    assert s["robots"] == list(range(1, 11))
    assert s["struts_total"] == s["struts_assembled"] == 36
    labels = {"recorder", "simulator", "sequencer", "coordinator", "markers",
              *(f"planner_{r}" for r in range(1, 11))}
    assert set(s["cpu_time_s"]) == labels
    assert all(v > 0 for v in s["cpu_time_s"].values())
    assert s["run_cpu_s"] >= sum(s["cpu_time_s"].values()) * 0.9
    check_bag_assembly(out, config, list(range(1, 11)), 36)
    check_published_equals_recorded(out, truss_messages=2)   # + the access sites
    assert json.loads((out / "summary.json").read_text())["wall_time_s"] > 0
