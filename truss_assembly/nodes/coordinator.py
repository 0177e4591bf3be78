"""``coordinator`` node: executes a mission sequence under the serial assembly strategy.

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s; times
in s of simulation time (``/clock``, s since the target's periapsis passage).

Graph (names from :mod:`truss_assembly.nodes.conversions`):

* subscribes ``/truss/model`` and ``/assembly/sequence`` (latched), ``/clock``,
  ``/robot_<i>/state`` and the simulator's ``/simulator/installed`` (latched);
* serves the ``ExecuteAssembly`` action on ``/assembly/execute`` (feedback: struts
  done/total, current task, phase, sim time);
* calls ``/robot_<i>/plan_trajectory`` for every transfer, ``/simulator/command``
  (transfer, install, hold) and, after a robot loss, ``/assembly/replan``;
* publishes ``/assembly/status``, and each committed plan on ``/robot_<i>/trajectory``
  and as ``nav_msgs/Path`` on ``/robot_<i>/path``.

The node is glue: its decisions are those of the one mission loop,
:class:`truss_assembly.core.mission.MissionRunner` (the in-process executor runs the same),
over the ROS ports of :mod:`truss_assembly.nodes.coordinator_ports`. The mission runs in
a worker thread per goal, so no executor callback ever blocks and one executor thread
serves them all. What this module adds: parameters, the action, the persisted mission
state (``coordination.state_file``, written atomically at every change, resumed from at
start) and the status. Reliability and crash recovery: docs/reliability.md.
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass

import numpy as np
from nav_msgs.msg import Path
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64
from truss_assembly_interfaces.action import ExecuteAssembly
from truss_assembly_interfaces.msg import (
    AssemblyStatus,
    MissionSequence,
    OffPlan,
    RobotState,
    Trajectory,
    Truss,
)
from truss_assembly_interfaces.srv import CommandRobot, PlanTrajectory, ReplanSequence

from truss_assembly.core.cell_config import uncertainty_pad
from truss_assembly.core.coordination import (
    COORDINATION_PARAMETERS,
    STRATEGIES,
    CommittedTransfer,
    CoordinationOptions,
)
from truss_assembly.core.errors import UserError
from truss_assembly.core.geometry import CapsuleKeepOut, sphere_keep_outs
from truss_assembly.core.mission import (
    MissionObserver,
    MissionRunner,
    MissionState,
    MissionStopped,
    MissionTiming,
)
from truss_assembly.core.tasks import Task
from truss_assembly.nodes import conversions as cv
from truss_assembly.nodes.base import (
    CellNode,
    LatestMessage,
    at_least,
    in_range,
    non_negative,
    one_of,
    positive,
    run_node,
)
from truss_assembly.nodes.coordinator_ports import RosCell, ServicePlanner, ServiceSequencer
from truss_assembly.nodes.coordinator_reports import MissionReports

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
    "strategy": one_of(*STRATEGIES), "concurrent_separation_m": non_negative,
}


@dataclass
class _Mission:
    """The goal being executed: the loop's state, its ROS cell, and what the status needs."""

    goal_handle: object
    state: MissionState
    cell: RosCell
    truss: cv.TrussData
    task_data: dict[int, Task]
    sep_t_s: float = -math.inf        # status: separation computed up to this sim time
    sep_min_m: float = math.inf       # ... and its value

    @property
    def scheduler(self):
        return self.state.scheduler


