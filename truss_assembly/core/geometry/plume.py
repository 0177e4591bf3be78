"""Plume impingement (paper eq. 14, ``Plu[r(t), dV, t] < 0``).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal), m, m/s,
rad; times in s since the target's periapsis passage.

The exhaust of a burn dV at robot position p is the solid *spherical sector* {q : |q - p|
<= L, angle(q - p, -dV) <= alpha}: a cone of half-angle ``alpha`` and slant length ``L``
with apex at the robot centre and axis opposite to dV, closed by a spherical cap.
:func:`plume_distance` is the exact Euclidean distance from points to that set, so a
sphere is plumed iff its centre is closer than its radius. Capsules (struts) are tested
through sample points ``h`` apart with the radius grown by ``h/2``
(:class:`~truss_assembly.core.geometry.keepouts.KeepOuts`); the distance to the sector is
1-Lipschitz, so that never misses a hit. See docs/planning.md.
"""

from __future__ import annotations

import math

import numpy as np

from truss_assembly.core.geometry.keepouts import KeepOuts

__all__ = ["plume_distance", "sector_distance", "plume_hits", "plume_clearance"]


def plume_distance(apex, axis, half_angle: float, length: float, points) -> np.ndarray:
    """Exact Euclidean distance (m) from ``points`` to the plume sector (0 inside).

    apex (...,3): burn position (m, LVLH); axis (...,3): exhaust direction (any length,
    = -dV); half_angle (rad) in (0, pi/2]; length L (m). The sector is {q : |q-apex| <= L,
    angle(q-apex, axis) <= half_angle}. Works in the plane spanned by the axis and the
    point: with d = |q - apex| and theta its angle to the axis, the distance is
    max(d - L, 0) if theta <= alpha, else the distance to the boundary ray segment
    (length L at angle alpha), else to the apex. Broadcasts apex/axis against points.
    """
    apex = np.asarray(apex, dtype=float)
    u = np.asarray(axis, dtype=float)                          # unit exhaust axis
    un = np.linalg.norm(u, axis=-1, keepdims=True)
    u = u / np.where(un > 0, un, 1.0)
    q = np.asarray(points, dtype=float) - apex                 # points from the apex
    q, u = np.broadcast_arrays(q, u)
    d2 = np.einsum("...i,...i->...", q, q)
    along = np.einsum("...i,...i->...", q, u)
    return sector_distance(d2, along, half_angle, length)


def sector_distance(d2, along, half_angle: float, length: float) -> np.ndarray:
    """Distance (m) to the plume sector of :func:`plume_distance` from the squared
    distance ``d2`` (m^2) of each point to the apex and its component ``along`` (m) the
    unit exhaust axis (same shapes)."""
    d = np.sqrt(d2)
    perp = np.sqrt(np.maximum(d2 - along * along, 0.0))
    ca, sa = math.cos(half_angle), math.sin(half_angle)        # cos, sin of alpha
    # with phi = theta - alpha (theta: angle of q to the axis), no trigonometry per point:
    s = along * ca + perp * sa                     # d cos(phi): along the boundary ray
    off = perp * ca - along * sa                   # d sin(phi): off the boundary ray
    to_end = np.sqrt(np.maximum(d2 + length * length - 2.0 * length * s, 0.0))
    outside = np.where(s <= 0.0, d, np.where(s <= length, off, to_end))
    return np.where(off <= 0.0, np.maximum(d - length, 0.0), outside)


def plume_hits(position, dv, t: float, keepouts: KeepOuts, half_angle: float,
               length: float, margin: float = 0.0) -> bool:
    """True if the exhaust of burn ``dv`` (m/s, LVLH) fired at ``position`` (m) at time
    ``t`` (s) comes within ``margin`` (m) of any keep-out body (eq. 14). A zero burn has no
    plume."""
    dv = np.asarray(dv, dtype=float)
    if not np.any(dv) or length <= 0:
        return False
    centers, radii = keepouts.plume_targets(t)
    if len(radii) == 0:
        return False
    dist = plume_distance(np.asarray(position, float), -dv, half_angle, length, centers)
    return bool(np.any(dist < radii + margin))


def plume_clearance(positions, dvs, times, keepouts: KeepOuts, half_angle: float,
                    length: float) -> np.ndarray:
    """Smallest distance (m) between each burn's plume and a keep-out body surface, for
    burns (B,) at positions (B,3), dvs (B,3), times (B,). ``inf`` for zero burns or no
    keep-outs; negative = impingement."""
    positions = np.asarray(positions, float).reshape(-1, 3)
    dvs = np.asarray(dvs, float).reshape(-1, 3)
    times = np.asarray(times, float).reshape(-1)
    out = np.full(len(times), np.inf)
    if length <= 0:
        return out
    for i in range(len(times)):
        if not np.any(dvs[i]):
            continue
        centers, radii = keepouts.plume_targets(times[i])
        if len(radii):
            out[i] = np.min(plume_distance(positions[i], -dvs[i], half_angle, length, centers)
                            - radii)
    return out
