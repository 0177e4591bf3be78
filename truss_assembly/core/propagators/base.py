"""The propagator interface: relative motion of N robots about one target orbit.

Frame and units, for every method of every backend: relative states
``[x, y, z, vx, vy, vz]`` in m and m/s in the **target's LVLH/Hill frame** (x radial
outward, y along-track, z along the target orbit's angular momentum; velocities are time
derivatives taken in the rotating frame); times ``t`` in s since the target's periapsis
passage (simulation time); impulses ``dv`` in m/s, LVLH components, instantaneous.

A propagator holds, for each robot, its state at an epoch (the time it was last set,
burned or advanced). Time only moves forward: a query or an update at a time earlier than
the robot's epoch (for Basilisk: the simulation's time) raises ``ValueError``.

Backends (``core/propagators/``): :mod:`~.stm` (the linear Yamanaka-Ankersen STM of
``core.dynamics``, exact for the model the planners plan on), :mod:`~.nonlinear` (two-body
truth, ``dynamics.propagate_nonlinear``) and :mod:`~.basilisk` (the target and every robot
as Basilisk spacecraft, point-mass Earth with optional J2 and differential drag).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from truss_assembly.core.dynamics import Orbit


class RelativePropagator(ABC):
    """Relative LVLH states of N robots about the target ``orbit`` (module docstring).

    Subclasses implement :meth:`set_state`, :meth:`state`, :meth:`advance`,
    :meth:`epoch`, :meth:`snapshot` and :meth:`restore`; :meth:`apply_impulse` and
    :meth:`advance_all` have generic implementations on top of them.
    """

    name: ClassVar[str] = ""

    def __init__(self, orbit: Orbit):
        if not isinstance(orbit, Orbit):
            raise ValueError(f"{type(self).__name__}: orbit must be an Orbit, "
                             f"got {type(orbit).__name__}")
        self.orbit = orbit

    @property
    @abstractmethod
    def robot_ids(self) -> list[int]:
        """The robots known, sorted."""

    @abstractmethod
    def set_state(self, robot_id: int, t: float, state) -> None:
        """The robot is at ``state`` (6,) (m, m/s, LVLH) at ``t`` (s); adds it if new."""

    @abstractmethod
    def state(self, robot_id: int, t: float) -> np.ndarray:
        """The robot's state (6,) (m, m/s, LVLH) at ``t`` >= its epoch (a new array).

        The stateless backends leave the robot's epoch where it was; Basilisk steps its
        simulation (every spacecraft) to ``t``."""

    @abstractmethod
    def advance(self, robot_id: int, t: float) -> None:
        """Move the robot's epoch to ``t`` (s) (a no-op for the STM, which stays exact
        from the last impulse; the numerical backends integrate to ``t``)."""

    @abstractmethod
    def epoch(self, robot_id: int) -> float:
        """Time (s since periapsis) of the robot's stored state."""

    @abstractmethod
    def snapshot(self) -> dict:
        """Everything needed to continue exactly from here, as picklable plain data."""

    @abstractmethod
    def restore(self, snap: dict) -> None:
        """Continue from a :meth:`snapshot` of a propagator of the same kind and orbit."""

    def apply_impulse(self, robot_id: int, t: float, dv) -> np.ndarray:
        """Apply impulse ``dv`` (3,) (m/s, LVLH) at ``t`` (s): the velocity jumps by ``dv``,
        the position is continuous. Returns the state (6,) right after the burn."""
        x = self.state(robot_id, t)
        x[3:] += np.asarray(dv, dtype=float)
        self.set_state(robot_id, t, x)
        return x

    def advance_all(self, t: float) -> None:
        """:meth:`advance` every robot to ``t`` (s)."""
        for robot_id in self.robot_ids:
            self.advance(robot_id, t)

    def states(self, t: float) -> dict[int, np.ndarray]:
        """Every robot's state (6,) (m, m/s, LVLH) at ``t`` (s), by id."""
        return {robot_id: self.state(robot_id, t) for robot_id in self.robot_ids}


def check_state(name: str, value) -> np.ndarray:
    """A finite (6,) float state (a new array) or ValueError."""
    x = np.array(value, dtype=float)
    if x.shape != (6,) or not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: expected 6 finite values [x y z vx vy vz] (m, m/s, LVLH), "
                         f"got {value!r}")
    return x


class AnchoredPropagator(RelativePropagator):
    """Base of the stateless backends: each robot is an anchor ``(t_anchor, state)`` and
    every state is computed from it by :meth:`_propagate` (one robot, ``t >= t_anchor``)."""

    def __init__(self, orbit: Orbit):
        super().__init__(orbit)
        self._anchors: dict[int, tuple[float, np.ndarray]] = {}

    @property
    def robot_ids(self) -> list[int]:
        return sorted(self._anchors)

    def _anchor(self, robot_id: int) -> tuple[float, np.ndarray]:
        try:
            return self._anchors[robot_id]
        except KeyError:
            raise ValueError(f"robot {robot_id!r}: unknown to the propagator "
                             f"(known: {self.robot_ids})") from None

    def set_state(self, robot_id: int, t: float, state) -> None:
        self._anchors[int(robot_id)] = (float(t), check_state("state", state))

    def epoch(self, robot_id: int) -> float:
        return self._anchor(robot_id)[0]

    def state(self, robot_id: int, t: float) -> np.ndarray:
        t_anchor, anchor = self._anchor(robot_id)
        if t == t_anchor:
            return anchor.copy()
        if t < t_anchor:
            raise ValueError(f"robot {robot_id}: t = {t} s is before its epoch "
                             f"{t_anchor} s (time only moves forward)")
        return self._propagate(anchor, t_anchor, float(t))

    @abstractmethod
    def _propagate(self, anchor: np.ndarray, t_anchor: float, t: float) -> np.ndarray:
        """State (6,) at ``t`` of the robot at ``anchor`` (6,) at ``t_anchor`` (s)."""

    def snapshot(self) -> dict:
        return {"anchors": {r: (t, x.copy()) for r, (t, x) in self._anchors.items()}}

    def restore(self, snap: dict) -> None:
        self._anchors = {int(r): (float(t), check_state("anchor", x))
                         for r, (t, x) in snap["anchors"].items()}
