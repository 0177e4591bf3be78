"""Bad input, clear answers: every ``truss-cell`` command on malformed files.

Each command must exit non-zero with ONE line on stderr naming the file, the field and
the problem -- never a traceback. The malformed inputs are written here (tmp_path) from
small valid bases:

* truss files (``check-truss``, ``sequence``, and ``run`` through ``cell.truss_file``): a
  one-tetrahedron truss in the format of ``truss_assembly.core.truss`` (``nodes: {id:
  [x, y, z]}``, ``struts: {id: [node, node]}``, ``sves: {id: {type, struts}}``,
  ``strut_radius_m``, ``site_standoff_m``; metres, structure frame) with missing keys,
  wrong types, unknown ids, a disconnected second part, a non-rigid (strut removed) part,
  NaN and negative values;
* cell configs (``plan --config``, ``run --config``): ``config/cell.yaml`` with e >= 1,
  NaN, negative limits, wrong types, missing keys;
* motion-planning scenarios (``plan``): ``config/scenarios/paper_fig2.yaml`` with the same
  kinds of errors.

A command that does not exist on this checkout is skipped (with its name). Cases where a
command lacks the validation are marked ``xfail`` with the reason (the command's owner
adds the check; the marker then shows XPASS and goes).
"""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from truss_assembly import cli

REPO = Path(__file__).resolve().parents[1]
CELL_YAML = REPO / "config" / "cell.yaml"
SCENARIO = REPO / "config" / "scenarios" / "paper_fig2.yaml"


def _commands() -> set[str]:
    parser = cli.build_parser()
    for action in parser._actions:  # argparse keeps subparsers here
        if hasattr(action, "choices") and isinstance(action.choices, dict):
            return set(action.choices)
    return set()


COMMANDS = _commands()


def need(command: str):
    if command not in COMMANDS:
        pytest.skip(f"truss-cell {command} does not exist on this checkout")


