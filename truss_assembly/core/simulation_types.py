"""The simulation's data: robot modes, options, events, statuses, argument checks.

Frame and units: the target's LVLH/Hill frame (x radial outward, y along-track, z orbit
angular momentum), m, m/s; times in s since the target's periapsis passage. Used by
:mod:`truss_assembly.core.simulation` (which re-exports the public names).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from truss_assembly.core.dispersions import DispersionOptions
from truss_assembly.core.guidance import GuidanceOptions
from truss_assembly.core.propagators import PROPAGATORS
from truss_assembly.core.propagators.basilisk import BasiliskOptions
from truss_assembly.core.station_keeping import StationKeepingOptions


class Mode(IntEnum):
    """Robot mode; values equal ``RobotState.MODE_*``."""

    IDLE = 0            # at the depot, no task (held)
    TRANSFERRING = 1    # coasting between impulses of a committed trajectory
    ASSEMBLING = 2      # holding at a strut site, installing it
    HOLDING = 3         # station keeping (site or depot), waiting


_HELD = (Mode.IDLE, Mode.ASSEMBLING, Mode.HOLDING)


@dataclass(frozen=True)
class SimulationOptions:
    """Options of :class:`Simulation` (SI units).

    Attributes:
        propagator: ``"stm"`` (linear Yamanaka–Ankersen, exact for the linear model, fast),
            ``"nonlinear"`` (two-body truth, ``solve_ivp`` DOP853) or ``"basilisk"``
            (Basilisk spacecraft; core/propagators/basilisk.py).
        rtol: relative tolerance of the nonlinear integration (dimensionless).
        j2, drag: Earth's J2 and differential drag (basilisk only).
        basilisk: the Basilisk backend's options (orbit orientation, step, ballistic
            coefficients, atmosphere); None = defaults.
        holds: ``"ideal"`` (at rest, no drift, no propellant -- as always before),
            ``"station_keeping"`` (the dead-band controller, real burns) or ``"auto"``
            (ideal with ``stm``, station keeping with every other propagator: the cell's
            choice). Default ``"ideal"``: the stm and nonlinear simulations of before stay
            bit-identical.
        station_keeping, guidance, dispersions: options of those models (guidance and
            dispersions are off unless ``enabled``).
        site_tolerance_m: with station keeping, an installation starts and continues only
            while the robot is within this distance (m) of its hold point (0: unchecked).
        install_wait_s: with station keeping, an installation due while the robot is
            outside the site tolerance (or another robot installs) waits up to this long
            (s) for it, never past the robot's next committed action; 0: refused at once
            (core/simulation_holds.py).
    """

    propagator: str = "stm"
    rtol: float = 1e-11
    j2: bool = False
    drag: bool = False
    basilisk: BasiliskOptions | None = None
    holds: str = "ideal"
    station_keeping: StationKeepingOptions = field(default_factory=StationKeepingOptions)
    guidance: GuidanceOptions = field(default_factory=GuidanceOptions)
    dispersions: DispersionOptions = field(default_factory=DispersionOptions)
    site_tolerance_m: float = 0.0
    install_wait_s: float = 0.0

    def __post_init__(self):
        if self.propagator not in PROPAGATORS:
            raise ValueError(f"SimulationOptions.propagator: expected one of "
                             f"{', '.join(PROPAGATORS)}, got {self.propagator!r}")
        if not (math.isfinite(self.rtol) and 0 < self.rtol < 1e-3):
            raise ValueError(f"SimulationOptions.rtol: expected 0 < rtol < 1e-3, "
                             f"got {self.rtol!r}")
        if (self.j2 or self.drag) and self.propagator != "basilisk":
            raise ValueError("SimulationOptions: j2 and drag need propagator 'basilisk', "
                             f"got {self.propagator!r}")
        if self.holds not in ("ideal", "station_keeping", "auto"):
            raise ValueError("SimulationOptions.holds: expected 'ideal', 'station_keeping' "
                             f"or 'auto', got {self.holds!r}")
        for name in ("site_tolerance_m", "install_wait_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SimulationOptions.{name}: must be >= 0, got {value!r}")

    @property
    def station_kept(self) -> bool:
        """True when holds are flown by the station-keeping controller."""
        return self.holds == "station_keeping" or (self.holds == "auto"
                                                   and self.propagator != "stm")


@dataclass(frozen=True)
class Event:
    """Something that happened to a robot at ``t_s`` (s since periapsis).

    ``kind`` is one of ``"departed"`` (first impulse of a transfer; mode -> transferring),
    ``"impulse"`` (a burn ``dv``, m/s LVLH, was applied: the executed burn; its
    ``purpose`` is ``"planned"``, ``"correction"``, ``"station_keeping"`` or ``"stop"``,
    ``commanded_dv`` what was commanded before the dispersions), ``"arrived"`` (end of a
    transfer; ``miss_m`` = true distance to the commanded goal position, ``residual_mps``
    = speed left after the final burn, zeroed by an ideal hold), ``"hold"``
    (command_hold), ``"aborted"`` (a transfer or installation was cancelled),
    ``"install_interrupted"`` (the robot left the site tolerance while installing: not
    installed; ``miss_m`` the site error), ``"install_waiting"``
    (an installation is due but cannot start yet: ``message`` why, ``miss_m`` the true
    site error), ``"install_started"`` (``t_s`` the actual start; ``miss_m`` the site
    error then), ``"install_refused"`` (it could not start within its wait: not
    installed; ``miss_m``, ``message``), ``"install_done"`` (with station keeping
    ``miss_m`` = the largest true distance from the site during the installation, m),
    ``"off_plan"`` (guidance: the robot is too far from its committed trajectory, a
    correction would break a limit, or none is compliant with the scene before the
    waypoint; ``miss_m`` = the deviation, m; ``message`` why) and ``"off_station"``
    (station keeping found no compliant arc within the delta-v limit; once until it finds
    one again). ``state`` is the true robot state right after the event (m, m/s, LVLH);
    ``estimate`` the robot's navigation estimate where the event used one.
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
    purpose: str = ""
    commanded_dv: np.ndarray | None = None
    estimate: np.ndarray | None = None


