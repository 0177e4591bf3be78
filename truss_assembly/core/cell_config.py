"""Cell config -> the core's specs and options: the one place that reads a cell file.

Frame and units: LVLH (x radial out, y along-track, z orbit normal), SI units.

Every function takes a :class:`~truss_assembly.core.config.CellConfig` (a parsed
``config/cell.yaml``) and returns what the node of that name would run with: the shared
``/**`` values completed from the defaults of :mod:`truss_assembly.core.spec` (the same
defaults every node declares), the node's own section over them. A value the specs or
options refuse is a :class:`~truss_assembly.core.errors.UserError` naming the file and
the field. Option classes themselves never parse cell files.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from truss_assembly.core.access import AccessOptions
from truss_assembly.core.config import CellConfig, check_type
from truss_assembly.core.coordination import (
    COORDINATION_PARAMETERS,
    CoordinationOptions,
)
from truss_assembly.core.errors import UserError
from truss_assembly.core.geometry import sphere_keep_outs
from truss_assembly.core.planning import CELL_PARAMETERS, PlannerOptions
from truss_assembly.core.runlog import RunLimits
from truss_assembly.core.sequencing.fleet import RobotFleet
from truss_assembly.core.sequencing.options import (
    SITE_POLICIES,
    SOLVERS,
    AcoOptions,
    SequencerOptions,
    TimeModel,
)
from truss_assembly.core.spec import (
    OrbitSpec,
    RobotSpec,
    SpecParameter,
    missing_shared_parameters,
    spec_parameters,
)

if TYPE_CHECKING:
    from truss_assembly.core.dispersions import DispersionOptions


def _spec(cfg: CellConfig, spec_class):
    values = {p.name: cfg.get(p.name, p.default, kind=float) for p in spec_parameters(spec_class)}
    try:
        return spec_class(**{f.name: values[f"{spec_class.PREFIX}.{f.name}"]
                             for f in fields(spec_class)})
    except ValueError as exc:
        field = next((n for n in values if n.split(".")[-1] in str(exc)), spec_class.PREFIX)
        raise UserError(cfg.path, field, str(exc)) from None


def orbit_spec(cfg: CellConfig) -> OrbitSpec:
    """The target orbit every node uses (``orbit.*``, completed from the defaults)."""
    return _spec(cfg, OrbitSpec)


def robot_spec(cfg: CellConfig) -> RobotSpec:
    """The robots' body, margin, exhaust cone and Delta-V limit (``robots.*``)."""
    return _spec(cfg, RobotSpec)


def completed_parameters(cfg: CellConfig) -> list[SpecParameter]:
    """The shared orbit and robot parameters the config leaves out: every node runs with
    their defaults (:func:`truss_assembly.core.spec.missing_shared_parameters`)."""
    return missing_shared_parameters(cfg.shared)


# ------------------------------------------------------------------------------ planner
def planner_options_from_mapping(mapping: dict, source="options",
                                 base: PlannerOptions | None = None,
                                 prefix: str = "") -> PlannerOptions:
    """:class:`~truss_assembly.core.planning.PlannerOptions` from a flat mapping of field
    names (optionally ``prefix``-ed, e.g. the ``planner.`` parameters of a cell config)
    over ``base``; unknown keys, wrong types and out-of-range values raise
    :class:`UserError` naming ``source`` and the field."""
    kinds = {f.name: f.type for f in fields(PlannerOptions)}
    values = asdict(base or PlannerOptions())
    for key, value in mapping.items():
        if prefix and not key.startswith(prefix):
            continue
        name = key[len(prefix):]
        if name not in kinds:
            raise UserError(source, key, f"unknown planner option (known: "
                                         f"{', '.join(sorted(kinds))})")
        kind = {"float": float, "int": int, "bool": bool}[str(kinds[name])]
        values[name] = check_type(source, key, value, kind)
    try:
        return PlannerOptions(**values)
    except ValueError as exc:
        # name the field when the message does ("PlannerOptions.<field> ...")
        match = re.match(r"PlannerOptions\.(\w+)", str(exc))
        field = f"{prefix}{match.group(1)}" if match else (prefix.rstrip(".") or "planner")
        raise UserError(source, field, str(exc)) from None


