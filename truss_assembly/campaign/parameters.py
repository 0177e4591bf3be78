"""The campaign grid's parameter names: where a value goes, and how the value a run
actually used is read back from the run's own objects.

Units are those of the names (SI: m, m/s, s, rad; positions in the target LVLH frame).

Two kinds of names:

* a :class:`~truss_assembly.core.montecarlo.MonteCarloOptions` field (no dot, e.g.
  ``struts_max``, ``e_max``, ``planner_time_budget_s``): ``mode: scenario`` only;
* a cell-config parameter, dotted as in ROS (e.g. ``cell.num_robots``,
  ``orbit.eccentricity``, ``robots.plume_length_m``, ``coordination.plan_time_budget_s``):
  it is set in the config section its first part belongs to (:data:`SECTIONS`: ``cell``,
  ``orbit``, ``robots``, ``keep_outs``, ``crew`` in ``/**``; ``planner`` in the planners'
  section; ``coordination`` in the coordinator's; ``aco``, ``time``, ``exact``,
  ``access``, ``sequencer`` in the sequencer's; ``sim`` in the simulator's), exactly as
  if the file said so.

**Read back.** A results row does not copy the spec's value: each name has a reader
(:func:`read_back`) taking it from the objects the run used -- ``cell.num_robots`` is the
number of depots the executor flew from, ``orbit.eccentricity`` the ``e`` of the
:class:`~truss_assembly.core.dynamics.Orbit` the planner and verifier used, a
``planner.*`` name the field of the :class:`PlannerOptions` the planner ran with,
``coordination.*`` the field of the :class:`CoordinationOptions` (through
:data:`~truss_assembly.core.coordination.COORDINATION_PARAMETERS`), ``aco.*`` /
``time.*`` the sequencer's options, a Monte Carlo field the :class:`MonteCarloOptions` of
the run. A name without a reader is refused when the spec is read, and a read-back value
that differs from the one asked makes the case fail (a name the run overrides, e.g.
``planner.time_budget_s`` in a scenario, is refused up front for that reason).

In scenario mode the cell config gives the robots and the planner (``robots.radius_m``,
``robots.safety_margin_m``, ``robots.plume_*``, ``robots.delta_v_max_mps``,
``planner.*``); the orbit, the robot count, the struts and obstacles are drawn by the
case, and the Monte Carlo's own fields set the planner's budget and longest transfer and
the separation.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from truss_assembly.core.config import CellConfig
from truss_assembly.core.coordination import COORDINATION_PARAMETERS
from truss_assembly.core.montecarlo import MonteCarloOptions
from truss_assembly.core.planning import CELL_PARAMETERS

MODES = ("scenario", "cell")

#: first part of a dotted name -> the config section it is set in ("/**" = shared)
SECTIONS = {"cell": "/**", "orbit": "/**", "robots": "/**", "keep_outs": "/**",
            "crew": "/**", "planner": "planner", "coordination": "coordinator",
            "aco": "sequencer", "time": "sequencer", "exact": "sequencer",
            "access": "sequencer", "sequencer": "sequencer", "sim": "simulator"}

MONTE_CARLO_FIELDS = tuple(f.name for f in dataclasses.fields(MonteCarloOptions))

# set by the campaign's seeds, never by the grid
_SEEDED = {"aco.seed": "the sequencer seed is the case's seed (seeds: first/count)",
           "coordination.base_seed": "the plan-request base seed is the case's seed "
                                     "(seeds: first/count)"}
# scenario mode: drawn by the case or set by a Monte Carlo field
_SCENARIO_REFUSED = {"orbit": "the scenario draws the orbit (use e_max)",
                     "cell": "the scenario draws robots and struts (robots_min/_max, "
                             "struts_min/_max)",
                     "planner.time_budget_s": "use planner_time_budget_s",
                     "planner.t_max_s": "use planner_t_max_s"}
_ROBOT_FIELDS = {name: field for field, name in CELL_PARAMETERS.items()
                 if name.startswith("robots.")}
_COORDINATION_FIELDS = {name: field for field, (name, _text) in
                        COORDINATION_PARAMETERS.items() if name.startswith("coordination.")}


@dataclass(frozen=True)
class RunObjects:
    """The objects one run used, as the readers see them: the planner's options, the
    target orbit, the coordinator's options, and either the Monte Carlo options
    (scenario) or the cell setup (:class:`~truss_assembly.core.cell_run.CellSetup`)."""

    planner: Any
    orbit: Any = None
    coordination: Any = None
    monte_carlo: Any = None
    cell: Any = None


Reader = Callable[[RunObjects], Any]


def _keep_out_centres(objs: RunObjects) -> list:
    return [float(v) for k in objs.cell.static_keep_outs for v in list(k.centers[0])]


def reader(mode: str, name: str) -> Reader:
    """The reader of grid name ``name`` in ``mode``: ``objs -> value``. Raises
    ValueError with the reason when the name cannot be set or read back."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r} (scenario or cell)")
    if name in _SEEDED:
        raise ValueError(_SEEDED[name])
    if "." not in name:
        if mode != "scenario":
            raise ValueError("not a cell-config parameter (a dotted name such as "
                             "cell.num_robots; MonteCarloOptions fields need mode: scenario)")
        if name not in MONTE_CARLO_FIELDS:
            raise ValueError(f"not a MonteCarloOptions field (known: "
                             f"{', '.join(MONTE_CARLO_FIELDS)})")
        return lambda objs: getattr(objs.monte_carlo, name)
    head, rest = name.split(".", 1)
    if head not in SECTIONS:
        raise ValueError(f"unknown parameter group {head!r} (known: "
                         f"{', '.join(SECTIONS)})")
    if mode == "scenario":
        why = _SCENARIO_REFUSED.get(name) or _SCENARIO_REFUSED.get(head)
        if why:
            raise ValueError(f"not varied in mode scenario: {why}")
        if head not in ("robots", "planner") or (head == "robots" and name not in
                                                 _ROBOT_FIELDS):
            raise ValueError("mode scenario takes the robots' body and exhaust cone "
                             "(robots.*) and planner.* from the cell config, nothing else")
    if name in _ROBOT_FIELDS:
        return lambda objs: getattr(objs.planner, _ROBOT_FIELDS[name])
    if head == "planner":
        return lambda objs: getattr(objs.planner, rest)
    fixed: dict[str, Reader] = {
        "cell.num_robots": lambda objs: len(objs.cell.depots),
        "cell.truss_file": lambda objs: objs.cell.truss.name,
        "orbit.semi_major_axis_m": lambda objs: objs.orbit.a,
        "orbit.eccentricity": lambda objs: objs.orbit.e,
        "orbit.mu_m3ps2": lambda objs: objs.orbit.mu,
        "keep_outs.centers_m": _keep_out_centres,
        "keep_outs.radii_m": lambda objs: [k.radius_m for k in objs.cell.static_keep_outs],
        "sequencer.solver": lambda objs: objs.cell.solver,
        "sequencer.sites": lambda objs: objs.cell.sites,
        "sim.start_time_s": lambda objs: objs.cell.t0_s,
        "exact.max_sves": lambda objs: objs.cell.sequencer_options.exact_max_sves,
        "exact.max_listed": lambda objs: objs.cell.sequencer_options.exact_max_listed,
    }
    if name in fixed:
        return fixed[name]
    if name in _COORDINATION_FIELDS:
        return lambda objs: getattr(objs.coordination, _COORDINATION_FIELDS[name])
    if head == "crew":
        return lambda objs: dict(objs.cell.sequencer_options.crew)[rest]
    if head in ("aco", "time"):
        return lambda objs: getattr(getattr(objs.cell.sequencer_options, head), rest)
    if head == "access" and rest not in ("plume_length_m", "plume_half_angle_rad"):
        return lambda objs: getattr(objs.cell.access_options, rest)
    raise ValueError("not a parameter the in-process cell run reads (or it cannot be "
                     "read back from the run)")