class Coordinator(MissionReports, CellNode):
    """The cell's coordinator (see module docstring)."""

    def __init__(self, **kwargs):
        self._closing = False                    # destroy_node: the mission thread stops
        self._mission_thread: threading.Thread | None = None
        super().__init__("coordinator", **kwargs)
        self.num_robots = self.param("cell.num_robots", 3, "robots in the cell",
                                     check=at_least(1), read_only=True)
        P = "coordination."
        # every CoordinationOptions field from its parameter (core COORDINATION_PARAMETERS:
        # name and description), defaults the dataclass's; the robots' body and cone are
        # /** (read-only)
        defaults = CoordinationOptions()
        self.options = CoordinationOptions(**{
            f: self.param(name, getattr(defaults, f), text, check=_OPTION_CHECKS[f],
                          read_only=name.startswith("robots."))
            for f, (name, text) in COORDINATION_PARAMETERS.items()},
            # derived from the cell's dispersions and guidance, as the planners derive it
            uncertainty_pad_m=uncertainty_pad(self.cell_config))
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
        self.command_timeout_s = self.param(P + "command_timeout_s", 1.0,
                                            "s wall time to wait for a simulator command's "
                                            "answer before sending it again", check=positive)
        state_file = self.param(P + "state_file", "", "mission state file (JSON), written "
                                "as tasks complete; resumed from at start ('' = none)",
                                read_only=True)
        self.state_path = os.path.abspath(state_file) if state_file else None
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

        self._clock_wall_s = math.inf
        self.clock_resumed_wall_s = -math.inf
        self.clock_step_s = 0.0               # s, the latest /clock increment (a tick)
        self.sim_now_s = math.nan
        self._installed_heard = False
        self.truss: cv.TrussData | None = None
        self.sequences: dict[int, cv.SequenceData] = {}
        self.latest_sequence_id = 0
        self.installed: list[int] = []        # strut ids in installation order (truth)
        self._installed_set: set[int] = set()
        self.lock = threading.RLock()
        self.mission: _Mission | None = None
        self.phase = "idle"
        self.last_result: ExecuteAssembly.Result | None = None
        self._last_status_key: tuple | None = None
        self._last_total = 0              # struts of the last mission (status after it)
        self.planner = ServicePlanner(self, self.plan_timeout_s, self.robot_lost_after_s)

        self.cbg = ReentrantCallbackGroup()
        latched, reliable = cv.latched_qos(), cv.reliable_qos(10)
        self.create_subscription(Truss, cv.TOPIC_TRUSS, self._on_truss, latched,
                                 callback_group=self.cbg)
        self.create_subscription(MissionSequence, cv.TOPIC_SEQUENCE,
                                 lambda msg: self.add_sequence(cv.sequence_from_msg(msg)),
                                 latched, callback_group=self.cbg)
        self.create_subscription(AssemblyStatus, cv.TOPIC_INSTALLED, self._on_installed,
                                 latched, callback_group=self.cbg)
        self.create_subscription(ClockMsg, cv.TOPIC_CLOCK, self._on_clock, cv.clock_qos(),
                                 callback_group=self.cbg)
        self.robot_ids = list(range(1, self.num_robots + 1))
        self._latest_states: dict[int, LatestMessage] = {}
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
            self.create_subscription(OffPlan, cv.robot_topic(r, "off_plan"), self._on_off_plan,
                                     cv.reliable_qos(10), callback_group=self.cbg)
        self.command_client = self.create_client(CommandRobot, cv.SERVICE_COMMAND,
                                                 callback_group=self.cbg)
        self.replan_client = self.create_client(ReplanSequence, cv.SERVICE_REPLAN,
                                                callback_group=self.cbg)
        self.status_pub = self.create_publisher(AssemblyStatus, cv.TOPIC_STATUS, reliable)
        # the sim time the simulator (in lockstep) may not pass while a commit is planned
        self.clock_limit_pub = self.create_publisher(Float64, cv.TOPIC_CLOCK_LIMIT, latched)
        self._clock_limit_s = math.inf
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
        self.create_timer(1.0, self._renew_clock_limit, callback_group=self.cbg, clock=wall)

    # ------------------------------------------------------------------ subscriptions
    def _on_truss(self, msg: Truss) -> None:
        try:
            self.truss = cv.truss_from_msg(msg)
        except ValueError as exc:
            self.get_logger().error(f"bad truss message: {exc}")

    def add_sequence(self, seq: cv.SequenceData) -> None:
        """Keep a sequence (latched topic, or a replan's answer) by its id."""
        with self.lock:
            self.sequences[seq.sequence_id] = seq
            self.latest_sequence_id = max(self.latest_sequence_id, seq.sequence_id)

    def _on_clock(self, msg: ClockMsg) -> None:
        wall = time.monotonic()
        if wall - self._clock_wall_s > self.clock_gap_s:
            self.clock_resumed_wall_s = wall      # the simulator was away (restart?)
        self._clock_wall_s = wall
        t = cv.from_stamp(msg.clock)
        if t > self.sim_now_s:                    # (False while sim_now_s is NaN)
            self.clock_step_s = t - self.sim_now_s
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
            for strut in msg.assembled_strut_ids:
                if int(strut) not in self._installed_set:
                    self._installed_set.add(int(strut))
                    self.installed.append(int(strut))
            if len(self.installed) != before and self.mission is not None:
                self._save_state(self.mission)

    def _on_off_plan(self, msg: OffPlan) -> None:
        """A robot cannot carry on with its committed work: the mission plans again from
        where the robots hold."""
        m = self.mission
        if m is not None:
            self.get_logger().warning(f"robot {msg.robot_id} {msg.kind} (task "
                                      f"{msg.task_index}, {msg.deviation_m:.2f} m): "
                                      f"{msg.reason}")
            m.cell.robot_off_plan(int(msg.robot_id), cv.from_stamp(msg.header.stamp),
                                  msg.kind, msg.reason)

    def now(self) -> float:
        """s, the latest sim time seen on /clock (NaN before the first)."""
        return self.sim_now_s

    # ------------------------------------------------------------------ ports' needs
    def closing(self) -> bool:
        return self._closing

    def pause(self, seconds: float) -> None:
        """Sleep in the mission thread; raises MissionStopped once the node is closing."""
        time.sleep(seconds)
        if self._closing:
            raise MissionStopped()

    def wake(self) -> None:
        self._wake.trigger()

    def publish_plan(self, ct: CommittedTransfer) -> None:
        traj = ct.plan.trajectory
        self.traj_pubs[ct.robot_id].publish(cv.trajectory_msg(traj, max(self.now(), 0.0)))
        self.path_pubs[ct.robot_id].publish(cv.path_msg(traj))

    def _dispatch(self) -> None:
        m = self.mission
        if m is not None:
            m.cell.dispatch()

    def publish_clock_limit(self, until_s: float) -> None:
        """Tell a lockstep simulator not to pass sim time ``until_s`` (s; inf: no limit)."""
        self._clock_limit_s = float(until_s)
        self.clock_limit_pub.publish(Float64(data=self._clock_limit_s))

    def _renew_clock_limit(self) -> None:
        # the simulator lets a limit lapse that is not renewed (sim.lockstep_lease_s)
        if math.isfinite(self._clock_limit_s):
            self.clock_limit_pub.publish(Float64(data=self._clock_limit_s))

    # ------------------------------------------------------------------ persistence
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
            except MissionStopped:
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
            self.pause(0.01)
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
        truss = self.truss
        cell = RosCell(self, goal_handle)
        if saved is not None:
            wall0 = time.monotonic()
            why = cell.stop_robots()
            if why:
                return self._finish(goal_handle, False, f"cannot resume: {why}")
            self.get_logger().warning(
                f"resuming sequence {seq.sequence_id} from {self.state_path}: "
                f"{len(cell.installed())} struts installed (simulator), "
                f"{len(saved.get('committed', []))} tasks were committed; robots held in "
                f"{time.monotonic() - wall0:.2f} s" + (f"; lost robots {lost}" if lost else ""))
        try:
            tasks = [_core_task(t, truss) for t in seq.tasks]
        except (KeyError, ValueError) as exc:
            return self._finish(goal_handle, False, f"sequence does not match truss: {exc}")
        homes = None
        if saved is not None and saved.get("depots"):     # resumed: the original depots
            homes = {int(r): np.asarray(p, float) for r, p in saved["depots"].items()}
        runner = MissionRunner(
            self.options, self.planner, cell,
            ServiceSequencer(self, self.replan_timeout_s,
                             lambda s: [_core_task(t, truss) for t in s.tasks]),
            MissionTiming(self.dispatch_margin_s, self.completion_grace_s, self.late_replans),
            _Observer(self), self.static_keep_outs, lambda sid: _capsule(truss, sid))
        try:
            state = runner.start(seq.sequence_id, tasks, seq.assembled_strut_ids, homes,
                                 sequence=seq, resumed=saved)
        except ValueError as exc:
            return self._finish(goal_handle, False, str(exc))
        m = _Mission(goal_handle, state, cell, truss, {t.index: t for t in seq.tasks})
        with self.lock:
            self.mission = m
            self.phase = "executing"
        self._save_state(m)
        self.get_logger().info(f"executing sequence {seq.sequence_id}: {len(state.tasks)} "
                               f"tasks, robots {self.robot_ids}, from t = "
                               f"{state.t_start_s:.1f} s")
        outcome = runner.run(state, lost=lost)
        if outcome.cancelled:
            with self.lock:
                self.mission = None
                self.phase = "failed"
            goal_handle.canceled()
            return self._result(False, outcome.message, m)
        return self._finish(goal_handle, outcome.success, outcome.message, m)

    # ------------------------------------------------------------------ progress
    def _finish(self, goal_handle, ok: bool, message: str,
                m: _Mission | None = None) -> ExecuteAssembly.Result:
        res = self._result(ok, message, m)
        if m is not None:
            self._save_state(m, phase="done" if ok else "failed")
        with self.lock:
            if m is not None:
                self._last_total = len(m.state.tasks)
            self.mission = None
            self.phase = "done" if ok else "failed"
            self.last_result = res
        if ok:        # (one call site per severity: rclpy refuses a changed severity)
            self.get_logger().info(f"mission done: {message}")
        else:
            self.get_logger().error(f"mission failed: {message}")
        st = self.planner.stats
        rejected = m.scheduler.rejected if m is not None else []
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


