"""The README's ways to drive the cell from outside work as printed.

- The rclpy snippet (the ```python block after "The same goal from Python") runs unchanged,
  as its own process, against the real coordinator node; the coordinator's neighbours are
  the kinematic stand-ins of test/test_coordinator_node.py (a straight-line planner, a
  simulator that follows the committed samples), so the mission takes about a second.
- Every ``ros2 action send_goal`` / ``ros2 service call`` line names an interface of
  msg_defs and its YAML fills that goal or request field by field, the way the ros2
  command line fills it (an unknown field or a wrong type fails).
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")

pytest_plugins = ["node_harness"]      # the `ros` fixture

from rclpy.parameter import Parameter  # noqa: E402
from test_coordinator_node import DEPOTS, KinematicSim, StraightPlanner, _truss_and_sequence  # noqa: E402
from truss_assembly_interfaces.msg import MissionSequence, Truss  # noqa: E402

from truss_assembly.nodes import conversions as cv  # noqa: E402

pytestmark = pytest.mark.ros

README = Path(__file__).resolve().parents[1] / "README.md"
SNIPPET_INTRO = "The same goal from Python"


def readme_snippet() -> str:
    text = README.read_text(encoding="utf-8")
    start = text.index(SNIPPET_INTRO)
    match = re.compile(r"```python\n(.*?)```", re.S).search(text, start)
    assert match, f"no ```python block after {SNIPPET_INTRO!r} in README.md"
    return match.group(1)


def readme_ros2_calls() -> list[list[str]]:
    """Each ``ros2 action send_goal`` / ``ros2 service call`` line, split as a shell would."""
    calls = []
    for line in README.read_text(encoding="utf-8").splitlines():
        if line.startswith(("ros2 action send_goal", "ros2 service call")):
            calls.append(shlex.split(line))
    return calls


def _interface(type_name: str, verb: str):
    package, kind, name = type_name.split("/")
    module = __import__(f"{package}.{kind}", fromlist=[name])
    interface = getattr(module, name)
    return interface.Goal() if verb == "send_goal" else interface.Request()


def fill(msg, values: dict) -> None:
    """Set ``values`` (a YAML mapping) on ``msg`` as ros2's set_message_fields does: each key
    must be a field; scalars are cast to the field's Python type, sequences assigned,
    mappings filled recursively. rclpy's setters reject a wrong type or range."""
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        assert name in fields, f"{type(msg).__name__} has no field {name!r}"
        current = getattr(msg, name)
        if isinstance(value, dict):
            fill(current, value)
        elif isinstance(current, (bool, int, float, str)):
            setattr(msg, name, type(current)(value))
        else:
            setattr(msg, name, value)


def test_readme_ros2_calls_fill_their_interfaces():
    calls = readme_ros2_calls()
    verbs = sorted({call[2] for call in calls})
    assert verbs == ["call", "send_goal"], calls
    for call in calls:
        args = [a for a in call[3:] if not a.startswith("-")]
        name, type_name, values = args
        assert name.startswith("/")
        msg = _interface(type_name, call[2])
        fill(msg, yaml.safe_load(values))
    with pytest.raises(AssertionError, match="no field"):
        fill(_interface("truss_assembly_interfaces/action/ExecuteAssembly", "send_goal"),
             {"sequence": 0})


def test_readme_rclpy_snippet_runs_a_mission(ros, ros_env, tmp_path):
    from truss_assembly.nodes.coordinator import Coordinator

    h = ros
    cfg = tmp_path / "cell.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                   "    cell: {num_robots: 2}\n"
                   "coordinator:\n  ros__parameters:\n    coordination:\n"
                   "      min_separation_m: 3.0\n      lead_time_s: 200.0\n"
                   "      dispatch_margin_s: 60.0\n")
    ctx = h.context
    h.add(KinematicSim(context=ctx))
    for robot in DEPOTS:
        h.add(StraightPlanner(robot, context=ctx))
    h.add(Coordinator(context=ctx, parameter_overrides=[Parameter("config_file", value=str(cfg))]))
    publisher = h.node("readme_cell_data")
    truss, seq = _truss_and_sequence()
    publisher.create_publisher(Truss, cv.TOPIC_TRUSS, cv.latched_qos()).publish(cv.truss_msg(truss))
    publisher.create_publisher(MissionSequence, cv.TOPIC_SEQUENCE,
                               cv.latched_qos()).publish(cv.sequence_msg(seq))
    script = tmp_path / "snippet.py"
    script.write_text(readme_snippet())
    log = tmp_path / "snippet.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, str(script)], env=ros_env, stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        finished = h.spin_until(lambda: proc.poll() is not None, 90.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines = log.read_text().splitlines()
    assert finished and proc.returncode == 0, "\n".join(lines[-30:])
    # (a loaded machine may add "; 1 re-plan(s) after a command reached the simulator too
    # late": the mission still installs every strut)
    assert lines[-1].startswith("3 struts installed"), lines[-5:]
    feedback = [line.split() for line in lines[:-1]]
    assert feedback and all(f[0].endswith("/3") for f in feedback), lines[:5]
    done = [int(f[0].split("/")[0]) for f in feedback]
    assert done == sorted(done) and done[-1] == 3 and feedback[-1][1] == "done"
    assert {f[1] for f in feedback} <= {"transfer", "install", "waiting", "done"}