def run_cli(args, tmp_path, timeout=120) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    return subprocess.run([sys.executable, "-m", "truss_assembly.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=tmp_path)


def assert_one_line_error(res, path: Path, field: str):
    out = res.stdout + res.stderr
    assert "Traceback" not in out, out
    assert res.returncode != 0, out
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one error line, got:\n{res.stderr}"
    line = lines[0]
    assert path.name in line, f"file {path.name} not named: {line}"
    assert field in line, f"field {field!r} not named: {line}"


# --------------------------------------------------------------------------- truss files
TETRA = {
    "name": "one_tetrahedron",
    "strut_radius_m": 0.05,
    "site_standoff_m": 0.75,
    "nodes": {1: [0.0, 0.0, 0.0], 2: [2.0, 0.0, 0.0], 3: [1.0, 1.732, 0.0],
              4: [1.0, 0.577, 1.633]},
    "struts": {1: [1, 2], 2: [2, 3], 3: [3, 1], 4: [1, 4], 5: [2, 4], 6: [3, 4]},
    "sves": {"a": {"type": "tetrahedron", "struts": [1, 2, 3, 4, 5, 6]}},
}


def _mut(fn):
    def make():
        d = copy.deepcopy(TETRA)
        fn(d)
        return d
    return make


def _disconnected(d):
    off = [50.0, 0.0, 0.0]
    for k in (1, 2, 3, 4):
        d["nodes"][k + 4] = [a + b for a, b in zip(TETRA["nodes"][k], off)]
    for k, (a, b) in TETRA["struts"].items():
        d["struts"][k + 6] = [a + 4, b + 4]
    d["sves"]["b"] = {"type": "tetrahedron", "struts": [7, 8, 9, 10, 11, 12]}


def _non_rigid(d):
    del d["struts"][6]
    d["sves"]["a"]["struts"] = [1, 2, 3, 4, 5]


TRUSS_CASES = {
    # name: (mutation, field expected in the message)
    "missing_nodes": (_mut(lambda d: d.pop("nodes")), "nodes"),
    "missing_struts": (_mut(lambda d: d.pop("struts")), "struts"),
    "missing_sves": (_mut(lambda d: d.pop("sves")), "sves"),
    "node_wrong_type": (_mut(lambda d: d["nodes"].__setitem__(2, ["two", 0.0, 0.0])),
                        "nodes.2"),
    "node_nan": (_mut(lambda d: d["nodes"].__setitem__(3, [math.nan, 1.0, 0.0])), "nodes.3"),
    "strut_unknown_node": (_mut(lambda d: d["struts"].__setitem__(5, [2, 99])), "struts.5"),
    "sve_unknown_strut": (_mut(lambda d: d["sves"]["a"].__setitem__(
        "struts", [1, 2, 3, 4, 5, 42])), "sves.a"),
    "sve_unknown_type": (_mut(lambda d: d["sves"]["a"].__setitem__("type", "cube")), "sves.a"),
    "disconnected": (_mut(_disconnected), "struts"),
    "non_rigid": (_mut(_non_rigid), "sves.a"),
    "negative_radius": (_mut(lambda d: d.__setitem__("strut_radius_m", -0.05)),
                        "strut_radius_m"),
    "nan_radius": (_mut(lambda d: d.__setitem__("strut_radius_m", math.nan)),
                   "strut_radius_m"),
}


def _write_yaml(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_base_truss_is_valid_for_check_truss(tmp_path):
    """The valid base passes (so the failures below are due to the mutations)."""
    need("check-truss")
    p = _write_yaml(tmp_path / "tetra.yaml", TETRA)
    res = run_cli(["check-truss", p], tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize("case", sorted(TRUSS_CASES))
@pytest.mark.parametrize("command", ["check-truss", "sequence"])
def test_truss_file_errors(command, case, tmp_path):
    need(command)
    make, field = TRUSS_CASES[case]
    p = _write_yaml(tmp_path / f"{case}.yaml", make())
    res = run_cli([command, p], tmp_path)
    assert_one_line_error(res, p, field)


def test_truss_file_not_yaml(tmp_path):
    for command in ("check-truss", "sequence"):
        if command not in COMMANDS:
            continue
        p = tmp_path / "broken.yaml"
        p.write_text("nodes: {1: [0, 0, 0]\nstruts: [\n")
        assert_one_line_error(run_cli([command, p], tmp_path), p, "line")
    if not {"check-truss", "sequence"} & COMMANDS:
        pytest.skip("neither check-truss nor sequence exists on this checkout")


def _cell_config(tmp_path, mutate, truss=None) -> Path:
    cfg = yaml.safe_load(CELL_YAML.read_text())
    if truss is not None:
        cfg["/**"]["ros__parameters"]["cell"]["truss_file"] = str(truss)
    mutate(cfg)
    return _write_yaml(tmp_path / "cell.yaml", cfg)


@pytest.mark.parametrize("case", ["strut_unknown_node", "disconnected", "nan_radius"])
def test_run_with_bad_truss_file(case, tmp_path):
    need("run")
    make, field = TRUSS_CASES[case]
    truss = _write_yaml(tmp_path / f"{case}.yaml", make())
    cfg = _cell_config(tmp_path, lambda c: None, truss=truss)
    res = run_cli(["run", "--config", cfg, "--out", tmp_path / "out", "--timeout", "10",
                   "--quiet"], tmp_path)
    assert_one_line_error(res, truss, field)


# --------------------------------------------------------------------------- cell configs
def _shared(c):
    return c["/**"]["ros__parameters"]


def _set(path: str, value, section="/**"):
    def mutate(c):
        node = c[section]["ros__parameters"]
        keys = path.split(".")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value
    return mutate


def _drop(path: str, section="/**"):
    def mutate(c):
        node = c[section]["ros__parameters"]
        keys = path.split(".")
        for k in keys[:-1]:
            node = node[k]
        node.pop(keys[-1])
    return mutate


RUN_CONFIG_CASES = {
    "num_robots_zero": (_set("cell.num_robots", 0), "cell.num_robots", ""),
    "num_robots_wrong_type": (_set("cell.num_robots", "three"), "cell.num_robots", ""),
    "num_robots_missing": (_drop("cell.num_robots"), "cell.num_robots", ""),
    "eccentricity_ge_1": (_set("orbit.eccentricity", 1.2), "orbit.eccentricity",
                          ""),
    "semi_major_axis_nan": (_set("orbit.semi_major_axis_m", math.nan),
                            "orbit.semi_major_axis_m",
                            ""),
    "truss_file_missing": (_set("cell.truss_file", "trusses/no_such_truss.yaml"),
                           "truss_file", ""),
    "depots_too_few": (_set("robots.depot_positions_m", [0.0, 0.0, 0.0]),
                       "robots.depot_positions_m", ""),
    "negative_delta_v_max": (_set("planner.delta_v_max_mps", -0.5, section="/**/planner"),
                             "planner.delta_v_max_mps",
                             ""),
}


@pytest.mark.parametrize("case", sorted(RUN_CONFIG_CASES))
def test_run_with_bad_config(case, tmp_path, request):
    need("run")
    mutate, field, gap = RUN_CONFIG_CASES[case]
    if gap:
        request.applymarker(pytest.mark.xfail(strict=False, reason=gap))
    cfg = _cell_config(tmp_path, mutate)
    res = run_cli(["run", "--config", cfg, "--out", tmp_path / "out", "--timeout", "10",
                   "--quiet"], tmp_path)
    assert_one_line_error(res, cfg, field)


def test_run_with_config_not_yaml(tmp_path):
    need("run")
    p = tmp_path / "cell.yaml"
    p.write_text("/**:\n  ros__parameters: {cell: [\n")
    assert_one_line_error(run_cli(["run", "--config", p, "--out", tmp_path / "o"], tmp_path),
                          p, "line")


def test_scenario_not_yaml_names_the_line(tmp_path):
    need("plan")
    p = tmp_path / "scenario.yaml"
    p.write_text("orbit: {a_m: 7.0e6\nrobots: [\n")
    assert_one_line_error(run_cli(["plan", p], tmp_path), p, "line")


def test_one_yaml_loader_reads_floats_as_ros_does(tmp_path):
    """``load_yaml`` (cell configs, truss files, scenarios): ``1e9`` and ``1.0e9`` are
    floats, as ROS 2's parameter parser reads them (PyYAML alone: strings); a folder or
    a missing file is a UserError naming the file."""
    from truss_assembly.core.config import load_cell_config, load_yaml
    from truss_assembly.core.errors import UserError

    p = tmp_path / "cell.yaml"
    p.write_text("/**:\n  ros__parameters:\n    a: 1e9\n    b: 1.0e9\n    c: -.5\n"
                 "    d: 10\n    e: '1e9'\n    f: .inf\n")
    cfg = load_cell_config(p)
    assert cfg.shared == {"a": 1e9, "b": 1e9, "c": -0.5, "d": 10, "e": "1e9",
                          "f": float("inf")}
    assert isinstance(cfg.shared["d"], int)
    for bad in (tmp_path, tmp_path / "missing.yaml"):
        with pytest.raises(UserError) as err:
            load_yaml(bad)
        assert str(bad) in str(err.value)


# --------------------------------------------------------------------------- scenarios
def _scenario(mutate):
    d = yaml.safe_load(SCENARIO.read_text())
    d["planner"]["time_budget_s"] = 0.5
    mutate(d)
    return d


def _robot(i, key, value):
    def mutate(d):
        d["robots"][i][key] = value
    return mutate


PLAN_CASES = {
    "orbit_missing": (lambda d: d.pop("orbit"), "orbit"),
    "e_ge_1": (lambda d: d["orbit"].__setitem__("e", 1.0), "orbit"),
    "e_wrong_type": (lambda d: d["orbit"].__setitem__("e", "low"), "orbit.e"),
    "a_nan": (lambda d: d["orbit"].__setitem__("a_m", math.nan), "orbit.a_m"),
    "negative_delta_v_max": (lambda d: d["planner"].__setitem__("delta_v_max_mps", -0.5),
                             "delta_v_max_mps"),
    "unknown_planner_option": (lambda d: d["planner"].__setitem__("warp_drive", 1),
                               "warp_drive"),
    "robots_missing": (lambda d: d.pop("robots"), "robots"),
    "start_short": (_robot(0, "start", [0.0, 1.0, 2.0, 0.0, 0.0]), "start"),
    "goal_nan": (_robot(0, "goal", [math.nan, 0.0, 0.0, 0.0, 0.0, 0.0]), "goal"),
    "obstacle_negative_radius": (lambda d: d["obstacles"][0].__setitem__("radius_m", -3.0),
                                 "obstacles.0"),
    "t0_wrong_type": (lambda d: d.__setitem__("t0_s", "soon"), "t0_s"),
}


@pytest.mark.parametrize("case", sorted(PLAN_CASES))
def test_plan_with_bad_scenario(case, tmp_path):
    need("plan")
    if not SCENARIO.exists():
        pytest.skip(f"{SCENARIO} not on this checkout")
    mutate, field = PLAN_CASES[case]
    p = _write_yaml(tmp_path / f"{case}.yaml", _scenario(mutate))
    assert_one_line_error(run_cli(["plan", p], tmp_path), p, field)


def test_plan_with_bad_config(tmp_path):
    need("plan")
    cfg = _cell_config(tmp_path, _set("planner.dt_s", -1.0, section="/**/planner"))
    scen = _write_yaml(tmp_path / "ok.yaml", _scenario(lambda d: d["planner"].pop("dt_s")))
    # (the message names field "planner" and the problem "PlannerOptions.dt_s ...")
    assert_one_line_error(run_cli(["plan", scen, "--config", cfg], tmp_path), cfg, "dt_s")


def test_plan_with_missing_files(tmp_path):
    need("plan")
    missing = tmp_path / "nope.yaml"
    assert_one_line_error(run_cli(["plan", missing], tmp_path), missing, "file")
