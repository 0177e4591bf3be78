"""In-process missions: the one mission loop (:mod:`truss_assembly.core.mission`) without ROS.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal), m, m/s;
times in s of simulation time since the target's periapsis passage.

:class:`CellExecutor` runs a whole mission through :class:`~truss_assembly.core.mission.
MissionRunner` with a plan function (typically the core planner,
:func:`~truss_assembly.core.coordination.planner_plan_function`) and, for robot loss, a
``replan`` function (e.g. the core sequencer). Its cell is :class:`ScheduledCell`: the
committed schedule *is* the execution -- no clock, nothing is ever late, a committed
strut counts as installed. The Monte Carlo, the access and scale benches and the tests use
it; the ROS coordinator drives the same runner with the real cell.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from truss_assembly.core.coordination import (
    CellScheduler,
    CommittedTransfer,
    CoordinationOptions,
    MissionResult,
    PlanFunction,
    TaskRecord,
    mission_result,
)
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.mission import (
    MissionObserver,
    MissionRunner,
    MissionState,
    MissionTiming,
    OffSchedule,
    Resequencing,
)
from truss_assembly.core.tasks import Task

ReplanFunction = Callable[[list[int], list[int]], Sequence[Task]]
"""``replan(robot_ids, assembled_strut_ids) -> tasks``: a new sequence of the struts not in
``assembled_strut_ids`` (installed or committed, in order) for the robots ``robot_ids``
(e.g. :meth:`truss_assembly.core.sequencing.Sequencer.solve` with ``assembled``)."""


class ScheduledCell:
    """A :class:`~truss_assembly.core.mission.CellPort` whose execution is the committed
    schedule itself: ``now`` is ``-inf`` (no departure is ever too soon), every committed
    strut counts as installed, nothing leaves the schedule, nothing fails."""

    def __init__(self, scheduler_of: Callable[[], CellScheduler]):
        self._scheduler_of = scheduler_of

    def now(self) -> float:
        return -math.inf

    def hold_positions(self) -> dict[int, np.ndarray]:
        return {r: tr.final_position.copy() for r, tr in self._scheduler_of().tracks.items()}

    def installed(self) -> list[int]:
        return [rec.task.strut_id for rec in self._scheduler_of().records]

    def send(self, transfers: Sequence[tuple[CommittedTransfer, str]],
             record: TaskRecord | None) -> None:
        pass

    def off_schedule(self) -> None:
        return None

    def failure(self) -> str:
        return ""

    def stop_robots(self) -> str:
        return ""

    def hold_all(self) -> None:
        pass

    def limit_clock(self, until_s: float) -> None:
        pass                          # no clock of its own: nothing runs while it plans

    def wait(self, seconds: float) -> None:
        pass

    def cancel_requested(self) -> bool:
        return False


class _CallableSequencer:
    """A :class:`~truss_assembly.core.mission.SequencerPort` around a ``replan`` function."""

    def __init__(self, replan: ReplanFunction):
        self.replan = replan

    def resequence(self, robot_ids: list[int], assembled: list[int]) -> Resequencing:
        return Resequencing(list(self.replan(list(robot_ids), list(assembled))))


class _TaskCallback(MissionObserver):
    """Calls ``on_task(record)`` after each commit."""

    def __init__(self, on_task: Callable[[TaskRecord], None] | None):
        self.on_task = on_task

    def on_commit(self, mission: MissionState, record: TaskRecord) -> None:
        if self.on_task:
            self.on_task(record)


class CellExecutor:
    """Runs a whole mission in-process: every task of ``tasks`` (in order) through the one
    mission loop with ``plan_fn`` on a :class:`ScheduledCell` -- the decisions the ROS
    coordinator makes, without ROS. ``on_task(record)`` is called after each commit."""

    def __init__(self, options: CoordinationOptions, depots: dict[int, Sequence[float]],
                 plan_fn: PlanFunction, t0_s: float = 0.0,
                 static_keep_outs: Sequence[SphereKeepOut] = (),
                 struts_installed: Sequence[CapsuleKeepOut] = (),
                 simulation=None, tick_s: float = 10.0, late_replans: int = 3,
                 completion_grace_s: float = 600.0):
        self.scheduler = CellScheduler(options, depots, plan_fn, t0_s, static_keep_outs,
                                       struts_installed)
        self.options = options
        self.plan_fn = plan_fn
        # with a Simulation the committed work is flown (SimulatedCell), else the
        # schedule is the execution (ScheduledCell)
        self.cell = None if simulation is None else SimulatedCell(simulation, tick_s)
        self.timing = MissionTiming(completion_grace_s=completion_grace_s,
                                    late_replans=late_replans)
        self.replans: list[tuple[int, list[int]]] = []   # (lost robot, assembled then)
        self.parked: list[CommittedTransfer | None] = []  # each lost robot's way home

    def run(self, tasks: Sequence[Task],
            on_task: Callable[[TaskRecord], None] | None = None,
            replan: ReplanFunction | None = None,
            assembled: Sequence[int] = ()) -> MissionResult:
        """Commit ``tasks`` in order. When the plan function raises
        :class:`~truss_assembly.core.coordination.RobotLost`, the task's partial commit
        is undone, the robot retired and -- with ``replan`` -- the rest of the mission
        sequenced again for the robots left, with the struts of ``assembled`` (in place
        before the mission) and of every committed task as the assembled part; without
        ``replan`` the mission fails there."""
        mission = MissionState(0, list(tasks), self.scheduler, pre_assembled=list(assembled))
        cell = self.cell or ScheduledCell(lambda: mission.scheduler)
        strut_capsule = {t.strut_id: t.strut for t in tasks}.get
        runner = MissionRunner(self.options, self.plan_fn, cell,
                               _CallableSequencer(replan) if replan else None,
                               self.timing if self.cell else None,
                               observer=_TaskCallback(on_task),
                               static_keep_outs=self.scheduler.static_keep_outs,
                               strut_capsule=strut_capsule)
        outcome = runner.run(mission)
        self.scheduler = mission.scheduler        # (a fresh one after a re-plan from here)
        self.mission = mission
        self.parked = mission.parked
        self.replans = [(int(r["robot"]), list(r["assembled_strut_ids"]))
                        for r in mission.replans]
        if self.cell is None:
            return mission_result(mission.scheduler, len(tasks), outcome.success,
                                  outcome.message)
        return flown_result(mission, self.cell, len(tasks), outcome.success, outcome.message)


class SimulatedCell:
    """A :class:`~truss_assembly.core.mission.CellPort` whose robots fly in a core
    :class:`~truss_assembly.core.simulation.Simulation` -- any propagator, dispersions,
    guidance and station keeping: what the ROS simulator node does, in one process.

    Committed work goes to the simulation in commit order, per robot, as the ROS cell's
    commands do (a command the simulation cannot take yet -- the robot still busy --
    waits for the next tick). :meth:`wait` advances sim time by ``tick_s``; the
    simulation's ``install_done`` events are the installed struts, and an ``off_plan``,
    ``off_station``, ``install_refused`` or ``install_interrupted`` event takes execution
    off the schedule (the mission loop stops the robots and plans the rest from there).
    The record (:attr:`track`, every burn in :attr:`burns`) is the truth a verifier
    checks (:meth:`truss_assembly.core.verify.Verifier.verify_flown`)."""

    OFF_KINDS = ("off_plan", "off_station", "install_refused", "install_interrupted")

    def __init__(self, simulation, tick_s: float = 10.0):
        self.sim = simulation
        self.tick_s = float(tick_s)
        self.queues: dict[int, list[tuple]] = {r: [] for r in simulation.robot_ids}
        self.done: list[int] = []
        self.off = None
        self.error = ""
        self.track: dict[int, list] = {r: [(simulation.t, simulation.state(r).copy())]
                                       for r in simulation.robot_ids}
        self.burns: list[tuple] = []          # (robot, t_s, dv, purpose)
        self.arrival_misses: list[float] = []
        self.installs: list[list] = []        # [robot, strut, start_s, end_s (nan: running)]

    # -- observing --------------------------------------------------------------------------
    def now(self) -> float:
        return self.sim.t

    def hold_positions(self) -> dict[int, np.ndarray]:
        return {r: self.sim.state(r)[:3].copy() for r in self.sim.robot_ids}

    def installed(self) -> list[int]:
        return list(self.done)

    def off_schedule(self):
        return self.off

    def failure(self) -> str:
        return self.error

    def cancel_requested(self) -> bool:
        return False

    # -- commanding -------------------------------------------------------------------------
    def send(self, transfers: Sequence[tuple[CommittedTransfer, str]],
             record: TaskRecord | None) -> None:
        for ct, _label in transfers:
            self.queues[ct.robot_id].append(("transfer", ct.plan.trajectory))
        if record is not None:
            self.queues[record.task.robot_id].append(("install", record))
            if record.retreat is not None:
                self.queues[record.retreat.robot_id].append(
                    ("transfer", record.retreat.plan.trajectory))
        self._dispatch()

    def _dispatch(self) -> None:
        for robot, queue in self.queues.items():
            while queue and not self.error and self.off is None:
                kind, item = queue[0]
                try:
                    if kind == "transfer":
                        self._command_transfer(robot, item)
                    else:
                        task = item.task
                        self.sim.command_install(robot, task.strut_id, item.install_start_s,
                                                 task.install_s, task.index)
                except ValueError as exc:
                    why = str(exc)
                    if "busy" in why or "transferring" in why:
                        break                       # taken at a later tick
                    if "before now" in why:
                        self.off = OffSchedule("late_command", f"robot {robot}: {why}")
                    else:
                        self.error = f"simulation refused a {kind} of robot {robot}: {why}"
                    return
                queue.pop(0)

    def _command_transfer(self, robot: int, trajectory) -> None:
        impulses = list(zip(trajectory.impulse_times_s, trajectory.impulse_dv))
        starts_there = trajectory.t_start_s <= trajectory.impulse_times_s[0]
        self.sim.command_transfer(
            robot, impulses, trajectory.t_end_s, goal_state=trajectory.goal_state,
            task_index=trajectory.task_index,
            t_depart=trajectory.t_start_s if starts_there else None,
            start_state=trajectory.start_state if starts_there else None)

    # -- time -------------------------------------------------------------------------------
    def wait(self, seconds: float) -> None:
        self._advance(self.sim.t + self.tick_s)

    def _advance(self, t_s: float) -> None:
        for ev in self.sim.step_to(t_s):
            self._record(ev)
        for r in self.sim.robot_ids:
            self.track[r].append((self.sim.t, self.sim.state(r).copy()))
        self._dispatch()

    def _record(self, ev) -> None:
        self.track[ev.robot_id].append((ev.t_s, np.asarray(ev.state, float).copy()))
        if ev.kind == "impulse":
            self.burns.append((ev.robot_id, ev.t_s, np.asarray(ev.dv, float).copy(),
                               getattr(ev, "purpose", "planned") or "planned"))
        elif ev.kind == "install_started":
            self.installs.append([ev.robot_id, int(ev.strut_id), ev.t_s, math.nan])
        elif ev.kind == "install_done":
            self.done.append(int(ev.strut_id))
            for install in self.installs:
                if install[1] == int(ev.strut_id) and math.isnan(install[3]):
                    install[3] = ev.t_s
        elif ev.kind == "arrived" and math.isfinite(ev.miss_m):
            self.arrival_misses.append(float(ev.miss_m))
        elif ev.kind in self.OFF_KINDS and self.off is None:
            self.off = OffSchedule(ev.kind if ev.kind in ("off_plan", "off_station")
                                   else "off_plan",
                                   f"robot {ev.robot_id} {ev.kind} at t = {ev.t_s:.1f} s"
                                   + (f": {ev.message}" if ev.message else ""))

    # -- stopping ---------------------------------------------------------------------------
    def stop_robots(self) -> str:
        """Drop the queued work, hold every robot (an installing one finishes its strut)
        and advance until none is installing (at most an hour of sim time)."""
        for queue in self.queues.values():
            queue.clear()
        self.hold_all()
        limit = self.sim.t + 3600.0
        while any(st.mode == 2 for st in self.sim.statuses()) and self.sim.t < limit:
            self._advance(self.sim.t + self.tick_s)
        self.off = None
        if any(st.mode == 2 for st in self.sim.statuses()):
            return "robots still installing after an hour"
        return ""

    def hold_all(self) -> None:
        for r in self.sim.robot_ids:
            for ev in self.sim.command_hold(r):
                self._record(ev)

    def limit_clock(self, until_s: float) -> None:
        pass                          # its clock moves only in wait(), never while planning

    def finish(self, seconds: float = 0.0) -> None:
        """Let the simulation run ``seconds`` more (e.g. to record the holds after the
        last installation)."""
        if seconds > 0:
            self._advance(self.sim.t + seconds)

    def site_errors(self, sites: dict[int, np.ndarray]) -> list[float]:
        """m, per finished installation: the robot's largest true distance from its
        strut's site (``sites``: strut id -> (3,) m) during it (the recorded samples: every
        tick and event)."""
        flown = self.flown()
        out = []
        for robot, strut, start, end in self.installs:
            if math.isnan(end) or strut not in sites:
                continue
            t, p = flown[robot]
            inside = (t >= start - 1e-9) & (t <= end + 1e-9)
            if inside.any():
                out.append(float(np.linalg.norm(p[inside] - sites[strut], axis=1).max()))
        return out

    def delta_v_by_purpose(self) -> dict[str, float]:
        """m/s, the sum of ``|dv|_1`` of the executed burns by purpose."""
        out: dict[str, float] = {}
        for _robot, _t, dv, purpose in self.burns:
            out[purpose] = out.get(purpose, 0.0) + float(np.abs(dv).sum())
        return out

    def flown(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Robot id -> (times (K,) s, positions (K, 3) m): the truth recorded so far."""
        out = {}
        for r, rows in self.track.items():
            rows = sorted(rows, key=lambda x: x[0])
            out[r] = (np.array([t for t, _ in rows]), np.array([x[:3] for _, x in rows]))
        return out


def flown_result(mission: MissionState, cell: SimulatedCell, struts_total: int, ok: bool,
                 message: str) -> MissionResult:
    """A flown mission's result: the struts the simulation installed, the records of every
    schedule it flew (a re-plan from here replaces the schedule), the executed Delta-V
    (every burn, corrections and station keeping included) and the makespan to the last
    installation's end."""
    schedules = [*mission.history, mission.scheduler]
    installed = set(cell.installed())
    # (a strut stopped before its installation is committed again by the next schedule:
    # the last schedule's record of it is the one that was flown)
    last_record = {rec.task.strut_id: rec for s in schedules for rec in s.records}
    records = sorted((rec for strut, rec in last_record.items() if strut in installed),
                     key=lambda rec: rec.install_start_s)
    dv = float(sum(np.abs(dv).sum() for _r, _t, dv, _p in cell.burns))
    ends = [rec.install_end_s for rec in records]
    makespan = (max(ends) - mission.t_start_s) if ends else 0.0
    seps = [s.min_separation_all()[0] for s in schedules]
    clear = min(s.min_clearance_all() for s in schedules)
    return MissionResult(ok and len(installed) >= struts_total, message, records, struts_total,
                         min(seps), clear, dv, makespan, dict(mission.scheduler.tracks))