def check_no_shared_planner_params(params, source) -> None:
    """Raise :class:`UserError` (``source``, field) when the planner parameters ``params``
    (names or a mapping) set a cell-wide field as ``planner.<field>``: those come only
    from ``/**`` (:data:`~truss_assembly.core.planning.CELL_PARAMETERS`, one source with
    the other nodes)."""
    for field_name, name in CELL_PARAMETERS.items():
        if "planner." + field_name in params:
            raise UserError(source, "planner." + field_name,
                            f"set {name} in the /** section instead (shared with the "
                            "other nodes)")


def planner_options(cfg: CellConfig, padded: bool = True) -> PlannerOptions:
    """The options a planner node of ``cfg`` runs with: its ``planner.*`` parameters
    (section ``/**/planner`` or ``planner``) over the orbit and robot specs of ``/**``,
    the safety margin grown by the cell's :func:`uncertainty_pad` (``padded``). Errors
    name the file and field, as the node reports them."""
    section = next((n for n in ("**/planner", "planner") if n in cfg.nodes), "planner")
    params = cfg.params_for(section)
    check_no_shared_planner_params(params, cfg.path)
    orbit, robot = orbit_spec(cfg), robot_spec(cfg)
    base = PlannerOptions(
        orbit_a_m=orbit.semi_major_axis_m, orbit_e=orbit.eccentricity,
        orbit_mu=orbit.mu_m3ps2, robot_radius_m=robot.radius_m,
        safety_margin_m=robot.safety_margin_m,
        plume_half_angle_rad=robot.plume_half_angle_rad, plume_length_m=robot.plume_length_m,
        delta_v_max_mps=robot.delta_v_max_mps)
    options = planner_options_from_mapping(params, cfg.path, base=base, prefix="planner.")
    if not padded:
        return options
    return padded_planner_options(options, uncertainty_pad(cfg),
                                  burn_limit_mps(cfg, options.delta_v_max_mps))


def padded_planner_options(options: PlannerOptions, pad_m: float,
                           delta_v_limit_mps: float | None = None) -> PlannerOptions:
    """``options`` for robots that may fly ``pad_m`` (m) off their plans: the body kept
    that much farther from every keep-out, and every burn's exhaust that much farther from
    every body (eq. 14's plume margin) -- the truth may be there, not at the nominal; and,
    with ``delta_v_limit_mps`` (m/s, :func:`burn_limit_mps`), no burn planned larger than
    that, so that it flies within eq. 12's limit in spite of its execution errors."""
    if pad_m > 0:
        # (a robot that holds or stops inside the pad may plan from there: the pad is
        # then what its errors used up -- PlannerOptions.start_tolerance_m)
        options = options.replace(safety_margin_m=options.safety_margin_m + pad_m,
                                  plume_margin_m=options.plume_margin_m + pad_m,
                                  start_tolerance_m=options.start_tolerance_m + pad_m)
    if delta_v_limit_mps is not None and delta_v_limit_mps < options.delta_v_max_mps:
        options = options.replace(delta_v_max_mps=delta_v_limit_mps)
    return options


def burn_limit_mps(cfg: CellConfig, delta_v_max_mps: float,
                   dispersions: DispersionOptions | None = None) -> float:
    """m/s, the largest burn a robot of ``cfg`` may command (plan, correct, station-keep)
    so that it executes within ``delta_v_max_mps`` under ``dispersions`` (default: the
    cell's, :func:`dispersion_options`) at ``uncertainty.k_sigma``
    (:func:`~truss_assembly.core.uncertainty.commanded_burn_limit_mps`);
    ``delta_v_max_mps`` with the dispersions off."""
    from truss_assembly.core.uncertainty import commanded_burn_limit_mps

    dispersions = dispersion_options(cfg) if dispersions is None else dispersions
    if not dispersions.enabled:
        return float(delta_v_max_mps)
    try:
        return commanded_burn_limit_mps(delta_v_max_mps, dispersions,
                                        uncertainty_options(cfg).k_sigma)
    except ValueError as exc:
        raise UserError(cfg.path, "robots.delta_v_max_mps", str(exc)) from None


