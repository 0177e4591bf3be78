"""The one mission loop (truss_assembly.core.mission) driven through fake ports (no ROS).

The cell here executes the committed schedule on a clock of its own (``wait`` advances
sim time): a robot is where its committed track has it, a strut counts as installed once
its installation has ended. It can be told to leave the schedule at a given time (as a
late command or a robot off its plan would), and it stops robots as the ROS cell does: a
robot mid-transfer holds where it is, an installing robot finishes its strut first, work
not yet started is dropped. Plans are straight lines (test_coordination's kinematic plan
function). Frame LVLH, m, s.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_coordination import straight_plan

from truss_assembly.core.coordination import (
    CoordinationOptions,
    RobotLost,
    TransferPlan,
    TransferRequest,
)
from truss_assembly.core.mission import (
    MissionObserver,
    MissionRunner,
    MissionTiming,
    OffSchedule,
    Resequencing,
    SequencingFailed,
)
from truss_assembly.core.tasks import Task

SITES = {s: np.array([15.0 * np.cos(a), 15.0 * np.sin(a), 0.0])
         for s, a in zip(range(1, 10), np.linspace(0.0, 2.0 * np.pi, 9, endpoint=False))}
DEPOTS = {1: np.array([0.0, 0.0, 25.0]), 2: np.array([0.0, 6.0, 30.0]),
          3: np.array([0.0, -6.0, 30.0])}


def _tasks(first: int = 0, robots=(1, 2, 3), struts=tuple(SITES)) -> list[Task]:
    return [Task(first + k, s, robots[k % len(robots)], SITES[s].copy(), 30.0)
            for k, s in enumerate(struts)]


class FakeCell:
    """A :class:`~truss_assembly.core.mission.CellPort` executing the schedule on its own
    clock (module docstring). ``leave_at_s``: sim time at which execution leaves the
    schedule (once)."""

    def __init__(self, mission_of, leave_at_s: float | None = None, step_s: float = 5.0,
                 installed=(), holds=None):
        self.mission_of = mission_of
        self.t = 0.0
        self.step_s = step_s
        self.leave_at_s = leave_at_s
        self.off = None
        self.records = []                       # every task record sent, not dropped
        self.sent_transfers = []
        self.done = list(installed)             # struts installed before (a resume)
        self.holds = {r: np.asarray(p, float) for r, p in (holds or DEPOTS).items()}
        self.stopped = False                    # robots hold at self.holds since a stop
        self.stops = 0
        self.installed_at_stop = 0
        self.limits = []                        # every limit_clock value, in order

    def now(self) -> float:
        return self.t

    def hold_positions(self):
        m = self.mission_of()
        if self.stopped or m is None:
            return {r: p.copy() for r, p in self.holds.items()}
        return {r: tr.at(self.t) for r, tr in m.scheduler.tracks.items()}

    def installed(self):
        ended = sorted((rec.install_end_s, rec.task.strut_id) for rec in self.records
                       if rec.install_end_s <= self.t)
        return self.done + [s for _, s in ended if s not in self.done]

    def send(self, transfers, record):
        self.stopped = False
        self.sent_transfers.extend(ct for ct, _label in transfers)
        if record is not None:
            self.records.append(record)

    def off_schedule(self):
        return self.off

    def failure(self) -> str:
        return ""

    def stop_robots(self) -> str:
        self.stops += 1
        m = self.mission_of()
        t_stop = self.t
        running = [rec.install_end_s for rec in self.records
                   if rec.install_start_s <= t_stop < rec.install_end_s]
        held = {r: tr.at(t_stop) for r, tr in m.scheduler.tracks.items()}
        self.t = max([t_stop, *running])        # an installing robot finishes first
        self.done = self.installed()
        self.installed_at_stop = len(self.done)
        self.records = []                       # what had not started is dropped
        self.holds = held
        self.stopped = True
        self.off = None
        return ""

    def hold_all(self) -> None:
        pass

    def limit_clock(self, until_s: float) -> None:
        self.limits.append(until_s)

    def wait(self, seconds: float) -> None:
        self.t += self.step_s
        if self.leave_at_s is not None and self.t >= self.leave_at_s:
            self.leave_at_s = None
            self.off = OffSchedule("off_plan", f"robot 2 off its plan at t = {self.t:.0f} s")

    def cancel_requested(self) -> bool:
        return False


class ListSequencer:
    """Sequences the struts left in SITES order for the robots given."""

    def __init__(self):
        self.asked = []

    def resequence(self, robot_ids, assembled):
        self.asked.append((list(robot_ids), list(assembled)))
        rest = [s for s in SITES if s not in assembled]
        return Resequencing(_tasks(len(assembled), robot_ids, rest), sequence_id=2,
                            message="list")


class Log(MissionObserver):
    def __init__(self):
        self.changes = 0
        self.lines = []

    def on_change(self, mission) -> None:
        self.changes += 1

    def on_log(self, level, text) -> None:
        self.lines.append((level, text))


def _runner(plan, cell_holder, sequencer=None, late_replans=2, observer=None, **options):
    opts = CoordinationOptions(min_separation_m=2.0, lead_time_s=10.0, **options)
    cell = cell_holder["cell"]
    return MissionRunner(opts, plan, cell, sequencer,
                         MissionTiming(dispatch_margin_s=1.0, completion_grace_s=500.0,
                                       late_replans=late_replans),
                         observer or Log())


def _once_each(cell: FakeCell) -> list[int]:
    installed = cell.installed()
    assert len(installed) == len(set(installed)), installed
    return installed


def test_runs_a_mission_to_the_end_and_reports_every_commit():
    holder = {}
    holder["cell"] = cell = FakeCell(lambda: holder.get("m"))
    log = Log()
    runner = _runner(straight_plan(60.0), holder, observer=log)
    m = holder["m"] = runner.start(1, _tasks())
    outcome = runner.run(m)
    assert outcome.success, outcome.message
    assert sorted(_once_each(cell)) == list(SITES)
    assert log.changes == len(SITES)                        # one per commit
    assert cell.t >= m.scheduler.last_install_end_s
    # serial: each installation after the one before
    recs = m.scheduler.records
    assert all(b.install_start_s >= a.install_end_s for a, b in zip(recs, recs[1:]))


def test_execution_off_the_schedule_stops_the_robots_and_plans_the_rest_from_there():
    holder = {}
    holder["cell"] = cell = FakeCell(lambda: holder.get("m"), leave_at_s=200.0)
    runner = _runner(straight_plan(60.0), holder)
    m = holder["m"] = runner.start(1, _tasks())
    first_schedule = m.scheduler
    outcome = runner.run(m)
    assert outcome.success, outcome.message
    assert "1 re-plan(s) after a robot left its planned trajectory" in outcome.message
    assert cell.stops == 1 and len(m.late_replans) == 1
    (late,) = m.late_replans
    assert "robot 2 off its plan" in late["why"]
    assert m.scheduler is not first_schedule                # a fresh schedule
    t_stop = late["sim_time_s"]
    assert t_stop >= 200.0 and m.scheduler.t0_s == t_stop
    # everything committed after the stop starts after it, from where the robots held
    assert all(ct.t_start_s >= t_stop for ct in m.scheduler.transfers)
    assert sorted(_once_each(cell)) == list(SITES)          # none twice, none lost
    assert late["tasks_left"] == len(SITES) - cell.installed_at_stop > 0


def test_leaving_the_schedule_more_often_than_allowed_fails_the_mission():
    holder = {}
    holder["cell"] = FakeCell(lambda: holder.get("m"), leave_at_s=100.0)
    runner = _runner(straight_plan(60.0), holder, late_replans=0)
    m = holder["m"] = runner.start(1, _tasks())
    outcome = runner.run(m)
    assert not outcome.success
    assert "robot 2 off its plan" in outcome.message and "after 0 re-plans" in outcome.message


def _losing(plan, robot_id: int, after_calls: int):
    served = {"n": 0}

    def lose(req: TransferRequest) -> TransferPlan:
        if (req.planner_id or req.robot_id) == robot_id:
            if served["n"] >= after_calls:
                raise RobotLost(robot_id, "planner gone")
            served["n"] += 1
        return plan(req)
    return lose


def test_robot_loss_retires_parks_and_resequences_for_the_others():
    holder = {}
    holder["cell"] = cell = FakeCell(lambda: holder.get("m"))
    seq = ListSequencer()
    plan = straight_plan(60.0)
    runner = _runner(_losing(plan, 2, after_calls=1), holder, sequencer=seq)
    m = holder["m"] = runner.start(1, _tasks())
    outcome = runner.run(m)
    assert outcome.success, outcome.message
    assert m.lost == [2] and m.scheduler.active_robots == [1, 3]
    assert seq.asked == [([1, 3], [1, 2, 3, 4])]            # lost at task 4 (strut 5)
    assert m.sequence_id == 2 and m.replans[0]["robot"] == 2
    (park,) = m.parked
    assert park is not None and park.robot_id == 2 and park in cell.sent_transfers
    assert any(c.robot_id == 2 and c.planner_id == 1 for c in plan.calls)
    assert sorted(_once_each(cell)) == list(SITES)
    assert all(rec.task.robot_id != 2 for rec in m.scheduler.records[4:])


def test_a_sequencer_that_cannot_answer_fails_the_mission_with_its_reason():
    class Refusing:
        def resequence(self, robot_ids, assembled):
            raise SequencingFailed("replan refused: no crew")

    holder = {}
    holder["cell"] = FakeCell(lambda: holder.get("m"))
    runner = _runner(_losing(straight_plan(60.0), 2, after_calls=0), holder,
                     sequencer=Refusing())
    m = holder["m"] = runner.start(1, _tasks())
    outcome = runner.run(m)
    assert not outcome.success
    assert "robot 2 lost" in outcome.message and "no crew" in outcome.message


def test_resume_skips_installed_struts_retires_lost_robots_and_finishes_the_rest():
    """A coordinator restarted mid-mission: the cell reports struts 1-3 installed and
    the robots held where they are; robot 3 was lost before the crash. The loop retires
    it again, asks for a sequence of the rest for robots 1 and 2, and installs every
    strut left once -- never one of the installed again."""
    holds = {1: SITES[3] + [0.0, 0.0, 3.0], 2: DEPOTS[2], 3: SITES[2] + [0.0, 0.0, 4.0]}
    holder = {}
    holder["cell"] = cell = FakeCell(lambda: holder.get("m"), installed=[1, 2, 3],
                                     holds=holds)
    cell.t = 500.0
    seq = ListSequencer()
    runner = _runner(straight_plan(60.0), holder, sequencer=seq)
    m = holder["m"] = runner.start(1, _tasks(), homes=DEPOTS,
                                   resumed={"pre_assembled_strut_ids": [],
                                            "replans": [{"robot": 3}]})
    assert [t.strut_id for t in m.tasks] == [4, 5, 6, 7, 8, 9]   # installed ones skipped
    assert m.scheduler.t0_s == 500.0
    assert len(m.scheduler.struts) == 0     # (the fake truss has no capsules)
    outcome = runner.run(m, lost=[3])
    assert outcome.success, outcome.message
    assert m.lost == [3] and seq.asked == [([1, 2], [1, 2, 3])]
    assert len(m.replans) == 2                                  # the saved one kept
    installed = _once_each(cell)
    assert installed[:3] == [1, 2, 3] and sorted(installed) == list(SITES)
    assert all(rec.task.robot_id in (1, 2) for rec in m.scheduler.records)
    # robot 3 was parked at its depot (home), by another robot's planner
    (park,) = m.parked
    assert park is not None and np.allclose(m.scheduler.tracks[3].final_position,
                                            DEPOTS[3])


def test_a_commit_that_planning_outlasted_is_planned_again_with_more_lead():
    """The clock runs on while the planner works: a commit whose departure is already
    inside the dispatch margin when planning ends is rolled back and made again with a
    larger lead, so no command is ever sent too late."""
    holder = {}
    holder["cell"] = cell = FakeCell(lambda: holder.get("m"))
    inner = straight_plan(60.0)

    def slow(req):
        cell.t += 15.0                       # planning takes 15 s of sim time
        return inner(req)

    log = Log()
    runner = _runner(slow, holder, observer=log)
    m = holder["m"] = runner.start(1, _tasks(struts=(1, 2, 3)))
    outcome = runner.run(m)
    assert outcome.success, outcome.message
    assert any("planning outlasted the lead time" in text for _lvl, text in log.lines)
    for rec in m.scheduler.records:
        if rec.transfer is not None:
            assert rec.transfer.t_start_s >= 0.0


def test_a_clock_that_stops_at_the_limit_gets_the_schedule_of_a_clock_that_waits():
    """Lockstep: the slow planner's clock runs while it plans, but never past the
    runner's limit (a lead time before the soonest a robot of the tasks left is free).
    No commit is late or planned again, the schedule is the one of a cell whose clock
    stands still while planning, and the limit is lifted (inf) once all is committed."""
    def mission(clock_runs: bool):
        holder = {}
        holder["cell"] = cell = FakeCell(lambda: holder.get("m"))
        inner = straight_plan(60.0)

        def plan(req):
            if clock_runs:                    # planning takes 15 s, up to the limit
                cell.t = max(cell.t, min(cell.t + 15.0, cell.limits[-1]))
            return inner(req)

        log = Log()
        runner = _runner(plan, holder, observer=log)
        m = holder["m"] = runner.start(1, _tasks(struts=(1, 2, 3, 4, 5, 6)))
        outcome = runner.run(m)
        assert outcome.success, outcome.message
        assert not any("outlasted" in text for _lvl, text in log.lines), log.lines
        times = [(r.task.index, r.transfer_start_s, r.arrive_s, r.install_start_s, r.install_end_s)
                 for r in m.scheduler.records]
        return cell, times

    cell, lockstep = mission(clock_runs=True)
    _still, reference = mission(clock_runs=False)
    assert lockstep == reference
    finite = [x for x in cell.limits if np.isfinite(x)]
    assert len(finite) == 6 and cell.limits[-1] == np.inf
    assert finite == sorted(finite) and cell.t > 0.0     # the clock did run, to a limit


@pytest.mark.parametrize("step_s", [5.0, 50.0])
def test_the_mission_fails_when_struts_are_not_reported_installed_in_time(step_s):
    class Stuck(FakeCell):
        def installed(self):
            return []                        # the simulator never reports an install

    holder = {}
    holder["cell"] = Stuck(lambda: holder.get("m"), step_s=step_s)
    runner = _runner(straight_plan(60.0), holder)
    m = holder["m"] = runner.start(1, _tasks(struts=(1, 2)))
    outcome = runner.run(m)
    assert not outcome.success and "not reported installed" in outcome.message
