"""Station keeping at a hold point: impulsive hovering inside a dead band.

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s, s
since the target's periapsis; burns in m/s (LVLH).

Why a controller at all: a point at rest in LVLH is not a natural motion on an orbit (on
the paper's e = 0.1 orbit not even a periodic one), so a robot "holding" at a site drifts
away at an acceleration of order 3 n^2 |r| (~3e-6 m/s^2 per metre from the target). The
idealised hold (zero drift, no propellant) of the ``stm`` simulator hides that cost.

Design (impulsive hovering, the "teardrop" idea of Hope & Trask: one burn per free arc
that comes back; docs/execution.md):

* **hover arcs**: every burn puts the robot on a *free* arc, planned on the linear STM
  (the planners' model) from its *estimated* state, that returns to a point near the hold
  point after a coast time ``T`` and stays within ``arc_fraction * dead_band_m`` of the hold
  point all the way. Candidates: return points at the hold point and at half and 0.9
  of that radius from it in 26 directions, coast times from ``hop_time_s / 4`` up to
  ``max_coast_s``;
  the one with the lowest cost rate ``|dv|_1 / T`` is flown. At the arc's end the robot
  plans the next arc from there (one burn per arc: the drift is cancelled at the arc's
  ends only; a longer arc means fewer burns, each of which leaves the velocity error of
  the estimate behind, but also more time for that error to carry the robot off);
* **dead band**: every ``check_interval_s`` the robot compares its estimated position with
  the hold point; outside a sphere of radius ``dead_band_m`` (the arc did not come back as
  planned: the estimate's velocity error, the burn's error, the model's) it plans anew at
  once;
* **return**: from farther out than 1.5 dead bands (after an arrival, a stop, a
  disturbance) a direct arc to the hold point (or a point near it) in ``hop_time_s``
  (else x0.5, x2, x4), no dead-band checks until it ends; then hover arcs again;
* **constraints** (the simulator's scene, :mod:`truss_assembly.core.scene`): a candidate
  whose burn's exhaust cone (eq. 14) or whose arc (the body clear of every keep-out,
  eq. 13) is not compliant is skipped; when no burn is compliant as one, the best
  candidate whose burn can be split into two compliant ones is flown; when none is,
  :meth:`StationKeeper.plan` returns no arc and the reason (the simulator lets the robot
  coast, and reports it ``off_station`` once it is outside its dead band);
* **limits**: a burn never exceeds ``delta_v_max_mps`` (eq. 12).

Cost: with exact navigation the hover arcs spend about the continuous-thrust hold cost
(:func:`analytic_hold_cost`: each burn reverses the velocity the drift built up over one
arc); with navigation errors each burn adds about the estimate's velocity error, so the
cost is set by the number of burns, i.e. by how long an arc stays predictable inside the
dead band (measured in docs/execution.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.scene import Compliance

_ARC_SAMPLES = 24                          # positions sampled along a candidate arc
_COAST_FACTORS = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)   # hover coast times, x hop_time_s / 2
# arc end points around the hold point: the 26 directions to a cube's faces, edges and
# corners (many burn directions: some clear of a structure's exhaust keep-outs)
_DIRECTIONS = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], float) - 1.0
_DIRECTIONS /= np.linalg.norm(_DIRECTIONS, axis=1)[:, None]
_RETURN_BEYOND = 1.5                       # x dead_band_m: farther out, a direct return


@dataclass(frozen=True)
class StationKeepingOptions:
    """Impulsive hovering at a hold point (module docstring); SI units.

    Attributes:
        dead_band_m: radius (m) of the sphere around the hold point outside which the
            robot's estimate makes it plan a new arc at once.
        depot_dead_band_m: the dead band (m) of a robot idle at its depot, away from the
            structure, where a wider band costs less propellant (0: ``dead_band_m``).
        arc_fraction: hover arcs stay within this fraction of the dead band (0-1].
        check_interval_s: s between dead-band checks.
        hop_time_s: flight time (s) of the direct return from outside the dead band.
        max_coast_s: longest hover arc (s).
        delta_v_max_mps: largest burn (m/s, ||dv||_2, eq. 12).
    """

    dead_band_m: float = 0.25
    depot_dead_band_m: float = 0.0
    arc_fraction: float = 0.7
    check_interval_s: float = 5.0
    hop_time_s: float = 100.0
    max_coast_s: float = 150.0
    delta_v_max_mps: float = 0.5

    def __post_init__(self):
        for name in ("dead_band_m", "check_interval_s", "hop_time_s", "max_coast_s",
                     "delta_v_max_mps"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"StationKeepingOptions.{name}: must be > 0, got {value!r}")
        if not (isinstance(self.depot_dead_band_m, (int, float))
                and math.isfinite(self.depot_dead_band_m) and self.depot_dead_band_m >= 0):
            raise ValueError("StationKeepingOptions.depot_dead_band_m: must be >= 0, got "
                             f"{self.depot_dead_band_m!r}")
        if not (isinstance(self.arc_fraction, (int, float)) and 0 < self.arc_fraction <= 1):
            raise ValueError("StationKeepingOptions.arc_fraction: must be in (0, 1], got "
                             f"{self.arc_fraction!r}")


@dataclass(frozen=True)
class Coast:
    """A station-keeping burn ``dv`` (3,) (m/s, LVLH) at ``t_s`` and the free arc it starts,
    planned to end at ``target`` (3,) (m) at ``t_end_s`` (s): ``kind`` ``"hover"`` (inside
    the dead band) or ``"return"`` (back into it); ``times`` (K,) and ``positions``
    (K, 3) sample the planned arc (STM, from the estimate); ``burns``: how ``dv`` is fired
    (itself, or two burns of the same sum that eq. 14 allows; empty: not checked)."""

    t_s: float
    dv: np.ndarray
    t_end_s: float
    target: np.ndarray
    kind: str
    times: np.ndarray
    positions: np.ndarray
    burns: tuple = ()

    @property
    def cost_mps(self) -> float:
        return float(np.abs(self.dv).sum())


class StationKeeper:
    """Hovering controller of one hold (module docstring); LVLH, SI units."""

    def __init__(self, orbit: Orbit, options: StationKeepingOptions | None = None):
        self.orbit = orbit
        self.options = options or StationKeepingOptions()

    def outside(self, estimate, hold_point, t: float | None = None,
                coast: Coast | None = None) -> bool:
        """True when the estimated position (``estimate[:3]``, m) is farther than the dead
        band from ``hold_point`` (3,) (m) -- and, on an arc ``coast`` at ``t`` (s), also
        farther than the arc planned to be then by the dead band's margin over the arcs
        (``(1 - arc_fraction) dead_band_m``): an arc that brings the robot back in from
        outside is flown, not re-planned at every check."""
        hold = np.asarray(hold_point, dtype=float)
        distance = float(np.linalg.norm(np.asarray(estimate[:3], dtype=float) - hold))
        band = self.options.dead_band_m
        if distance <= band:
            return False
        if coast is None or t is None or not coast.t_s <= t <= coast.t_end_s:
            return True
        planned = np.array([np.interp(t, coast.times, coast.positions[:, i])
                            for i in range(3)])
        margin = (1.0 - self.options.arc_fraction) * band
        return distance > float(np.linalg.norm(planned - hold)) + margin

    def candidates(self, t: float, estimate, hold_point,
                   force_return: bool = False) -> list[Coast]:
        """Every admissible arc from the estimated state ``estimate`` (6,) at ``t`` (s), best
        first: hover arcs (by cost rate) near the hold point, return arcs (shortest first)
        from farther out than 1.5 dead bands or with ``force_return``; burns within
        ``delta_v_max_mps``."""
        est = np.asarray(estimate, dtype=float)
        hold = np.asarray(hold_point, dtype=float)
        opts = self.options
        distance = float(np.linalg.norm(est[:3] - hold))
        radius = opts.arc_fraction * opts.dead_band_m
        returning = force_return or distance > _RETURN_BEYOND * opts.dead_band_m
        if returning:
            targets = hold + np.vstack([np.zeros(3), 0.5 * radius * _DIRECTIONS])
            durations = opts.hop_time_s * np.array([1.0, 0.5, 2.0, 4.0])
            reach = distance * 1.05 + 0.01       # a return never wanders farther out
        else:
            targets = hold + np.vstack([np.zeros(3), 0.5 * radius * _DIRECTIONS,
                                        0.9 * radius * _DIRECTIONS])
            durations = np.array([f * opts.hop_time_s / 2 for f in _COAST_FACTORS
                                  if f * opts.hop_time_s / 2 <= opts.max_coast_s]
                                 or [opts.max_coast_s])
            reach = max(radius, distance)   # from outside the band: never farther out
        arcs = self.orbit.two_impulse(est[:3], est[3:], targets[:, None, :], t,
                                      durations[None, :])
        fraction = np.linspace(0.0, 1.0, _ARC_SAMPLES)
        times = t + durations[:, None] * fraction[None, :]                   # (D, K)
        phi = self.orbit.stm(t, times)                                        # (D, K, 6, 6)
        out = []
        for p, target in enumerate(targets):
            for d, duration in enumerate(durations):
                if bool(arcs.singular[p, d]):
                    continue
                dv = np.asarray(arcs.dv_depart[p, d], dtype=float)
                if np.linalg.norm(dv) > opts.delta_v_max_mps or \
                        np.linalg.norm(arcs.v_arrive[p, d]) > opts.delta_v_max_mps:
                    continue
                start = np.r_[est[:3], arcs.v_depart[p, d]]
                positions = np.einsum("kij,j->ki", phi[d, :, :3, :], start)
                if np.linalg.norm(positions - hold, axis=1).max() > reach + 1e-9:
                    continue
                kind = "return" if returning else "hover"
                coast = Coast(float(t), dv, float(t + duration), target.copy(), kind,
                              times[d].copy(), positions)
                # returns: hop_time_s to the hold point first, then the other times and
                # points in order; hovers: the lowest cost rate first
                out.append(((d, p) if returning else (coast.cost_mps / duration,), coast))
        out.sort(key=lambda item: item[0])
        return [coast for _, coast in out]

    def plan(self, t: float, estimate, hold_point, compliance: Compliance | None = None,
             force_return: bool = False) -> tuple[Coast | None, str]:
        """The arc to fly from the estimated state ``estimate`` (6,) at ``t`` (s): the best
        candidate (:meth:`candidates`) whose arc and burn pass ``compliance`` (None: every
        one does) -- fired as one burn if any can be, else as a split pair
        (:meth:`~truss_assembly.core.scene.SceneCheck.split`). Returns ``(coast, "")`` or
        ``(None, why not)``."""
        found = self.candidates(t, estimate, hold_point, force_return)
        if not found:
            return None, "no arc back within delta_v_max"
        if compliance is None:
            return replace(found[0], burns=(found[0].dv,)), ""
        clear = []
        first_reason = ""
        for coast in found:
            why = compliance.arc(coast.times, coast.positions) or \
                compliance.burn(coast.t_s, coast.positions[0], coast.dv)
            if why is None:
                return replace(coast, burns=(coast.dv,)), ""
            first_reason = first_reason or why
            if why.startswith("eq. 14"):
                clear.append(coast)          # its arc is fine: its burn may be split
        for coast in clear:
            parts, _ = compliance.split(coast.t_s, coast.positions[0], coast.dv)
            if parts is not None:
                return replace(coast, burns=tuple(parts)), ""
        return None, f"none of {len(found)} arcs is compliant (first: {first_reason})"


def hold_acceleration(orbit: Orbit, t, point) -> np.ndarray:
    """Acceleration (m/s^2, LVLH) that keeps ``point`` (3,) (m) at rest in LVLH at ``t``
    (s): minus the linearized (Tschauner-Hempel) natural acceleration of a point at rest,
    ``a_x = (w^2 + 2 mu/r^3) x + w' y``, ``a_y = -w' x + (w^2 - mu/r^3) y``,
    ``a_z = -mu/r^3 z`` with ``w = nu'`` the frame's rate. Broadcasts over ``t``."""
    t = np.asarray(t, dtype=float)
    nu = orbit.true_anomaly(t)
    rho = 1.0 + orbit.e * np.cos(nu)
    rate = orbit.k2 * rho * rho                              # nu'
    rate_dot = -2.0 * orbit.k2**2 * rho**3 * orbit.e * np.sin(nu)   # nu''
    mu_r3 = orbit.k2**2 * rho**3                             # mu / r^3
    x, y, z = (float(c) for c in point)
    natural = np.stack([(rate**2 + 2 * mu_r3) * x + rate_dot * y,
                        -rate_dot * x + (rate**2 - mu_r3) * y,
                        -mu_r3 * z + 0.0 * rate], axis=-1)
    return -natural


def analytic_hold_cost(orbit: Orbit, point, t0: float, t1: float, samples: int = 2001) -> float:
    """Continuous-thrust cost (m/s) of holding ``point`` (3,) (m, LVLH) at rest from ``t0``
    to ``t1`` (s): the integral of ``||hold_acceleration||_1`` (the L1 norm, as the
    project counts delta-v), trapezoidal rule on ``samples`` times."""
    times = np.linspace(t0, t1, samples)
    acc = np.abs(hold_acceleration(orbit, times, point)).sum(axis=-1)
    return float(np.trapezoid(acc, times))


__all__ = ["Coast", "StationKeeper", "StationKeepingOptions",
           "analytic_hold_cost", "hold_acceleration"]
