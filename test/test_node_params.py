"""Parameters of the cell's nodes: config-file fallback, ROS override precedence, errors."""

import pytest
from ros_helpers import require_ros

require_ros()
pytest_plugins = ["node_harness"]      # the `ros` fixture

from rclpy.parameter import Parameter  # noqa: E402

from truss_assembly.core.errors import UserError  # noqa: E402
from truss_assembly.nodes.planner import PlannerNode  # noqa: E402
from truss_assembly.nodes.simulator import SimulatorNode  # noqa: E402

pytestmark = pytest.mark.ros

CONFIG = """
/**:
  ros__parameters:
    use_sim_time: true
    cell: {num_robots: 2}
    orbit: {semi_major_axis_m: 7000000.0, eccentricity: 0.05, mu_m3ps2: 398600441800000.0}
    robots: {depot_positions_m: [0.0, -5.0, 0.0, 0.0, 5.0, 0.0]}
/**/planner:
  ros__parameters:
    planner: {t_max_s: 333.0, n_neighbors: NEIGHBORS}
simulator:
  ros__parameters:
    sim: {tick_s: 2.0, paused: true}
"""


def _config(tmp_path, neighbors="7"):
    path = tmp_path / "cell.yaml"
    path.write_text(CONFIG.replace("NEIGHBORS", neighbors))
    return str(path)


def _planner(ros, cfg, **over):
    params = [Parameter("config_file", value=cfg), Parameter("robot_id", value=1)]
    params += [Parameter(k, value=v) for k, v in over.items()]
    return ros.add(PlannerNode(context=ros.context, namespace="robot_1",
                               parameter_overrides=params))


def test_values_come_from_the_config_file(ros, tmp_path):
    node = _planner(ros, _config(tmp_path))
    assert node.p("planner.t_max_s") == 333.0          # from /**/planner
    assert node.p("planner.n_neighbors") == 7
    assert node.p("orbit.eccentricity") == 0.05         # from /**
    assert node.p("planner.dt_s") == 1.0                # code default (not in the file)
    assert node.get_parameter("use_sim_time").value is True
    assert node.planner.options.t_max_s == 333.0 and node.planner.orbit.e == 0.05
    sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=[
        Parameter("config_file", value=_config(tmp_path))]))
    assert sim.robot_ids == [1, 2] and sim.tick_s == 2.0
    assert sim.get_parameter("use_sim_time").value is False   # the clock source


def test_ros_overrides_win_over_the_file(ros, tmp_path):
    node = _planner(ros, _config(tmp_path), **{"planner.t_max_s": 222.0,
                                               "use_sim_time": False})
    assert node.p("planner.t_max_s") == 222.0
    assert node.get_parameter("use_sim_time").value is False


def test_wrong_type_in_file_names_file_and_field(ros, tmp_path):
    cfg = _config(tmp_path, neighbors="many")
    with pytest.raises(UserError) as err:
        _planner(ros, cfg)
    assert str(err.value).startswith(cfg) and "planner.n_neighbors" in str(err.value)
    assert "expected an integer" in str(err.value)


def test_missing_config_file(ros, tmp_path):
    with pytest.raises(UserError, match="not found"):
        _planner(ros, str(tmp_path / "nope.yaml"))


@pytest.mark.parametrize("name", ["cell.yaml", "cell_scale.yaml"])
def test_coordinator_options_match_the_in_process_reading(ros, name):
    """The coordinator node and coordination_options_from_config (in-process runs, bench)
    read the same CoordinationOptions from a cell config."""
    from pathlib import Path

    from truss_assembly.core.cell_config import coordination_options
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.nodes.coordinator import Coordinator

    path = Path(__file__).resolve().parents[1] / "config" / name
    node = ros.add(Coordinator(context=ros.context, parameter_overrides=[
        Parameter("config_file", value=str(path))]))
    core = coordination_options(load_cell_config(path))
    assert node.options == core
    if name == "cell_scale.yaml":      # values from the file, not defaults
        assert (core.park_after_installs, core.clear_way_m, core.plume_length_m) == \
            (1, 4.0, 4.0)


@pytest.mark.parametrize("name", ["cell.yaml", "cell_scale.yaml"])
def test_planner_options_match_the_in_process_reading(ros, name):
    """The planner node and cell_config.planner_options (truss-cell plan/run checks,
    bench scripts) read the same PlannerOptions from a cell config, the cell-wide orbit
    and robot values included."""
    from pathlib import Path

    from truss_assembly.core.cell_config import planner_options
    from truss_assembly.core.config import load_cell_config

    path = str(Path(__file__).resolve().parents[1] / "config" / name)
    node = _planner(ros, path)
    core = planner_options(load_cell_config(path))
    assert node._options({}) == core
    cfg = load_cell_config(path)
    assert (core.orbit_a_m, core.orbit_e, core.plume_length_m) == (
        cfg.get("orbit.semi_major_axis_m"), cfg.get("orbit.eccentricity"),
        cfg.get("robots.plume_length_m"))


def test_planner_options_from_cell_config_name_the_field(tmp_path):
    """A bad cell-wide value or a planner.* copy of one names the file and the field."""
    from truss_assembly.core.cell_config import planner_options
    from truss_assembly.core.config import load_cell_config

    bad = tmp_path / "bad.yaml"
    bad.write_text(CONFIG.replace("NEIGHBORS", "7").replace(
        "robots: {", "robots: {radius_m: -1.0, "))
    with pytest.raises(UserError, match="robots.radius_m"):
        planner_options(load_cell_config(bad))
    dup = tmp_path / "dup.yaml"
    dup.write_text(CONFIG.replace("NEIGHBORS", "7, plume_length_m: 3.0"))
    with pytest.raises(UserError, match=r"planner\.plume_length_m.*/\*\* section"):
        planner_options(load_cell_config(dup))