# -------------------------------------------------------------------------- coordinator
def coordination_options(cfg: CellConfig, node: str = "coordinator",
                         **overrides) -> CoordinationOptions:
    """:class:`~truss_assembly.core.coordination.CoordinationOptions` as the coordinator
    node ``node`` reads them (its section over ``/**``, the dataclass's defaults);
    ``overrides`` (field=value) win. Raises ValueError for values the options refuse."""
    params = cfg.params_for(node)
    defaults = CoordinationOptions()
    values = {f: params.get(name, getattr(defaults, f))
              for f, (name, _text) in COORDINATION_PARAMETERS.items()}
    values["uncertainty_pad_m"] = uncertainty_pad(cfg)
    values.update(overrides)
    return CoordinationOptions(**values)


#: m, how close to its strut's site a robot must stay while installing in an exact world
#: (no dispersions): plans land within micrometres there, so anything more is a fault --
#: e.g. planners and simulator on different orbits (6-23 cm misses)
EXACT_SITE_TOLERANCE_M = 0.05


def run_limits(cfg: CellConfig) -> RunLimits:
    """What a run of ``cfg`` is checked against: the coordinator's
    ``coordination.min_separation_m``, the robots' radius, the static keep-outs, and the
    site tolerance -- :data:`EXACT_SITE_TOLERANCE_M` in an exact world, the simulator's
    ``sim.site_tolerance_m`` (the one it installs within) when dispersions are on.
    Raises :class:`UserError` for bad values."""
    sep = cfg.get("coordination.min_separation_m", CoordinationOptions.min_separation_m,
                  kind=float, node="coordinator")
    if sep < 0:
        raise UserError(cfg.path, "coordination.min_separation_m", f"must be >= 0, got {sep}")
    robot = robot_spec(cfg)
    centres = cfg.get("keep_outs.centers_m", [], kind=list, node="coordinator")
    radii = cfg.get("keep_outs.radii_m", [], kind=list, node="coordinator")
    try:
        spheres = sphere_keep_outs(centres, radii)
    except (TypeError, ValueError) as exc:
        raise UserError(cfg.path, "keep_outs.centers_m/radii_m", str(exc)) from None
    tolerance = EXACT_SITE_TOLERANCE_M
    if cfg.get("dispersions.enabled", False, kind=bool):
        tolerance = cfg.get("sim.site_tolerance_m", tolerance, kind=float, node="simulator")
    options = coordination_options(cfg)
    concurrent = (options.concurrent_separation_m if options.strategy == "concurrent"
                  else None)
    return RunLimits(sep, robot.radius_m, tuple(spheres), tolerance, concurrent)


# ---------------------------------------------------------------------------- sequencer
#: the ``aco.*`` keys read, in order, with their types (= :class:`AcoOptions`'s fields)
_ACO_KINDS = (("ants", int), ("iterations", int), ("alpha", float), ("beta", float),
              ("gamma", float), ("deposit_w", float), ("evaporation_rho", float),
              ("initial_pheromone", float), ("time_beta", float), ("elitist_weight", float),
              ("seed_with_greedy", bool), ("local_search_ants", int),
              ("local_search_max_sves", int), ("candidates", int), ("max_sve_steps", int),
              ("lower_level_labels", int), ("lower_level_max_sves", int),
              ("polish_orders", int), ("polish_max_sves", int), ("tie_break", str),
              ("stagnation_iterations", int), ("access_aware", bool),
              ("access_factor", float), ("access_penalty_s", float), ("access_stride", int),
              ("access_lookahead", float))
#: the ``time.*`` keys read (floats, = :class:`TimeModel`'s fields)
_TIME_FIELDS = ("install_time_s", "crew_change_s", "direction_change_s", "robot_speed_mps",
                "transfer_overhead_s")


