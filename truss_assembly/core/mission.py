"""The one mission loop: commit, dispatch, observe, and recover (pure Python, no ROS).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal), m, m/s;
times in s of simulation time since the target's periapsis passage.

:class:`MissionRunner` executes a mission sequence under the serial assembly strategy on a
:class:`~truss_assembly.core.coordination.CellScheduler` and three small *ports*, so that
the ROS coordinator and the in-process executor (Monte Carlo, access and scale benches)
drive the same decisions:

* a **plan function** (:data:`~truss_assembly.core.coordination.PlanFunction`): one
  transfer request in, one plan out; raises
  :class:`~truss_assembly.core.coordination.RobotLost` once a robot's planner is gone;
* a :class:`SequencerPort`: a new sequence of the struts left for the robots left;
* a :class:`CellPort`: the robots and the clock -- what time it is, where the robots hold,
  which struts are installed (the physical truth), sending committed work, stopping every
  robot, and whether something went wrong in execution.

What the loop does, once for every user of it:

1. **Commit** the tasks in sequence order, each *ahead of time*: a commit whose first
   transfer departs before ``now + dispatch_margin_s`` once planning is over is rolled back
   and planned again with more lead (:meth:`MissionRunner._ahead_of_time`). Each commit is
   sent to the cell at once. Meanwhile the cell's clock is limited to a lead time before
   the earliest departure still to commit (a lockstep simulator stops there, so planning
   latency never shifts the schedule).
2. **Robot loss**: when the plan function raises ``RobotLost``, the partial commit is undone,
   the robot retired and parked (a transfer planned by another robot's planner), and the
   struts neither installed nor committed are sequenced again for the robots left.
3. **Wait** for the cell to report every strut installed, failing after
   ``completion_grace_s`` past the last planned installation end.
4. **Re-plan from here**: when the cell reports that execution left the schedule (a
   command reached the simulator too late; a robot is off its plan), every robot is
   stopped, and the struts not installed are planned again, in sequence order, from where
   the robots hold, on a fresh schedule (``late_replans`` times per mission at most).
5. **Resume** (after a coordinator crash): the same stop and fresh schedule first, lost
   robots retired again, then on with the sequence's remaining tasks.

Every change the loop makes is reported to a :class:`MissionObserver` (progress, commits,
replans; the ROS node publishes feedback and writes its state file from there).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from truss_assembly.core.coordination import (
    CellScheduler,
    CommittedTransfer,
    CoordinationOptions,
    PlanFunction,
    RobotLost,
    SchedulingError,
    TaskRecord,
)
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.tasks import Task


# ------------------------------------------------------------------------------ ports
class MissionStopped(Exception):
    """The runner's host is shutting down under the mission: stop where it is, without
    a result (the persisted state keeps the mission executing, to be resumed)."""


#: what re-plans from here were for, by :attr:`OffSchedule.kind` (the result message)
OFF_SCHEDULE_CAUSES = {"late_command": "a command reached the simulator too late",
                       "off_plan": "a robot left its planned trajectory",
                       "off_station": "a robot could not keep its station"}


@dataclass(frozen=True)
class OffSchedule:
    """Execution left the committed schedule: ``kind`` (a key of
    :data:`OFF_SCHEDULE_CAUSES`) and ``why`` (one line for the log and the state file)."""

    kind: str
    why: str


class SequencingFailed(RuntimeError):
    """A :class:`SequencerPort` could not give a new sequence (the message says why)."""


@dataclass(frozen=True)
class Resequencing:
    """A sequencer's answer: the new ``tasks`` (in order), its ``sequence_id`` and a
    ``message`` (e.g. how it was found)."""

    tasks: list[Task]
    sequence_id: int = 0
    message: str = ""
    source: object = None             # the port's own form of the sequence (e.g. its message)


class SequencerPort(Protocol):
    def resequence(self, robot_ids: list[int], assembled_strut_ids: list[int]
                   ) -> Resequencing:
        """A new sequence of the struts not in ``assembled_strut_ids`` for the robots
        ``robot_ids``; raises :class:`SequencingFailed`."""


class CellPort(Protocol):
    """The robots and the clock as the mission sees them."""

    def now(self) -> float:
        """s sim time now (``-inf`` for a cell without a clock: nothing is ever late)."""

    def hold_positions(self) -> dict[int, np.ndarray]:
        """Robot id -> where it is now (m, LVLH), for a fresh schedule."""

    def installed(self) -> list[int]:
        """Strut ids the cell reports installed, in installation order (the truth)."""

    def send(self, transfers: Sequence[tuple[CommittedTransfer, str]],
             record: TaskRecord | None) -> None:
        """Queue committed work: ``transfers`` (each with a label) in order, then -- for a
        task -- its installation, then its retreat (``record.retreat``) if any."""

    def off_schedule(self) -> OffSchedule | None:
        """How execution has left the committed schedule (a late command, a robot off its
        plan), or None; cleared by :meth:`stop_robots`."""

    def failure(self) -> str:
        """Why the cell cannot go on (e.g. the simulator refused a command), or ""."""

    def stop_robots(self) -> str:
        """Drop every queued command, hold every robot (an installing robot finishes its
        strut first) and wait until they hold and the struts they finished are reported
        installed. Returns "" or why it could not."""

    def hold_all(self) -> None:
        """Hold every robot at once, without waiting (the mission failed)."""

    def limit_clock(self, until_s: float) -> None:
        """While tasks are being committed: sim time need not pass ``until_s`` (s; ``inf``:
        no limit) for every commit to be in time with the schedule a clockless cell gets.
        A cell whose clock runs on its own (the ROS simulator in lockstep) may stop there
        until the limit moves on; a cell whose clock only moves in :meth:`wait` ignores
        it."""

    def wait(self, seconds: float) -> None:
        """Let execution go on for a moment (ROS: wall time; in-process: sim time)."""

    def cancel_requested(self) -> bool:
        """The mission's client asked to cancel it."""


