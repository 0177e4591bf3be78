"""The cell config's mission in one process: sequence, execute, verify (no ROS).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal), SI units
(m, m/s, s); times in s of simulation time since the target's periapsis passage. The
truss file's structure frame is LVLH shifted by ``cell.truss_origin_m`` (axes parallel).

:func:`run_cell` does what the node graph of ``truss-cell run`` does, with the same
options read from the same cell config, in-process:

1. **sequence** the config's truss (``cell.truss_file``) with the core
   :class:`~truss_assembly.core.sequencing.Sequencer` -- the sequencer node's options
   (:func:`~truss_assembly.core.cell_config.sequencer_options`), solver
   ``sequencer.solver``, site policy ``sequencer.sites`` with its ``access.*`` options --
   for robots 1..``cell.num_robots`` at their depots;
2. **execute** the sequence's tasks through
   :class:`~truss_assembly.core.inprocess.CellExecutor` (the one mission loop with the
   committed schedule as the execution) with the core planner
   (:func:`~truss_assembly.core.cell_config.planner_options`: the planner nodes'
   options), the coordinator's options (:func:`~truss_assembly.core.cell_config.
   coordination_options`), the static keep-outs ``keep_outs.*`` and the
   mission start ``sim.start_time_s`` of the simulator;
3. **verify** every committed transfer with the independent
   :class:`~truss_assembly.core.verify.Verifier` (nonlinear two-body truth) against the
   keep-outs, the struts (each from its installation start) and the other robots
   (:func:`verify_schedule`, shared with the Monte Carlo).

The seed drives the sequencer's ``np.random.default_rng(seed)`` and is the coordinator's
``base_seed`` (the first plan request's seed); None keeps the config's (``aco.seed``,
``coordination.base_seed``).

What differs from the node graph: no clock (a command is never late, so
``lead_time_s`` never binds), no robot is ever lost, and the sequence's transfer costs
are always the time model's distances (``sequencer.transfer_costs: planner`` needs the
planner nodes and is refused).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from truss_assembly.core.access import AccessOptions
from truss_assembly.core.cell_config import (
    access_options,
    coordination_options,
    fleet_of_cell,
    planner_options,
    sequencer_options,
    sequencer_settings,
)
from truss_assembly.core.config import CellConfig
from truss_assembly.core.coordination import (
    CellScheduler,
    CoordinationOptions,
    planner_plan_function,
)
from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.errors import UserError
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut, sphere_keep_outs
from truss_assembly.core.inprocess import CellExecutor
from truss_assembly.core.planning import Planner, PlannerOptions
from truss_assembly.core.sequencing import (
    RobotFleet,
    Sequencer,
    SequenceResult,
    SequencerOptions,
)
from truss_assembly.core.sequencing.execution import ExecutionModel
from truss_assembly.core.tasks import Task
from truss_assembly.core.trajectory import Trajectory
from truss_assembly.core.truss import Truss, load_truss
from truss_assembly.core.verify import (
    Scene,
    VerificationResult,
    Verifier,
    VerifierOptions,
)

__all__ = ["CellSetup", "CellRunResult", "cell_sequence", "prepare_cell", "run_cell",
           "verify_schedule", "committed_plans", "depots_from_config",
           "static_keep_outs_from_config", "access_options_from_config", "mission_tasks"]


@dataclass(frozen=True)
class CellSetup:
    """Everything a cell run uses, built from a cell config by :func:`prepare_cell`: the
    ``truss``, the sequencer's ``fleet`` (structure frame) and the robots' ``depots``
    (robot id -> m, LVLH), ``origin_m`` (LVLH position of the structure frame's origin,
    m), the target ``orbit``, ``planner_options``, ``coordination_options``,
    ``sequencer_options``, ``access_options``, the sequencer's ``solver``, ``sites``
    policy and ``sequencer_seed``, the ``static_keep_outs`` and the start ``t0_s`` (s)."""

    truss: Truss
    fleet: RobotFleet
    depots: dict
    origin_m: tuple
    orbit: Orbit
    planner_options: PlannerOptions
    coordination_options: CoordinationOptions
    sequencer_options: SequencerOptions
    access_options: AccessOptions
    solver: str
    sites: str
    sequencer_seed: int
    static_keep_outs: tuple
    t0_s: float


@dataclass
class CellRunResult:
    """Outcome of :func:`run_cell`: the ``setup`` it ran with (the objects themselves, so
    what a run used can be read back from them), the ``sequence``, struts assembled of
    ``struts_total``, ``makespan_s`` (s from t0 to the last installation's end, nan when
    none), ``predicted_makespan_s`` (s, the execution model's prediction of the same
    mission: :class:`~truss_assembly.core.sequencing.execution.ExecutionModel` of the
    setup's planner and coordination options on the sequence; the sequencer's own time
    model is ``sequence.assembly_time_s``), ``delta_v_mps`` (sum |dv|_1 over every
    committed transfer's burns, m/s),
    ``n_transfers``, the ``verification``, and wall times (s) of sequencing, the cell run
    and the verification."""

    setup: CellSetup
    sequence: SequenceResult
    success: bool
    message: str
    struts_assembled: int
    struts_total: int
    verification: VerificationResult | None
    makespan_s: float
    delta_v_mps: float
    n_transfers: int
    sequence_wall_s: float
    plan_wall_s: float
    verify_wall_s: float
    predicted_makespan_s: float = math.nan

    @property
    def violations(self) -> list:
        return [] if self.verification is None else self.verification.violations


# ------------------------------------------------------------------ config -> objects
def depots_from_config(cfg: CellConfig) -> dict[int, np.ndarray]:
    """Robot id (1..``cell.num_robots``) -> its depot (m, LVLH): the sequencer's fleet
    (:func:`fleet_of_cell`, validated) moved back from the structure frame."""
    fleet = fleet_of_cell(cfg)
    origin = np.asarray(cfg.get("cell.truss_origin_m", [0.0, 0.0, 0.0], kind=list), float)
    return {int(r): fleet.start_xyz[i] + origin for i, r in enumerate(fleet.ids)}


def static_keep_outs_from_config(cfg: CellConfig) -> list[SphereKeepOut]:
    """The static obstacles ``keep_outs.centers_m`` / ``keep_outs.radii_m`` (m, LVLH), as
    the coordinator sends them (:func:`sphere_keep_outs`)."""
    try:
        return sphere_keep_outs(cfg.get("keep_outs.centers_m", [], kind=list),
                                cfg.get("keep_outs.radii_m", [], kind=list))
    except ValueError as exc:
        raise UserError(cfg.path, "keep_outs", str(exc)) from None


def access_options_from_config(cfg: CellConfig) -> AccessOptions:
    """:class:`AccessOptions` as the sequencer node reads them
    (:func:`~truss_assembly.core.cell_config.access_options`)."""
    return access_options(cfg)


def mission_tasks(truss: Truss, sequence: SequenceResult, origin_m: Sequence[float],
                  sites: np.ndarray | None = None) -> list[Task]:
    """The sequence's tasks as the mission loop's :class:`Task` list (LVLH): sites are the
    tasks' own (structure frame + ``origin_m``) unless ``sites`` (M, 3), indexed like the
    truss's struts, replaces them; each strut is a capsule of the truss's strut radius."""
    origin = np.asarray(origin_m, float)
    ends = truss.strut_endpoints() + origin
    tasks = []
    for i, t in enumerate(sequence.tasks):
        k = truss.strut_index(t.strut_id)
        site = np.asarray(t.site, float) if sites is None else np.asarray(sites[k], float)
        tasks.append(replace(t, index=i, site=site + origin, strut=CapsuleKeepOut(
            ends[k, 0], ends[k, 1], truss.strut_radius_m, f"strut_{t.strut_id}")))
    return tasks


# ----------------------------------------------------------------------- verification
def committed_plans(scheduler: CellScheduler) -> list[Trajectory]:
    """Every committed transfer (evacuations and parking included) as the verifier's
    :class:`~truss_assembly.core.trajectory.Trajectory` (start state, departure,
    impulses), labelled by task."""
    return [replace(ct.plan.trajectory, label=f"task{ct.task_index}:")
            for ct in scheduler.transfers]


def delta_v_of(plans: Sequence[Trajectory]) -> float:
    """Sum of |dv|_1 over every burn of ``plans`` (m/s)."""
    return float(sum(np.abs(dv).sum() for p in plans for _, dv in p.impulses))


def verify_schedule(scheduler: CellScheduler, plans: Sequence[Trajectory],
                    orbit: Orbit, static_keep_outs: Sequence[SphereKeepOut],
                    depots: dict, t0_s: float, options: VerifierOptions
                    ) -> VerificationResult:
    """Re-propagate ``plans`` (:func:`committed_plans` of ``scheduler``) with the nonlinear
    truth and check them against the static spheres, every committed strut (a capsule from
    its installation start) and the other robots (holding at their depots before their
    first plan), from ``t0_s`` to the last installation end or arrival (s)."""
    installed = [rec for rec in scheduler.records if rec.task.strut is not None]
    scene = Scene(spheres=tuple(static_keep_outs),
                  capsules=tuple(rec.task.strut for rec in installed),
                  capsule_from_s=tuple(rec.install_start_s for rec in installed))
    t_end = max([t0_s] + [r.install_end_s for r in scheduler.records]
                + [p.t_end_s for p in plans])
    return Verifier(options, orbit).verify(plans, scene, initial_positions=depots,
                                           t_begin=t0_s, t_finish=t_end)


def verifier_options_for(popts: PlannerOptions, min_separation_m: float,
                         step_s: float) -> VerifierOptions:
    """The verifier's limits: the planner's body, ΔV limit and exhaust cone, the
    coordinator's separation; truth step ``step_s`` (s)."""
    return VerifierOptions(robot_radius_m=popts.robot_radius_m,
                           min_separation_m=min_separation_m,
                           delta_v_max_mps=popts.delta_v_max_mps,
                           plume_half_angle_rad=popts.plume_half_angle_rad,
                           plume_length_m=popts.plume_length_m, step_s=step_s)


# ------------------------------------------------------------------------------ run
def prepare_cell(cfg: CellConfig, seed: int | None = None) -> CellSetup:
    """The objects a run of cell config ``cfg`` uses (module doc); config problems are
    :class:`UserError` naming the file and field. Cheap: nothing is planned."""
    truss = load_truss(cfg.resolve(cfg.get("cell.truss_file", kind=str)))
    origin = tuple(float(v) for v in cfg.get("cell.truss_origin_m", [0.0, 0.0, 0.0],
                                             kind=list))
    settings = sequencer_settings(cfg)
    if settings.transfer_costs != "distance":
        raise UserError(cfg.path, "sequencer.transfer_costs",
                        f"{settings.transfer_costs!r}: an in-process run takes distance")
    popts = planner_options(cfg)
    try:
        copts = coordination_options(
            cfg, **({} if seed is None else {"base_seed": int(seed)}))
    except (TypeError, ValueError) as exc:
        raise UserError(cfg.path, "coordination", str(exc)) from None
    try:
        orbit = Orbit(popts.orbit_a_m, popts.orbit_e, popts.orbit_mu)
    except ValueError as exc:
        raise UserError(cfg.path, "orbit", str(exc)) from None
    return CellSetup(
        truss=truss, fleet=fleet_of_cell(cfg), depots=depots_from_config(cfg),
        origin_m=origin, orbit=orbit, planner_options=popts, coordination_options=copts,
        sequencer_options=sequencer_options(cfg),
        access_options=settings.access, solver=settings.solver, sites=settings.sites,
        sequencer_seed=int(settings.seed if seed is None else seed),
        static_keep_outs=tuple(static_keep_outs_from_config(cfg)),
        t0_s=cfg.get("sim.start_time_s", 0.0, kind=float, node="simulator"))


def cell_sequence(setup: CellSetup, model: ExecutionModel | None = None) -> SequenceResult:
    """The sequence the cell's sequencer node makes for ``setup``: its solver, seed, site
    policy and access options, ties broken by ``model`` (default: the cell's execution
    model) from the fleet's start sites."""
    if model is None:
        model = ExecutionModel.of_cell(setup.planner_options, setup.coordination_options)
    return Sequencer(setup.sequencer_options).solve(
        setup.truss, setup.fleet, solver=setup.solver,
        rng=np.random.default_rng(setup.sequencer_seed), seed=setup.sequencer_seed,
        sites=setup.sites, access=setup.access_options,
        tie_break=model.makespan_key(dict(zip(setup.fleet.ids, setup.fleet.start_xyz)),
                                     setup.origin_m, truss=setup.truss))


def run_cell(setup: CellSetup | CellConfig, seed: int | None = None,
             verify_step_s: float = 0.1) -> CellRunResult:
    """Sequence, execute and verify the mission of ``setup`` (or of the cell config,
    :func:`prepare_cell` with ``seed``); module doc."""
    if isinstance(setup, CellConfig):
        setup = prepare_cell(setup, seed)
    popts, copts = setup.planner_options, setup.coordination_options
    model = ExecutionModel.of_cell(popts, copts)
    wall = time.perf_counter()
    sequence = cell_sequence(setup, model)
    sequence_wall = time.perf_counter() - wall
    tasks = mission_tasks(setup.truss, sequence, setup.origin_m)
    predicted = model.predict(tasks, setup.depots).makespan_s
    wall = time.perf_counter()
    planner = Planner(popts, setup.orbit)
    executor = CellExecutor(copts, setup.depots, planner_plan_function(planner),
                            t0_s=setup.t0_s, static_keep_outs=setup.static_keep_outs)
    mission = executor.run(tasks)
    plan_wall = time.perf_counter() - wall
    plans = committed_plans(executor.scheduler)
    wall = time.perf_counter()
    verification = verify_schedule(
        executor.scheduler, plans, setup.orbit, setup.static_keep_outs, setup.depots,
        setup.t0_s, verifier_options_for(popts, copts.min_separation_m, verify_step_s))
    verify_wall = time.perf_counter() - wall
    return CellRunResult(
        setup=setup, sequence=sequence, success=mission.success, message=mission.message,
        struts_assembled=mission.struts_assembled, struts_total=len(tasks),
        verification=verification,
        makespan_s=mission.makespan_s if mission.records else math.nan,
        delta_v_mps=delta_v_of(plans), n_transfers=len(plans), sequence_wall_s=sequence_wall,
        plan_wall_s=plan_wall, verify_wall_s=verify_wall, predicted_makespan_s=predicted)
