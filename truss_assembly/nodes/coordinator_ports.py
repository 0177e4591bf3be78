"""The coordinator's ports of the mission loop, over ROS (see :mod:`truss_assembly.core.mission`).

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s; sim
times in s since the target's periapsis passage (``/clock``); timeouts in s of wall time.

* :class:`ServicePlanner` -- the plan function: ``/robot_<i>/plan_trajectory``, a robot
  whose planner stays unreachable for ``robot_lost_after_s`` is lost (``RobotLost``);
* :class:`ServiceSequencer` -- ``/assembly/replan`` for the robots left after a loss;
* :class:`RosCell` -- the robots and the clock: each robot's simulator commands go out in
  commit order, one in flight per robot (``/simulator/command``), a command that reaches
  the simulator too late puts the mission off its schedule, and :meth:`RosCell.stop_robots`
  holds every robot (an installing one finishes its strut first).

All waiting happens in the coordinator's mission thread, on asynchronous calls that the
node's executor completes (:mod:`truss_assembly.nodes.calls`): no executor callback blocks.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from truss_assembly_interfaces.srv import CommandRobot, ReplanSequence

from truss_assembly.core.coordination import (
    CommittedTransfer,
    RobotLost,
    TaskRecord,
    TransferPlan,
    TransferRequest,
)
from truss_assembly.core.mission import (
    MissionStopped,
    OffSchedule,
    Resequencing,
    SequencingFailed,
)
from truss_assembly.core.simulation import Mode
from truss_assembly.nodes import conversions as cv
from truss_assembly.nodes.calls import CallInterrupted, call_with_timeout


# ----------------------------------------------------------------------------- planning
class ServicePlanner:
    """The mission's plan function over the robots' ``PlanTrajectory`` services.

    ``plan_timeout_s`` bounds both the wait for a planner's service and for its answer; a
    request that gets no answer at all starts (or continues) that robot's unreachable
    time, and once it reaches ``robot_lost_after_s`` (0 = never) the robot is lost."""

    def __init__(self, node, plan_timeout_s: float, robot_lost_after_s: float):
        self.node = node
        self.plan_timeout_s = plan_timeout_s
        self.robot_lost_after_s = robot_lost_after_s
        self._unreachable_since: dict[int, float] = {}      # robot -> monotonic s
        self.stats = {"requests": 0, "failed": 0, "planning_s": 0.0, "round_trip_s": 0.0}
        self._lock = threading.Lock()

    def _raise_if_lost(self, robot_id: int, last: str = "") -> None:
        since = self._unreachable_since.get(robot_id)
        down = time.monotonic() - since if since is not None else 0.0
        if since is not None and self.robot_lost_after_s > 0 and \
                down >= self.robot_lost_after_s:
            raise RobotLost(robot_id, f"planner unreachable for {down:.1f} s"
                                      + (f" (last: {last})" if last else ""))

    def _unreachable(self, robot_id: int, reason: str) -> TransferPlan:
        self._unreachable_since.setdefault(robot_id, time.monotonic())
        self._raise_if_lost(robot_id, reason)
        return TransferPlan(False, reason)

    def __call__(self, req: TransferRequest) -> TransferPlan:
        planner_id = int(req.planner_id or req.robot_id)    # another's planner: a lost robot
        client = self.node.plan_clients.get(planner_id)
        if client is None:
            return TransferPlan(False, f"no planner for robot {planner_id}")
        self._raise_if_lost(planner_id)
        data = cv.PlanRequestData(
            robot_id=planner_id, start_state=req.start_state, goal_state=req.goal_state,
            start_time_s=req.start_time_s, max_flight_time_s=req.max_flight_time_s,
            delta_v_max_mps=req.delta_v_max_mps,
            keep_outs=list(req.keep_outs), struts=list(req.struts),
            time_budget_s=req.time_budget_s, seed=int(req.seed) % (2 ** 32))
        if not client.wait_for_service(timeout_sec=self.plan_timeout_s):
            return self._unreachable(planner_id, f"planner of robot {planner_id}: service "
                                     f"not available within {self.plan_timeout_s} s")
        t0 = time.perf_counter()
        resp = _interruptible(call_with_timeout, client, cv.plan_request(data),
                              self.plan_timeout_s, self.node.closing)
        if resp is None:
            self.node.get_logger().warning(
                f"plan request to robot {planner_id}'s planner (task {req.task_index}): no "
                f"answer within {self.plan_timeout_s} s")
            return self._unreachable(planner_id, f"planner of robot {planner_id}: no "
                                     f"answer within {self.plan_timeout_s} s")
        self._unreachable_since.pop(planner_id, None)      # it answers again
        with self._lock:
            self.stats["requests"] += 1
            self.stats["round_trip_s"] += time.perf_counter() - t0
            self.stats["planning_s"] += float(resp.planning_time_s)
            self.stats["failed"] += 0 if resp.success else 1
        if not resp.success:
            self.node.get_logger().info(
                f"plan for robot {req.robot_id} (task {req.task_index}) from t = "
                f"{req.start_time_s:.1f} s, seed {req.seed}: {resp.reason}")
            return TransferPlan(False, resp.reason or "planner failed",
                                planning_time_s=time.perf_counter() - t0)
        try:
            trajectory = cv.trajectory_from_msg(resp.trajectory)
        except ValueError as exc:
            return TransferPlan(False, f"malformed trajectory: {exc}")
        # (flown by the robot asked for, for its task -- whichever planner planned it)
        return TransferPlan(True, "", trajectory.for_robot(req.robot_id, req.task_index),
                            float(resp.planning_time_s))


class ServiceSequencer:
    """The mission's sequencer port over ``/assembly/replan`` (answers within
    ``timeout_s``); ``to_tasks(sequence_data)`` turns the answer into core tasks."""

    def __init__(self, node, timeout_s: float, to_tasks):
        self.node = node
        self.timeout_s = timeout_s
        self.to_tasks = to_tasks

    def resequence(self, robot_ids: list[int], assembled: list[int]) -> Resequencing:
        client = self.node.replan_client
        if not client.wait_for_service(timeout_sec=self.timeout_s):
            raise SequencingFailed(f"sequencer's {cv.SERVICE_REPLAN} not available")
        req = ReplanSequence.Request(robot_ids=list(robot_ids),
                                     assembled_strut_ids=list(assembled))
        res = _interruptible(call_with_timeout, client, req, self.timeout_s,
                             self.node.closing)
        if res is None:
            raise SequencingFailed(f"no replan within {self.timeout_s} s")
        if not res.success:
            raise SequencingFailed(f"replan refused: {res.message}")
        seq = cv.sequence_from_msg(res.sequence)
        self.node.add_sequence(seq)
        try:
            tasks = self.to_tasks(seq)
        except (KeyError, ValueError) as exc:
            raise SequencingFailed(f"replanned sequence does not match truss: {exc}") from None
        return Resequencing(tasks, seq.sequence_id, res.message, source=seq)


def _interruptible(call, *args):
    """``call(*args)``; a node shutting down under it stops the mission."""
    try:
        return call(*args)
    except CallInterrupted:
        raise MissionStopped() from None


# ------------------------------------------------------------------------------- the cell
@dataclass
class _Command:
    """A simulator command waiting for its moment (sim time ``ready_s``)."""

    robot_id: int
    kind: str                         # "transfer" | "install"
    request: CommandRobot.Request
    ready_s: float                    # s sim time from which the simulator can accept it
    deadline_s: float                 # s sim time after which it is too late
    label: str = ""
    sent_wall_s: float = math.inf     # monotonic s when sent (in flight)
    future: object = None             # of the latest send


class RosCell:
    """The mission's cell port over the simulator (module docstring). ``node`` is the
    coordinator: its clock, robot states, installed struts, command client, plan
    publishers and timing parameters; ``goal_handle`` the action goal (cancel)."""

    def __init__(self, node, goal_handle):
        self.node = node
        self.goal_handle = goal_handle
        self.queues: dict[int, deque] = {r: deque() for r in node.robot_ids}
        self.in_flight: dict[int, _Command | None] = {r: None for r in node.robot_ids}
        self.error = ""
        self.late: OffSchedule | None = None
        self.lock = node.lock

    # -- observing --------------------------------------------------------------------------
    def now(self) -> float:
        return self.node.now()

    def hold_positions(self) -> dict:
        states = self.node.states
        return {r: states[r].state[:3].copy() for r in self.node.robot_ids}

    def installed(self) -> list[int]:
        with self.lock:
            return list(self.node.installed)

    def off_schedule(self) -> OffSchedule | None:
        return self.late

    def robot_off_plan(self, robot_id: int, t_s: float, kind: str, why: str) -> None:
        """The simulator reported that robot ``robot_id`` cannot carry on with its
        committed work (``OffPlan.msg`` ``kind``: off its plan, off its station, an
        installation refused or interrupted): the mission plans anew from where the robots
        hold."""
        with self.lock:
            if self.late is None:
                self.late = OffSchedule(
                    "off_station" if kind == "off_station" else "off_plan",
                    f"robot {robot_id} {kind or 'off_plan'} at t = {t_s:.1f} s: {why}")

    def failure(self) -> str:
        return self.error

    def cancel_requested(self) -> bool:
        return bool(self.goal_handle.is_cancel_requested)

    def wait(self, seconds: float) -> None:
        self.node.pause(seconds)

    # -- commanding -------------------------------------------------------------------------
    def send(self, transfers: Sequence[tuple[CommittedTransfer, str]],
             record: TaskRecord | None) -> None:
        with self.lock:
            for ct, label in transfers:
                self._queue_transfer(ct, label)
            if record is not None:
                task = record.task
                self.queues[task.robot_id].append(_Command(
                    task.robot_id, "install",
                    cv.install_command(task.robot_id, task.strut_id, record.install_start_s,
                                       task.install_s, task.index),
                    ready_s=-math.inf, deadline_s=record.install_start_s,
                    label=f"install of strut {task.strut_id} (task {task.index})"))
                if record.retreat is not None:                 # back to the depot after
                    self._queue_transfer(record.retreat,
                                         f"transfer of robot {record.retreat.robot_id} to its "
                                         f"depot after task {task.index}")
        self.node.wake()

    def _queue_transfer(self, ct: CommittedTransfer, label: str) -> None:
        self.node.publish_plan(ct)
        self.queues[ct.robot_id].append(_Command(
            ct.robot_id, "transfer",
            cv.transfer_command(ct.robot_id, cv.trajectory_msg(ct.plan.trajectory), ct.task_index),
            ready_s=-math.inf, deadline_s=ct.t_start_s, label=label))

    def dispatch(self) -> None:
        """Send each robot's next queued command (one in flight per robot); an executor
        callback (timer and wake-up guard condition), never blocking."""
        if self.error or self.late:
            return                                # (late: the mission thread re-plans)
        node = self.node
        client = node.command_client
        now = node.now()
        wall = time.monotonic()
        with self.lock:
            for r, queue in self.queues.items():
                cmd = self.in_flight[r]
                if cmd is not None and (wall - cmd.sent_wall_s > node.command_timeout_s or
                                        cmd.sent_wall_s < node.clock_resumed_wall_s):
                    node.get_logger().warning(f"{cmd.label}: no answer from the simulator "
                                              f"within {node.command_timeout_s} s; sending it "
                                              "again")
                    client.remove_pending_request(cmd.future)
                    self.in_flight[r] = None
                    queue.appendleft(cmd)
                if not queue or self.in_flight[r] is not None:
                    continue
                cmd = queue[0]
                if now < cmd.ready_s + 1e-6:
                    continue
                if now > cmd.deadline_s - node.dispatch_margin_s * 0.5 and \
                        cmd.kind == "transfer":
                    self.late = OffSchedule(
                        "late_command", f"{cmd.label}: sim time {now:.1f} s passed its "
                        f"departure {cmd.deadline_s:.1f} s before the robot was free (raise "
                        "coordination.lead_time_s or lower the sim rate)")
                    return
                if not client.service_is_ready():
                    continue                      # simulator (re)starting: wait
                queue.popleft()
                self.in_flight[r] = cmd
                cmd.sent_wall_s = wall
                fut = client.call_async(cmd.request)
                cmd.future = fut
                fut.add_done_callback(lambda f, cmd=cmd: self._on_command_done(cmd, f))

    def _on_command_done(self, cmd: _Command, fut) -> None:
        resp = fut.result()
        with self.lock:
            if self.in_flight[cmd.robot_id] is not cmd or cmd.future is not fut:
                return                            # an answer to a send given up on
            self.in_flight[cmd.robot_id] = None
            if resp is not None and resp.accepted:
                self.node.wake()                  # the robot's next command
                return
            why = resp.message if resp is not None else "no answer"
            if cmd.kind == "transfer" and "transferring" in why and \
                    self.node.now() < cmd.deadline_s - self.node.dispatch_margin_s:
                self.queues[cmd.robot_id].appendleft(cmd)   # still arriving: retry shortly
                return
            if "before now" in why:
                # it reached the simulator after its departure / install start (the
                # simulator refuses actions in its past): the schedule is re-planned
                self.late = OffSchedule("late_command", f"simulator rejected {cmd.label}: {why}")
                return
            self.error = f"simulator rejected {cmd.label}: {why}"

    def hold_all(self) -> None:
        for r in self.node.robot_ids:
            self.node.command_client.call_async(cv.hold_command(r))

    def limit_clock(self, until_s: float) -> None:
        self.node.publish_clock_limit(until_s)

    def call_command(self, req, tries: int = 5) -> str:
        """Blocking simulator command from the mission thread, retried when no answer
        comes within ``command_timeout_s`` (wall). Returns "" when accepted, else why
        not: the simulator's refusal with its message, or that it never answered -- a
        mission that ends on it says which, so a user knows whether to look at the
        simulator's state or at the graph (is it running, is the service reachable)."""
        client = self.node.command_client
        for _ in range(tries):
            resp = _interruptible(call_with_timeout, client, req,
                                  self.node.command_timeout_s, self.node.closing)
            if resp is not None:
                return "" if resp.accepted else f"refused by the simulator: {resp.message}"
        return (f"not answered by {client.srv_name} ({tries} tries, "
                f"{self.node.command_timeout_s} s each)")

    # -- stopping ---------------------------------------------------------------------------
    def stop_robots(self) -> str:
        """Stop what the robots do (after a coordinator crash: for the dead coordinator;
        after a late command: for the schedule). Drops the commands not yet sent, holds
        every robot not installing at once, lets installing robots finish their strut,
        then holds them, and waits until the simulator reports the struts they finished
        installed (so a fresh schedule never commits one of them again). Returns "" or
        why it could not."""
        with self.lock:
            for r in self.queues:
                self.queues[r].clear()
                cmd = self.in_flight[r]
                if cmd is not None and cmd.future is not None:
                    self.node.command_client.remove_pending_request(cmd.future)
                self.in_flight[r] = None           # (a late answer to it is ignored)
        why = self._hold_and_settle()
        if not why:
            self.late = None
        return why

    def _hold_and_settle(self) -> str:
        node = self.node
        end = time.monotonic() + node.startup_timeout_s
        held: set[int] = set()
        finishing: set[int] = set()
        while time.monotonic() < end:
            states = node.states
            assembling = {r for r, st in states.items() if st.mode == Mode.ASSEMBLING}
            finishing |= {int(states[r].current_strut) for r in assembling
                          if states[r].current_strut > 0}
            for r in [r for r in node.robot_ids if r not in held and r not in assembling]:
                why = self.call_command(cv.hold_command(r))
                if why:
                    return f"robot {r}: hold {why}"
                held.add(r)
            if len(held) == len(node.robot_ids):
                break
            node.pause(0.02)
        else:
            return f"robots {sorted(set(node.robot_ids) - held)} still installing"
        # wait for states showing every robot held (published at the hold event) and for
        # the finished struts on /simulator/installed (another topic: it may come later).
        # The states must be from two ticks after the holds at least: a hold sent on a
        # state a few ms old may reach a robot that has just begun installing -- the
        # simulator lets that installation finish (Simulation.command_hold), and only a
        # newer state shows it (before, the hold tore it off and the strut was later
        # installed a second time, seen once in a coordinator-crash test)
        # (a paused or slow simulator, whose clock has not got there within a second:
        # states at the latest clock -- a state lag is ~0 s of sim time there anyway)
        fresh_s = node.now() + 2.0 * node.clock_step_s
        patience = time.monotonic() + 1.0
        missing: set[int] = set()
        while time.monotonic() < end:
            if time.monotonic() > patience:
                fresh_s = min(fresh_s, node.now())
            states = node.states
            finishing |= {int(st.current_strut) for st in states.values()
                          if st.mode == Mode.ASSEMBLING and st.current_strut > 0}
            missing = finishing - set(self.installed())
            if not missing and all(st.mode in (Mode.HOLDING, Mode.IDLE) and
                                   st.t_s >= fresh_s for st in states.values()):
                return ""
            node.pause(0.02)
        if missing:
            return f"struts {sorted(missing)} not reported installed after the hold"
        return "robots not reported holding after the hold"