def sequencer_options(cfg: CellConfig) -> SequencerOptions:
    """:class:`SequencerOptions` from a :class:`~truss_assembly.core.config.CellConfig`
    (``crew.*`` shared, ``aco.*``, ``time.*``, ``exact.*`` of node ``sequencer``; the
    assembly strategy -- ``coordination.strategy``, ``coordination.concurrent_separation_m``
    -- the coordinator's, :func:`coordination_options`: one source, so the sequencer
    optimises the rule the coordinator enforces; ``sequencer.transfers_via_depot``: every
    move from a site through the robot's depot, for a coordinator that parks after each
    installation). Type errors are
    :class:`~truss_assembly.core.errors.UserError` naming the field."""
    node = "sequencer"
    crew = {k.split(".", 1)[1]: cfg.get(k, kind=int) for k in cfg.shared if
            k.startswith("crew.")}
    if not crew:
        raise UserError(cfg.path, "crew", "missing (robots per SVE type)")
    aco_defaults, time_defaults, defaults = AcoOptions(), TimeModel(), SequencerOptions()

    def read(name, default, kind):
        return cfg.get(name, default, kind=kind, node=node)

    try:
        aco = AcoOptions(**{name: read(f"aco.{name}", getattr(aco_defaults, name), kind)
                            for name, kind in _ACO_KINDS})
        time_model = TimeModel(**{name: read(f"time.{name}", getattr(time_defaults, name), float)
                          for name in _TIME_FIELDS})
        for sve_type, size in crew.items():
            if size < 1:
                raise UserError(cfg.path, f"crew.{sve_type}", f"must be >= 1, got {size}")
        strategy, separation = coordination_strategy(cfg)
        return SequencerOptions(crew=crew, time=time_model, aco=aco,
                                exact_max_sves=read("exact.max_sves", defaults.exact_max_sves,
                                                    int),
                                exact_max_listed=read("exact.max_listed",
                                                      defaults.exact_max_listed, int),
                                strategy=strategy, concurrent_separation_m=separation,
                                transfers_via_start=read("sequencer.transfers_via_depot",
                                                         False, bool))
    except ValueError as exc:
        if isinstance(exc, UserError):
            raise
        raise UserError(cfg.path, "sequencer", str(exc)) from None


def checked_coordination_options(cfg: CellConfig) -> CoordinationOptions:
    """:func:`coordination_options` of the coordinator of ``cfg``; :class:`UserError`
    naming ``coordination`` for values the options refuse."""
    try:
        return coordination_options(cfg)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, UserError):
            raise
        raise UserError(cfg.path, "coordination", str(exc)) from None


def coordination_strategy(cfg: CellConfig) -> tuple[str, float]:
    """(``coordination.strategy``, ``coordination.concurrent_separation_m`` m) of the
    coordinator of ``cfg``; :class:`UserError` for values the options refuse."""
    options = checked_coordination_options(cfg)
    return options.strategy, float(options.concurrent_separation_m)


#: ``sequencer.transfer_costs`` values: the time model's distance estimate, or flight times
#: planned by the planner nodes (the sequencer node only)
TRANSFER_COSTS = ("distance", "planner")


@dataclass(frozen=True)
class SequencerSettings:
    """How the sequencer node of a cell config runs its solver: ``solver``
    (``sequencer.solver``), ``sites`` (``sequencer.sites``: static or access),
    ``transfer_costs`` (``sequencer.transfer_costs``), ``seed`` (``aco.seed``) and the
    ``access`` options (:func:`access_options`, with the robots' exhaust cone)."""

    solver: str
    sites: str
    transfer_costs: str
    seed: int
    access: AccessOptions