class MissionObserver:
    """What the host wants to hear of a mission; every hook is optional (no-op here)."""

    def on_commit(self, mission: MissionState, record: TaskRecord) -> None:
        """Task ``record`` was committed (and its work sent to the cell)."""

    def on_change(self, mission: MissionState) -> None:
        """The mission state changed (commit, replan, late replan, retire): persist it."""

    def on_progress(self, mission: MissionState, phase: str | None = None) -> None:
        """A moment to publish feedback (after each commit and while waiting)."""

    def on_log(self, level: str, text: str) -> None:
        """A line for the host's log (``level``: info, warning or error)."""


# ------------------------------------------------------------------------------ state
@dataclass
class MissionState:
    """A mission in progress (what a host persists and reports).

    ``tasks``: the sequence's tasks in order (after a robot loss: the committed part, then
    the new sequence's); ``pre_assembled``: strut ids in place before the mission;
    ``lost``: retired robots in order; ``replans`` / ``late_replans``: one dict each;
    ``history``: the schedules a re-plan from here replaced (their committed work was
    partly flown).
    """

    sequence_id: int
    tasks: list[Task]
    scheduler: CellScheduler
    pre_assembled: list[int] = field(default_factory=list)
    lost: list[int] = field(default_factory=list)
    replans: list[dict] = field(default_factory=list)
    late_replans: list[dict] = field(default_factory=list)
    sequence: object = None           # the host's own form of the current sequence
    parked: list[CommittedTransfer | None] = field(default_factory=list)
    history: list[CellScheduler] = field(default_factory=list)   # schedules replaced

    @property
    def t_start_s(self) -> float:
        return (self.history[0] if self.history else self.scheduler).t0_s

    def target_struts(self) -> set[int]:
        return {t.strut_id for t in self.tasks}


@dataclass(frozen=True)
class MissionOutcome:
    """How a mission ended: ``success`` and a ``message``; ``cancelled`` when its client
    cancelled it (the robots were held)."""

    success: bool
    message: str
    cancelled: bool = False


