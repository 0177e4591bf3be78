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

Motion models:

* **transferring** (coasting between impulses): propagated exactly by the linear
  Yamanaka–Ankersen STM from the last impulse (``propagator="stm"``, default), or by the
  nonlinear two-body truth :func:`~truss_assembly.core.dynamics.propagate_nonlinear`
  (``propagator="nonlinear"``, integrated tick to tick);
* **holding / assembling / idle**: the robot stays at its hold position with zero relative
  velocity, without drift. This is an *idealization* of closed-loop station keeping (a
  point at rest in LVLH is not a natural motion on an elliptical orbit); the station
  keeping propellant is not modelled and not counted. Entering a hold from a coasting
  state zeroes the velocity: on arrival the residual velocity after the final burn is
  reported in the event (a good plan leaves ~0); :meth:`command_hold` during a transfer is
  an emergency stop whose burn ``-v`` *is* counted as an impulse.

Mode numbers equal ``truss_assembly_interfaces/RobotState`` ``MODE_*``.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from truss_assembly.core.dynamics import Orbit, propagate_nonlinear


class Mode(IntEnum):
    """Robot mode; values equal ``RobotState.MODE_*``."""

    IDLE = 0            # at the depot, no task (held)
    TRANSFERRING = 1    # coasting between impulses of a committed trajectory
    ASSEMBLING = 2      # holding at a strut site, installing it
    HOLDING = 3         # station keeping (site or depot), waiting


_HELD = (Mode.IDLE, Mode.ASSEMBLING, Mode.HOLDING)


@dataclass(frozen=True)
class SimulationOptions:
    """Options of :class:`Simulation`.

    Attributes:
        propagator: ``"stm"`` (linear Yamanaka–Ankersen, exact for the linear model, fast)
            or ``"nonlinear"`` (two-body truth, ``solve_ivp`` DOP853).
        rtol: relative tolerance of the nonlinear integration (dimensionless).
    """

    propagator: str = "stm"
    rtol: float = 1e-11

    def __post_init__(self):
        if self.propagator not in ("stm", "nonlinear"):
            raise ValueError(f"SimulationOptions.propagator: expected 'stm' or 'nonlinear', "
                             f"got {self.propagator!r}")
        if not (math.isfinite(self.rtol) and 0 < self.rtol < 1e-3):
            raise ValueError(f"SimulationOptions.rtol: expected 0 < rtol < 1e-3, "
                             f"got {self.rtol!r}")


@dataclass(frozen=True)
class Event:
    """Something that happened to a robot at ``t_s`` (s since periapsis).

    ``kind`` is one of ``"departed"`` (first impulse of a transfer; mode -> transferring),
    ``"impulse"`` (a burn ``dv``, m/s LVLH, was applied), ``"arrived"`` (end of a transfer;
    ``miss_m`` = distance to the commanded goal position, ``residual_mps`` = speed left
    after the final burn, zeroed by the hold), ``"hold"`` (command_hold),
    ``"aborted"`` (a transfer was cancelled), ``"install_started"``, ``"install_done"``.
    ``state`` is the robot state right after the event (m, m/s, LVLH).
    """

    t_s: float
    robot_id: int
    kind: str
    state: np.ndarray
    mode: Mode
    dv: np.ndarray = field(default_factory=lambda: np.zeros(3))
    task_index: int = -1
    strut_id: int = 0
    miss_m: float = float("nan")
    residual_mps: float = float("nan")
    message: str = ""


@dataclass(frozen=True)
class RobotStatus:
    """Snapshot of one robot (fields match ``RobotState.msg``; state m, m/s LVLH).

    ``delta_v_spent_mps`` is the sum of ``||dv||_1`` of all impulses applied so far.
    ``busy_until_s`` is the end time of the committed transfer or installation (``t_s``
    when idle), ``hold_position`` the held position (NaN while transferring).
    """

    robot_id: int
    t_s: float
    mode: Mode
    state: np.ndarray
    current_task: int
    current_strut: int
    delta_v_spent_mps: float
    impulses_applied: int
    busy_until_s: float
    hold_position: np.ndarray


