"""``coordinator`` node: executes a mission sequence under the serial assembly strategy.

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s; times
in s of simulation time (``/clock``, s since the target's periapsis passage).

Graph (names from :mod:`truss_assembly.nodes.conversions`):

* subscribes ``/truss/model`` and ``/assembly/sequence`` (latched), ``/clock``,
  ``/robot_<i>/state`` and the simulator's ``/simulator/installed`` (latched);
* serves the ``ExecuteAssembly`` action on ``/assembly/execute`` (feedback: struts
  done/total, current task, phase, sim time);
* calls ``/robot_<i>/plan_trajectory`` for every transfer -- the other robots' committed
  tracks as moving keep-outs, holding robots as static ones, installed/committed struts as
  capsules -- and ``/simulator/command`` (transfer, install, hold);
* publishes ``/assembly/status``, and each committed plan on ``/robot_<i>/trajectory``
  and as ``nav_msgs/Path`` on ``/robot_<i>/path``.

The decisions are those of :class:`truss_assembly.core.coordination.CellScheduler`
(the in-process :class:`CellExecutor` makes the same ones): tasks in sequence order,
installation k after installation k-1 and the robot's arrival, transfers overlapping only
when the exact separation check over the whole committed schedule passes; replan with
another seed, delay, wait for the conflicting robot, evacuate a robot that blocks a site.
No plan reaches the simulator before it is verified.

Threading. The mission runs in a worker thread per goal (the scheduler's plan function
waits there on an *asynchronous* service call completed by the executor), so no executor
callback ever blocks and one executor thread serves them all. Each robot's simulator
commands go out in commit order, one in flight per robot, as soon as they are committed
(the simulator queues a transfer behind the robot's committed transfer or installation).
A commit whose departure is already too close to "now" when planning ends (planning was
slower than ``lead_time_s``) is rolled back and planned again with more lead. A command
that still reaches the simulator too late -- the dispatch finds its departure within half
of ``dispatch_margin_s``, or the simulator refuses it as "before now" (the coordinator or
the transport stalled after the commit) -- leaves its robot where the schedule does not
have it: every robot is then stopped (held; an installing robot finishes its strut first)
and the struts not installed are planned again, in sequence order, from where the robots
hold, on a fresh schedule (``coordination.late_replans`` times per mission at most; the
result message counts them).

Crash recovery (README ``## Reliability``):

* **Persisted mission state.** With ``coordination.state_file`` set (``truss-cell run``
  sets ``OUT/coordinator_state.json``) the coordinator writes a JSON file atomically
  (tmp + rename) when a mission starts, each time a task is committed and each time the
  simulator reports an installation: sequence id, installed strut ids in order (the
  simulator's), the committed tasks (index, strut, robot, install window) and each
  robot's last position and mode.
* **Resume.** A coordinator started while that file records an unfinished mission
  reconciles before it plans: the simulator's latched ``/simulator/installed`` is the
  physical truth (a strut it reports installed is never installed again); robots still
  executing commands of the dead coordinator are stopped -- every robot not installing is
  held at once, a robot installing finishes its strut first and is held then -- and the
  mission continues with the sequence's remaining tasks from where the robots are, under
  the sequence id of the file when the goal names none.
* **Lost answers.** A plan request waits ``plan_timeout_s`` (wall) for the planner's
  service to be there and as long again for the answer; a timed-out request is a failed
  plan (the scheduler tries the next seed / delay). A simulator command not answered
  within ``command_timeout_s`` (wall), or sent before ``/clock`` came back after a gap of
  more than ``clock_gap_s`` (wall: the simulator restarted), is sent again --
  the simulator answers a repeat of an accepted command ``accepted`` without effect.
* **Lost robots.** A robot whose planner has not answered (service gone, or requests
  timing out) for ``robot_lost_after_s`` of wall time is *lost*: the task being committed
  is rolled back, the robot retired (it finishes what it has committed, then holds there
  for good, an obstacle to the others -- :class:`~truss_assembly.core.coordination.
  CellScheduler`), and the coordinator asks the sequencer (``/assembly/replan``) for a
  new sequence of the remaining struts for the robots left, with the installed and
  committed struts as the assembled part; the mission goes on with it (the new sequence
  is published on ``/assembly/sequence`` as usual, so the bag holds both). The state
  file records the lost robots; a coordinator resumed after a crash retires them again
  and replans the same way. The mission fails only when no robot is left or the
  sequencer cannot answer.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from nav_msgs.msg import Path
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from truss_assembly_interfaces.action import ExecuteAssembly
from truss_assembly_interfaces.msg import (
    AssemblyStatus,
    AssemblyTask,
    MissionSequence,
    RobotState,
    Trajectory,
    Truss,
)
from truss_assembly_interfaces.srv import CommandRobot, PlanTrajectory, ReplanSequence

from truss_assembly.core.coordination import (
    COORDINATION_PARAMETERS,
    CapsuleKeepOut,
    CellScheduler,
    CommittedTransfer,
    CoordinationOptions,
    RobotLost,
    SchedulingError,
    Task,
    TaskRecord,
    TransferPlan,
    TransferRequest,
    sphere_keep_outs,
)
from truss_assembly.core.errors import UserError
from truss_assembly.core.simulation import Mode
from truss_assembly.nodes import conversions as cv
from truss_assembly.nodes.base import (
    CellNode,
    LatestMessage,
    at_least,
    in_range,
    non_negative,
    positive,
    run_node,
)

#: the node's check of each CoordinationOptions parameter (core COORDINATION_PARAMETERS)
_OPTION_CHECKS = {
    "min_separation_m": non_negative, "robot_radius_m": non_negative,
    "safety_margin_m": non_negative, "keep_out_pad_m": non_negative,
    "replan_seeds": at_least(1), "delay_step_s": positive, "max_delays": at_least(0),
    "keep_out_horizon_s": positive, "lead_time_s": non_negative,
    "turnaround_s": non_negative, "base_seed": at_least(0),
    "plume_half_angle_rad": in_range(1e-6, math.pi / 2), "plume_length_m": non_negative,
    "time_budget_s": non_negative, "time_budget_max_s": non_negative,
    "max_flight_time_s": non_negative, "park_after_installs": at_least(0),
    "park_lead_s": non_negative, "clear_way_m": non_negative,
}


class _NodeClosing(Exception):
    """The coordinator node is being destroyed (shutdown) under a running mission: the
    mission thread stops where it is, publishing and writing nothing more -- the state
    file keeps the mission as executing, so a coordinator started again resumes it."""


class _KeepsOutlasting(RuntimeError):
    """Planning kept outlasting the lead time (:meth:`Coordinator._ahead_of_time`)."""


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


@dataclass
class _Mission:
    goal_handle: object
    sequence: cv.SequenceData
    truss: cv.TrussData
    tasks: list[Task]
    scheduler: CellScheduler | None = None
    queues: dict[int, deque] = field(default_factory=dict)
    in_flight: dict[int, _Command | None] = field(default_factory=dict)
    error: str = ""
    t_start_s: float = 0.0
    done: threading.Event = field(default_factory=threading.Event)
    sep_t_s: float = -math.inf        # status: separation computed up to this sim time
    sep_min_m: float = math.inf       # ... and its value
    pre_assembled: list[int] = field(default_factory=list)   # in place before the mission
    lost: list[int] = field(default_factory=list)            # robots retired, in order
    replans: list[dict] = field(default_factory=list)        # {robot, sequence_id, ...}
    task_data: dict[int, cv.TaskData] = field(default_factory=dict)  # index -> task
    late: str = ""                    # a command reached the simulator too late: why
    late_replans: list[dict] = field(default_factory=list)   # {sim_time_s, why, tasks}


class Coordinator(CellNode):
    """The cell's coordinator (see module docstring)."""

    def __init__(self, **kwargs):
        self._closing = False                    # destroy_node: the mission thread stops
        self._mission_thread: threading.Thread | None = None
        super().__init__("coordinator", **kwargs)
        self.num_robots = self.param("cell.num_robots", 3, "robots in the cell",
                                     check=at_least(1), read_only=True)
        P = "coordination."
        # every CoordinationOptions field from its parameter (core COORDINATION_PARAMETERS:
        # name, cell default, description); the robots' body and cone are /** (read-only)
        self.options = CoordinationOptions(**{
            f: self.param(name, default, text, check=_OPTION_CHECKS[f],
                          read_only=name.startswith("robots."))
            for f, (name, default, text) in COORDINATION_PARAMETERS.items()})
        self.plan_timeout_s = self.param(P + "plan_timeout_s", 10.0,
                                         "s wall time to wait for a planner answer",
                                         check=positive)
        self.robot_lost_after_s = self.param(
            P + "robot_lost_after_s", 30.0, "s wall time a robot's planner may stay "
            "unreachable before the robot counts as lost and its tasks are replanned for "
            "the others (0 = never)", check=non_negative)
        self.replan_timeout_s = self.param(P + "replan_timeout_s", 60.0,
                                           "s wall time to wait for the sequencer's replan",
                                           check=positive)
        self._unreachable_since: dict[int, float] = {}   # robot -> monotonic s
        self.dispatch_margin_s = self.param(P + "dispatch_margin_s", 1.0,
                                            "s sim time a command must precede its action",
                                            check=non_negative)
        self.late_replans = self.param(
            P + "late_replans", 3, "times a mission stops and plans its remaining tasks "
            "again from where the robots are when a command reaches the simulator too late "
            "(0 = the mission fails instead)", check=at_least(0))
        self.startup_timeout_s = self.param(P + "startup_timeout_s", 20.0,
                                            "s wall time to wait for truss, sequence, "
                                            "robots and services", check=positive)
        self.completion_grace_s = self.param(P + "completion_grace_s", 120.0,
                                             "s sim time after the last planned install "
                                             "end before the mission fails",
                                             check=positive)
        self.clock_gap_s = self.param(P + "clock_gap_s", 1.0,
                                      "s wall time without /clock after which the simulator "
                                      "counts as restarted (commands in flight are sent "
                                      "again)", check=positive)
        self._clock_wall_s = math.inf
        self._clock_resumed_wall_s = -math.inf
        self.command_timeout_s = self.param(P + "command_timeout_s", 1.0,
                                            "s wall time to wait for a simulator command's "
                                            "answer before sending it again", check=positive)
        state_file = self.param(P + "state_file", "", "mission state file (JSON), written "
                                "as tasks complete; resumed from at start ('' = none)",
                                read_only=True)
        self.state_path = os.path.abspath(state_file) if state_file else None
        self._installed_heard = False
        self.status_period_s = self.param(P + "status_period_s", 0.1,
                                          "s wall time between status messages",
                                          check=positive)
        centres = self.param("keep_outs.centers_m", [0.0], "m LVLH, static spheres, x y z "
                             "per sphere ([] or [0.0] = none)", read_only=True)
        radii = self.param("keep_outs.radii_m", [0.0], "m, body radius of each static "
                           "sphere", read_only=True)
        try:
            self.static_keep_outs = sphere_keep_outs(centres, radii)
        except ValueError as exc:
            raise UserError(str(self.config_path), "keep_outs.centers_m/radii_m",
                            str(exc)) from None

        self.cbg = ReentrantCallbackGroup()
        latched, reliable = cv.latched_qos(), cv.reliable_qos(10)
        self.truss: cv.TrussData | None = None
        self.sequences: dict[int, cv.SequenceData] = {}
        self.latest_sequence_id = 0
        self._latest_states: dict[int, LatestMessage] = {}
        self.installed: list[int] = []        # strut ids in installation order (truth)
        self._installed_set: set[int] = set()
        self.sim_now_s = math.nan
        self._clock_step_s = 0.0              # s, the latest /clock increment (a tick)
        self.lock = threading.RLock()
        self.mission: _Mission | None = None
        self.phase = "idle"
        self.last_result: ExecuteAssembly.Result | None = None
        self._last_status_key: tuple | None = None
        self._last_total = 0              # struts of the last mission (status after it)
        self.plan_stats = {"requests": 0, "failed": 0, "planning_s": 0.0, "round_trip_s": 0.0}

        self.create_subscription(Truss, cv.TOPIC_TRUSS, self._on_truss, latched,
                                 callback_group=self.cbg)
        self.create_subscription(MissionSequence, cv.TOPIC_SEQUENCE, self._on_sequence,
                                 latched, callback_group=self.cbg)
        self.create_subscription(AssemblyStatus, cv.TOPIC_INSTALLED, self._on_installed,
                                 latched, callback_group=self.cbg)
        self.create_subscription(ClockMsg, cv.TOPIC_CLOCK, self._on_clock, cv.clock_qos(),
                                 callback_group=self.cbg)
        self.robot_ids = list(range(1, self.num_robots + 1))
        self.plan_clients, self.traj_pubs, self.path_pubs = {}, {}, {}
        for r in self.robot_ids:
            self._latest_states[r] = LatestMessage(self, RobotState, cv.robot_topic(r, "state"),
                                                   cv.reliable_qos(50), callback_group=self.cbg)
            self.plan_clients[r] = self.create_client(
                PlanTrajectory, cv.robot_topic(r, "plan_trajectory"), callback_group=self.cbg)
            self.traj_pubs[r] = self.create_publisher(Trajectory,
                                                      cv.robot_topic(r, "trajectory"), reliable)
            self.path_pubs[r] = self.create_publisher(Path, cv.robot_topic(r, "path"),
                                                      reliable)
        self.command_client = self.create_client(CommandRobot, cv.SERVICE_COMMAND,
                                                 callback_group=self.cbg)
        self.replan_client = self.create_client(ReplanSequence, cv.SERVICE_REPLAN,
                                                callback_group=self.cbg)
        self.status_pub = self.create_publisher(AssemblyStatus, cv.TOPIC_STATUS, reliable)
        self.action = ActionServer(self, ExecuteAssembly, cv.ACTION_EXECUTE,
                                   execute_callback=self._execute,
                                   goal_callback=self._on_goal,
                                   cancel_callback=lambda _g: CancelResponse.ACCEPT,
                                   callback_group=self.cbg)
        # commands go out when queued or when the previous one is answered (the guard
        # condition), the timer only retries
        self._wake = self.create_guard_condition(self._dispatch, callback_group=self.cbg)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.1, self._dispatch, callback_group=self.cbg, clock=wall)
        self.create_timer(self.status_period_s, self._publish_status, callback_group=self.cbg,
                          clock=wall)

    # ------------------------------------------------------------------ subscriptions
    def _on_truss(self, msg: Truss) -> None:
        try:
            self.truss = cv.truss_from_msg(msg)
        except ValueError as exc:
            self.get_logger().error(f"bad truss message: {exc}")

    def _on_sequence(self, msg: MissionSequence) -> None:
        seq = cv.sequence_from_msg(msg)
        with self.lock:
            self.sequences[seq.sequence_id] = seq
            self.latest_sequence_id = max(self.latest_sequence_id, seq.sequence_id)

    def _on_clock(self, msg: ClockMsg) -> None:
        wall = time.monotonic()
        if wall - self._clock_wall_s > self.clock_gap_s:
            self._clock_resumed_wall_s = wall     # the simulator was away (restart?)
        self._clock_wall_s = wall
        t = cv.from_stamp(msg.clock)
        if t > self.sim_now_s:                    # (False while sim_now_s is NaN)
            self._clock_step_s = t - self.sim_now_s
        self.sim_now_s = t

    @property
    def states(self) -> dict[int, cv.RobotStateData]:
        """The latest ``/robot_<i>/state`` of each robot heard from (decoded on demand:
        the topics carry one state per robot and tick, the coordinator needs a few)."""
        out = {}
        for r, latest in self._latest_states.items():
            msg = latest.get()
            if msg is not None:
                out[r] = cv.robot_state_from_msg(msg)
        return out

    def _on_installed(self, msg: AssemblyStatus) -> None:
        with self.lock:
            self._installed_heard = True
            before = len(self.installed)
            self._mark_installed(list(msg.assembled_strut_ids))
            if len(self.installed) != before and self.mission is not None:
                self._save_state(self.mission)

    # ------------------------------------------------------------------ persistence
    def _save_state(self, m: _Mission | None, phase: str = "executing") -> None:
        """Write the mission state file atomically (module docstring); no-op without
        ``coordination.state_file``."""
        if self.state_path is None:
            return
        with self.lock:
            recs = m.scheduler.records if m is not None and m.scheduler else []
            data = {
                "phase": phase,
                "sequence_id": m.sequence.sequence_id if m is not None else 0,
                "pre_assembled_strut_ids": list(m.pre_assembled) if m is not None else [],
                "lost_robots": list(m.lost) if m is not None else [],
                "replans": list(m.replans) if m is not None else [],
                "late_replans": list(m.late_replans) if m is not None else [],
                "depots": ({str(r): np.asarray(p).tolist() for r, p in m.scheduler.depots.items()}
                           if m is not None and m.scheduler else {}),
                "sim_time_s": None if math.isnan(self.now()) else self.now(),
                "installed_strut_ids": list(self.installed),
                "committed": [{"task": r.task.index, "strut": r.task.strut_id,
                               "robot": r.task.robot_id,
                               "install_start_s": r.install_start_s,
                               "install_end_s": r.install_end_s} for r in recs],
                "robots": {str(r): {"position_m": st.state[:3].tolist(), "mode": st.mode}
                           for r, st in self.states.items()},
            }
            tmp = self.state_path + ".tmp"       # under the lock: one writer at a time
            with open(tmp, "w") as f:
                json.dump(data, f, indent=1)
            os.replace(tmp, self.state_path)

    def _load_state(self) -> dict | None:
        """The state file of an unfinished mission, else None."""
        if self.state_path is None or not os.path.exists(self.state_path):
            return None
        try:
            with open(self.state_path) as f:
                data = json.load(f)
        except (OSError, ValueError) as exc:
            self.get_logger().error(f"ignoring unreadable state file {self.state_path}: {exc}")
            return None
        return data if data.get("phase") == "executing" else None

    def _reconcile(self) -> str:
        """Stop what the robots do (after a coordinator crash: for the dead coordinator;
        after a late command: for the schedule). Holds every robot not installing at once,
        lets installing robots finish their strut, then holds them, and waits until the
        simulator reports the struts they finished installed (so a fresh schedule never
        commits one of them again). Returns "" or why it could not."""
        end = time.monotonic() + self.startup_timeout_s
        held: set[int] = set()
        finishing: set[int] = set()
        while time.monotonic() < end:
            states = self.states
            assembling = {r for r, st in states.items() if st.mode == Mode.ASSEMBLING}
            finishing |= {int(states[r].current_strut) for r in assembling
                          if states[r].current_strut > 0}
            todo = [r for r in self.robot_ids if r not in held and r not in assembling]
            for r in todo:
                why = self._call_command(cv.hold_command(r))
                if why:
                    return f"robot {r}: hold {why}"
                held.add(r)
            if len(held) == len(self.robot_ids):
                break
            self._pause(0.02)
        else:
            return f"robots {sorted(set(self.robot_ids) - held)} still installing"
        # wait for states showing every robot held (published at the hold event) and for
        # the finished struts on /simulator/installed (another topic: it may come later).
        # The states must be from two ticks after the holds at least: a hold sent on a
        # state a few ms old may reach a robot that has just begun installing -- the
        # simulator lets that installation finish (Simulation.command_hold), and only a
        # newer state shows it (before, the hold tore it off and the strut was later
        # installed a second time, seen once in a coordinator-crash test)
        # (a paused or slow simulator, whose clock has not got there within a second:
        # states at the latest clock -- a state lag is ~0 s of sim time there anyway)
        fresh_s = self.now() + 2.0 * self._clock_step_s
        patience = time.monotonic() + 1.0
        while time.monotonic() < end:
            if time.monotonic() > patience:
                fresh_s = min(fresh_s, self.now())
            states = self.states
            finishing |= {int(st.current_strut) for st in states.values()
                          if st.mode == Mode.ASSEMBLING and st.current_strut > 0}
            with self.lock:
                missing = finishing - self._installed_set
            if not missing and all(st.mode in (Mode.HOLDING, Mode.IDLE) and
                                   st.t_s >= fresh_s for st in states.values()):
                return ""
            self._pause(0.02)
        if missing:
            return f"struts {sorted(missing)} not reported installed after the hold"
        return "robots not reported holding after the hold"

    def _call_command(self, req, tries: int = 5) -> str:
        """Blocking simulator command from the worker thread, retried when no answer
        comes within ``command_timeout_s`` (wall). Returns "" when accepted, else why
        not: the simulator's refusal with its message, or that it never answered -- a
        mission that ends on it says which, so a user knows whether to look at the
        simulator's state or at the graph (is it running, is the service reachable)."""
        for _ in range(tries):
            done = threading.Event()
            fut = self.command_client.call_async(req)
            fut.add_done_callback(lambda _f, done=done: done.set())
            if self._wait(done, self.command_timeout_s):
                resp = fut.result()
                if resp is None:
                    return "failed: the service call returned no response"
                return "" if resp.accepted else f"refused by the simulator: {resp.message}"
            self.command_client.remove_pending_request(fut)
        return (f"not answered by {self.command_client.srv_name} ({tries} tries, "
                f"{self.command_timeout_s} s each)")

    def _mark_installed(self, ids) -> None:
        for s in ids:
            if int(s) not in self._installed_set:
                self._installed_set.add(int(s))
                self.installed.append(int(s))

    def now(self) -> float:
        """s, the latest sim time seen on /clock (NaN before the first)."""
        return self.sim_now_s

    # ------------------------------------------------------------------ action
    def _on_goal(self, goal) -> GoalResponse:
        with self.lock:
            if self.mission is not None:
                self.get_logger().warning("goal rejected: a mission is already executing")
                return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute(self, goal_handle):
        """Runs the mission in a worker thread; awaits its end without blocking."""
        future = Future()

        def worker():
            try:
                result = self._run_mission(goal_handle)
            except _NodeClosing:
                return
            except Exception as exc:  # noqa: BLE001 - report, never kill the node
                if self._closing:
                    # (a publisher or client destroyed under the thread before it saw
                    # the flag: the same shutdown, not a mission failure)
                    return
                self.get_logger().error(f"mission failed: {exc!r}")
                result = self._finish(goal_handle, False, f"internal error: {exc!r}")
            future.set_result(result)
            self._wake.trigger()

        self._mission_thread = threading.Thread(target=worker, name="mission", daemon=True)
        self._mission_thread.start()
        return await future

    def destroy_node(self) -> None:
        """Destroy the node; a running mission's thread is told to stop first and given
        a second to do so (it stops at its next pause or feedback, at once unless it is
        waiting on a planner or the simulator). A stopped mission publishes no result and
        keeps its state file as executing: a coordinator started again resumes it."""
        self._closing = True
        t = self._mission_thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)
        super().destroy_node()

    def _pause(self, seconds: float) -> None:
        """Sleep in the mission thread; raises _NodeClosing once the node is closing."""
        time.sleep(seconds)
        if self._closing:
            raise _NodeClosing()

    def _wait(self, event: threading.Event, timeout_s: float) -> bool:
        """``event.wait(timeout_s)`` in the mission thread (an answer from a planner,
        the sequencer or the simulator), in slices of 0.05 s: raises _NodeClosing once
        the node is closing, whose executor completes no more futures."""
        end = time.monotonic() + timeout_s
        while True:
            left = end - time.monotonic()
            if event.wait(min(max(left, 0.0), 0.05)):
                return True
            if self._closing:
                raise _NodeClosing()
            if left <= 0.0:
                return False

    def _wait_ready(self, seq_id: int, resuming: bool = False, lost=()
                    ) -> tuple[str, cv.SequenceData | None]:
        """Wait (worker thread) for clock, truss, sequence, robot states and services (and
        the simulator's installed list when resuming; not the planners of ``lost``
        robots)."""
        end = time.monotonic() + self.startup_timeout_s
        missing = ""
        while time.monotonic() < end:
            with self.lock:
                sid = seq_id or self.latest_sequence_id
                seq = self.sequences.get(sid)
                robots = set(self.robot_ids) | ({t.robot_id for t in seq.tasks} if seq else set())
                missing_robots = sorted(robots - set(self.states))
            planners = [c for r, c in self.plan_clients.items() if r not in lost]
            services = [c.srv_name for c in [self.command_client, *planners]
                        if not c.service_is_ready()]
            missing = ", ".join(filter(None, [
                "clock" if math.isnan(self.sim_now_s) else "",
                "/simulator/installed" if resuming and not self._installed_heard else "",
                "truss" if self.truss is None else "",
                f"sequence {seq_id or '(any)'}" if seq is None else "",
                f"robot states {missing_robots}" if missing_robots else "",
                f"services {services}" if services else ""]))
            if not missing:
                unknown = sorted({t.robot_id for t in seq.tasks} - set(self.robot_ids))
                if unknown:
                    return f"sequence assigns tasks to unknown robots {unknown}", None
                return "", seq
            self._pause(0.01)
        return f"not ready after {self.startup_timeout_s} s: waiting for {missing}", None

    def _run_mission(self, goal_handle) -> ExecuteAssembly.Result:
        saved = self._load_state()
        seq_id = int(goal_handle.request.sequence_id)
        if saved is not None and not seq_id:
            seq_id = int(saved.get("sequence_id", 0))
        lost = [int(r) for r in (saved or {}).get("lost_robots", [])]
        why, seq = self._wait_ready(seq_id, resuming=saved is not None, lost=lost)
        if seq is None:
            return self._finish(goal_handle, False, why)
        if saved is not None:
            t0 = time.monotonic()
            why = self._reconcile()
            if why:
                return self._finish(goal_handle, False, f"cannot resume: {why}")
            with self.lock:
                done = list(self.installed)
            self.get_logger().warning(
                f"resuming sequence {seq.sequence_id} from {self.state_path}: "
                f"{len(done)} struts installed (simulator), "
                f"{len(saved.get('committed', []))} tasks were committed; robots held in "
                f"{time.monotonic() - t0:.2f} s" + (f"; lost robots {lost}" if lost else ""))
        truss = self.truss
        pre_assembled = ([int(s) for s in saved.get("pre_assembled_strut_ids", [])]
                         if saved is not None and "pre_assembled_strut_ids" in saved
                         else list(seq.assembled_strut_ids))
        with self.lock:
            skip = set(seq.assembled_strut_ids) | self._installed_set
        try:
            tasks = [self._task(t, truss) for t in seq.tasks if t.strut_id not in skip]
        except (KeyError, ValueError) as exc:
            return self._finish(goal_handle, False, f"sequence does not match truss: {exc}")
        homes = None
        if saved is not None and saved.get("depots"):     # resumed: the original depots
            homes = {int(r): np.asarray(p, float) for r, p in saved["depots"].items()}
        try:
            scheduler = self._schedule_from_here(truss, seq.assembled_strut_ids, homes)
        except ValueError as exc:
            return self._finish(goal_handle, False, str(exc))
        m = _Mission(goal_handle, seq, truss, tasks, scheduler, t_start_s=scheduler.t0_s,
                     queues={r: deque() for r in self.robot_ids},
                     in_flight={r: None for r in self.robot_ids},
                     pre_assembled=pre_assembled,
                     replans=list((saved or {}).get("replans", [])),
                     task_data={t.index: t for t in seq.tasks})
        with self.lock:
            self.mission = m
            self.phase = "executing"
        self._save_state(m)
        self.get_logger().info(f"executing sequence {seq.sequence_id}: {len(tasks)} tasks, "
                               f"robots {self.robot_ids}, from t = {m.t_start_s:.1f} s")
        if lost:
            # resumed after losing robots: retire them again; struts the dead coordinator
            # had committed were stopped by the reconcile, so sequence what is not
            # installed again for the robots left
            for r in lost:
                self._retire(m, r)
            m.lost = list(lost)
            why = self._replan(m, lost[-1], 0, "resumed with lost robots")
            if why:
                return self._finish(goal_handle, False, why, m)
        i = 0
        while True:
            while i < len(m.tasks) and not m.late:
                task = m.tasks[i]
                if goal_handle.is_cancel_requested:
                    return self._abort(m, goal_handle, "canceled")
                if m.error:
                    break
                with self.lock:
                    installed = task.strut_id in self._installed_set
                if installed:                  # (in place already: never installed twice)
                    i += 1
                    continue
                try:
                    self._commit(m, task, m.tasks[i + 1:])
                except SchedulingError as exc:
                    m.error = str(exc)
                    break
                except RobotLost as exc:
                    self.get_logger().error(f"task {task.index}: {exc}; retiring robot "
                                            f"{exc.robot_id} and replanning without it")
                    self._retire(m, exc.robot_id)
                    m.lost.append(exc.robot_id)
                    why = self._replan(m, exc.robot_id, i, str(exc))
                    if why:
                        m.error = why
                        break
                    continue                   # m.tasks[i:] is the new sequence now
                self._save_state(m)
                self._feedback(m)
                i += 1
            # Wait for the simulator to report every installation (truth), or fail.
            target = {t.strut_id for t in m.tasks}
            end_s = m.scheduler.last_install_end_s + self.completion_grace_s
            while not m.error and not m.late:
                with self.lock:
                    if target <= self._installed_set:
                        break
                if goal_handle.is_cancel_requested:
                    return self._abort(m, goal_handle, "canceled")
                if self.now() > end_s:
                    m.error = (f"struts {sorted(target - self._installed_set)} not reported "
                               f"installed by t = {end_s:.1f} s")
                self._feedback(m)
                self._pause(0.02)
            if not m.late or m.error:
                break
            # a command was late (while committing or waiting): plan the rest again
            i, why = self._replan_late(m)
            if why:
                m.error = why
                break
        if m.error:
            self._hold_all(m)
            return self._finish(goal_handle, False, m.error, m)
        self._feedback(m, phase="done")           # the last one shows every strut in
        late = (f"; {len(m.late_replans)} re-plan(s) after a command reached the simulator "
                "too late" if m.late_replans else "")
        return self._finish(goal_handle, True, f"{len(m.tasks)} struts installed{late}", m)

    def _schedule_from_here(self, truss: cv.TrussData, assembled,
                            homes: dict | None = None) -> CellScheduler:
        """A fresh schedule from now: every robot held where its latest state has it, the
        struts ``assembled`` (in place before the mission) and every strut the simulator
        reports installed as capsules, ``homes`` the robots' depots (None: where they
        are). ValueError (CellScheduler's) for robots closer than the separation."""
        with self.lock:
            states = self.states
            held = {r: states[r].state[:3].copy() for r in self.robot_ids}
            start = self.now()
            already = list(assembled) + [s for s in self.installed if s not in assembled]
        return CellScheduler(self.options, held, self._plan_via_service, start,
                             self.static_keep_outs, [_capsule(truss, s) for s in already],
                             homes=homes)

    def _replan_late(self, m: _Mission) -> tuple[int, str]:
        """A command reached the simulator too late (``m.late``: its departure or install
        start had passed -- the coordinator or the transport was slower than the lead
        time): that robot is not where the committed schedule has it, so none of the
        schedule can be trusted. Every robot is stopped (as when a mission resumes after a
        coordinator crash: robots not installing are held at once, installing ones when
        their strut is done), the commands not yet sent are dropped, and the struts not
        installed are planned again, in sequence order, from where the robots hold, with
        a fresh schedule (at most ``coordination.late_replans`` times per mission).
        Returns (the task position to go on from, "") or (0, why not)."""
        why_late = m.late
        if len(m.late_replans) >= self.late_replans:
            return 0, (f"{why_late} (after {len(m.late_replans)} re-plans for late "
                       "commands; raise coordination.lead_time_s or lower the sim rate)")
        self.get_logger().warning(f"{why_late}: stopping the robots to plan the tasks left "
                                  "again from where they hold")
        t0 = time.monotonic()
        with self.lock:
            for r in m.queues:
                m.queues[r].clear()
                cmd = m.in_flight[r]
                if cmd is not None and cmd.future is not None:
                    self.command_client.remove_pending_request(cmd.future)
                m.in_flight[r] = None           # (a late answer to it is ignored)
        why = self._reconcile()
        if why:
            return 0, f"{why_late}; stopping the robots: {why}"
        with self.lock:                           # (the robots hold: nothing installs now)
            installed = set(self._installed_set)
        try:
            scheduler = self._schedule_from_here(m.truss, m.pre_assembled, m.scheduler.depots)
        except ValueError as exc:
            return 0, f"{why_late}; new schedule: {exc}"
        start = scheduler.t0_s
        m.scheduler = scheduler
        m.late = ""
        for r in m.lost:                          # retired robots stay retired
            self._retire(m, r)
        i = next((k for k, t in enumerate(m.tasks) if t.strut_id not in installed),
                 len(m.tasks))
        m.late_replans.append({"sim_time_s": start, "why": why_late,
                               "tasks_left": len(m.tasks) - i,
                               "stop_wall_s": round(time.monotonic() - t0, 3)})
        self._save_state(m)
        self.get_logger().warning(
            f"robots held at t = {start:.1f} s after {time.monotonic() - t0:.2f} s; planning "
            f"the {len(m.tasks) - i} tasks left again (late re-plan {len(m.late_replans)} of "
            f"at most {self.late_replans})")
        return i, ""

    def _retire(self, m: _Mission, robot_id: int) -> None:
        """Retire a lost robot and park it at its depot (a transfer planned by another
        robot's planner, :meth:`CellScheduler.retire`), planned ahead of time like a
        task (:meth:`_ahead_of_time`); without a plan it holds where it is."""
        s = m.scheduler

        def attempt(now_s):
            ct = s.retire(robot_id, now_s=now_s)
            return ct, [ct] if ct is not None else []
        try:
            ct = self._ahead_of_time(s, attempt, f"parking of lost robot {robot_id}")
        except _KeepsOutlasting:
            ct = None
        if ct is None:
            self.get_logger().warning(f"lost robot {robot_id} holds where it is")
            return
        self._enqueue_transfer(m, ct, f"parking of lost robot {robot_id}")
        self.get_logger().warning(
            f"lost robot {robot_id} parked at its depot: departure {ct.t_start_s:.1f} s, "
            f"arrival {ct.t_end_s:.1f} s (planned by robot {s.active_robots[0]}'s planner)")

    def _replan(self, m: _Mission, robot_id: int, i: int, why: str) -> str:
        """After robot ``robot_id`` was retired at task position ``i``: a new sequence of
        the struts neither installed nor committed for the robots left, from the
        sequencer's ``/assembly/replan`` (asynchronous call awaited in the worker
        thread); ``m.tasks[i:]`` becomes its tasks. Returns "" or why not."""
        s = m.scheduler
        active = s.active_robots
        if not active:
            return f"{why}: no robot left"
        with self.lock:
            done: list[int] = []
            for sid in [*m.pre_assembled, *self.installed,
                        *(r.task.strut_id for r in s.records)]:
                if sid not in done:
                    done.append(int(sid))
        if not self.replan_client.wait_for_service(timeout_sec=self.replan_timeout_s):
            return f"{why}: sequencer's {cv.SERVICE_REPLAN} not available"
        req = ReplanSequence.Request(robot_ids=active, assembled_strut_ids=done)
        t0 = time.monotonic()
        ready = threading.Event()
        future = self.replan_client.call_async(req)
        future.add_done_callback(lambda _f: ready.set())
        if not self._wait(ready, self.replan_timeout_s):
            self.replan_client.remove_pending_request(future)
            return f"{why}: no replan within {self.replan_timeout_s} s"
        res = future.result()
        if res is None or not res.success:
            return f"{why}: replan refused: {res.message if res is not None else 'no answer'}"
        seq = cv.sequence_from_msg(res.sequence)
        with self.lock:
            self.sequences[seq.sequence_id] = seq
            self.latest_sequence_id = max(self.latest_sequence_id, seq.sequence_id)
            skip = set(done) | self._installed_set
        try:
            new = [self._task(t, m.truss) for t in seq.tasks if t.strut_id not in skip]
        except (KeyError, ValueError) as exc:
            return f"{why}: replanned sequence does not match truss: {exc}"
        m.tasks = [*m.tasks[:i], *new]
        m.sequence = seq
        m.task_data.update({t.index: t for t in seq.tasks})
        m.replans.append({"robot": int(robot_id), "sequence_id": int(seq.sequence_id),
                          "robots": list(active), "assembled": len(done),
                          "tasks": len(new), "sim_time_s": self.now(),
                          "replan_wall_s": round(time.monotonic() - t0, 3)})
        self._save_state(m)
        self.get_logger().warning(
            f"replanned without robot {robot_id}: sequence {seq.sequence_id}, {len(new)} "
            f"tasks for robots {active} ({len(done)} struts installed or committed; "
            f"{res.message}; {time.monotonic() - t0:.2f} s)")
        return ""

    def _task(self, t: cv.TaskData, truss: cv.TrussData) -> Task:
        site = np.asarray(t.site, float)
        if not np.all(np.isfinite(site)):
            raise ValueError(f"task {t.index}: site not finite")
        if not (math.isfinite(t.planned_duration_s) and t.planned_duration_s > 0):
            raise ValueError(f"task {t.index}: no install time (planned_duration_s)")
        duration = float(t.planned_duration_s)
        return Task(int(t.index), int(t.strut_id), int(t.robot_id), site, duration,
                    sve_id=str(t.sve_id), strut=_capsule(truss, t.strut_id))

    def _ahead_of_time(self, s: CellScheduler, attempt, what: str):
        """Run ``attempt(now_s) -> (result, first transfers)`` on the schedule and keep it
        only when none of those transfers departs before now + ``dispatch_margin_s``
        once planning is over; otherwise roll it back and plan again with more lead:
        twice the extra lead of the one before (1, 3, 7, 15 x ``lead_time_s``) and at
        least 1.5 x the sim time the failed attempt took plus ``dispatch_margin_s``, so
        that a hard task (a long fallback chain: seeds, delays, detours) gets the lead
        its planning needs at once. A :class:`RobotLost` rolls the attempt back and goes
        on up. Returns the result, or raises :class:`_KeepsOutlasting` after 5 tries."""
        extra = 0.0
        for _attempt in range(5):
            snap = s.snapshot()
            t_before = self.now()
            try:
                result, first = attempt(self.now() + extra)
            except RobotLost:
                s.restore(snap)           # nothing of this attempt stays committed
                raise
            now = self.now()
            if not any(ct.t_start_s < now + self.dispatch_margin_s for ct in first):
                return result
            s.restore(snap)
            took = now - t_before if math.isfinite(now - t_before) else 0.0
            extra = max(2.0 * extra + self.options.lead_time_s,
                        1.5 * took + self.dispatch_margin_s)
            self.get_logger().warning(f"{what}: planning outlasted the lead time; "
                                      f"planning again with {extra:.0f} s more lead")
        raise _KeepsOutlasting(what)

    def _commit(self, m: _Mission, task: Task, upcoming: list[Task]) -> TaskRecord:
        """Commit one task (:meth:`_ahead_of_time`) and queue its commands."""
        def attempt(now_s):
            rec = m.scheduler.commit_task(task, now_s=now_s, upcoming=upcoming)
            return rec, [*rec.evacuations, *([rec.transfer] if rec.transfer else [])]
        try:
            rec = self._ahead_of_time(m.scheduler, attempt, f"task {task.index}")
        except _KeepsOutlasting:
            raise SchedulingError(task, ["planning keeps outlasting the lead time"]) from None
        self._enqueue(m, rec)
        return rec

    # ------------------------------------------------------------------ planning
    def _raise_if_lost(self, robot_id: int, last: str = "") -> None:
        """:class:`RobotLost` once robot ``robot_id``'s planner has been unreachable for
        ``robot_lost_after_s`` (wall)."""
        since = self._unreachable_since.get(robot_id)
        down = time.monotonic() - since if since is not None else 0.0
        if since is not None and self.robot_lost_after_s > 0 and \
                down >= self.robot_lost_after_s:
            raise RobotLost(robot_id, f"planner unreachable for {down:.1f} s"
                                      + (f" (last: {last})" if last else ""))

    def _unreachable(self, robot_id: int, reason: str) -> TransferPlan:
        """A failed request that got no answer at all (see :meth:`_raise_if_lost`)."""
        self._unreachable_since.setdefault(robot_id, time.monotonic())
        self._raise_if_lost(robot_id, reason)
        return TransferPlan(False, reason)

    def _plan_via_service(self, req: TransferRequest) -> TransferPlan:
        """The scheduler's plan function: an async PlanTrajectory call, awaited here in
        the worker thread (the executor completes it). Raises :class:`RobotLost` for a
        robot whose planner stays unreachable (module docstring)."""
        pid = int(req.planner_id or req.robot_id)    # another's planner: a lost robot
        client = self.plan_clients.get(pid)
        if client is None:
            return TransferPlan(False, f"no planner for robot {pid}")
        self._raise_if_lost(pid)
        data = cv.PlanRequestData(
            robot_id=pid, start_state=req.start_state, goal_state=req.goal_state,
            start_time_s=req.start_time_s, max_flight_time_s=req.max_flight_time_s,
            delta_v_max_mps=req.delta_v_max_mps,
            keep_outs=[cv.KeepOutData(k.label, k.radius_m, k.centers, k.times)
                       for k in req.keep_outs],
            struts=[cv.CapsuleData(c.a, c.b, c.radius_m) for c in req.struts],
            time_budget_s=req.time_budget_s, seed=int(req.seed) % (2 ** 32))
        if not client.wait_for_service(timeout_sec=self.plan_timeout_s):
            return self._unreachable(pid, f"planner of robot {pid}: "
                                     f"service not available within {self.plan_timeout_s} s")
        done = threading.Event()
        t0 = time.perf_counter()
        future = client.call_async(cv.plan_request(data))
        future.add_done_callback(lambda _f: done.set())
        if not self._wait(done, self.plan_timeout_s):
            client.remove_pending_request(future)
            self.get_logger().warning(f"plan request to robot {pid}'s planner (task "
                                      f"{req.task_index}): no answer within "
                                      f"{self.plan_timeout_s} s")
            return self._unreachable(pid, f"planner of robot {pid}: no "
                                     f"answer within {self.plan_timeout_s} s")
        resp = future.result()
        rtt = time.perf_counter() - t0
        if resp is not None:
            self._unreachable_since.pop(pid, None)     # it answers again
        with self.lock:
            st = self.plan_stats
            st["requests"] += 1
            st["round_trip_s"] += rtt
            if resp is not None:
                st["planning_s"] += float(resp.planning_time_s)
                st["failed"] += 0 if resp.success else 1
        if resp is None:
            return TransferPlan(False, "planner call failed")
        if not resp.success:
            self.get_logger().info(
                f"plan for robot {req.robot_id} (task {req.task_index}) from t = "
                f"{req.start_time_s:.1f} s, seed {req.seed}: {resp.reason}")
            return TransferPlan(False, resp.reason or "planner failed",
                                planning_time_s=time.perf_counter() - t0)
        traj = resp.trajectory
        traj.robot_id = int(req.robot_id)
        traj.task_index = int(req.task_index)
        try:
            data = cv.trajectory_from_msg(traj)
        except ValueError as exc:
            return TransferPlan(False, f"malformed trajectory: {exc}")
        return TransferPlan(True, "", data.sample_times_s, data.sample_states,
                            data.impulse_times_s, data.impulse_dv, float(data.delta_v_mps),
                            float(resp.planning_time_s), raw=traj)

    # ------------------------------------------------------------------ dispatch
    def _enqueue(self, m: _Mission, rec: TaskRecord) -> None:
        with self.lock:
            for ct in [*rec.evacuations, *([rec.transfer] if rec.transfer else [])]:
                self._publish_plan(ct)
                m.queues[ct.robot_id].append(_Command(
                    ct.robot_id, "transfer",
                    cv.transfer_command(ct.robot_id, ct.plan.raw, ct.task_index),
                    ready_s=-math.inf, deadline_s=ct.t_start_s,
                    label=f"transfer of robot {ct.robot_id} for task {ct.task_index}"))
            t = rec.task
            m.queues[t.robot_id].append(_Command(
                t.robot_id, "install",
                cv.install_command(t.robot_id, t.strut_id, rec.install_start_s, t.install_s,
                                   t.index),
                ready_s=-math.inf, deadline_s=rec.install_start_s,
                label=f"install of strut {t.strut_id} (task {t.index})"))
            if rec.retreat is not None:                # back to the depot afterwards
                ct = rec.retreat
                self._publish_plan(ct)
                m.queues[ct.robot_id].append(_Command(
                    ct.robot_id, "transfer",
                    cv.transfer_command(ct.robot_id, ct.plan.raw, ct.task_index),
                    ready_s=-math.inf, deadline_s=ct.t_start_s,
                    label=f"transfer of robot {ct.robot_id} to its depot after task "
                          f"{t.index}"))
        self._wake.trigger()

    def _enqueue_transfer(self, m: _Mission, ct: CommittedTransfer, label: str) -> None:
        with self.lock:
            self._publish_plan(ct)
            m.queues[ct.robot_id].append(_Command(
                ct.robot_id, "transfer",
                cv.transfer_command(ct.robot_id, ct.plan.raw, ct.task_index),
                ready_s=-math.inf, deadline_s=ct.t_start_s, label=label))
        self._wake.trigger()

    def _dispatch(self) -> None:
        """Send each robot's next queued command (one in flight per robot)."""
        m = self.mission
        if m is None or m.error or m.late:
            return                                # (late: the mission thread re-plans)
        now = self.now()
        wall = time.monotonic()
        with self.lock:
            for r, q in m.queues.items():
                cmd = m.in_flight[r]
                if cmd is not None and (wall - cmd.sent_wall_s > self.command_timeout_s or
                                        cmd.sent_wall_s < self._clock_resumed_wall_s):
                    self.get_logger().warning(f"{cmd.label}: no answer from the simulator "
                                              f"within {self.command_timeout_s} s; sending "
                                              "it again")
                    self.command_client.remove_pending_request(cmd.future)
                    m.in_flight[r] = None
                    q.appendleft(cmd)
                if not q or m.in_flight[r] is not None:
                    continue
                cmd = q[0]
                if now < cmd.ready_s + 1e-6:
                    continue
                if now > cmd.deadline_s - self.dispatch_margin_s * 0.5 and \
                        cmd.kind == "transfer":
                    m.late = (f"{cmd.label}: sim time {now:.1f} s passed its departure "
                              f"{cmd.deadline_s:.1f} s before the robot was free "
                              "(raise coordination.lead_time_s or lower the sim rate)")
                    return
                if not self.command_client.service_is_ready():
                    continue                      # simulator (re)starting: wait
                q.popleft()
                m.in_flight[r] = cmd
                cmd.sent_wall_s = wall
                fut = self.command_client.call_async(cmd.request)
                cmd.future = fut
                fut.add_done_callback(lambda f, cmd=cmd: self._on_command_done(m, cmd, f))

    def _on_command_done(self, m: _Mission, cmd: _Command, fut) -> None:
        resp = fut.result()
        with self.lock:
            if m.in_flight[cmd.robot_id] is not cmd or cmd.future is not fut:
                return                            # an answer to a send given up on
            m.in_flight[cmd.robot_id] = None
            if resp is not None and resp.accepted:
                self._wake.trigger()                     # the robot's next command
                return
            why = resp.message if resp is not None else "no answer"
            if cmd.kind == "transfer" and "transferring" in why and \
                    self.now() < cmd.deadline_s - self.dispatch_margin_s:
                m.queues[cmd.robot_id].appendleft(cmd)   # still arriving: retry shortly
                return
            if "before now" in why:
                # it reached the simulator after its departure / install start (the
                # simulator refuses actions in its past): the schedule is re-planned
                m.late = f"simulator rejected {cmd.label}: {why}"
                return
            m.error = f"simulator rejected {cmd.label}: {why}"

    def _hold_all(self, m: _Mission) -> None:
        for r in self.robot_ids:
            self.command_client.call_async(cv.hold_command(r))

    def _publish_plan(self, ct: CommittedTransfer) -> None:
        traj = ct.plan.raw
        if traj is None:
            return
        traj.header = cv.make_header(max(self.now(), 0.0))
        self.traj_pubs[ct.robot_id].publish(traj)
        self.path_pubs[ct.robot_id].publish(cv.path_msg(cv.trajectory_from_msg(traj)))

    # ------------------------------------------------------------------ progress
    def _active(self, m: _Mission, now: float) -> tuple[TaskRecord | None, str]:
        """The task being installed at ``now`` (or the next one) and the phase."""
        recs = m.scheduler.records if m.scheduler else []
        for rec in recs:
            if rec.install_end_s > now:
                if rec.install_start_s <= now:
                    return rec, "install"
                if rec.transfer_start_s <= now < rec.arrive_s:
                    return rec, "transfer"
                return rec, "waiting"
        return (recs[-1] if recs else None), "waiting"

    def _feedback(self, m: _Mission, phase: str | None = None) -> None:
        if self._closing:
            raise _NodeClosing()
        now = self.now()
        rec, active = self._active(m, now)
        phase = phase or active
        fb = ExecuteAssembly.Feedback()
        with self.lock:
            fb.struts_done = len([s for s in self.installed
                                  if s in {t.strut_id for t in m.tasks}])
        fb.struts_total = len(m.tasks)
        if rec is not None:
            fb.current_task = _task_msg(m, rec)
        fb.phase = phase
        fb.sim_time_s = float(now)
        m.goal_handle.publish_feedback(fb)

    def _publish_status(self) -> None:
        """Status every ``status_period_s`` of wall time -- when something changed (sim
        time, phase, installed struts): a paused cell publishes nothing."""
        m = self.mission
        now = self.now()
        if math.isnan(now):
            return
        with self.lock:
            now = self.now()                      # read under the lock: in time order
            key = (now, self.phase, len(self.installed), id(m))
            if key == self._last_status_key:
                return
            self._last_status_key = key
            st = cv.StatusData(t_s=max(now, 0.0), phase=self.phase,
                               # (the mission read under the lock, with the phase: one
                               # starting just now is not reported with the last total)
                               struts_total=(len(self.mission.tasks) if self.mission
                                             else self._last_total),
                               assembled_strut_ids=list(self.installed))
            st.total_delta_v_mps = float(sum(s.delta_v_spent_mps for s in self.states.values()))
            if m is not None and m.scheduler is not None:
                st.sequence_id = m.sequence.sequence_id
                rec, phase = self._active(m, now)
                if rec is not None and phase == "install":
                    st.active_task, st.active_strut = rec.task.index, rec.task.strut_id
                    st.active_robot = rec.task.robot_id
                st.min_separation_m = self._separation_so_far(m, now)
                st.min_obstacle_clearance_m = m.scheduler.min_clearance_all(t_to=now)
            elif self.last_result is not None:
                st.min_separation_m = self.last_result.min_separation_m
                st.min_obstacle_clearance_m = self.last_result.min_obstacle_clearance_m
            # published under the lock: two overlapping timer callbacks (reentrant group,
            # a loaded machine) must not publish out of time order
            self.status_pub.publish(cv.status_msg(st))

    def _separation_so_far(self, m: _Mission, now: float) -> float:
        """m, smallest robot distance of the committed schedule up to ``now``: computed
        over the time since the last call only (the past of a schedule never changes).
        Until the schedule's start time the robots hold where it starts them, so a status
        published at or before it reports their distance there (was inf: nothing computed
        while now <= start; with one robot it stays inf, there is no pair)."""
        s = m.scheduler
        t_from = max(m.sep_t_s, s.t0_s)
        best = m.sep_min_m
        t_to = max(now, s.t0_s)
        if t_to > t_from or not math.isfinite(best):
            best = min(best, s.min_separation_all(t_to, t_from)[0])
            m.sep_t_s, m.sep_min_m = t_to, best
        return best

    def _abort(self, m: _Mission, goal_handle, why: str):
        self._hold_all(m)
        with self.lock:
            self.mission = None
            self.phase = "failed"
        goal_handle.canceled()
        return self._result(False, why, m)

    def _result(self, ok: bool, message: str, m: _Mission | None) -> ExecuteAssembly.Result:
        res = ExecuteAssembly.Result(success=bool(ok), message=message)
        if m is not None and m.scheduler is not None:
            s = m.scheduler
            with self.lock:
                target = {t.strut_id for t in m.tasks}
                res.struts_assembled = len(target & self._installed_set)
                res.total_delta_v_mps = float(sum(st.delta_v_spent_mps
                                                  for st in self.states.values()))
            res.struts_total = len(m.tasks)
            res.makespan_s = float(s.last_install_end_s - m.t_start_s) if s.records else 0.0
            sep = s.min_separation_all()[0]
            res.min_separation_m = float(sep) if math.isfinite(sep) else 0.0
            clear = s.min_clearance_all()
            res.min_obstacle_clearance_m = float(clear) if math.isfinite(clear) else 0.0
        return res

    def _finish(self, goal_handle, ok: bool, message: str,
                m: _Mission | None = None) -> ExecuteAssembly.Result:
        res = self._result(ok, message, m)
        if m is not None:
            self._save_state(m, phase="done" if ok else "failed")
        with self.lock:
            if m is not None:
                self._last_total = len(m.tasks)
            self.mission = None
            self.phase = "done" if ok else "failed"
            self.last_result = res
        (self.get_logger().info if ok else self.get_logger().error)(
            f"mission {'done' if ok else 'failed'}: {message}")
        st = self.plan_stats
        rejected = m.scheduler.rejected if m is not None and m.scheduler is not None else []
        self.get_logger().info(
            f"plan requests: {st['requests']} ({st['failed']} failed, {len(rejected)} "
            f"rejected by the schedule's checks), planning {st['planning_s']:.2f} s, round "
            f"trips {st['round_trip_s']:.2f} s of wall time")
        for why in rejected[:20]:
            self.get_logger().info(f"rejected plan: {why}")
        self._publish_status()               # the final phase out before the result
        if ok:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return res


def _task_msg(m: _Mission, rec: TaskRecord) -> AssemblyTask:
    src = m.task_data.get(rec.task.index)
    if src is not None:
        return cv.task_msg(src)
    return AssemblyTask(index=rec.task.index, strut_id=rec.task.strut_id,
                        robot_id=rec.task.robot_id, direction=1,
                        site=cv.to_point(rec.task.site))


def _capsule(truss: cv.TrussData, strut_id: int) -> CapsuleKeepOut:
    a, b = truss.strut_endpoints([int(strut_id)])
    return CapsuleKeepOut(a[0], b[0], float(truss.strut_radius_m), f"strut_{int(strut_id)}")


def main(args=None) -> int:
    return run_node(Coordinator, args)         # no callback blocks: one thread


if __name__ == "__main__":
    raise SystemExit(main())
