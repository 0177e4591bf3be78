"""launch/cell.launch.py: byte-compiles and names real executables (no launch package here)."""

import ast
import importlib.util
import py_compile
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch" / "cell.launch.py"


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / "cell.pyc"), doraise=True)


def test_launch_file_imports_without_launch_packages(monkeypatch):
    monkeypatch.setattr(sys, "dont_write_bytecode", True)   # no launch/__pycache__ in the tree
    spec = importlib.util.spec_from_file_location("cell_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)          # launch/launch_ros imported lazily
    assert callable(module.generate_launch_description)
    assert module._num_robots_from(str(ROOT / "config" / "cell.yaml")) >= 1


def test_launch_executables_are_entry_points():
    tree = ast.parse(LAUNCH.read_text())
    exes = {kw.value.value for node in ast.walk(tree) if isinstance(node, ast.Call)
            for kw in node.keywords if kw.arg == "executable"}
    assert exes == {"sequencer", "planner", "coordinator", "simulator", "markers"}
    setup = (ROOT / "setup.py").read_text()
    declared = set(re.findall(r'"(\w+)"', setup.split("NODES = [", 1)[1].split("]", 1)[0]))
    assert exes <= declared