# priority of simultaneous actions of one robot
# Order of actions due at the same instant: an installation ending at t frees the robot
# for a departure burn at the same t; a final burn at t_arrive precedes the arrival; an
# installation starts after the arrival it waits for.
_P_INSTALL_END, _P_IMPULSE, _P_ARRIVE, _P_INSTALL_START = 0, 1, 2, 3


@dataclass
class _Robot:
    robot_id: int
    mode: Mode
    t_anchor: float                 # s, epoch of `anchor`
    anchor: np.ndarray              # state at t_anchor (coasting) or held state
    task: int = -1
    strut: int = 0
    dv_spent: float = 0.0
    impulses: int = 0
    busy_until: float = -math.inf
    generation: int = 0             # increments on command_hold: cancels queued actions
    install_end: float = -math.inf  # s, end of the installation in progress


class Simulation:
    """Robots in the target's LVLH frame (x radial out, y along-track, z orbit normal; SI).

    ``Simulation(orbit, options, t0)`` starts at ``t0`` (s since periapsis) with no
    robots. Typical use (a ROS node does the same on each tick)::

        sim = Simulation(Orbit(7.0e6, 0.1))
        sim.add_robot(1, [0, -50, 0, 0, 0, 0])                  # held at the depot
        sim.command_transfer(1, impulses=[(t1, dv1), (t2, dv2)], t_arrive=t2,
                             goal_state=goal, task_index=0)
        events = sim.step_to(t)                                  # any later time
        sim.status(1).state
    """

    def __init__(self, orbit: Orbit, options: SimulationOptions | None = None,
                 t0: float = 0.0):
        if not isinstance(orbit, Orbit):
            raise ValueError(f"Simulation: orbit must be an Orbit, got {type(orbit).__name__}")
        self.orbit = orbit
        self.options = options or SimulationOptions()
        self._t = _finite_scalar("t0", t0)
        self._robots: dict[int, _Robot] = {}
        self._queue: list[tuple] = []      # (t, priority, seq, robot_id, generation, kind, data)
        self._seq = 0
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
        self._robots[robot_id] = _Robot(robot_id, mode, self._t, x, busy_until=self._t)

    def state(self, robot_id: int) -> np.ndarray:
        """Current state (6,) of a robot (a copy; m, m/s, LVLH)."""
        return self._state_at(self._robot(robot_id), self._t)

    def status(self, robot_id: int) -> RobotStatus:
        """Snapshot of a robot at the current time."""
        r = self._robot(robot_id)
        held = r.mode in _HELD
        return RobotStatus(
            robot_id=r.robot_id, t_s=self._t, mode=r.mode, state=self.state(robot_id),
            current_task=r.task, current_strut=r.strut, delta_v_spent_mps=r.dv_spent,
            impulses_applied=r.impulses, busy_until_s=max(r.busy_until, self._t),
            hold_position=r.anchor[:3].copy() if held else np.full(3, np.nan))

    def statuses(self) -> list[RobotStatus]:
        """Snapshots of all robots, by id."""
        return [self.status(i) for i in self.robot_ids]

    # ---------------------------------------------------------------- commands
    def command_transfer(self, robot_id: int, impulses: Iterable, t_arrive: float,
                         goal_state=None, task_index: int = -1,
                         arrive_mode: Mode = Mode.HOLDING,
                         t_depart: float | None = None) -> None:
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
        distance to ``goal_state[:3]`` when given). Raises ValueError for bad arguments or a
        departure before the end of the robot's committed transfer or installation
        (``busy_until_s``).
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
        r.busy_until = t_arrive
        coast_first = t_dep < imps[0][0]
        if coast_first:
            self._push(t_dep, _P_IMPULSE, r, "depart", int(task_index))
        for k, (ti, dv) in enumerate(imps):
            self._push(ti, _P_IMPULSE, r, "impulse",
                       (dv, k == 0 and not coast_first, int(task_index)))
        self._push(t_arrive, _P_ARRIVE, r, "arrive", (goal, arrive_mode))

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
        self._push(start, _P_INSTALL_START, r, "install_start", (int(strut_id),
                                                                 int(task_index),
                                                                 start + duration))
        self._push(start + duration, _P_INSTALL_END, r, "install_end", None)

    def command_hold(self, robot_id: int) -> list[Event]:
        """Station-keep now where the robot is. A transfer in progress or pending is
        aborted (its remaining impulses dropped, event ``"aborted"``); a coasting robot is
        stopped by an impulse ``-v`` (counted in the delta-v). Pending installations are
        cancelled; an installation in progress is finished, not torn off (the robot is
        at rest at its site already): the robot stays assembling until its end, then
        holds there, and every later action is cancelled. (Before, a hold sent on a
        state a few ms old -- a coordinator stopping the robots after a crash -- aborted
        an installation just begun, and the strut was installed again later.) Returns
        the events (also appended to :attr:`events`)."""
        r = self._robot(robot_id)
        out = []
        x = self._state_at(r, self._t)
        r.generation += 1                  # invalidates queued actions of this robot
        if r.mode == Mode.ASSEMBLING and r.install_end > self._t:
            if r.busy_until > r.install_end:
                out.append(self._event(r, "aborted", x.copy(), strut_id=0,
                                       message="actions after the installation cancelled"))
            r.busy_until = r.install_end
            self._push(r.install_end, _P_INSTALL_END, r, "install_end", None)
            out.append(self._event(r, "hold", x.copy(),
                                   message=f"holding after the installation of strut "
                                           f"{r.strut} (ends at {r.install_end:.1f} s)"))
            self.events.extend(out)
            return out
        if r.busy_until > self._t:
            out.append(self._event(r, "aborted", x.copy(),
                                   message="pending transfer/installation cancelled"))
        was_coasting = r.mode == Mode.TRANSFERRING
        r.mode = Mode.HOLDING
        r.busy_until = self._t
        r.strut = 0
        if was_coasting and np.any(x[3:] != 0):
            dv = -x[3:].copy()
            x[3:] = 0.0
            r.dv_spent += float(np.abs(dv).sum())
            r.impulses += 1
            out.append(self._event(r, "impulse", x.copy(), dv=dv, message="stop burn of hold"))
        x[3:] = 0.0
        r.t_anchor, r.anchor = self._t, x
        out.append(self._event(r, "hold", x.copy()))
        self.events.extend(out)
        return out

    # ------------------------------------------------------------------ persistence
    def snapshot(self) -> dict:
        """The dynamic state (time, robots, queued actions) as a picklable dict -- what a
        restarted simulator needs to continue exactly where this one was (see
        :meth:`restore`); the event log is not included."""
        import copy

        return {"t": self._t, "robots": copy.deepcopy(self._robots),
                "queue": list(self._queue), "seq": self._seq}

    def restore(self, snap: dict) -> None:
        """Continue from a :meth:`snapshot` (same orbit and options as the one that took
        it): time, every robot (state, mode, pending impulses, arrivals, installations)."""
        self._t = _finite_scalar("t", snap["t"])
        self._robots = dict(snap["robots"])
        self._queue = list(snap["queue"])
        heapq.heapify(self._queue)
        self._seq = int(snap["seq"])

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

    def _state_at(self, r: _Robot, t: float) -> np.ndarray:
        if r.mode in _HELD or t == r.t_anchor:
            return r.anchor.copy()
        if self.options.propagator == "stm":
            return self.orbit.propagate(r.anchor, r.t_anchor, t)
        return propagate_nonlinear(self.orbit, r.anchor, r.t_anchor, [t],
                                   rtol=self.options.rtol)[0]

    def _advance(self, r: _Robot, t: float) -> None:
        """Move a coasting robot's anchor to ``t`` (nonlinear: always; STM: the anchor
        stays at the last impulse, the STM is exact from there)."""
        if r.mode in _HELD or t == r.t_anchor:
            return
        if self.options.propagator == "nonlinear":
            r.anchor = self._state_at(r, t)
            r.t_anchor = t

    def _rebase(self, r: _Robot, t: float) -> np.ndarray:
        x = self._state_at(r, t)
        r.t_anchor, r.anchor = t, x
        return x

    def _apply(self, r: _Robot, t: float, kind: str, data) -> list[Event]:
        out = []
        if kind == "depart":                 # leaves the hold: coasts from here on
            x = self._rebase(r, t)
            r.mode = Mode.TRANSFERRING
            r.strut = 0
            r.task = data
            out.append(self._event(r, "departed", x.copy(), t=t))
        elif kind == "impulse":
            dv, first, task = data
            x = self._rebase(r, t)
            if first:
                r.mode = Mode.TRANSFERRING
                r.strut = 0
                r.task = task
                out.append(self._event(r, "departed", x.copy(), t=t))
            x[3:] += dv
            r.dv_spent += float(np.abs(dv).sum())
            r.impulses += 1
            out.append(self._event(r, "impulse", x.copy(), dv=dv.copy(), t=t))
        elif kind == "arrive":
            goal, arrive_mode = data
            x = self._rebase(r, t)
            residual = float(np.linalg.norm(x[3:]))
            miss = float("nan") if goal is None else float(np.linalg.norm(x[:3] - goal[:3]))
            x[3:] = 0.0
            r.mode = arrive_mode
            out.append(self._event(r, "arrived", x.copy(), t=t, miss_m=miss,
                                   residual_mps=residual))
        elif kind == "install_start":
            # (a snapshot of an older version has no end: unknown, so a hold then
            # cancels the installation as that version did, never waits forever)
            strut, task, *end = data
            r.install_end = end[0] if end else -math.inf
            if r.mode not in _HELD:
                x = self._state_at(r, t)
                out.append(self._event(r, "aborted", x, t=t, strut_id=strut,
                                       message="install not started: robot not holding"))
                return out
            r.mode = Mode.ASSEMBLING
            r.strut = strut
            if task >= 0:
                r.task = task
            out.append(self._event(r, "install_started", r.anchor.copy(), t=t))
        elif kind == "install_end":
            if r.mode == Mode.ASSEMBLING:
                out.append(self._event(r, "install_done", r.anchor.copy(), t=t))
                r.mode = Mode.HOLDING
                r.strut = 0
        return out

    def _event(self, r: _Robot, kind: str, state, t: float | None = None, **kw) -> Event:
        kw.setdefault("task_index", r.task)
        kw.setdefault("strut_id", r.strut)
        return Event(t_s=self._t if t is None else t, robot_id=r.robot_id, kind=kind,
                     state=np.asarray(state, dtype=float), mode=r.mode, **kw)


