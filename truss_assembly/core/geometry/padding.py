"""Sampling pad: why a keep-out check sampled every dt is conservative (paper eq. 13).

Frame and units: LVLH (x radial outward, y along-track, z orbit normal); m, m/s, m/s^2, s.

Between two samples t_k and t_k + dt the robot is at most dt/2 (in time) from one of
them and moves at most ``v_max dt/2`` in that time, where ``v_max`` bounds its speed on
the interval. With sampled speeds ``|v_k|`` and an acceleration bound ``a_max``
(:func:`relative_accel_bound`), ``v_max <= max_k |v_k| + a_max dt/2``, so

    pad = (max_k |v_k| + a_max dt / 2) * dt / 2

added to every keep-out radius guarantees that no point of the continuous arc is inside
a keep-out when every sample clears the padded radius. A moving keep-out moves between
the samples too: its own speed bound adds ``v_obs_max dt/2``
(:class:`~truss_assembly.core.geometry.grid.KeepOutGrid`). The pad grows with dt, which is
why coarse steps find fewer feasible arcs (paper Table 7). (The pad is ours: the paper
checks the samples of its incremental simulator only.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["conservative_pad", "relative_accel_bound"]


def conservative_pad(speed_max, dt: float, accel_max=0.0) -> np.ndarray:
    """Radius pad (m) making a check sampled every ``dt`` (s) conservative:
    ``(speed_max + accel_max*dt/2) * dt/2`` with speed_max (m/s) the largest sampled speed
    and accel_max (m/s^2) an acceleration bound on the interval (module doc)."""
    return (np.asarray(speed_max, float) + np.asarray(accel_max, float) * dt / 2.0) * dt / 2.0


def relative_accel_bound(a: float, e: float, mu: float, r_max, v_max) -> np.ndarray:
    """Upper bound (m/s^2) on the LVLH relative acceleration of a coasting chaser.

    Linearised relative motion on an elliptical orbit (x radial, y along-track, z normal):
    x'' = 2 nu' y' + nu'' y + nu'^2 x + 2 mu x / R^3, y'' = -2 nu' x' - nu'' x + nu'^2 y
    - mu y / R^3, z'' = -mu z / R^3; so |a| <= 2 nu'_max |v| + (|nu''|_max + nu'^2_max +
    2 mu / R_min^3) |r|, with nu'_max = sqrt(mu/p^3)(1+e)^2, R_min = a(1-e) and
    |nu''| = 2 |R'| nu' / R <= 2 e sqrt(mu/p) nu'_max / R_min. A factor 1.5 covers the
    (tiny, second-order) nonlinear terms at the planner's ranges. r_max in m, v_max in m/s.
    """
    p = a * (1.0 - e * e)
    nud = np.sqrt(mu / p**3) * (1.0 + e) ** 2                 # nu'_max
    rmin = a * (1.0 - e)                                      # R_min
    nudd = 2.0 * e * np.sqrt(mu / p) * nud / rmin             # |nu''|_max
    k_r = nudd + nud * nud + 2.0 * mu / rmin**3
    return 1.5 * (2.0 * nud * np.asarray(v_max, float) + k_r * np.asarray(r_max, float))
