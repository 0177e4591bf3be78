"""How far a robot flying a plan imperfectly can be from it: a linear covariance pad.

Frame and units: LVLH (x radial outward, y along-track, z orbit normal); m, m/s, s.

Model (linear covariance analysis on the elliptical-orbit STM, the planner's own
dynamics). A robot's deviation from its committed trajectory starts at a checkpoint of its
guidance (or at its departure) with

* its navigation error -- what it believes minus the truth: position and velocity,
  1 sigma ``nav_position_sigma_m`` / ``nav_velocity_sigma_mps`` per axis
  (:class:`~truss_assembly.core.dispersions.DispersionOptions`), and
* the execution error of the burn it makes there, at most ``delta_v_max_mps``: magnitude
  ``burn_magnitude_sigma`` x |dv| along the burn, pointing ``burn_pointing_sigma_rad`` x
  |dv| on each perpendicular axis (the minimum impulse bit adds a uniform error of
  ``bit / sqrt(12)`` per axis);

and grows with the STM, ``P(t) = Phi(t, t_c) P_c Phi(t, t_c)^T``, until the next checkpoint,
where the guidance measures and corrects it. The transfer pad is ``k_sigma`` times the largest
position standard deviation (the square root of the largest eigenvalue of the 3 x 3
position block) over a whole checkpoint interval, maximised over where in the orbit the
interval starts (true anomaly sampled over one revolution). It is uniform along the arc
-- conservative: the deviation right after a checkpoint is smaller -- so the planner can
simply keep its body ``pad`` farther from every keep-out (a larger safety margin), and
the coordinator keeps nominal robot tracks ``2 pad`` farther apart (both robots deviate).
The burn that opens a leg is the planned burn a transfer typically makes (configurable:
the planner's per-impulse limit, 0.5 m/s, would pad for a burn the cell rarely fires --
and, at 3 sigma, pads the paper case beyond what its sites allow). A station-kept robot
holding at a site or depot is anywhere in its dead band, give or take its navigation
error (:func:`hold_pad_m`); the pad a robot is given is the larger of the two.
Without guidance the deviation is not bounded by checkpoints: the interval is the whole
transfer (``t_max_s``), which pads generously -- the reason the cell flies with guidance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from truss_assembly.core.dispersions import DispersionOptions
from truss_assembly.core.dynamics import Orbit

__all__ = ["UncertaintyOptions", "initial_covariance", "position_sigma_m", "uncertainty_pad_m",
           "guided_legs", "hold_pad_m", "commanded_burn_limit_mps"]


@dataclass(frozen=True)
class UncertaintyOptions:
    """``k_sigma``: how many standard deviations the pad covers (3: ~97 % per axis, the
    usual proximity-operations choice); ``anomaly_samples``: where in the orbit an
    interval may start (true anomalies sampled over a revolution); ``time_samples``:
    points per interval at which the covariance is evaluated."""

    k_sigma: float = 3.0
    anomaly_samples: int = 12
    time_samples: int = 24

    def __post_init__(self):
        if not (math.isfinite(self.k_sigma) and self.k_sigma >= 0):
            raise ValueError(f"UncertaintyOptions.k_sigma must be >= 0, got {self.k_sigma!r}")
        if self.anomaly_samples < 1 or self.time_samples < 2:
            raise ValueError("UncertaintyOptions: anomaly_samples >= 1, time_samples >= 2")


def commanded_burn_limit_mps(delta_v_max_mps: float, dispersions: DispersionOptions,
                             k_sigma: float) -> float:
    """m/s, the largest burn (||dv||_2) a robot may command so that the burn it executes
    stays within ``delta_v_max_mps`` (eq. 12) up to ``k_sigma`` magnitude errors: the
    executed burn is ``(1 + eps)`` times the commanded one quantised to the minimum
    impulse bit (:func:`~truss_assembly.core.dispersions.disperse_burn`), and rounding
    each LVLH axis adds at most half a bit (``sqrt(3) / 2`` bit in the 2-norm); pointing
    errors turn a burn, they do not lengthen it. ``delta_v_max_mps`` itself with the
    dispersions off. (Without this margin a plan's burn at the limit flew 0.504 m/s
    against 0.5 in 2 of 1,000 dispersed Monte Carlo missions.)"""
    if not dispersions.enabled:
        return float(delta_v_max_mps)
    quantum = math.sqrt(3.0) / 2.0 * dispersions.min_impulse_bit_mps
    limit = float(delta_v_max_mps) / (1.0 + k_sigma * dispersions.burn_magnitude_sigma) \
        - quantum
    if limit <= 0:
        raise ValueError(f"no burn fits delta_v_max_mps {delta_v_max_mps} m/s under the "
                         f"dispersions at {k_sigma} sigma")
    return limit


def initial_covariance(dispersions: DispersionOptions, delta_v_mps: float) -> np.ndarray:
    """(6, 6) covariance (m^2, m^2/s^2) of the deviation right after a checkpoint where a
    burn of ``delta_v_mps`` (m/s) is made (module docstring). The burn's direction is
    unknown in advance: its magnitude and pointing variances are spread isotropically
    over the three axes (their sum, the trace, is what an arbitrary direction carries)."""
    d = dispersions
    p = np.zeros((6, 6))
    p[:3, :3] = np.eye(3) * d.nav_position_sigma_m ** 2
    burn = ((d.burn_magnitude_sigma * delta_v_mps) ** 2
            + 2.0 * (d.burn_pointing_sigma_rad * delta_v_mps) ** 2) / 3.0
    bit = d.min_impulse_bit_mps ** 2 / 12.0
    p[3:, 3:] = np.eye(3) * (d.nav_velocity_sigma_mps ** 2 + burn + bit)
    return p


def position_sigma_m(orbit: Orbit, covariance: np.ndarray, t0_s: float,
                     times_s) -> np.ndarray:
    """m, the largest position standard deviation at ``times_s`` (s, >= ``t0_s``) of a
    deviation with ``covariance`` (6, 6) at ``t0_s``, propagated by the STM."""
    times = np.atleast_1d(np.asarray(times_s, float))
    phi = orbit.stm(t0_s, times)                                    # (N, 6, 6)
    pos = phi[:, :3, :] @ covariance @ np.swapaxes(phi[:, :3, :], 1, 2)   # (N, 3, 3)
    return np.sqrt(np.maximum(np.linalg.eigvalsh(pos)[:, -1], 0.0))


def uncertainty_pad_m(orbit: Orbit, dispersions: DispersionOptions,
                      legs: list[tuple[float, float]],
                      options: UncertaintyOptions | None = None) -> float:
    """m, the keep-out pad of the module docstring: ``k_sigma`` x the largest position
    standard deviation over any of the ``legs`` -- ``(interval_s, delta_v_mps)``: a burn
    of that size (m/s) starting an interval of that length (s) before the next check --
    wherever in the orbit it starts. 0 without dispersions."""
    o = options or UncertaintyOptions()
    if not dispersions.enabled or o.k_sigma == 0:
        return 0.0
    period = 2.0 * math.pi / orbit.n
    worst = 0.0
    for interval_s, delta_v_mps in legs:
        if interval_s <= 0:
            continue
        cov = initial_covariance(dispersions, delta_v_mps)
        for k in range(o.anomaly_samples):
            t0 = period * k / o.anomaly_samples
            times = t0 + np.linspace(0.0, interval_s, o.time_samples)
            worst = max(worst, float(position_sigma_m(orbit, cov, t0, times).max()))
    return o.k_sigma * worst


def hold_pad_m(dead_band_m: float, dispersions: DispersionOptions,
               options: UncertaintyOptions | None = None) -> float:
    """m, how far a station-kept robot can truly be from its hold point: its estimate is
    kept within the dead band ``dead_band_m`` (m), the estimate is off by the navigation
    error, ``k_sigma`` of it (0 without dispersions or station keeping)."""
    o = options or UncertaintyOptions()
    if not dispersions.enabled:
        return 0.0
    return dead_band_m + o.k_sigma * dispersions.nav_position_sigma_m


def guided_legs(first_check_s: float, correction_interval_s: float, delta_v_max_mps: float,
                correction_mps: float, guided: bool, t_max_s: float
                ) -> list[tuple[float, float]]:
    """The legs between a robot's checks (:func:`uncertainty_pad_m`): with guidance, a
    planned burn of up to ``delta_v_max_mps`` until the first check ``first_check_s``
    later, and a correction of about ``correction_mps`` until the next check
    ``correction_interval_s`` later; without, the planned burn and the whole transfer
    (``t_max_s``) uncorrected."""
    if not guided:
        return [(t_max_s, delta_v_max_mps)]
    return [(first_check_s, delta_v_max_mps), (correction_interval_s, correction_mps)]
