"""``truss-cell run``: run the whole cell (the main job; ``make run``).

The node graph (sequencer, planners, coordinator, simulator, bridge, recorder) has not
landed yet, so this command does the part of the job that exists and says so plainly:

1. loads and validates the cell configuration (``config/cell.yaml``, ROS 2
   ``ros__parameters`` form; SI units, LVLH frame),
2. checks which parts of the cell are present: the truss file the config names, the
   interface package ``truss_assembly_interfaces`` and each node module of
   ``truss_assembly.nodes``,
3. prints what it did and exits with status 1 and the message that the node graph is not
   implemented yet. It never reports a run that did not happen.

A bad config file is a :class:`~truss_assembly.core.errors.UserError` (exit status 2).
The node engineer replaces steps 2-3 with starting the graph.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
from pathlib import Path

from truss_assembly.core.config import CellConfig, default_config_path, load_cell_config
from truss_assembly.core.errors import UserError

#: Node modules the cell consists of (the executables of setup.py's NODES).
NODE_MODULES = ["sequencer", "planner", "coordinator", "simulator", "zenoh_bridge", "recorder"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run the whole cell (node graph) on the cell configuration",
        description="Run the assembly cell described by a cell configuration file.",
    )
    p.add_argument("--config", type=Path, default=None,
                   help="cell configuration (ros__parameters YAML); default: config/cell.yaml")
    p.set_defaults(func=handler)


def validate(cfg: CellConfig) -> list[str]:
    """Check the shared cell parameters; return one line per checked item.

    Raises :class:`UserError` (file, dotted field, problem) on a missing or bad value.
    """
    lines = []
    name = cfg.get("cell.name", kind=str)
    truss_file = cfg.get("cell.truss_file", kind=str)
    num_robots = cfg.get("cell.num_robots", kind=int)
    if num_robots < 1:
        raise UserError(cfg.path, "cell.num_robots", f"must be >= 1, got {num_robots}")
    lines.append(f"cell '{name}': {num_robots} robots, truss file {truss_file}")
    crew = {k.split(".", 1)[1]: v for k, v in cfg.shared.items() if k.startswith("crew.")}
    if not crew:
        raise UserError(cfg.path, "crew", "missing (robots each SVE type needs)")
    for sve_type in sorted(crew):
        size = cfg.get(f"crew.{sve_type}", kind=int)
        if not 1 <= size <= num_robots:
            raise UserError(cfg.path, f"crew.{sve_type}",
                            f"must be between 1 and cell.num_robots={num_robots}, got {size}")
    lines.append("crew: " + ", ".join(f"{t} {crew[t]}" for t in sorted(crew)))
    use_sim_time = cfg.get("use_sim_time", default=True, kind=bool)
    lines.append(f"use_sim_time: {use_sim_time}")
    for node in sorted(cfg.nodes):
        lines.append(f"node section '{node}': {len(cfg.nodes[node])} parameters")
    return lines


def _module_present(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


def handler(args: argparse.Namespace) -> int:
    path = args.config or default_config_path()
    cfg = load_cell_config(path)
    print(f"truss-cell run: loaded {path}")
    for line in validate(cfg):
        print(f"  {line}")

    truss = cfg.resolve(cfg.get("cell.truss_file", kind=str))
    print(f"  truss file {truss}: {'present' if truss.is_file() else 'MISSING'}")
    try:
        importlib.import_module("truss_assembly_interfaces.msg")
        interfaces = "importable"
    except ImportError as exc:
        interfaces = f"NOT importable ({exc})"
    print(f"  interfaces truss_assembly_interfaces: {interfaces}")
    present = [n for n in NODE_MODULES if _module_present(f"truss_assembly.nodes.{n}")]
    missing = [n for n in NODE_MODULES if n not in present]
    print(f"  node modules present: {', '.join(present) or 'none'}")
    print(f"  node modules missing: {', '.join(missing) or 'none'}")
    print("truss-cell run: not run: the node graph (sequencer, planner, coordinator, "
          "simulator) is not implemented yet; only the configuration was loaded and checked.")
    return 1