class _Observer(MissionObserver):
    """The mission loop's reports, into the node: state file, action feedback, log."""

    def __init__(self, node: Coordinator):
        self.node = node

    def on_change(self, mission: MissionState) -> None:
        m = self.node.mission
        if m is not None and m.state is mission:
            self.node._save_state(m)

    def on_progress(self, mission: MissionState, phase: str | None = None) -> None:
        m = self.node.mission
        if m is not None and m.state is mission:
            self.node.feedback(m, phase)

    def on_log(self, level: str, text: str) -> None:
        # (one call site per severity: rclpy refuses a call site whose severity changes)
        logger = self.node.get_logger()
        if level == "error":
            logger.error(text)
        elif level == "warning":
            logger.warning(text)
        else:
            logger.info(text)


def _core_task(t: Task, truss: cv.TrussData) -> Task:
    """A sequence's task, checked, with its strut as a capsule (for later keep-outs)."""
    if not all(math.isfinite(c) for c in t.site):
        raise ValueError(f"task {t.index}: site not finite")
    if not (math.isfinite(t.install_s) and t.install_s > 0):
        raise ValueError(f"task {t.index}: no install time (planned_duration_s)")
    return t.placed(strut=_capsule(truss, t.strut_id))


def _capsule(truss: cv.TrussData, strut_id: int) -> CapsuleKeepOut:
    a, b = truss.strut_endpoints([int(strut_id)])
    return CapsuleKeepOut(a[0], b[0], float(truss.strut_radius_m), f"strut_{int(strut_id)}")


def main(args=None) -> int:
    return run_node(Coordinator, args)         # no callback blocks: one thread


if __name__ == "__main__":
    raise SystemExit(main())
