"""Launch the whole cell on a real ROS 2 Jazzy install (needs launch and launch_ros).

    ros2 launch truss_assembly cell.launch.py [config_file:=/path/cell.yaml] [num_robots:=3]

Starts the sequencer, one planner per robot (namespace ``/robot_<i>``, parameter
``robot_id``), the coordinator, the simulator and the markers node (RViz markers on
``/visualization/markers``; robot size, plume cone and the static obstacles come from the
config's shared ``robots.*`` and ``keep_outs.*``, the same values the coordinator and the
planners use), all with ``--params-file`` = the cell config (default:
``share/truss_assembly/config/cell.yaml``). Every node but the simulator
uses sim time (``use_sim_time`` in the config's ``/**`` section); the simulator publishes
``/clock``. ``num_robots`` defaults to ``cell.num_robots`` of the config file.

This file imports ``launch``/``launch_ros`` only inside :func:`generate_launch_description`
so that it can be byte-compiled and inspected where those packages are absent (the pip
development environment has no ``launch``).
"""

from __future__ import annotations

import os

PACKAGE = "truss_assembly"


def _default_config() -> str:
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory(PACKAGE), "config", "cell.yaml")


def _num_robots_from(config_file: str) -> int:
    """``cell.num_robots`` of the config's ``/**`` section (3 if absent)."""
    import yaml
    with open(config_file) as fh:
        raw = yaml.safe_load(fh) or {}
    cell = (raw.get("/**", {}).get("ros__parameters", {}) or {}).get("cell", {}) or {}
    return int(cell.get("num_robots", 3))


def _nodes(context):
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    config_file = LaunchConfiguration("config_file").perform(context) or _default_config()
    count = LaunchConfiguration("num_robots").perform(context)
    num_robots = int(count) if count else _num_robots_from(config_file)
    common = dict(package=PACKAGE, output="screen", emulate_tty=True,
                  parameters=[config_file, {"config_file": config_file}])
    actions = [
        Node(executable="simulator", name="simulator", **common),
        Node(executable="sequencer", name="sequencer", **common),
    ]
    for i in range(1, num_robots + 1):
        actions.append(Node(executable="planner", name="planner", namespace=f"robot_{i}",
                            package=PACKAGE, output="screen", emulate_tty=True,
                            parameters=[config_file, {"config_file": config_file,
                                                      "robot_id": i}]))
    actions.append(Node(executable="coordinator", name="coordinator", **common))
    actions.append(Node(executable="markers", name="markers", **common))
    return actions


def generate_launch_description():
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription

    return LaunchDescription([
        DeclareLaunchArgument("config_file", default_value="",
                              description="cell config YAML ('' = the package's cell.yaml)"),
        DeclareLaunchArgument("num_robots", default_value="",
                              description="planners to start ('' = cell.num_robots)"),
        OpaqueFunction(function=_nodes),
    ])
