"""Simulator node: the cell's physics and clock (wraps :mod:`truss_assembly.core.simulation`).

Frame and units: target LVLH (x radial outward, y along-track, z orbit angular momentum),
m, m/s; times in s of simulation time = s since the target's periapsis passage.

The simulator is the clock source and never uses sim time itself. Every ``sim.tick_s`` of
sim time -- one wall-clock timer period ``sim.tick_s / sim.rate`` -- it advances
:class:`~truss_assembly.core.simulation.Simulation` by one tick (applying the impulses,
arrivals and installation starts/ends that fall inside it, at their exact times) and
publishes:

* ``/clock`` (rosgraph_msgs/Clock) -- the new sim time;
* ``/robot_<i>/odom`` (nav_msgs/Odometry, frame ``lvlh``, child ``robot_<i>``) and
  ``/robot_<i>/state`` (RobotState) -- each robot's true state at the tick, and also at the
  exact time of each of its events (departure, each impulse -- the state right after the
  burn --, arrival, installation start and end), so a bag holds every discontinuity with
  its stamp; ``delta_v_spent_mps`` counts every executed burn, whatever its purpose;
* ``/robot_<i>/odom_estimate`` (nav_msgs/Odometry, same frames and times) -- the robot's
  navigation estimate of that state (truth + its navigation filter's error with
  ``dispersions.enabled`` -- the estimate its GNC flies on --, the error's variances on
  the covariance diagonals; = the truth otherwise);
* ``/robot_<i>/burns`` (Burn) -- every executed burn with its purpose (``planned``,
  ``correction``, ``station_keeping``, ``stop``), executed and commanded delta-v;
* ``/robot_<i>/off_plan`` (OffPlan) -- the robot cannot carry on as committed, ``kind``:
  ``off_plan`` (its guidance found it off its committed trajectory, a correction would
  break delta_v_max, or none is compliant with the scene: a coordinator may plan anew),
  ``off_station`` (station keeping found no compliant arc), ``install_refused`` (an
  installation could not start within ``sim.install_wait_s``: not installed, the strut is
  free to be commanded again), ``install_interrupted`` (the robot left the site tolerance
  while installing);
* ``/simulator/installed`` (AssemblyStatus, latched) -- ground truth of installations:
  published at every installation start (``active_*`` set) and end (strut appended to
  ``assembled_strut_ids``, in installation order), with ``struts_total`` from
  ``/truss/model``, ``min_separation_m`` (smallest distance between robots over every
  published state so far), ``min_obstacle_clearance_m`` (smallest robot-centre distance to
  an installed strut's capsule surface; the static keep-outs are the run checks' part),
  ``total_delta_v_mps``; ``phase`` "idle" (nothing installed yet), "executing", "done"
  (every strut of the truss installed).

Service ``/simulator/command`` (CommandRobot, reliable):

* ``COMMAND_TRANSFER`` -- schedule the trajectory's impulses (absolute sim times); the
  robot holds until ``t_start_s`` (the planner's start: a plan may coast before its
  first burn), coasts, and holds at the goal after ``t_end_s``. The departure must not be
  in the past: send the command with some lead time (the sim runs ``sim.rate`` times
  faster than the wall clock). It may be sent while the robot still flies or installs:
  it is queued when it departs after the committed end (else rejected).
* ``COMMAND_INSTALL`` -- ``strut_id`` from ``start_time_s`` for ``duration_s``; the robot must
  be (or by its committed arrival be) within ``sim.site_tolerance_m`` of the strut's site
  (once ``/truss/model`` is known), the strut known and not installed or in progress.
* ``COMMAND_HOLD`` -- station-keep now; a pending transfer or installation is cancelled.

A rejected command answers ``accepted = false`` with the reason. Robots start held at their
depots (``robots.depot_positions_m``, 3 numbers per robot) in mode IDLE.

Parameters (dotted names as in ``config/cell.yaml``): ``cell.num_robots``,
``robots.depot_positions_m``, ``orbit.semi_major_axis_m``, ``orbit.eccentricity``,
``orbit.mu_m3ps2``, ``sim.rate`` (sim s per wall s; settable at run time), ``sim.tick_s``,
``sim.start_time_s``, ``sim.propagator`` ("stm", "nonlinear" or "basilisk"), ``sim.j2`` and
``sim.drag`` (basilisk), ``sim.holds`` ("auto": ideal with stm, station keeping otherwise;
"ideal"; "station_keeping"), ``sim.basilisk.*`` (BasiliskOptions), ``sim.paused``
(settable), ``sim.lockstep`` (settable; true: sim time stops at the limit the coordinator
publishes on ``/coordinator/clock_limit`` -- std_msgs/Float64, sim s, latched; inf = none --
while it plans a commit that could otherwise come too late, so the mission's makespan
does not depend on how fast this machine plans; a limit not renewed within
``sim.lockstep_lease_s`` wall s lapses), ``sim.site_tolerance_m`` (settable; 0
disables the site check; with station keeping an installation also starts and continues
only this close to its site),
``sim.install_wait_s`` (an installation due while the robot is off its site waits this
long at most), ``sim.state_file``; ``dispersions.*`` (DispersionOptions, in ``/**``: every
node reads the same values), ``guidance.*`` (GuidanceOptions) and ``station_keeping.*``
(StationKeepingOptions) -- their ``delta_v_max_mps`` is the shared
``robots.delta_v_max_mps`` --, ``robots.*`` (RobotSpec: body radius, exhaust cone) and
``keep_outs.*`` (static spheres). docs/execution.md describes the models.

The robots' own burns (corrections, station keeping) keep clear of the scene the
simulator knows (:class:`~truss_assembly.core.scene.Scene`): the static keep-outs, the
installed struts (their capsules from ``/truss/model``), the other robots.

Persistence (crash recovery, README ``## Reliability``). With ``sim.state_file`` set (``truss-cell
run`` sets ``OUT/simulator_state.pkl``) the node writes its whole state atomically (tmp +
rename) after every tick and every accepted command: sim time, each robot's state, mode,
pending impulses, arrivals and installations
(:meth:`~truss_assembly.core.simulation.Simulation.snapshot`), the installed struts,
metrics, ``sim.paused`` and the accepted commands. A simulator started while that file
exists restores it and continues: ``/clock`` resumes from the last sim time it published
(never backwards; sim time stands still while the process is down and for
``sim.resume_delay_s`` of wall time after the restore, so that clients have rediscovered
the restarted node before time runs on and no command misses its moment, and until every
publisher has as many subscribers as before -- the recorder too, so the bag misses
nothing), robots coast on their
committed transfers and installations complete as scheduled, ``/simulator/installed`` is
re-published. A command already accepted (same robot, kind, task and start) is answered
``accepted = true`` again without effect, so a client may re-send a command whose answer
was lost in a crash.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import time
from pathlib import Path

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from truss_assembly_interfaces.msg import AssemblyStatus, Burn, OffPlan, RobotState, Truss
from truss_assembly_interfaces.srv import CommandRobot

from truss_assembly.core.cell_config import burn_limit_mps
from truss_assembly.core.dispersions import DispersionOptions
from truss_assembly.core.dynamics import MU_EARTH, Orbit
from truss_assembly.core.errors import UserError
from truss_assembly.core.guidance import GuidanceOptions
from truss_assembly.core.propagators import PROPAGATORS
from truss_assembly.core.propagators.basilisk import BasiliskOptions
from truss_assembly.core.scene import Scene
from truss_assembly.core.simulation import Mode, Simulation, SimulationOptions
from truss_assembly.core.spec import RobotSpec
from truss_assembly.core.station_keeping import StationKeepingOptions
from truss_assembly.nodes import conversions as cv
from truss_assembly.nodes.base import (
    CellNode,
    at_least,
    in_range,
    non_negative,
    one_of,
    positive,
    run_node,
    vector,
)

# simulation events published on /robot_<i>/off_plan (OffPlan.kind: the event's kind)
_OFF_PLAN_KINDS = ("off_plan", "off_station", "install_refused", "install_interrupted")


class SimulatorNode(CellNode):
    """The simulator (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("simulator", sim_time=False, **kwargs)
        n = self.param("cell.num_robots", 3, "robots in the cell", at_least(1), read_only=True)
        depots = self.param("robots.depot_positions_m", [0.0, -10.0, 0.0],
                            "m, LVLH depot of each robot (x, y, z per robot)",
                            vector(multiple_of=3), read_only=True)
        a = self.param("orbit.semi_major_axis_m", 7.2e6, "m, target orbit", positive,
                       read_only=True)
        e = self.param("orbit.eccentricity", 0.1, "target orbit", in_range(0.0, 0.99),
                       read_only=True)
        mu = self.param("orbit.mu_m3ps2", MU_EARTH, "m^3/s^2", positive, read_only=True)
        self.param("sim.rate", 50.0, "sim seconds per wall second", positive)
        tick = self.param("sim.tick_s", 1.0, "s of sim time per step", positive,
                          read_only=True)
        t0 = self.param("sim.start_time_s", 0.0, "s since target periapsis at start",
                        non_negative, read_only=True)
        prop = self.param("sim.propagator", "stm", "stm, nonlinear or basilisk",
                          one_of(*PROPAGATORS), read_only=True)
        j2 = self.param("sim.j2", False, "basilisk: Earth's J2", read_only=True)
        drag = self.param("sim.drag", False, "basilisk: differential drag", read_only=True)
        holds = self.param("sim.holds", "auto", "ideal, station_keeping or auto (ideal with "
                           "stm, station keeping otherwise)",
                           one_of("auto", "ideal", "station_keeping"), read_only=True)
        robot = self.declare_spec(RobotSpec)
        basilisk = self._options("sim.basilisk", BasiliskOptions)
        dispersions = self._options("dispersions", DispersionOptions)
        # robots.delta_v_max_mps, less what the dispersions may add to a commanded burn
        # (the planners plan to the same limit): corrections fly within eq. 12 too
        shared = {"delta_v_max_mps": burn_limit_mps(self.cell_config, robot.delta_v_max_mps,
                                                    dispersions)}
        guidance = self._options("guidance", GuidanceOptions, shared)
        station_keeping = self._options("station_keeping", StationKeepingOptions, shared)
        self.param("sim.paused", False, "true: sim time stands still")
        self.param("sim.lockstep", False, "true: sim time stops at the coordinator's clock "
                   "limit while it plans a commit that could otherwise come too late")
        self.lockstep_lease_s = self.param(
            "sim.lockstep_lease_s", 5.0, "s wall: a clock limit not renewed this long "
            "lapses (a coordinator gone mid-plan does not stop time for good)", positive,
            read_only=True)
        self._clock_limit = (math.inf, -math.inf)   # (sim s, monotonic s it was heard)
        self._held_clock_wall_s = -math.inf         # last /clock sent while held
        self.param("sim.site_tolerance_m", 0.5, "m, install site tolerance (0: off)",
                   non_negative)
        install_wait = self.param("sim.install_wait_s", 60.0, "s an installation due while "
                                  "the robot is off its site may wait for it (0: refused "
                                  "at once)", non_negative, read_only=True)
        self.static_keep_outs = self.declare_keep_outs()
        state_file = self.param("sim.state_file", "", "state file written on every tick and "
                                "command, restored at start when it exists ('' = none)",
                                read_only=True)
        self.state_path = Path(state_file) if state_file else None
        self._accepted: set[tuple] = set()          # keys of accepted commands
        self.resume_delay_s = self.param(
            "sim.resume_delay_s", 2.0, "s wall time a restored simulator keeps time still "
            "before it runs on (clients rediscover it meanwhile)", non_negative,
            read_only=True)
        self._resume_wall_s = -math.inf
        self._subs_before: dict[str, int] = {}      # after a restore: wait for these

        pos = np.asarray(depots, dtype=np.float64).reshape(-1, 3)
        if len(pos) < n:
            raise UserError(str(self.config_path), "robots.depot_positions_m",
                            f"{len(pos)} depots for cell.num_robots = {n}")
        self.tick_s = float(tick)
        try:
            options = SimulationOptions(
                propagator=prop, j2=j2, drag=drag, basilisk=basilisk, holds=holds,
                station_keeping=station_keeping, guidance=guidance, dispersions=dispersions,
                site_tolerance_m=float(self.p("sim.site_tolerance_m")),
                install_wait_s=float(install_wait))
        except ValueError as exc:
            raise UserError(str(self.config_path), "sim", str(exc)) from None
        self.dispersions = dispersions
        scene = Scene(robot, [(k.centers[0], k.radius_m) for k in self.static_keep_outs])
        self.sim = Simulation(Orbit(a, e, mu), options, t0=t0, scene=scene)
        for i in range(n):
            self.sim.add_robot(i + 1, np.r_[pos[i], 0.0, 0.0, 0.0], mode=Mode.IDLE)
        self.robot_ids = self.sim.robot_ids
        self._goal: dict[int, np.ndarray] = {}      # committed goal position per robot
        self._dv = {r: 0.0 for r in self.robot_ids}
        self._imp = {r: 0 for r in self.robot_ids}
        self.truss: cv.TrussData | None = None
        self.installed: list[int] = []
        self.in_progress: dict[int, int] = {}       # strut -> robot, scheduled or running
        self.active: tuple[int, int, int] | None = None   # (task, strut, robot)
        self.min_separation_m = math.inf
        self.min_clearance_m = math.inf
        self._last_pos: dict[int, np.ndarray] = {}
        self._installed_segments = (np.zeros((0, 3)), np.zeros((0, 3)))

        group = MutuallyExclusiveCallbackGroup()    # tick, commands, truss: never concurrent
        self.pub_clock = self.create_publisher(Clock, cv.TOPIC_CLOCK, cv.clock_pub_qos())
        self.pub_odom = {r: self.create_publisher(Odometry, cv.robot_topic(r, "odom"),
                                                  cv.reliable_qos(200))
                         for r in self.robot_ids}
        self.pub_state = {r: self.create_publisher(RobotState, cv.robot_topic(r, "state"),
                                                   cv.reliable_qos(200))
                          for r in self.robot_ids}
        self.pub_estimate = {r: self.create_publisher(Odometry,
                                                      cv.robot_topic(r, "odom_estimate"),
                                                      cv.reliable_qos(200))
                             for r in self.robot_ids}
        self.pub_burns = {r: self.create_publisher(Burn, cv.robot_topic(r, "burns"),
                                                   cv.reliable_qos(200))
                          for r in self.robot_ids}
        self.pub_off_plan = {r: self.create_publisher(OffPlan, cv.robot_topic(r, "off_plan"),
                                                      cv.reliable_qos(50))
                             for r in self.robot_ids}
        # latched, depth 20: an installation's end and the next one's start can come in
        # one step; depth 1 would let the second replace the first before a slow reader
        # (the recorder) has it. Every message is cumulative, so a late joiner may get
        # several, the newest last.
        self.pub_installed = self.create_publisher(AssemblyStatus, cv.TOPIC_INSTALLED,
                                                   cv.latched_qos(20))
        self.srv = self.create_service(CommandRobot, cv.SERVICE_COMMAND, self._on_command,
                                       qos_profile=cv.reliable_qos(10), callback_group=group)
        self.sub_truss = self.create_subscription(Truss, cv.TOPIC_TRUSS, self._on_truss,
                                                  cv.latched_qos(), callback_group=group)
        self.sub_clock_limit = self.create_subscription(
            Float64, cv.TOPIC_CLOCK_LIMIT, self._on_clock_limit, cv.latched_qos())
        self.timer = self.create_timer(self.tick_s / self.p("sim.rate"), self._on_tick,
                                       callback_group=group)
        self.add_post_set_parameters_callback(self._after_set)
        self.restored = self._restore()
        if not self.p("sim.paused"):    # started paused: nothing until time runs, so a
            self._publish_states(self.sim.t)  # recorder started with it misses nothing
        self._publish_installed()
        self.get_logger().info(
            f"{n} robots, orbit a={a:.0f} m e={e}, {prop} propagator"
            + (f" (J2 {j2}, drag {drag})" if prop == "basilisk" else "")
            + f", {'station-kept' if options.station_kept else 'ideal'} holds, "
            f"dispersions {'on' if dispersions.enabled else 'off'}, guidance "
            f"{'on' if guidance.enabled else 'off'}, tick {self.tick_s} s "
            f"at {self.p('sim.rate')}x from t={self.sim.t} s"
            + (f" (restored from {self.state_path}, {len(self.installed)} struts installed)"
               if self.restored else ""))

    def _options(self, prefix: str, cls, shared: dict | None = None):
        """Options dataclass ``cls`` from parameters ``<prefix>.<field>`` (typed defaults =
        the dataclass's; read only), the fields in ``shared`` from those values instead (the
        cell's shared ``/**`` parameters, not declared here). A value the dataclass rejects
        is a UserError."""
        values = dict(shared or {})
        for f in dataclasses.fields(cls):
            if f.name in values:
                continue
            default = getattr(cls(), f.name)
            if isinstance(default, tuple):
                default = [float(v) for v in default]
            value = self.param(f"{prefix}.{f.name}", default,
                               f"{cls.__name__}.{f.name} (docs/execution.md)", read_only=True)
            values[f.name] = tuple(value) if isinstance(default, list) else value
        try:
            return cls(**values)
        except ValueError as exc:
            raise UserError(str(self.config_path), prefix, str(exc)) from None

    # ------------------------------------------------------------------ persistence
    _SAVED = ("installed", "in_progress", "active", "_goal", "_dv", "_imp",
              "min_separation_m", "min_clearance_m", "_last_pos", "truss", "_accepted")

    def save_state(self) -> None:
        """Write the state file atomically (tmp + rename); no-op without ``sim.state_file``."""
        if self.state_path is None:
            return
        data = {"sim": self.sim.snapshot(), "paused": bool(self.p("sim.paused")),
                "subscribers": {k: p.get_subscription_count()
                                for k, p in self._cell_publishers().items()},
                **{k: getattr(self, k) for k in self._SAVED}}
        tmp = self.state_path.with_name(self.state_path.name + ".tmp")
        with open(tmp, "wb") as f:
            pickle.dump(data, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, self.state_path)

    def _restore(self) -> bool:
        if self.state_path is None or not self.state_path.exists():
            return False
        try:
            data = pickle.loads(self.state_path.read_bytes())
            self.sim.restore(data["sim"])
        except (OSError, pickle.UnpicklingError, KeyError, EOFError, ValueError) as exc:
            raise UserError(str(self.state_path), "sim.state_file",
                            f"cannot restore: {exc}") from None
        for k in self._SAVED:
            setattr(self, k, data[k])
        self._refresh_segments()
        from rclpy.parameter import Parameter

        self.set_parameters([Parameter("sim.paused", value=bool(data["paused"]))])
        self._resume_wall_s = time.monotonic() + self.resume_delay_s
        self._subs_before = dict(data.get("subscribers", {}))
        return True

    # ------------------------------------------------------------------ parameters
    def _after_set(self, params) -> None:
        for prm in params:
            if prm.name == "sim.rate":
                self.timer.timer_period_ns = int(self.tick_s / prm.value * 1e9)
            elif prm.name == "sim.site_tolerance_m":
                self.sim.options = dataclasses.replace(self.sim.options,
                                                       site_tolerance_m=float(prm.value))
            elif prm.name == "sim.paused":
                self.get_logger().info(f"sim.paused = {prm.value} at t = {self.sim.t:.1f} s")

    # ------------------------------------------------------------------ stepping
    def _cell_publishers(self) -> dict:
        return {"clock": self.pub_clock, "installed": self.pub_installed,
                **{f"odom{r}": p for r, p in self.pub_odom.items()},
                **{f"state{r}": p for r, p in self.pub_state.items()},
                **{f"estimate{r}": p for r, p in self.pub_estimate.items()},
                **{f"burns{r}": p for r, p in self.pub_burns.items()},
                **{f"off_plan{r}": p for r, p in self.pub_off_plan.items()}}

    def _subscribers_back(self) -> bool:
        """After a restore: every publisher has as many subscribers as before the crash
        (the recorder among them -- a message published earlier would be missing from the
        bag), or ``10 * sim.resume_delay_s`` have passed."""
        if time.monotonic() > self._resume_wall_s + 9 * self.resume_delay_s:
            return True
        return all(p.get_subscription_count() >= self._subs_before.get(k, 0)
                   for k, p in self._cell_publishers().items())

    def _on_clock_limit(self, msg: Float64) -> None:
        self._clock_limit = (float(msg.data), time.monotonic())

    def held_by_clock_limit(self) -> bool:
        """Lockstep: the next tick would pass the coordinator's clock limit, heard (or
        renewed) less than ``sim.lockstep_lease_s`` ago."""
        limit_s, heard = self._clock_limit
        return (bool(self.p("sim.lockstep")) and math.isfinite(limit_s)
                and time.monotonic() - heard < self.lockstep_lease_s
                and self.sim.t + self.tick_s > limit_s + 1e-9)

    def _on_tick(self) -> None:
        if self.p("sim.paused") or time.monotonic() < self._resume_wall_s:
            return
        if self.held_by_clock_limit():
            # time stands still; /clock goes on at 4 Hz with the same time, so that its
            # readers do not take the pause for a simulator gone away
            wall = time.monotonic()
            if wall - self._held_clock_wall_s >= 0.25:
                self.pub_clock.publish(cv.clock_msg(self.sim.t))
                self._held_clock_wall_s = wall
            return
        if self._subs_before:
            if not self._subscribers_back():
                return
            self.get_logger().info(f"subscribers back: time runs on from t = {self.sim.t} s")
            self._subs_before = {}
        try:
            self.step(self.sim.t + self.tick_s)
        except Exception:
            if self.context.ok():
                raise              # a real error; during shutdown publishing may fail

    def step(self, t_s: float) -> list:
        """Advance the simulation to ``t_s`` and publish (also used by tests directly)."""
        events = self.sim.step_to(t_s)
        for ev in events:
            self._publish_event(ev)
        self.pub_clock.publish(cv.clock_msg(self.sim.t))
        self._publish_states(self.sim.t)
        self.save_state()
        return events

    def _publish_event(self, ev) -> None:
        r = ev.robot_id
        if ev.kind == "impulse":
            self._dv[r] += float(np.abs(ev.dv).sum())
            self._imp[r] += 1
            self.pub_burns[r].publish(self._burn_msg(ev))
        elif ev.kind in _OFF_PLAN_KINDS:
            kind = ev.kind
            self.pub_off_plan[r].publish(self._off_plan_msg(ev, kind))
            self.get_logger().warning(f"robot {r}: {kind.replace('_', ' ')} at t = "
                                      f"{ev.t_s:.1f} s: {ev.message}")
        elif ev.kind == "install_waiting":
            self.get_logger().info(f"robot {r}: strut {ev.strut_id}: {ev.message}")
        mode, strut = int(ev.mode), int(ev.strut_id)
        if ev.kind in ("install_done", "install_waiting", "install_refused",
                       "install_interrupted", "aborted"):
            mode = int(Mode.HOLDING) if ev.kind == "install_done" else mode
            # no strut in hand after these -- but a hold during an installation ("aborted":
            # what comes after it is cancelled) leaves the robot installing the active
            # strut (a strut 0 there read as a second installation of it)
            installing = (mode == Mode.ASSEMBLING and self.active is not None
                          and self.active[2] == r)
            strut = self.active[1] if installing else 0
        self._publish_robot(r, ev.t_s, ev.state, mode, ev.task_index, strut)
        if ev.kind == "install_started":
            self.active = (ev.task_index, ev.strut_id, r)
            self._publish_installed(ev.t_s)
        elif ev.kind == "install_done":
            self.installed.append(int(ev.strut_id))
            self.in_progress.pop(int(ev.strut_id), None)
            self.active = None
            self._refresh_segments()
            self._update_metrics()
            self._publish_installed(ev.t_s)
        if ev.kind in ("aborted", "install_refused", "install_interrupted") and ev.strut_id:
            self.in_progress.pop(int(ev.strut_id), None)
            if self.active is not None and self.active[1:] == (int(ev.strut_id), r):
                self.active = None                  # an installation interrupted
                self._publish_installed(ev.t_s)
            if ev.kind == "aborted":
                self.get_logger().warning(f"robot {r}: {ev.message} (strut {ev.strut_id})")
        elif ev.kind == "arrived" and ev.miss_m > 0.05:
            self.get_logger().warning(f"robot {r}: arrived {ev.miss_m:.3f} m from its goal")

    def _burn_msg(self, ev) -> Burn:
        msg = Burn()
        msg.header = cv.make_header(ev.t_s)
        msg.robot_id = int(ev.robot_id)
        msg.task_index = int(ev.task_index)
        msg.purpose = ev.purpose
        msg.delta_v = cv.to_vector3(ev.dv)
        commanded = ev.dv if ev.commanded_dv is None else ev.commanded_dv
        msg.delta_v_commanded = cv.to_vector3(commanded)
        msg.state = [float(v) for v in ev.state]
        return msg

    def _off_plan_msg(self, ev, kind: str = "off_plan") -> OffPlan:
        msg = OffPlan()
        msg.header = cv.make_header(ev.t_s)
        msg.robot_id = int(ev.robot_id)
        msg.task_index = int(ev.task_index)
        msg.kind = kind
        msg.strut_id = int(ev.strut_id) if kind.startswith("install") else 0
        msg.deviation_m = float(ev.miss_m)
        msg.reason = ev.message
        msg.estimate = [float(v) for v in (ev.state if ev.estimate is None else ev.estimate)]
        msg.state = [float(v) for v in ev.state]
        return msg

    def _estimate_msg(self, r, t_s, state) -> Odometry:
        msg = cv.odometry_msg(r, t_s, self.sim.navigation_estimate(r, state, t_s))
        if self.dispersions.enabled:     # the estimate's error variances (m^2, (m/s)^2)
            for axis in range(3):
                msg.pose.covariance[7 * axis] = self.dispersions.nav_position_sigma_m ** 2
                msg.twist.covariance[7 * axis] = self.dispersions.nav_velocity_sigma_mps ** 2
        return msg

    def _publish_robot(self, r, t_s, state, mode, task, strut) -> None:
        self.pub_odom[r].publish(cv.odometry_msg(r, t_s, state))
        self.pub_estimate[r].publish(self._estimate_msg(r, t_s, state))
        self.pub_state[r].publish(cv.robot_state_msg(cv.RobotStateData(
            robot_id=r, t_s=t_s, state=state, mode=mode, current_task=task,
            current_strut=strut, delta_v_spent_mps=self._dv[r],
            impulses_applied=self._imp[r])))
        self._last_pos[r] = np.asarray(state[:3], dtype=np.float64)
        self._update_metrics()

    def _publish_states(self, t_s: float) -> None:
        for st in self.sim.statuses():
            self._dv[st.robot_id] = st.delta_v_spent_mps
            self._imp[st.robot_id] = st.impulses_applied
            self._publish_robot(st.robot_id, t_s, st.state, int(st.mode), st.current_task,
                                st.current_strut)

    def _update_metrics(self) -> None:
        """Separation and strut clearance over the latest published position of each
        robot (called after every published state, so every state is covered)."""
        pos = np.array([self._last_pos[r] for r in self.robot_ids if r in self._last_pos])
        if len(pos) > 1:
            d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
            self.min_separation_m = min(self.min_separation_m,
                                        float(d[np.triu_indices(len(pos), 1)].min()))
        if self.truss is not None and len(self._installed_segments[0]):
            a, b = self._installed_segments
            dist = _segment_distance(a[None], b[None], pos[:, None])
            self.min_clearance_m = min(self.min_clearance_m,
                                       float(dist.min() - self.truss.strut_radius_m))

    def _publish_installed(self, t_s: float | None = None) -> None:
        total = len(self.truss.strut_ids) if self.truss is not None else 0
        if not self.installed and self.active is None:
            phase = "idle"
        elif total and len(set(self.installed)) >= total:
            phase = "done"
        else:
            phase = "executing"
        task, strut, robot = self.active or (-1, 0, 0)
        self.pub_installed.publish(cv.status_msg(cv.StatusData(
            t_s=self.sim.t if t_s is None else t_s, phase=phase, struts_total=total,
            assembled_strut_ids=list(self.installed), active_task=task, active_strut=strut,
            active_robot=robot, min_separation_m=self.min_separation_m,
            min_obstacle_clearance_m=self.min_clearance_m,
            total_delta_v_mps=float(sum(self._dv.values())))))

    # ------------------------------------------------------------------ inputs
    def _on_truss(self, msg: Truss) -> None:
        try:
            self.truss = cv.truss_from_msg(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignoring malformed /truss/model: {exc}")
            return
        self.get_logger().info(f"truss {self.truss.name!r}: {len(self.truss.strut_ids)} struts")
        ids = [int(s) for s in self.truss.strut_ids]
        ends_a, ends_b = self.truss.strut_endpoints(ids)
        radius = float(self.truss.strut_radius_m)
        self.sim.scene.set_struts({s: (a, b, radius) for s, a, b in zip(ids, ends_a, ends_b)})
        for strut in self.installed:             # installed before the truss was known
            self.sim.scene.mark_installed(strut)
        self._refresh_segments()
        self._publish_installed()

    def _refresh_segments(self) -> None:
        if self.truss is not None:
            known = [s for s in self.installed if s in set(self.truss.strut_ids.tolist())]
            self._installed_segments = self.truss.strut_endpoints(known)

    def _on_command(self, req: CommandRobot.Request, res: CommandRobot.Response):
        key = _command_key(req)
        if key is not None and key in self._accepted:
            res.accepted, res.message = True, "duplicate of an accepted command: ignored"
            return res
        try:
            res.message = self._command(req)
            res.accepted = True
            if key is not None:
                self._accepted.add(key)
            self.save_state()
        except ValueError as exc:
            res.accepted, res.message = False, str(exc)
            self.get_logger().warning(f"command rejected: {exc}")
        return res

    def _command(self, req: CommandRobot.Request) -> str:
        r = int(req.robot_id)
        if r not in self.robot_ids:
            raise ValueError(f"robot_id {r}: unknown (robots {self.robot_ids})")
        if req.command == CommandRobot.Request.COMMAND_TRANSFER:
            traj = cv.trajectory_from_msg(req.trajectory)
            if traj.robot_id not in (0, r):
                raise ValueError(f"trajectory is robot {traj.robot_id}'s, command is for "
                                 f"robot {r}")
            if len(traj.impulse_times_s) == 0:
                raise ValueError("trajectory has no impulses")
            task = int(req.task_index) if req.task_index >= 0 else traj.task_index
            t_dep = float(traj.t_start_s)
            starts_there = math.isfinite(t_dep) and t_dep <= traj.impulse_times_s[0]
            self.sim.command_transfer(r, zip(traj.impulse_times_s, traj.impulse_dv),
                                      traj.t_end_s, goal_state=traj.goal_state,
                                      task_index=task,
                                      t_depart=t_dep if starts_there else None,
                                      start_state=traj.start_state if starts_there and
                                      np.all(np.isfinite(traj.start_state)) else None)
            self._goal[r] = traj.goal_state[:3].copy()
            return (f"robot {r}: transfer {traj.t_start_s:.1f}-{traj.t_end_s:.1f} s, "
                    f"{len(traj.impulse_times_s)} impulses")
        if req.command == CommandRobot.Request.COMMAND_INSTALL:
            strut = int(req.strut_id)
            self._check_install(r, strut)
            self.sim.command_install(r, strut, req.start_time_s, req.duration_s,
                                     task_index=int(req.task_index))
            self.in_progress[strut] = r
            return (f"robot {r}: install strut {strut} at {req.start_time_s:.1f} s for "
                    f"{req.duration_s:.1f} s")
        if req.command == CommandRobot.Request.COMMAND_HOLD:
            for ev in self.sim.command_hold(r):
                self._publish_event(ev)
            self._goal.pop(r, None)
            st = self.sim.status(r)
            # an installation in progress finishes (Simulation.command_hold): its strut
            # stays in progress until install_done reports it installed
            finishing = int(st.current_strut) if st.mode == Mode.ASSEMBLING else 0
            for s in [s for s, q in self.in_progress.items() if q == r and s != finishing]:
                self.in_progress.pop(s)
            if finishing:
                return f"robot {r}: holding after the installation of strut {finishing}"
            return f"robot {r}: holding"
        raise ValueError(f"command {req.command}: unknown (1 transfer, 2 install, 3 hold)")

    def _check_install(self, r: int, strut: int) -> None:
        if strut in self.installed:
            raise ValueError(f"strut {strut}: already installed")
        if strut in self.in_progress:
            raise ValueError(f"strut {strut}: already being installed by robot "
                             f"{self.in_progress[strut]}")
        if self.truss is None:
            return
        try:
            site = self.truss.site_of(strut)
        except KeyError:
            raise ValueError(f"strut {strut}: not in truss {self.truss.name!r}") from None
        tol = float(self.p("sim.site_tolerance_m"))
        # where the robot will hold: its committed transfer's goal, else where it holds now
        where = self._goal.get(r, self.sim.status(r).hold_position)
        if tol > 0 and np.all(np.isfinite(where)):
            miss = float(np.linalg.norm(np.asarray(where) - site))
            if miss > tol:
                raise ValueError(f"robot {r} holds {miss:.2f} m from strut {strut}'s site "
                                 f"(tolerance {tol} m)")


def _command_key(req: CommandRobot.Request) -> tuple | None:
    """Identity of a transfer or install command (robot, kind, task, start time); None for
    a hold (never deduplicated)."""
    if req.command == CommandRobot.Request.COMMAND_TRANSFER:
        return ("transfer", int(req.robot_id), int(req.task_index),
                round(float(req.trajectory.t_start_s), 6))
    if req.command == CommandRobot.Request.COMMAND_INSTALL:
        return ("install", int(req.robot_id), int(req.strut_id), int(req.task_index),
                round(float(req.start_time_s), 6))
    return None


def _segment_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance (m) from points ``p`` to segments ``a``-``b`` (broadcast over leading dims)."""
    d = b - a
    dd = np.maximum(np.einsum("...i,...i->...", d, d), 1e-24)
    s = np.clip(np.einsum("...i,...i->...", p - a, d) / dd, 0.0, 1.0)
    return np.linalg.norm(p - (a + s[..., None] * d), axis=-1)


def main(args=None) -> int:
    return run_node(lambda: SimulatorNode(), args)


if __name__ == "__main__":
    raise SystemExit(main())