@dataclass(frozen=True)
class MissionTiming:
    """The loop's timing options (s of sim time): ``dispatch_margin_s`` a command must
    precede its action, ``completion_grace_s`` after the last planned installation end
    before a mission fails, ``late_replans`` re-plans from here per mission at most."""

    dispatch_margin_s: float = 0.0
    completion_grace_s: float = math.inf
    late_replans: int = 0


class _KeepsOutlasting(RuntimeError):
    """Planning kept outlasting the lead time (:meth:`MissionRunner._ahead_of_time`)."""


# ----------------------------------------------------------------------------- runner
class MissionRunner:
    """Runs one mission (module docstring). ``make_scheduler(t0, holds, homes)`` builds a
    fresh :class:`CellScheduler` from where the robots hold -- the runner calls it at the
    start, after a late re-plan and on resume."""

    def __init__(self, options: CoordinationOptions, plan: PlanFunction, cell: CellPort,
                 sequencer: SequencerPort | None = None,
                 timing: MissionTiming | None = None,
                 observer: MissionObserver | None = None,
                 static_keep_outs: Sequence[SphereKeepOut] = (),
                 strut_capsule: Callable[[int], CapsuleKeepOut] | None = None):
        self.options = options
        self.plan = plan
        self.cell = cell
        self.sequencer = sequencer
        self.timing = timing or MissionTiming()
        self.observer = observer or MissionObserver()
        self.static_keep_outs = tuple(static_keep_outs)
        self.strut_capsule = strut_capsule or (lambda sid: None)

    # -- set-up ---------------------------------------------------------------------------
    def schedule_from_here(self, assembled: Sequence[int],
                           homes: dict[int, np.ndarray] | None = None,
                           t0_s: float | None = None,
                           holds: dict[int, np.ndarray] | None = None) -> CellScheduler:
        """A fresh schedule from now: every robot held where the cell has it (or
        ``holds``), the struts ``assembled`` and every strut the cell reports installed as
        capsules, ``homes`` the depots (None: where they are). ValueError (the
        scheduler's) for robots closer than the separation."""
        holds = self.cell.hold_positions() if holds is None else holds
        start = self.cell.now() if t0_s is None else t0_s
        installed = self.cell.installed()
        already = list(assembled) + [s for s in installed if s not in assembled]
        capsules = [c for c in (self.strut_capsule(s) for s in already) if c is not None]
        return CellScheduler(self.options, holds, self.plan, start, self.static_keep_outs,
                             capsules, homes=homes)

    def start(self, sequence_id: int, tasks: Sequence[Task], assembled: Sequence[int] = (),
              homes: dict[int, np.ndarray] | None = None, t0_s: float | None = None,
              holds: dict[int, np.ndarray] | None = None, sequence: object = None,
              resumed: dict | None = None) -> MissionState:
        """The state of a new (or ``resumed``) mission: the tasks whose struts are not in
        place, on a schedule from here. ``resumed``: a persisted state's ``replans``,
        ``pre_assembled`` and ``lost``."""
        resumed = resumed or {}
        pre = [int(s) for s in resumed.get("pre_assembled_strut_ids", assembled)]
        skip = set(assembled) | set(self.cell.installed())
        todo = [t for t in tasks if t.strut_id not in skip]
        scheduler = self.schedule_from_here(assembled, homes, t0_s, holds)
        return MissionState(sequence_id, todo, scheduler, pre_assembled=pre,
                            replans=list(resumed.get("replans", [])), sequence=sequence)

    # -- the loop ---------------------------------------------------------------------------
    def run(self, m: MissionState, lost: Sequence[int] = ()) -> MissionOutcome:
        """Execute mission ``m`` to its end. ``lost``: robots already lost (a resumed
        mission) -- retired again and the rest sequenced anew for the others."""
        if lost:
            for robot_id in lost:
                self._retire(m, robot_id)
            m.lost = list(lost)
            why = self._resequence(m, lost[-1], 0, "resumed with lost robots")
            if why:
                return self._fail(m, why)
        error = ""
        i = 0
        while True:
            error, cancelled = self._commit_all(m, i)
            if cancelled:
                return self._cancel(m)
            if not error:
                error, cancelled = self._wait_installed(m)
                if cancelled:
                    return self._cancel(m)
            if error or not self.cell.off_schedule():
                break
            i, error = self._replan_from_here(m)
            if error:
                break
        if error:
            return self._fail(m, error)
        self.observer.on_progress(m, "done")
        causes: dict[str, int] = {}
        for replan in m.late_replans:
            causes[replan["kind"]] = causes.get(replan["kind"], 0) + 1
        late = "".join(f"; {count} re-plan(s) after {OFF_SCHEDULE_CAUSES.get(kind, kind)}"
                       for kind, count in causes.items())
        return MissionOutcome(True, f"{len(m.tasks)} struts installed{late}")

    def _commit_all(self, m: MissionState, i: int) -> tuple[str, bool]:
        """Commit ``m.tasks[i:]`` in order; (error or "", cancelled). Meanwhile the cell's
        clock is limited to a lead time before the earliest departure the tasks still to
        commit can have (:meth:`CellPort.limit_clock`): a clock that stops there never
        makes a commit late, and the schedule is the one a cell without a clock gets."""
        try:
            return self._commit_from(m, i)
        finally:
            self.cell.limit_clock(math.inf)

    def _clock_limit(self, m: MissionState, i: int) -> float:
        """s, lead_time_s before the earliest departure of the work still to commit: the
        soonest any robot of ``m.tasks[i:]`` is free (:meth:`CellScheduler.free_from`).
        (A make-room move of a robot with no task left departs a lead time after the
        clock at the earliest: later than without a clock, never late.)"""
        s = m.scheduler
        robots = {t.robot_id for t in m.tasks[i:]} - set(s.lost)
        frees = [s.free_from(r) for r in robots if r in s.busy_until]
        return min(frees, default=math.inf) - self.options.lead_time_s

    def _commit_from(self, m: MissionState, i: int) -> tuple[str, bool]:
        while i < len(m.tasks) and not self.cell.off_schedule():
            self.cell.limit_clock(self._clock_limit(m, i))
            task = m.tasks[i]
            if self.cell.cancel_requested():
                return "", True
            failure = self.cell.failure()
            if failure:
                return failure, False
            if task.strut_id in set(self.cell.installed()):
                i += 1                         # in place already: never installed twice
                continue
            try:
                rec = self._commit(m, task, m.tasks[i + 1:])
            except SchedulingError as exc:
                return str(exc), False
            except RobotLost as exc:
                self.observer.on_log("error", f"task {task.index}: {exc}; retiring robot "
                                              f"{exc.robot_id} and replanning without it")
                self._retire(m, exc.robot_id)
                m.lost.append(exc.robot_id)
                why = self._resequence(m, exc.robot_id, i, str(exc))
                if why:
                    return why, False
                continue                       # m.tasks[i:] is the new sequence now
            self.observer.on_commit(m, rec)
            self.observer.on_change(m)
            self.observer.on_progress(m)
            i += 1
        return "", False

    def _wait_installed(self, m: MissionState) -> tuple[str, bool]:
        """Wait for the cell to report every installation (truth), or fail; (error or
        "", cancelled). Returns at once when execution left the schedule."""
        target = m.target_struts()
        end_s = m.scheduler.last_install_end_s + self.timing.completion_grace_s
        while not self.cell.off_schedule():
            failure = self.cell.failure()
            if failure:
                return failure, False
            installed = set(self.cell.installed())
            if target <= installed:
                return "", False
            if self.cell.cancel_requested():
                return "", True
            if self.cell.now() > end_s:
                return (f"struts {sorted(target - installed)} not reported installed by "
                        f"t = {end_s:.1f} s"), False
            self.observer.on_progress(m)
            self.cell.wait(0.02)
        return "", False

    def _fail(self, m: MissionState, why: str) -> MissionOutcome:
        self.cell.hold_all()
        return MissionOutcome(False, why)

    def _cancel(self, m: MissionState) -> MissionOutcome:
        self.cell.hold_all()
        return MissionOutcome(False, "canceled", cancelled=True)

    # -- commits ------------------------------------------------------------------------------
    def _ahead_of_time(self, s: CellScheduler, attempt, what: str):
        """Run ``attempt(now_s) -> (result, first transfers)`` on the schedule and keep it
        only when none of those transfers departs before now + ``dispatch_margin_s``
        once planning is over; otherwise roll it back and plan again with more lead:
        twice the extra lead of the one before (1, 3, 7, 15 x ``lead_time_s``) and at
        least 1.5 x the sim time the failed attempt took plus ``dispatch_margin_s``, so
        that a hard task (a long fallback chain: seeds, delays, detours) gets the lead
        its planning needs at once. A :class:`RobotLost` rolls the attempt back and goes
        on up. Returns the result, or raises :class:`_KeepsOutlasting` after 5 tries."""
        margin = self.timing.dispatch_margin_s
        extra = 0.0
        for _attempt in range(5):
            snap = s.snapshot()
            t_before = self.cell.now()
            try:
                result, first = attempt(t_before + extra)
            except RobotLost:
                s.restore(snap)           # nothing of this attempt stays committed
                raise
            now = self.cell.now()
            if not any(ct.t_start_s < now + margin for ct in first):
                return result
            s.restore(snap)
            took = now - t_before if math.isfinite(now - t_before) else 0.0
            extra = max(2.0 * extra + self.options.lead_time_s, 1.5 * took + margin)
            self.observer.on_log("warning", f"{what}: planning outlasted the lead time; "
                                            f"planning again with {extra:.0f} s more lead")
        raise _KeepsOutlasting(what)

    def _commit(self, m: MissionState, task: Task, upcoming: list[Task]) -> TaskRecord:
        """Commit one task (:meth:`_ahead_of_time`) and send its work to the cell."""
        def attempt(now_s):
            rec = m.scheduler.commit_task(task, now_s=now_s, upcoming=upcoming)
            return rec, [*rec.evacuations, *([rec.transfer] if rec.transfer else [])]
        try:
            rec = self._ahead_of_time(m.scheduler, attempt, f"task {task.index}")
        except _KeepsOutlasting:
            raise SchedulingError(task, ["planning keeps outlasting the lead time"]) from None
        transfers = [(ct, f"transfer of robot {ct.robot_id} for task {ct.task_index}")
                     for ct in [*rec.evacuations, *([rec.transfer] if rec.transfer else [])]]
        self.cell.send(transfers, rec)
        return rec

    # -- robot loss ---------------------------------------------------------------------------
    def _retire(self, m: MissionState, robot_id: int) -> None:
        """Retire a lost robot and park it at its depot (a transfer planned by another
        robot's planner, :meth:`CellScheduler.retire`), planned ahead of time like a
        task; without a plan it holds where it is."""
        s = m.scheduler

        def attempt(now_s):
            ct = s.retire(robot_id, now_s=now_s)
            return ct, [ct] if ct is not None else []
        try:
            ct = self._ahead_of_time(s, attempt, f"parking of lost robot {robot_id}")
        except _KeepsOutlasting:
            ct = None
        m.parked.append(ct)
        if ct is None:
            self.observer.on_log("warning", f"lost robot {robot_id} holds where it is")
            return
        self.cell.send([(ct, f"parking of lost robot {robot_id}")], None)
        self.observer.on_log(
            "warning", f"lost robot {robot_id} parked at its depot: departure "
                       f"{ct.t_start_s:.1f} s, arrival {ct.t_end_s:.1f} s (planned by robot "
                       f"{s.active_robots[0]}'s planner)")

    def _resequence(self, m: MissionState, robot_id: int, i: int, why: str) -> str:
        """After robot ``robot_id`` was retired at task position ``i``: a new sequence of
        the struts neither installed nor committed for the robots left; ``m.tasks[i:]``
        becomes its tasks. Returns "" or why not."""
        s = m.scheduler
        active = s.active_robots
        if self.sequencer is None:
            at = f" at task {m.tasks[i].index}" if i < len(m.tasks) else ""
            return f"{why}{at} (no replan)"
        if not active:
            return f"{why}: no robot left"
        done: list[int] = []
        for sid in [*m.pre_assembled, *self.cell.installed(),
                    *(r.task.strut_id for r in s.records)]:
            if sid not in done:
                done.append(int(sid))
        wall0 = time.monotonic()
        try:
            answer = self.sequencer.resequence(active, done)
        except SequencingFailed as exc:
            return f"{why}: {exc}"
        wall_s = time.monotonic() - wall0
        skip = set(done) | set(self.cell.installed())
        new = [t for t in answer.tasks if t.strut_id not in skip]
        m.tasks = [*m.tasks[:i], *new]
        m.sequence_id = answer.sequence_id or m.sequence_id
        m.sequence = answer.source if answer.source is not None else m.sequence
        m.replans.append({"robot": int(robot_id), "sequence_id": int(m.sequence_id),
                          "robots": list(active), "assembled": len(done),
                          "assembled_strut_ids": list(done),
                          "tasks": len(new), "sim_time_s": self.cell.now(),
                          "replan_wall_s": round(wall_s, 3)})
        self.observer.on_change(m)
        self.observer.on_log(
            "warning", f"replanned without robot {robot_id}: sequence {m.sequence_id}, "
                       f"{len(new)} tasks for robots {active} ({len(done)} struts installed "
                       f"or committed; {answer.message}; {wall_s:.2f} s)")
        return ""

    # -- re-plan from here ----------------------------------------------------------------------
    def _replan_from_here(self, m: MissionState) -> tuple[int, str]:
        """Execution left the schedule (:meth:`CellPort.off_schedule`): none of it can be
        trusted. Every robot is stopped, and the struts not installed are planned again,
        in sequence order, from where the robots hold, on a fresh schedule (at most
        ``late_replans`` times per mission). Returns (the task position to go on from,
        "") or (0, why not)."""
        off = self.cell.off_schedule()
        why_off = off.why
        if len(m.late_replans) >= self.timing.late_replans:
            return 0, (f"{why_off} (after {len(m.late_replans)} re-plans from here; raise "
                       "coordination.lead_time_s or lower the sim rate)")
        self.observer.on_log("warning", f"{why_off}: stopping the robots to plan the tasks "
                                        "left again from where they hold")
        wall0 = time.monotonic()
        why = self.cell.stop_robots()
        if why:
            return 0, f"{why_off}; stopping the robots: {why}"
        installed = set(self.cell.installed())    # (the robots hold: nothing installs now)
        try:
            scheduler = self.schedule_from_here(m.pre_assembled, m.scheduler.depots)
        except ValueError as exc:
            return 0, f"{why_off}; new schedule: {exc}"
        m.history.append(m.scheduler)
        m.scheduler = scheduler
        for robot_id in m.lost:                   # retired robots stay retired
            self._retire(m, robot_id)
        i = next((k for k, t in enumerate(m.tasks) if t.strut_id not in installed),
                 len(m.tasks))
        stop_wall_s = time.monotonic() - wall0
        m.late_replans.append({"sim_time_s": scheduler.t0_s, "kind": off.kind, "why": why_off,
                               "tasks_left": len(m.tasks) - i,
                               "stop_wall_s": round(stop_wall_s, 3)})
        self.observer.on_change(m)
        self.observer.on_log(
            "warning", f"robots held at t = {scheduler.t0_s:.1f} s after {stop_wall_s:.2f} s; "
                       f"planning the "
                       f"{len(m.tasks) - i} tasks left again (re-plan "
                       f"{len(m.late_replans)} of at most {self.timing.late_replans})")
        return i, ""