def sequencer_settings(cfg: CellConfig) -> SequencerSettings:
    """:class:`SequencerSettings` of node ``sequencer`` (its section over ``/**``, the
    node's defaults: ``aco``, ``static``, ``distance``, seed 1). A value the node would
    refuse is a :class:`UserError` naming the file and the field."""
    node = "sequencer"
    solver = cfg.get("sequencer.solver", "aco", kind=str, node=node)
    sites = cfg.get("sequencer.sites", "static", kind=str, node=node)
    costs = cfg.get("sequencer.transfer_costs", "distance", kind=str, node=node)
    for name, value, known in (("sequencer.solver", solver, SOLVERS),
                               ("sequencer.sites", sites, SITE_POLICIES),
                               ("sequencer.transfer_costs", costs, TRANSFER_COSTS)):
        if value not in known:
            raise UserError(cfg.path, name, f"{value!r}: one of {', '.join(known)}")
    if sites == "access" and costs == "planner":
        raise UserError(cfg.path, "sequencer.sites",
                        "access sites need sequencer.transfer_costs: distance (planner "
                        "costs are planned between the static sites)")
    seed = cfg.get("aco.seed", 1, kind=int, node=node)
    if seed < 0:
        raise UserError(cfg.path, "aco.seed", f"must be >= 0, got {seed}")
    return SequencerSettings(solver, sites, costs, seed, access_options(cfg))


def access_options(cfg: CellConfig) -> AccessOptions:
    """:class:`AccessOptions` as the sequencer node reads them: ``access.*`` of node
    ``sequencer``, the exhaust cone of the robot spec (``robots.plume_length_m`` /
    ``robots.plume_half_angle_rad`` of ``/**``, one source with the planners), m and rad,
    and the coordinator's ``coordination.park_after_installs`` (one source with it)."""
    defaults = AccessOptions()
    robot = robot_spec(cfg)
    kw = {"plume_length_m": robot.plume_length_m,
          "plume_half_angle_rad": robot.plume_half_angle_rad,
          "park_after_installs": int(checked_coordination_options(cfg).park_after_installs)}
    for f in fields(AccessOptions):
        if f.name not in kw:
            default = getattr(defaults, f.name)
            kind = int if isinstance(default, int) else float
            kw[f.name] = cfg.get(f"access.{f.name}", default, kind=kind, node="sequencer")
    try:
        return AccessOptions(**kw)
    except ValueError as exc:
        raise UserError(cfg.path, "access", str(exc)) from None


def execution_model(cfg: CellConfig):
    """The :class:`~truss_assembly.core.sequencing.execution.ExecutionModel` of ``cfg``:
    the surrogate of its planners (:func:`planner_options`: orbit, k, flight times,
    impulse limit) with the fitted line, and its coordinator's rules
    (:func:`coordination_options`: turnaround, room, parking, strategy).
    :class:`UserError` for values the options refuse."""
    from truss_assembly.core.sequencing.execution import ExecutionModel

    try:
        return ExecutionModel.of_cell(planner_options(cfg), coordination_options(cfg))
    except (TypeError, ValueError) as exc:
        if isinstance(exc, UserError):
            raise
        raise UserError(cfg.path, "coordination", str(exc)) from None


def fleet_of_cell(cfg: CellConfig) -> RobotFleet:
    """Robots 1..``cell.num_robots`` at their depots, free at t = 0.

    The depots are ``robots.depot_positions_m`` (m, LVLH, 3 numbers per robot, at least
    ``cell.num_robots`` robots) -- the same key the sequencer and simulator nodes read --
    expressed in the structure frame by subtracting ``cell.truss_origin_m`` (axes are
    parallel, see ``config/cell.yaml``)."""
    n_robots = cfg.get("cell.num_robots", kind=int)
    xyz = cfg.get("robots.depot_positions_m", kind=list)
    origin = cfg.get("cell.truss_origin_m", [0.0, 0.0, 0.0], kind=list)
    if n_robots < 1:
        raise UserError(cfg.path, "cell.num_robots", f"must be >= 1, got {n_robots}")
    for name, values, size in (("robots.depot_positions_m", xyz, None),
                               ("cell.truss_origin_m", origin, 3)):
        if (len(values) % 3 if size is None else len(values) != size) or any(
                isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c)
                for c in values):
            raise UserError(cfg.path, name,
                            f"expected finite numbers, 3 per point, got {values!r}")
    if len(xyz) < 3 * n_robots:
        raise UserError(cfg.path, "robots.depot_positions_m",
                        f"{len(xyz) // 3} depots for cell.num_robots = {n_robots}")
    depots = np.array(xyz[:3 * n_robots], float).reshape(n_robots, 3) - np.array(origin, float)
    return RobotFleet.at(depots)