# ------------------------------------------------------------------ validation
def _finite_scalar(name: str, v) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {v!r}") from None
    if not math.isfinite(f):
        raise ValueError(f"{name}: must be finite, got {v!r}")
    return f


def _state(name: str, v) -> np.ndarray:
    x = np.array(v, dtype=float)
    if x.shape != (6,):
        raise ValueError(f"{name}: expected 6 values [x y z vx vy vz], got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: must be finite, got {x.tolist()}")
    return x


def _robot_id(v) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ValueError(f"robot_id: expected an integer >= 1, got {v!r}")
    return int(v)


def _impulses(impulses: Iterable) -> list[tuple[float, np.ndarray]]:
    out = []
    for k, item in enumerate(impulses):
        if hasattr(item, "t_s") and hasattr(item, "dv"):
            ti, dv = item.t_s, item.dv
        else:
            try:
                ti, dv = item
            except (TypeError, ValueError):
                raise ValueError(f"impulses[{k}]: expected (t_s, dv[3]), got {item!r}") \
                    from None
        ti = _finite_scalar(f"impulses[{k}].t_s", ti)
        dv = np.array(dv, dtype=float)
        if dv.shape != (3,) or not np.all(np.isfinite(dv)):
            raise ValueError(f"impulses[{k}].dv: expected 3 finite values (m/s, LVLH), "
                             f"got {dv!r}")
        out.append((ti, dv))
    out.sort(key=lambda it: it[0])
    return out


__all__ = ["Event", "Mode", "RobotStatus", "Simulation", "SimulationOptions"]
