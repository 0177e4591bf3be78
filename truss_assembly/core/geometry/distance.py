"""Point-segment and segment-segment distances: the one implementation of the core.

Positions in m, any frame (the callers use LVLH or the structure frame). Every function
broadcasts over leading axes. A segment shorter than 1e-12 m (squared length below
``_EPS``) counts as a point. (:mod:`truss_assembly.core.verify` keeps its own copy on
purpose: the verifier does not share code with what it checks.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["segment_point_distance", "point_segment_distance", "segment_segment_distance",
           "pairwise_segment_distance"]

_EPS = 1e-24  # m^2: squared length below which a segment is a point


def segment_point_distance(p0: np.ndarray, p1: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance (m) from point(s) ``c`` to segment(s) ``p0``-``p1``; broadcasts ``(..., 3)``."""
    d = p1 - p0
    dd = np.einsum("...i,...i->...", d, d)
    s = np.einsum("...i,...i->...", c - p0, d) / np.where(dd > _EPS, dd, 1.0)
    s = np.clip(np.where(dd > _EPS, s, 0.0), 0.0, 1.0)
    closest = p0 + s[..., None] * d
    return np.linalg.norm(c - closest, axis=-1)


def point_segment_distance(points, a, b) -> np.ndarray:
    """Distance (m) from every point ``points`` (..., 3) to every segment ``a``-``b``
    (C, 3): shape (..., C)."""
    points = np.asarray(points, dtype=float)
    return segment_point_distance(np.asarray(a, dtype=float), np.asarray(b, dtype=float),
                                  points[..., None, :])


def segment_segment_distance(p0: np.ndarray, p1: np.ndarray,
                             q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Smallest distance (m) between segments ``p0-p1`` and ``q0-q1``; broadcasts ``(..., 3)``.

    Closest points of two segments (Ericson, *Real-Time Collision Detection*, 5.1.9),
    vectorized, with the degenerate (point) cases handled.
    """
    p0, p1, q0, q1 = np.broadcast_arrays(*(np.asarray(v, float) for v in (p0, p1, q0, q1)))
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    # Ericson's scalars: a = |d1|^2, e = |d2|^2, f = d2.r, c = d1.r, b = d1.d2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    a_ok = a > _EPS
    e_ok = e > _EPS
    a_safe = np.where(a_ok, a, 1.0)
    e_safe = np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    s = np.where(denom > _EPS * np.maximum(a * e, 1.0),
                 np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_safe
    s = np.where(t < 0.0, np.clip(-c / a_safe, 0.0, 1.0),
                 np.where(t > 1.0, np.clip((b - c) / a_safe, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments.
    s = np.where(~a_ok, 0.0, s)
    t = np.where(~a_ok, np.clip(f / e_safe, 0.0, 1.0), t)
    t = np.where(~e_ok, 0.0, t)
    s = np.where(~e_ok & a_ok, np.clip(-c / a_safe, 0.0, 1.0), s)
    closest_p = p0 + s[..., None] * d1
    closest_q = q0 + t[..., None] * d2
    dist = np.linalg.norm(closest_p - closest_q, axis=-1)
    # Nearly parallel segments: a e - b^2 cancels catastrophically and the closed form
    # can miss the minimum (found by hypothesis: 1e-9 m for segments meeting at an end);
    # for them the minimum is also at an endpoint, so take the endpoint distances too.
    near = a_ok & e_ok & (denom <= 1e-9 * a * e)
    if np.any(near):
        ends = np.minimum.reduce([
            segment_point_distance(q0[near], q1[near], p0[near]),
            segment_point_distance(q0[near], q1[near], p1[near]),
            segment_point_distance(p0[near], p1[near], q0[near]),
            segment_point_distance(p0[near], p1[near], q1[near])])
        dist = np.array(dist, copy=True)
        dist[near] = np.minimum(dist[near], ends)
    return dist


def pairwise_segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray,
                              q1: np.ndarray) -> np.ndarray:
    """(P, M) smallest distance (m) between every segment p0-p1 (P, 3) and every segment
    q0-q1 (M, 3)."""
    return segment_segment_distance(p0[:, None], p1[:, None], q0[None], q1[None])