def read_back(mode: str, name: str, objs: RunObjects) -> Any:
    """The value of ``name`` the run of ``objs`` used; ValueError when it has none."""
    try:
        return reader(mode, name)(objs)
    except (AttributeError, KeyError):
        raise ValueError("the run has no such parameter") from None


def _none_list(value) -> bool:
    """A config's "no keep-outs" list: ``[]``, ``[0.0]`` or ``[nan]``."""
    return isinstance(value, (list, tuple)) and (len(value) == 0 or (
        len(value) == 1 and isinstance(value[0], (int, float))
        and (value[0] == 0 or math.isnan(value[0]))))


def same_value(asked: Any, ran: Any) -> bool:
    """Whether a read-back value is the one asked (numbers to 1e-12 relative; lists
    element by element; a "none" keep-out list equals an empty one)."""
    if isinstance(asked, (list, tuple)) or isinstance(ran, (list, tuple)):
        if _none_list(asked) and _none_list(ran):
            return True
        if not (isinstance(asked, (list, tuple)) and isinstance(ran, (list, tuple))):
            return False
        return len(asked) == len(ran) and all(same_value(a, b) for a, b in zip(asked, ran))
    if isinstance(asked, bool) or isinstance(ran, bool):
        return type(asked) is type(ran) and asked == ran
    if isinstance(asked, (int, float)) and isinstance(ran, (int, float)):
        return math.isclose(float(asked), float(ran), rel_tol=1e-12, abs_tol=0.0)
    return asked == ran


#: names whose read-back is another kind of value than the spec's (not compared)
NOT_COMPARED = ("cell.truss_file",)      # a path asked, the truss's name read back


def section_of(cfg: CellConfig, name: str) -> str:
    """The config section dotted ``name`` is set in ("/**" = shared)."""
    section = SECTIONS[name.split(".", 1)[0]]
    if section == "planner":
        return next((n for n in ("**/planner", "planner") if n in cfg.nodes), "**/planner")
    return section


def with_overrides(cfg: CellConfig, values: Mapping[str, Any]) -> CellConfig:
    """A copy of ``cfg`` with the dotted parameters ``values`` set in their sections (a
    shared one also in any node section that sets it itself: it would win there)."""
    shared = dict(cfg.shared)
    nodes = {node: dict(params) for node, params in cfg.nodes.items()}
    for name, value in values.items():
        section = section_of(cfg, name)
        if section == "/**":
            shared[name] = value
            for params in nodes.values():
                if name in params:
                    params[name] = value
        else:
            nodes.setdefault(section, {})[name] = value
    return CellConfig(path=cfg.path, shared=shared, nodes=nodes)


def split_point(point: Mapping[str, Any]) -> tuple[dict, dict]:
    """A grid point -> (MonteCarloOptions fields, cell-config parameters)."""
    fields = {k: v for k, v in point.items() if "." not in k}
    params = {k: v for k, v in point.items() if "." in k}
    return fields, params


def monte_carlo_options(fields: Mapping[str, Any]) -> MonteCarloOptions:
    """:class:`MonteCarloOptions` with ``fields`` (a list value of ``install_s`` becomes
    its tuple); ValueError names the field."""
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in fields.items()}
    return MonteCarloOptions(**kw)


def to_text(value: Any) -> str:
    """A value as a results cell: numbers as Python writes them (round trip), lists as
    JSON, None as empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)