@dataclass(frozen=True)
class RobotStatus:
    """Snapshot of one robot (fields match ``RobotState.msg``; state m, m/s LVLH).

    ``delta_v_spent_mps`` is the sum of ``||dv||_1`` of all impulses applied so far (the
    executed burns), ``delta_v_by_purpose_mps`` the same split by burn purpose.
    ``busy_until_s`` is the end time of the committed transfer or installation (``t_s``
    when idle), ``hold_position`` the held position (the station-keeping hold point; NaN
    while transferring).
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
    delta_v_by_purpose_mps: dict = field(default_factory=dict)


# priority of simultaneous actions of one robot
# Order of actions due at the same instant: an installation ending at t frees the robot
# for a departure burn at the same t; a final burn at t_arrive precedes the arrival; an
# installation starts after the arrival it waits for.
# Checks of guidance and station keeping come last: they see the state after the burns.
_P_INSTALL_END, _P_IMPULSE, _P_ARRIVE, _P_INSTALL_START, _P_GNC = 0, 1, 2, 3, 4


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
    # station keeping (class-level defaults: snapshots of older versions lack them)
    hold_point: np.ndarray | None = None    # m, LVLH point a station-kept hold keeps
    hold_epoch: int = 0             # increments when a hold starts or ends: cancels checks
    hop_until: float = -math.inf    # s, end of the station-keeping return in flight
    coast_id: int = 0               # the station-keeping arc in flight (cancels older ends)
    coast: object = None            # that arc (station_keeping.Coast), None: none
    off_station: bool = False       # the last station-keeping plan found no compliant arc
    install_wait: tuple | None = None   # a waiting installation: (strut, task, duration,
                                        # deadline, due time)
    install_max_error: float = float("nan")  # m, largest distance from the site so far
    plan_id: int = 0                # the committed transfer being flown (0: none)
    dv_by_purpose: dict | None = None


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


__all__ = ["Event", "Mode", "RobotStatus", "SimulationOptions"]
