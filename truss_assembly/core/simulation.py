"""Simulation core: robots coasting under relative dynamics, impulses, holds, events.

Frame and units: the target's LVLH/Hill frame (x radial outward, y along-track, z orbit
angular momentum), m, m/s; times ``t_s`` in s since the target's periapsis passage
(simulation time). Robot states are ``[x, y, z, vx, vy, vz]``.

A :class:`Simulation` owns the robots and a time ``t``. :meth:`Simulation.step_to` advances
every robot to a later time, applying the scheduled actions (impulses, arrivals,
installation start/end) in time order across robots and returning the :class:`Event` s
that happened. A ROS simulator node wraps it: it calls ``step_to(now)`` on every clock
tick, publishes :meth:`Simulation.status` of each robot and the returned events, and maps
``CommandRobot`` requests onto :meth:`command_transfer`, :meth:`command_install` and
:meth:`command_hold` (their ``ValueError`` becomes ``accepted = False`` with the message).

Motion models (docs/execution.md):

* **transferring** (coasting between impulses): one propagator of
  :mod:`truss_assembly.core.propagators` -- the linear Yamanaka–Ankersen STM from the last
  impulse (``propagator="stm"``, default), the nonlinear two-body truth
  (``"nonlinear"``, integrated tick to tick) or Basilisk spacecraft with optional J2 and
  differential drag (``"basilisk"``);
* **holding / assembling / idle**, ``holds="ideal"`` (the default): the robot stays at its
  hold position with zero relative velocity, without drift. This is an *idealization* of
  closed-loop station keeping (a point at rest in LVLH is not a natural motion on an
  elliptical orbit); the station keeping propellant is not modelled and not counted.
  Entering a hold from a coasting state zeroes the velocity: on arrival the residual
  velocity after the final burn is reported in the event (a good plan leaves ~0);
  :meth:`command_hold` during a transfer is an emergency stop whose burn ``-v`` *is*
  counted as an impulse;
* ``holds="station_keeping"`` (``"auto"``: that for every propagator but ``stm``): the
  robot keeps flying under the propagator and a hovering controller
  (:mod:`~truss_assembly.core.station_keeping`) keeps it near its hold point (the
  transfer's goal, or where a hold found it) with real, counted burns; an installation
  starts and continues only while the robot is within ``site_tolerance_m`` of it, and
  one due while it is not waits up to ``install_wait_s``
  (:mod:`~truss_assembly.core.simulation_holds`).

Execution under uncertainty (all off by default): ``dispersions``
(:mod:`~truss_assembly.core.dispersions`) disperse every executed burn and give each
robot a navigation estimate = truth + its navigation filter's error, which its guidance
and station keeping use; ``guidance`` (:mod:`~truss_assembly.core.guidance`) flies every
planned burn closed loop and makes correction burns at checkpoints of a transfer, or
reports the robot ``off_plan``. Every burn the robots add (corrections, station keeping)
is checked against the :class:`~truss_assembly.core.scene.Scene` -- static keep-outs,
installed struts, the other robots along their predicted tracks: eq. 14 for its exhaust,
eq. 13 for its arc, with margins of 3 sigma of the navigation and pointing errors (they
are checked as commanded, from the estimate). Every burn's event says its ``purpose``:
``"planned"``, ``"correction"``, ``"station_keeping"`` or ``"stop"``.

Mode numbers equal ``truss_assembly_interfaces/RobotState`` ``MODE_*``.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from truss_assembly.core.dispersions import Dispersions
from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.geometry import SphereKeepOut
from truss_assembly.core.guidance import Guidance, GuidedTransfer
from truss_assembly.core.propagators import make_propagator
from truss_assembly.core.scene import Compliance, Scene
from truss_assembly.core.simulation_holds import HoldsMixin
from truss_assembly.core.simulation_types import (
    _HELD,
    _P_ARRIVE,
    _P_GNC,
    _P_IMPULSE,
    _P_INSTALL_END,
    _P_INSTALL_START,
    Event,
    Mode,
    RobotStatus,
    SimulationOptions,
    _finite_scalar,
    _impulses,
    _Robot,
    _robot_id,
    _state,
)
from truss_assembly.core.station_keeping import StationKeeper

_TRACK_STEP_S = 5.0     # s, sampling of the other robots' predicted tracks (scene checks)
_MARGIN_SIGMAS = 3.0    # scene checks keep this many sigmas of the dispersions' errors


class Simulation(HoldsMixin):
    """Robots in the target's LVLH frame (x radial out, y along-track, z orbit normal; SI).

    ``Simulation(orbit, options, t0, scene)`` starts at ``t0`` (s since periapsis) with no
    robots; ``scene`` (:class:`~truss_assembly.core.scene.Scene`: static keep-outs, strut
    geometry, the robots' body and exhaust cone; default: none, the default robot) is what
    the robots' own burns keep clear of; an installed strut joins it when its
    installation ends. Typical use (a ROS node does the same on each tick)::

        sim = Simulation(Orbit(7.0e6, 0.1))
        sim.add_robot(1, [0, -50, 0, 0, 0, 0])                  # held at the depot
        sim.command_transfer(1, impulses=[(t1, dv1), (t2, dv2)], t_arrive=t2,
                             goal_state=goal, task_index=0)
        events = sim.step_to(t)                                  # any later time
        sim.status(1).state
    """

    def __init__(self, orbit: Orbit, options: SimulationOptions | None = None,
                 t0: float = 0.0, scene: Scene | None = None):
        if not isinstance(orbit, Orbit):
            raise ValueError(f"Simulation: orbit must be an Orbit, got {type(orbit).__name__}")
        self.orbit = orbit
        self.options = options or SimulationOptions()
        self.scene = scene if scene is not None else Scene()
        self._t = _finite_scalar("t0", t0)
        opts = self.options
        self._prop = make_propagator(opts.propagator, orbit, self._t, rtol=opts.rtol,
                                     j2=opts.j2, drag=opts.drag, basilisk=opts.basilisk)
        self._dispersions = Dispersions(opts.dispersions)
        self._keeper = StationKeeper(orbit, opts.station_keeping) if opts.station_kept \
            else None
        depot_band = opts.station_keeping.depot_dead_band_m
        self._depot_keeper = StationKeeper(orbit, replace(
            opts.station_keeping, dead_band_m=depot_band)) \
            if opts.station_kept and depot_band > 0 else None
        nav = opts.dispersions
        self._guidance = Guidance(orbit, opts.guidance, (
            nav.nav_position_sigma_m, nav.nav_velocity_sigma_mps) if nav.enabled else
            (0.0, 0.0)) if opts.guidance.enabled else None
        self._robots: dict[int, _Robot] = {}
        self._queue: list[tuple] = []      # (t, priority, seq, robot_id, generation, kind, data)
        self._seq = 0
        self._plans: dict[int, GuidedTransfer] = {}   # committed transfers by id
        self._plan_seq = 0
        self.events: list[Event] = []      # the whole log, in time order

    # ------------------------------------------------------------------ robots
    @property
    def t(self) -> float:
        """Current simulation time (s since periapsis)."""
        return self._t

    @property
    def robot_ids(self) -> list[int]:
        return sorted(self._robots)

    def add_robot(self, robot_id: int, state, mode: Mode = Mode.IDLE) -> None:
        """Add robot ``robot_id`` (int >= 1) at ``state`` (m, m/s, LVLH) at the current time.

        In a held mode (idle, holding, assembling) the robot is held at the state's
        position and its velocity is set to zero; with ``Mode.TRANSFERRING`` it coasts
        freely from ``state`` (no impulses scheduled).
        """
        robot_id = _robot_id(robot_id)
        if robot_id in self._robots:
            raise ValueError(f"robot {robot_id}: already exists")
        x = _state("state", state)
        mode = Mode(mode)
        if mode in _HELD:
            x[3:] = 0.0
        r = _Robot(robot_id, mode, self._t, x, busy_until=self._t)
        self._robots[robot_id] = r
        self._prop.set_state(robot_id, self._t, x)
        if mode in _HELD:
            self._start_hold(r, self._t, x[:3])

    def state(self, robot_id: int) -> np.ndarray:
        """Current true state (6,) of a robot (a copy; m, m/s, LVLH)."""
        return self._state_at(self._robot(robot_id), self._t)

    def estimate(self, robot_id: int) -> np.ndarray:
        """The robot's navigation estimate (6,) of its current state (m, m/s, LVLH)."""
        return self.navigation_estimate(robot_id, self.state(robot_id))

    def navigation_estimate(self, robot_id: int, state, t_s: float | None = None
                            ) -> np.ndarray:
        """An estimate (6,) of the true ``state`` (m, m/s, LVLH) of robot ``robot_id`` at
        ``t_s`` (s; default now), as its navigation gives it: the truth without
        dispersions, else truth + the navigation error (a correlated error: the one its
        GNC flies on; white: a draw of the stream kept for observers, so asking does not
        change what it flies)."""
        return self._dispersions.published_estimate(self._robot(robot_id).robot_id, state,
                                                    self._t if t_s is None else t_s)

    def status(self, robot_id: int) -> RobotStatus:
        """Snapshot of a robot at the current time."""
        r = self._robot(robot_id)
        held = r.mode in _HELD
        if held and r.hold_point is not None:
            hold = r.hold_point.copy()
        else:
            hold = r.anchor[:3].copy() if held else np.full(3, np.nan)
        return RobotStatus(
            robot_id=r.robot_id, t_s=self._t, mode=r.mode, state=self.state(robot_id),
            current_task=r.task, current_strut=r.strut, delta_v_spent_mps=r.dv_spent,
            impulses_applied=r.impulses, busy_until_s=max(r.busy_until, self._t),
            hold_position=hold, delta_v_by_purpose_mps=dict(r.dv_by_purpose or {}))

    def statuses(self) -> list[RobotStatus]:
        """Snapshots of all robots, by id."""
        return [self.status(i) for i in self.robot_ids]

    # ---------------------------------------------------------------- commands
    def command_transfer(self, robot_id: int, impulses: Iterable, t_arrive: float,
                         goal_state=None, task_index: int = -1,
                         arrive_mode: Mode = Mode.HOLDING,
                         t_depart: float | None = None, start_state=None) -> None:
        """Commit an impulsive transfer; it may be queued behind what the robot is already
        committed to (a transfer or an installation ending by its first impulse).

        ``impulses``: ``(t_s, dv)`` pairs (s since periapsis, m/s LVLH), all at times
        ``>= t`` (now) and ``<= t_arrive``, usually the departure burn and the final
        velocity-matching burn at ``t_arrive`` (objects with ``t_s`` and ``dv`` attributes
        are accepted too). The robot keeps its hold until ``t_depart`` (default: the first
        impulse; event ``"departed"``) -- a plan that starts with a coast (its first burn
        after its start time) leaves the hold at its start and drifts freely until that
        burn --, coasts between impulses, and at ``t_arrive`` (after an impulse at that same
        time) holds where it is, in ``arrive_mode`` (event ``"arrived"`` with the miss
        distance to ``goal_state[:3]`` when given; a station-kept hold keeps the goal).
        ``start_state`` (6,): where the plan starts at ``t_depart`` (the guidance's nominal
        trajectory; default: at rest at the robot's hold position then). Raises ValueError
        for bad arguments or a departure before the end of the robot's committed transfer
        or installation (``busy_until_s``).
        """
        r = self._robot(robot_id)
        t_arrive = _finite_scalar("t_arrive", t_arrive)
        imps = _impulses(impulses)
        if not imps:
            raise ValueError("impulses: a transfer needs at least one impulse")
        if imps[0][0] < self._t:
            raise ValueError(f"impulses: first impulse at {imps[0][0]:.6f} s is before now "
                             f"({self._t:.6f} s)")
        t_dep = imps[0][0] if t_depart is None else _finite_scalar("t_depart", t_depart)
        if t_dep > imps[0][0]:
            raise ValueError(f"t_depart: {t_dep} s is after the first impulse at "
                             f"{imps[0][0]} s")
        if t_dep < self._t:
            raise ValueError(f"t_depart: departure at {t_dep:.6f} s is before now "
                             f"({self._t:.6f} s)")
        if t_arrive < imps[-1][0]:
            raise ValueError(f"t_arrive: {t_arrive} s is before the last impulse at "
                             f"{imps[-1][0]} s")
        if r.busy_until > t_dep:
            what = "transferring" if r.mode == Mode.TRANSFERRING else "busy"
            raise ValueError(f"robot {r.robot_id}: {what} until {r.busy_until:.3f} s, after "
                             f"the departure at {t_dep:.3f} s; command_hold first to abort")
        arrive_mode = Mode(arrive_mode)
        if arrive_mode not in _HELD:
            raise ValueError(f"arrive_mode: must be a held mode, got {arrive_mode.name}")
        goal = None if goal_state is None else _state("goal_state", goal_state)
        start = None if start_state is None else _state("start_state", start_state)
        r.busy_until = t_arrive
        self._plan_seq += 1
        plan_id = self._plan_seq
        plan = GuidedTransfer.from_impulses(t_dep, imps, t_arrive, int(task_index))
        plan.robot_id = r.robot_id
        if start is not None:
            plan.start_state = start
        self._plans[plan_id] = plan
        coast_first = t_dep < imps[0][0]
        if coast_first:
            self._push(t_dep, _P_IMPULSE, r, "depart", (int(task_index), plan_id))
        for k, (ti, dv) in enumerate(imps):
            self._push(ti, _P_IMPULSE, r, "impulse",
                       (dv, k == 0 and not coast_first, int(task_index), plan_id, k))
        self._push(t_arrive, _P_ARRIVE, r, "arrive", (goal, arrive_mode, plan_id))

    def command_install(self, robot_id: int, strut_id: int, start_time_s: float,
                        duration_s: float, task_index: int = -1) -> None:
        """Install ``strut_id`` from ``start_time_s`` for ``duration_s`` (s): the robot must
        be held there by then (it may still be arriving: the start must not precede its
        committed arrival). Mode assembling during the installation, holding after it."""
        r = self._robot(robot_id)
        start = _finite_scalar("start_time_s", start_time_s)
        duration = _finite_scalar("duration_s", duration_s)
        if duration < 0:
            raise ValueError(f"duration_s: must be >= 0, got {duration}")
        if start < self._t:
            raise ValueError(f"start_time_s: {start} s is before now ({self._t} s)")
        if start < r.busy_until:
            raise ValueError(f"robot {r.robot_id}: busy until {r.busy_until:.3f} s, after "
                             f"start_time_s {start:.3f} s")
        if int(strut_id) < 0:
            raise ValueError(f"strut_id: must be >= 0, got {strut_id}")
        r.busy_until = start + duration
        self._push(start, _P_INSTALL_START, r, "install_start",
                   (int(strut_id), int(task_index), start + duration))
        self._push(start + duration, _P_INSTALL_END, r, "install_end", None)

    def command_hold(self, robot_id: int) -> list[Event]:
        """Station-keep now where the robot is. A transfer in progress or pending is
        aborted (its remaining impulses dropped, event ``"aborted"``); a coasting robot is
        stopped by an impulse ``-v`` (counted in the delta-v; with station keeping ``-v``
        of its estimate, dispersed, and it then holds its estimated position). Pending
        installations are cancelled; an installation in progress is finished, not torn off
        (the robot is at rest at its site already): the robot stays assembling until its
        end, then holds there, and every later action is cancelled. (Before, a hold sent on
        a state a few ms old -- a coordinator stopping the robots after a crash -- aborted
        an installation just begun, and the strut was installed again later.) Returns
        the events (also appended to :attr:`events`)."""
        r = self._robot(robot_id)
        out = []
        x = self._state_at(r, self._t)
        r.generation += 1                  # invalidates queued actions of this robot
        for plan_id in [p for p, plan in self._plans.items() if plan.robot_id == r.robot_id]:
            self._plans.pop(plan_id)
        if r.mode == Mode.ASSEMBLING and r.install_end > self._t:
            if r.busy_until > r.install_end:
                out.append(self._event(r, "aborted", x.copy(), strut_id=0,
                                       message="actions after the installation cancelled"))
            r.busy_until = r.install_end
            self._push(r.install_end, _P_INSTALL_END, r, "install_end", None)
            if self._keeper is not None:                # the generation cancelled its checks
                self._push(self._t, _P_GNC, r, "sk_check", r.hold_epoch)
            out.append(self._event(r, "hold", x.copy(),
                                   message=f"holding after the installation of strut "
                                           f"{r.strut} (ends at {r.install_end:.1f} s)"))
            self.events.extend(out)
            return out
        if r.busy_until > self._t:
            out.append(self._event(r, "aborted", x.copy(),
                                   message="pending transfer/installation cancelled"))
        was_coasting = r.mode == Mode.TRANSFERRING
        was_held = r.mode in _HELD
        r.mode = Mode.HOLDING
        r.busy_until = self._t
        r.strut = 0
        r.plan_id = 0
        if self._keeper is not None:
            est = self._dispersions.estimate(r.robot_id, x, self._t)
            if was_coasting:
                x = self._fire(r, self._t, -est[3:], "stop", out, message="stop burn of hold")
            self._start_hold(r, self._t, r.hold_point if was_held and r.hold_point is not None
                             else est[:3])
            out.append(self._event(r, "hold", x.copy(), estimate=est))
            self.events.extend(out)
            return out
        if was_coasting and np.any(x[3:] != 0):
            dv = -x[3:].copy()
            x[3:] = 0.0
            self._count(r, dv, "stop")
            out.append(self._event(r, "impulse", x.copy(), dv=dv, purpose="stop",
                                   commanded_dv=dv.copy(), message="stop burn of hold"))
        x[3:] = 0.0
        r.t_anchor, r.anchor = self._t, x
        out.append(self._event(r, "hold", x.copy()))
        self.events.extend(out)
        return out

    # ------------------------------------------------------------------ persistence
    def snapshot(self) -> dict:
        """The dynamic state (time, robots, queued actions, committed plans, the
        propagator's and the dispersions' states, the installed struts of the scene) as a
        picklable dict -- what a restarted
        simulator needs to continue exactly where this one was (see :meth:`restore`); the
        event log is not included."""
        import copy

        return {"t": self._t, "robots": copy.deepcopy(self._robots),
                "queue": list(self._queue), "seq": self._seq,
                "plans": copy.deepcopy(self._plans), "plan_seq": self._plan_seq,
                "propagator": self._prop.snapshot(),
                "dispersions": copy.deepcopy(self._dispersions),
                "scene": copy.deepcopy(self.scene.snapshot())}

    def restore(self, snap: dict) -> None:
        """Continue from a :meth:`snapshot` (same orbit and options as the one that took
        it): time, every robot (state, mode, pending impulses, arrivals, installations)."""
        self._t = _finite_scalar("t", snap["t"])
        self._robots = dict(snap["robots"])
        self._queue = list(snap["queue"])
        heapq.heapify(self._queue)
        self._seq = int(snap["seq"])
        self._plans = dict(snap.get("plans", {}))
        self._plan_seq = int(snap.get("plan_seq", 0))
        if "propagator" in snap:
            self._prop.restore(snap["propagator"])
        else:                             # a snapshot of an older version: robot anchors
            for r in self._robots.values():
                self._prop.set_state(r.robot_id, r.t_anchor, r.anchor)
        if "dispersions" in snap:
            self._dispersions = snap["dispersions"]
        if "scene" in snap:
            self.scene.restore(snap["scene"])

    # ------------------------------------------------------------------ stepping
    def step_to(self, t: float) -> list[Event]:
        """Advance all robots to time ``t`` (s since periapsis, >= :attr:`t`), applying
        the due actions in time order; returns the new events (also in :attr:`events`)."""
        t = _finite_scalar("t", t)
        if t < self._t:
            raise ValueError(f"t: {t} s is before the current time {self._t} s "
                             "(the simulation only moves forward)")
        new: list[Event] = []
        while self._queue and self._queue[0][0] <= t:
            ta, _p, _s, rid, gen, kind, data = heapq.heappop(self._queue)
            r = self._robots[rid]
            if gen != r.generation:
                continue                   # cancelled
            self._advance(r, ta)
            new.extend(self._apply(r, ta, kind, data))
        for r in self._robots.values():
            self._advance(r, t)
        self._t = t
        self.events.extend(new)
        return new

    # --------------------------------------------------------------- internals
    def _robot(self, robot_id) -> _Robot:
        try:
            return self._robots[int(robot_id)]
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"robot {robot_id!r}: unknown (known: {self.robot_ids})") from None

    def _push(self, t, prio, r: _Robot, kind, data):
        self._seq += 1
        heapq.heappush(self._queue, (t, prio, self._seq, r.robot_id, r.generation, kind, data))

    def _ideal_hold(self, r: _Robot) -> bool:
        """Held at rest by the idealization (no propagation, no station keeping)."""
        return self._keeper is None and r.mode in _HELD

    def _state_at(self, r: _Robot, t: float) -> np.ndarray:
        if self._ideal_hold(r):
            return r.anchor.copy()
        return self._prop.state(r.robot_id, t)

    def _advance(self, r: _Robot, t: float) -> None:
        """Move a flying robot's state to ``t`` (nonlinear and basilisk: integrate; STM:
        the anchor stays at the last impulse, the STM is exact from there)."""
        if not self._ideal_hold(r):
            self._prop.advance(r.robot_id, t)

    def _count(self, r: _Robot, dv: np.ndarray, purpose: str) -> None:
        cost = float(np.abs(dv).sum())
        r.dv_spent += cost
        r.impulses += 1
        r.dv_by_purpose = dict(r.dv_by_purpose or {})
        r.dv_by_purpose[purpose] = r.dv_by_purpose.get(purpose, 0.0) + cost

    def _fire(self, r: _Robot, t: float, dv_commanded, purpose: str, out: list,
              **kw) -> np.ndarray:
        """Execute a burn (dispersed when dispersions are on), count it, log it; returns
        the true state right after it."""
        commanded = np.array(dv_commanded, dtype=float)
        dv = self._dispersions.execute(r.robot_id, commanded)
        x = self._prop.apply_impulse(r.robot_id, t, dv)
        self._count(r, dv, purpose)
        out.append(self._event(r, "impulse", x.copy(), dv=dv.copy(), t=t, purpose=purpose,
                               commanded_dv=commanded, **kw))
        return x

    def _depart(self, r: _Robot, t: float, task: int, plan_id: int, out: list) -> None:
        """Leave the hold at ``t``: the plan's nominal trajectory starts here."""
        x = self._state_at(r, t)
        start_from = r.hold_point if r.hold_point is not None else x[:3]
        if self._ideal_hold(r):
            self._prop.set_state(r.robot_id, t, x)
        r.mode = Mode.TRANSFERRING
        r.strut = 0
        r.task = task
        r.hold_epoch += 1                   # ends the hold: its pending checks lapse
        r.plan_id = plan_id
        plan = self._plans.get(plan_id)
        if plan is not None and self._guidance is not None:
            start = plan.start_state if np.all(np.isfinite(plan.start_state)) \
                else np.r_[start_from, 0.0, 0.0, 0.0]
            plan.fly_nominal(self.orbit, start)
            plan.checkpoints = self._guidance.checkpoint_times(plan)
            for t_check in plan.checkpoints:
                self._push(t_check, _P_GNC, r, "guidance", plan_id)
        out.append(self._event(r, "departed", x.copy(), t=t))

    def _apply(self, r: _Robot, t: float, kind: str, data) -> list[Event]:
        out = []
        if kind == "depart":                 # leaves the hold: coasts from here on
            task, plan_id = data if isinstance(data, tuple) else (data, 0)
            self._depart(r, t, task, plan_id, out)
        elif kind == "impulse":
            dv, first, task, *rest = data    # (older snapshots: no plan id and index)
            plan = self._plans.get(rest[0]) if rest else None
            if first:
                self._depart(r, t, task, rest[0] if rest else 0, out)
            if plan is None:
                self._fire(r, t, dv, "planned", out)
            else:
                self._planned_burn(r, t, plan, rest[1], out)
        elif kind == "arrive":
            goal, arrive_mode, *plan_id = data
            if plan_id:
                self._plans.pop(plan_id[0], None)
            x = self._state_at(r, t)
            residual = float(np.linalg.norm(x[3:]))
            miss = float("nan") if goal is None else float(np.linalg.norm(x[:3] - goal[:3]))
            r.mode = arrive_mode
            r.plan_id = 0
            if self._keeper is not None:
                self._start_hold(r, t, x[:3] if goal is None else goal[:3])
            else:
                x[3:] = 0.0
                r.t_anchor, r.anchor = t, x
            out.append(self._event(r, "arrived", x.copy(), t=t, miss_m=miss,
                                   residual_mps=residual))
        elif kind == "install_start":
            self._install_start(r, t, data, out)
        elif kind == "install_retry":
            self._install_retry(r, t, data, out)
        elif kind == "install_end":
            self._install_end(r, t, data, out)
        elif kind == "sk_check":
            self._station_keeping_check(r, t, data, out)
        elif kind == "sk_end":
            self._station_keeping_end(r, t, data, out)
        elif kind == "guidance":
            self._guidance_check(r, t, data, out)
        return out

    def _guidance_check(self, r: _Robot, t: float, plan_id: int, out: list) -> None:
        """A checkpoint of the committed transfer ``plan_id`` (core/guidance.py)."""
        plan = self._plans.get(plan_id)
        if plan is None or r.plan_id != plan_id or r.mode != Mode.TRANSFERRING \
                or plan.off_plan:
            return
        x = self._state_at(r, t)
        est = self._dispersions.estimate(r.robot_id, x, t)
        k = plan.next_impulse(t)
        t_next = plan.impulse_times[k] if k is not None else plan.t_arrive
        decision = self._guidance.check(t, est, plan, self._compliance(r, t, t_next))
        if decision.kind == "blocked":
            retry = t + self._guidance.options.retry_interval_s
            later = [c for c in plan.checkpoints if c > t + 1e-9]
            if later and later[0] <= retry + 1e-9:
                pass                         # a checkpoint comes first anyway
            elif retry < t_next - self._guidance.options.min_time_to_go_s:
                plan.checkpoints = sorted(plan.checkpoints + [retry])
                self._push(retry, _P_GNC, r, "guidance", plan_id)
            elif not later and \
                    decision.predicted_miss_m > self._guidance.options.report_blocked_miss_m:
                # reported, but the plan is still flown closed loop: the robot is near it
                out.append(self._event(r, "off_plan", x, t=t, estimate=est,
                                       miss_m=decision.deviation_m, message=(
                                           "no compliant correction before the waypoint "
                                           f"(predicted miss {decision.predicted_miss_m:.2f}"
                                           f" m): {decision.reason}")))
            return
        if decision.kind == "off_plan":
            plan.off_plan = True
            out.append(self._event(r, "off_plan", x, t=t, estimate=est,
                                   miss_m=decision.deviation_m, message=decision.reason))
        elif decision.kind == "correct":
            plan.impulse_dvs[decision.k_next] = decision.dv_next
            for part in decision.burns_now:
                self._fire(r, t, part, "correction", out, estimate=est,
                           miss_m=decision.predicted_miss_m)

    def _planned_burn(self, r: _Robot, t: float, plan: GuidedTransfer, k: int,
                      out: list) -> None:
        """Planned impulse ``k`` of ``plan``; with guidance, closed loop: the correction the
        estimate asks for is fired with it (core/guidance.py ``at_impulse``)."""
        decision = None
        if self._guidance is not None and plan.nominal_pre and not plan.off_plan:
            x = self._state_at(r, t)
            est = self._dispersions.estimate(r.robot_id, x, t)
            t_next = plan.impulse_times[k + 1] if k + 1 < len(plan.impulse_times) else t
            decision = self._guidance.at_impulse(t, est, plan, k,
                                                 self._compliance(r, t, t_next))
            if decision.kind == "off_plan":
                plan.off_plan = True
                out.append(self._event(r, "off_plan", x, t=t, estimate=est,
                                       miss_m=decision.deviation_m, message=decision.reason))
        self._fire(r, t, plan.impulse_dvs[k], "planned", out)
        if decision is not None and decision.kind == "correct":
            if decision.k_next >= 0:
                plan.impulse_dvs[decision.k_next] = decision.dv_next
            for part in decision.burns_now:
                self._fire(r, t, part, "correction", out, estimate=est,
                           miss_m=decision.predicted_miss_m,
                           message=f"closed loop at planned burn {k}")

    # ------------------------------------------------------------------ the scene
    def _compliance(self, r: _Robot, t_from: float, t_to: float) -> Compliance:
        """The scene's compliance check for burns and arcs of robot ``r`` between
        ``t_from`` and ``t_to`` (s), with the other robots along their predicted tracks."""
        times = np.unique(np.r_[np.arange(t_from, t_to, _TRACK_STEP_S), t_to])
        others = [SphereKeepOut.along(times, self._predicted_positions(q, times),
                                      self.scene.robot.radius_m, f"robot_{q.robot_id}")
                  for q in self._robots.values() if q is not r]
        disp = self._dispersions.options
        if not disp.enabled:
            return self.scene.checker(others)
        # the robot checks its burns as commanded, from its estimate: margins of
        # _MARGIN_SIGMAS of its navigation error and of its pointing error (per axis: the
        # component towards a body is what matters)
        return self.scene.checker(others, _MARGIN_SIGMAS * disp.nav_position_sigma_m,
                                  _MARGIN_SIGMAS * disp.burn_pointing_sigma_rad)

    def _predicted_positions(self, q: _Robot, times: np.ndarray) -> np.ndarray:
        """Where robot ``q`` will be at ``times`` (s, from now; m, LVLH): its true state now,
        held where it is while it holds, flown on the STM with the burns of its committed
        plans, held again at their arrivals."""
        t0 = float(times[0])
        x = self._state_at(q, t0)
        burns = sorted((t_k, np.asarray(dv, dtype=float))
                       for plan in self._plans.values() if plan.robot_id == q.robot_id
                       for t_k, dv in zip(plan.impulse_times, plan.impulse_dvs) if t_k >= t0)
        arrivals = sorted(plan.t_arrive for plan in self._plans.values()
                          if plan.robot_id == q.robot_id and plan.t_arrive >= t0)
        held = q.mode in _HELD
        if held:
            x[3:] = 0.0
        out = np.empty((len(times), 3))
        t_state = t0
        for i, t in enumerate(times):
            while burns and burns[0][0] <= t:
                t_k, dv = burns.pop(0)
                if not held:
                    x = self.orbit.propagate(x, t_state, t_k)
                x[3:] = (0.0 if held else x[3:]) + dv
                held, t_state = False, t_k
            if arrivals and arrivals[0] <= t and not held:
                x = self.orbit.propagate(x, t_state, arrivals.pop(0))
                x[3:] = 0.0
                held = True
            out[i] = x[:3] if held else self.orbit.propagate(x, t_state, t)[:3]
        return out

    def _event(self, r: _Robot, kind: str, state, t: float | None = None, **kw) -> Event:
        kw.setdefault("task_index", r.task)
        kw.setdefault("strut_id", r.strut)
        return Event(t_s=self._t if t is None else t, robot_id=r.robot_id, kind=kind,
                     state=np.asarray(state, dtype=float), mode=r.mode, **kw)


__all__ = ["Event", "Mode", "RobotStatus", "Simulation", "SimulationOptions"]
