"""Dispersions: execution errors of burns and errors of the robots' navigation.

Frame and units: burns ``dv`` in m/s, LVLH components (x radial out, y along-track, z orbit
normal; the thrusters are taken as aligned with LVLH); states ``[x y z vx vy vz]`` in m,
m/s, LVLH.

Models (all 1 sigma, independent, Gaussian; docs/execution.md):

* **minimum impulse bit** (``min_impulse_bit_mps``, MIB): the thrusters fire in whole
  impulse bits along each LVLH axis, so each component of a commanded burn is rounded to
  the nearest multiple of the MIB (a component below half a bit is not fired at all);
* **magnitude**: the executed burn is ``(1 + eps) dv`` with ``eps ~ N(0, burn_magnitude_sigma)``
  (a fraction);
* **pointing**: the executed direction is tilted by a small rotation whose two components
  perpendicular to ``dv`` are each ``N(0, burn_pointing_sigma_rad)`` (so the tilt angle is
  Rayleigh distributed, mean sigma sqrt(pi/2));
* **navigation**: what a robot believes about its own state = truth + the error of its
  navigation filter. The error is modelled as the output of a filter, not as raw sensor
  noise: each of the six axes is an independent first-order Gauss-Markov process (an
  Ornstein-Uhlenbeck process) with correlation time ``nav_correlation_s`` (tau) and
  steady-state 1 sigma ``nav_position_sigma_m`` (position axes) and
  ``nav_velocity_sigma_mps`` (velocity axes): ``e(t + h) = phi e(t) + sigma sqrt(1 - phi^2)
  w``, ``phi = exp(-h / tau)``, ``w ~ N(0, 1)``, started from its stationary distribution;
  sampled on a grid of step ``h = min(1 s, tau / 10)`` and linearly interpolated between
  grid points (so the error is a function of time, whoever asks and however often). With
  ``nav_correlation_s = 0`` the error is white: drawn afresh at every estimate (as a raw
  measurement would be).

Why a correlated error (docs/execution.md): the estimate a GNC system flies on comes out of
a navigation filter, whose error wanders slowly instead of jumping at every call. A white
error drawn at every check makes a dead-band controller chase noise that no real
filter output has. The default tau = 50 s is ``nav_position_sigma_m /
nav_velocity_sigma_mps`` for the issue's 5 cm and 1 mm/s: for a steady-state Kalman filter
of position and velocity (white-acceleration model, position fixes) the error is a
second-order process of natural frequency ``omega`` with ``sigma_r / sigma_v = 1 /
omega``, so ``1 / omega`` -- the filter's memory -- is what those two sigmas imply. (The
model keeps the axes and the position and velocity errors independent; a real filter's
position and velocity errors are correlated, coefficient ~0.7 for that filter.)

Randomness: only ``np.random.default_rng`` generators. :class:`Dispersions` gives each robot
independent streams seeded by ``(seed, robot_id, stream)``: its burns, its navigation
error, and (white noise only) the estimates published for observers -- so what one robot
flies does not depend on another robot's events, nor on how often the estimate is
published. A correlated navigation error is one process per robot: the estimate its GNC
flies on is the one it publishes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_BURN, _GNC, _PUBLISHED = 0, 1, 2
_NAV_GRID_MAX_S = 1.0        # s, longest grid step of a correlated navigation error
_NAV_HISTORY = 2048          # grid points of a correlated error kept for late queries


@dataclass(frozen=True)
class DispersionOptions:
    """Burn and navigation errors (module docstring); ``enabled = False``: none at all.

    Attributes:
        enabled: apply the dispersions below.
        burn_magnitude_sigma: 1 sigma of the burn magnitude error (fraction, 0.02 = 2 %).
        burn_pointing_sigma_rad: 1 sigma of each perpendicular pointing error (rad).
        min_impulse_bit_mps: burn quantum per LVLH axis (m/s; 0 = continuous).
        nav_position_sigma_m: 1 sigma of each position axis of the estimate (m).
        nav_velocity_sigma_mps: 1 sigma of each velocity axis of the estimate (m/s).
        nav_correlation_s: correlation time (s) of the navigation error (first-order
            Gauss-Markov per axis; 0 = white noise drawn at every estimate). Default 50 s
            = 5 cm / 1 mm/s (module docstring).
        seed: seed of every draw (int >= 0).
    """

    enabled: bool = False
    burn_magnitude_sigma: float = 0.0
    burn_pointing_sigma_rad: float = 0.0
    min_impulse_bit_mps: float = 0.0
    nav_position_sigma_m: float = 0.0
    nav_velocity_sigma_mps: float = 0.0
    nav_correlation_s: float = 50.0
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.enabled, (bool, np.bool_)):
            raise ValueError(f"DispersionOptions.enabled: expected a bool, got {self.enabled!r}")
        for name in ("burn_magnitude_sigma", "burn_pointing_sigma_rad", "min_impulse_bit_mps",
                     "nav_position_sigma_m", "nav_velocity_sigma_mps",
                     "nav_correlation_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"DispersionOptions.{name}: must be a number >= 0, "
                                 f"got {value!r}")
        if self.burn_magnitude_sigma >= 0.5:
            raise ValueError("DispersionOptions.burn_magnitude_sigma: a fraction < 0.5, got "
                             f"{self.burn_magnitude_sigma!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise ValueError(f"DispersionOptions.seed: expected an integer >= 0, "
                             f"got {self.seed!r}")

    @classmethod
    def from_mapping(cls, values: dict) -> DispersionOptions:
        """From the ``dispersions:`` mapping of config/cell.yaml (same names)."""
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"dispersions: unknown keys {unknown} (known: {sorted(known)})")
        return cls(**values)

    def as_dict(self) -> dict:
        """The settings as plain data (e.g. for a run's summary)."""
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


def quantise_burn(dv, min_impulse_bit_mps: float) -> np.ndarray:
    """``dv`` (3,) (m/s, LVLH) with each component rounded to a multiple of the minimum
    impulse bit (m/s); unchanged when the bit is 0."""
    dv = np.asarray(dv, dtype=float)
    if min_impulse_bit_mps <= 0:
        return dv.copy()
    return np.round(dv / min_impulse_bit_mps) * min_impulse_bit_mps


def disperse_burn(dv, options: DispersionOptions, rng: np.random.Generator) -> np.ndarray:
    """The burn (3,) (m/s, LVLH) executed for the command ``dv``: quantised to the minimum
    impulse bit, then magnitude and pointing errors (module docstring) drawn from ``rng``.
    Always draws three numbers (so a stream stays aligned), even for a zero burn."""
    dv = quantise_burn(dv, options.min_impulse_bit_mps)
    eps, tilt_a, tilt_b = rng.standard_normal(3)
    norm = float(np.linalg.norm(dv))
    if norm == 0.0:
        return dv
    u = dv / norm
    # two unit vectors perpendicular to the burn direction
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    tilt = options.burn_pointing_sigma_rad * np.array([tilt_a, tilt_b])
    angle = float(np.hypot(*tilt))
    if angle > 0.0:
        axis = (tilt[0] * e1 + tilt[1] * e2) / angle     # tilt u towards this direction
        u = math.cos(angle) * u + math.sin(angle) * axis
    return (1.0 + options.burn_magnitude_sigma * eps) * norm * u


def navigation_estimate(state, options: DispersionOptions,
                        rng: np.random.Generator) -> np.ndarray:
    """Estimate (6,) of the true ``state`` (6,) (m, m/s, LVLH) with a *white* error of the
    configured sigmas (module docstring), drawn from ``rng`` (six numbers)."""
    noise = rng.standard_normal(6)
    return np.asarray(state, dtype=float) + _nav_sigmas(options) * noise


def _nav_sigmas(options: DispersionOptions) -> np.ndarray:
    return np.r_[np.full(3, options.nav_position_sigma_m),
                 np.full(3, options.nav_velocity_sigma_mps)]


class GaussMarkovError:
    """A correlated navigation error (6,) (m, m/s, LVLH axes) as a function of time: six
    independent first-order Gauss-Markov processes of correlation time ``tau`` (s) and
    steady-state sigmas ``sigmas`` (6,), on a grid of step ``step`` (s), linearly
    interpolated (module docstring). Grid values are drawn from ``rng`` in time order, as
    far as the latest time asked; the last ``_NAV_HISTORY`` of them are kept, so a time
    up to that many steps before the latest one asked is answered from the same path
    (an older one gets the oldest kept value)."""

    def __init__(self, sigmas, tau: float, rng: np.random.Generator):
        self.sigmas = np.asarray(sigmas, dtype=float)
        self.tau = float(tau)
        self.step = min(_NAV_GRID_MAX_S, self.tau / 10.0)
        self.phi = math.exp(-self.step / self.tau)
        self._innovation = self.sigmas * math.sqrt(1.0 - self.phi * self.phi)
        self._rng = rng
        self._first = 0                     # grid index of values[0]
        self._values: list[np.ndarray] = []

    def _extend_to(self, index: int) -> None:
        if not self._values:
            self._first = index
            self._values.append(self.sigmas * self._rng.standard_normal(6))  # stationary
        missing = self._first + len(self._values) - 1 - index
        if missing < 0:
            # e[k+1] = phi e[k] + innovation w[k]: a first-order recursive filter
            # imported here: scipy.signal costs every node process ~1 s of CPU at start-up
            # (each reads the cell's dispersions) and only a dispersed run filters
            from scipy.signal import lfilter

            noise = self._innovation * self._rng.standard_normal((-missing, 6))
            block, _ = lfilter([1.0], [1.0, -self.phi], noise, axis=0,
                               zi=(self.phi * self._values[-1])[None, :])
            self._values.extend(block)
        if len(self._values) > 2 * _NAV_HISTORY:
            drop = len(self._values) - _NAV_HISTORY
            del self._values[:drop]
            self._first += drop

    def at(self, t: float) -> np.ndarray:
        """The error (6,) at time ``t`` (s)."""
        position = float(t) / self.step
        index = math.floor(position)
        self._extend_to(index + 1)
        k = index - self._first
        if k < 0:
            return self._values[0].copy()
        frac = position - index
        return (1.0 - frac) * self._values[k] + frac * self._values[k + 1]


class Dispersions:
    """Per-robot streams of burn and navigation errors (module docstring).

    ``execute(robot_id, dv)``: the burn flown for a commanded one; ``estimate(robot_id,
    state, t)``: the estimate of ``state`` at time ``t`` (s) the robot's guidance and
    station keeping use; ``published_estimate(robot_id, state, t)``: the one published for
    observers (the same with a correlated error; white: another draw of its own stream).
    With ``options.enabled`` False all return their input unchanged and draw nothing.
    """

    def __init__(self, options: DispersionOptions | None = None):
        self.options = options or DispersionOptions()
        self._streams: dict[tuple[int, int], np.random.Generator] = {}
        self._nav: dict[int, GaussMarkovError] = {}

    def _rng(self, robot_id: int, stream: int) -> np.random.Generator:
        key = (int(robot_id), stream)
        if key not in self._streams:
            self._streams[key] = np.random.default_rng([self.options.seed, key[0], stream])
        return self._streams[key]

    def execute(self, robot_id: int, dv) -> np.ndarray:
        if not self.options.enabled:
            return np.array(dv, dtype=float)
        return disperse_burn(dv, self.options, self._rng(robot_id, _BURN))

    def navigation_error(self, robot_id: int, t: float) -> np.ndarray:
        """The correlated navigation error (6,) of robot ``robot_id`` at ``t`` (s); needs
        ``nav_correlation_s > 0``."""
        nav = self._nav.get(int(robot_id))
        if nav is None:
            nav = self._nav[int(robot_id)] = GaussMarkovError(
                _nav_sigmas(self.options), self.options.nav_correlation_s,
                self._rng(robot_id, _GNC))
        return nav.at(t)

    def _estimate(self, robot_id: int, state, t: float | None, stream: int) -> np.ndarray:
        if not self.options.enabled:
            return np.array(state, dtype=float)
        if self.options.nav_correlation_s > 0:
            if t is None:
                raise ValueError("Dispersions: a correlated navigation error needs the time")
            return np.asarray(state, dtype=float) + self.navigation_error(robot_id, t)
        return navigation_estimate(state, self.options, self._rng(robot_id, stream))

    def estimate(self, robot_id: int, state, t: float | None = None) -> np.ndarray:
        return self._estimate(robot_id, state, t, _GNC)

    def published_estimate(self, robot_id: int, state, t: float | None = None) -> np.ndarray:
        return self._estimate(robot_id, state, t, _PUBLISHED)


__all__ = ["DispersionOptions", "Dispersions", "GaussMarkovError", "disperse_burn",
           "navigation_estimate", "quantise_burn"]