# --------------------------------------------------------------------------- dispersions
def dispersion_options(cfg: CellConfig):
    """:class:`~truss_assembly.core.dispersions.DispersionOptions` of ``dispersions.*``
    (``/**``: one source for every node that needs them), the dataclass's defaults for
    keys left out. :class:`UserError` names the section for values it refuses."""
    from truss_assembly.core.dispersions import DispersionOptions

    values = {k.split(".", 1)[1]: v for k, v in cfg.shared.items()
              if k.startswith("dispersions.")}
    try:
        return DispersionOptions.from_mapping(values)
    except (TypeError, ValueError) as exc:
        raise UserError(cfg.path, "dispersions", str(exc)) from None


def uncertainty_options(cfg: CellConfig):
    """The :class:`~truss_assembly.core.uncertainty.UncertaintyOptions` of ``cfg``
    (``uncertainty.k_sigma`` of ``/**``); a bad value is a UserError naming the field."""
    from truss_assembly.core.uncertainty import UncertaintyOptions

    k_sigma = cfg.get("uncertainty.k_sigma", UncertaintyOptions.k_sigma, kind=float)
    try:
        return UncertaintyOptions(k_sigma=k_sigma)
    except ValueError as exc:
        raise UserError(cfg.path, "uncertainty.k_sigma", str(exc)) from None


def uncertainty_pad(cfg: CellConfig) -> float:
    """m, how far a robot may truly be off its committed trajectory or hold point under
    the cell's dispersions, guidance and station keeping (:mod:`truss_assembly.core.
    uncertainty`): the larger of the transfer pad (``uncertainty.k_sigma`` of ``/**``,
    the simulator's ``guidance.*``, a planned burn of ``uncertainty.burn_mps``, the
    planners' T_max) and the hold pad (the simulator's ``station_keeping.dead_band_m``
    when holds are station-kept); 0 with dispersions off. Planners add it to their
    margin, the coordinator to every robot (one value for every node)."""
    from truss_assembly.core.guidance import GuidanceOptions
    from truss_assembly.core.station_keeping import StationKeepingOptions
    from truss_assembly.core.uncertainty import (
        guided_legs,
        hold_pad_m,
        uncertainty_pad_m,
    )

    dispersions = dispersion_options(cfg)
    if not dispersions.enabled:
        return 0.0
    guidance_defaults = GuidanceOptions()

    def simulator(name, default, kind):
        return cfg.get(name, default, kind=kind, node="simulator")

    def guidance(name, kind):
        return simulator(f"guidance.{name}", getattr(guidance_defaults, name), kind)

    burn = cfg.get("uncertainty.burn_mps", 0.25, kind=float)
    correction = cfg.get("uncertainty.correction_mps", 0.01, kind=float)
    options = uncertainty_options(cfg)
    legs = guided_legs(guidance("first_check_s", float),
                       guidance("correction_interval_s", float), burn, correction,
                       guidance("enabled", bool), planner_options(cfg, padded=False).t_max_s)
    orbit = orbit_spec(cfg)
    pad = uncertainty_pad_m(orbit.orbit(), dispersions, legs, options)
    holds = simulator("sim.holds", "auto", str)
    propagator = simulator("sim.propagator", "stm", str)
    if holds == "station_keeping" or (holds == "auto" and propagator != "stm"):
        dead_band = simulator("station_keeping.dead_band_m",
                              StationKeepingOptions.dead_band_m, float)
        pad = max(pad, hold_pad_m(dead_band, dispersions, options))
    return pad
