"""Committed robot tracks: piecewise-linear position histories and their exact distances.

Frame and units: LVLH (x radial outward, y along-track, z orbit normal), m; times in s of
sim time. A :class:`Track` holds constant before its first and after its last breakpoint
(a hold between transfers is modelled without drift); :func:`min_separation` is the exact
minimum distance of two tracks, :func:`path_clearance` a track's distance to keep-outs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from truss_assembly.core.geometry import (
    CapsuleKeepOut,
    SphereKeepOut,
    segment_point_distance,
    segment_segment_distance,
)

_EPS = 1e-24  # m^2: squared length below which a segment is a point


# ------------------------------------------------------------------------------- tracks
@dataclass(frozen=True)
class Track:
    """A robot's piecewise-linear position history (m, LVLH) over sim time (s).

    ``times`` (K,) strictly increasing, ``positions`` (K, 3). The position is linear
    between breakpoints and constant before the first and after the last one (holding
    without drift). ``K >= 1``.
    """

    times: np.ndarray
    positions: np.ndarray

    @staticmethod
    def hold(position: Sequence[float], t: float = 0.0) -> Track:
        """A robot holding at ``position`` (m) for all time."""
        return Track(np.array([float(t)]), np.asarray(position, float).reshape(1, 3))

    @property
    def t_end(self) -> float:
        """s, time of the last breakpoint (the robot holds from then on)."""
        return float(self.times[-1])

    @property
    def final_position(self) -> np.ndarray:
        return self.positions[-1]

    def at(self, t: np.ndarray | float) -> np.ndarray:
        """Positions (m) at times ``t`` (s): shape ``t.shape + (3,)``."""
        t = np.asarray(t, float)
        flat = t.reshape(-1)
        out = np.stack([np.interp(flat, self.times, self.positions[:, i]) for i in range(3)],
                       axis=-1)
        return out.reshape(t.shape + (3,))

    def appended(self, times: np.ndarray, positions: np.ndarray) -> Track:
        """This track followed by a transfer sampled at ``times`` (must start after t_end)."""
        times = np.asarray(times, float)
        positions = np.asarray(positions, float)
        if times[0] < self.t_end - 1e-9:
            raise ValueError(f"transfer starts at {times[0]} s before the track ends "
                             f"at {self.t_end} s")
        keep = times > self.t_end + 1e-9
        return Track(np.concatenate([self.times, times[keep]]),
                     np.concatenate([self.positions, positions[keep]]))

    def clipped(self, t0: float = -math.inf, t1: float = math.inf) -> Track:
        """The track with only the breakpoints that shape it over ``[t0, t1]`` (s): the last
        one at or before ``t0``, those inside, the first one at or after ``t1``. Positions
        at any ``t0 <= t <= t1`` are the same, bit for bit (the same two breakpoints
        bracket ``t``). Why: a robot's track grows with the mission (every transfer's
        samples), and the schedule's checks look at a flight's window only; without this
        each check costs the whole mission's length (quadratic over a mission)."""
        times = self.times
        if not t0 <= t1:                  # (an empty window: nothing to clip to)
            return self
        i = max(0, int(np.searchsorted(times, t0, side="right")) - 1) \
            if math.isfinite(t0) else 0
        j = min(len(times), int(np.searchsorted(times, t1, side="left")) + 1) \
            if math.isfinite(t1) else len(times)
        if i == 0 and j == len(times):
            return self
        return Track(times[i:j], self.positions[i:j])

    def window(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """Breakpoints inside ``[t0, t1]`` plus the interpolated ends: ``(times, positions)``."""
        tr = self.clipped(t0, t1)
        inner = (tr.times > t0) & (tr.times < t1)
        times = np.concatenate([[t0], tr.times[inner], [t1]])
        return times, tr.at(times)


def clean_samples(times: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sampled states (K, >=3) -> strictly increasing times and positions (K', 3).

    Duplicate times (pre/post impulse samples) keep the first sample; positions are
    continuous through an impulse, so nothing is lost.
    """
    times = np.asarray(times, float).reshape(-1)
    pos = np.asarray(states, float).reshape(len(times), -1)[:, :3]
    order = np.argsort(times, kind="stable")
    times, pos = times[order], pos[order]
    keep = np.concatenate([[True], np.diff(times) > 1e-9])
    return times[keep], pos[keep]


def min_separation(a: Track, b: Track, t_from: float = -math.inf,
                   t_to: float = math.inf) -> tuple[float, float]:
    """Exact smallest distance (m) between tracks ``a`` and ``b`` for ``t_from <= t <= t_to``.

    Both tracks are piecewise linear on their merged breakpoints, so on each interval the
    relative position is linear and its minimum norm has a closed form. Returns
    ``(distance_m, time_s)``.
    """
    # (only the breakpoints of the window: the same grid inside it, the same positions)
    a, b = a.clipped(t_from, t_to), b.clipped(t_from, t_to)
    grid = np.union1d(a.times, b.times)
    if math.isfinite(t_from):
        grid = np.union1d(grid[grid > t_from], [t_from])
    if math.isfinite(t_to):
        grid = np.union1d(grid[grid < t_to], [t_to])
    d = a.at(grid) - b.at(grid)
    if len(grid) == 1:
        return float(np.linalg.norm(d[0])), float(grid[0])
    d0, d1 = d[:-1], d[1:]
    e = d1 - d0
    ee = np.einsum("ij,ij->i", e, e)
    s = np.clip(-np.einsum("ij,ij->i", d0, e) / np.where(ee > _EPS, ee, 1.0), 0.0, 1.0)
    s = np.where(ee > _EPS, s, 0.0)
    dist = np.linalg.norm(d0 + s[:, None] * e, axis=1)
    i = int(np.argmin(dist))
    return float(dist[i]), float(grid[i] + s[i] * (grid[i + 1] - grid[i]))


def path_clearance(track: Track, spheres: Sequence[SphereKeepOut],
                   capsules: Sequence[CapsuleKeepOut], t_from: float = -math.inf,
                   capsules_from_s: Sequence[float] | None = None) -> float:
    """Smallest distance (m) from a track's positions (times >= ``t_from``) to the surface
    of the static keep-outs (spheres, capsules); negative inside; ``inf`` when none.
    ``capsules_from_s`` (s sim time, parallel to ``capsules``): capsule i exists from then
    on (a strut from its installation start) -- only the track from then on, including
    the open-ended hold at its end, is checked against it; None: always there."""
    track = track.clipped(t_from)         # the same positions from t_from on
    times = track.times[track.times > t_from] if math.isfinite(t_from) else track.times
    if math.isfinite(t_from):
        times = np.concatenate([[t_from], times])
    pts = track.at(times)
    p0, p1 = (pts[:-1], pts[1:]) if len(pts) > 1 else (pts, pts)
    seg_end = times[1:] if len(pts) > 1 else times[-1:]
    if capsules_from_s is not None:     # the hold after the last breakpoint lasts forever
        p0, p1 = np.vstack([p0, pts[-1:]]), np.vstack([p1, pts[-1:]])
        seg_end = np.concatenate([seg_end, [math.inf]])
    best = math.inf
    for s in spheres:
        if s.moving:
            continue
        c = np.asarray(s.centers, float).reshape(-1, 3)[0]
        best = min(best, float(segment_point_distance(p0, p1, c).min()) - s.radius_m)
    if capsules:
        a = np.array([c.a for c in capsules], float)
        b = np.array([c.b for c in capsules], float)
        rad = np.array([c.radius_m for c in capsules], float)
        dist = segment_segment_distance(p0[:, None], p1[:, None], a[None], b[None])
        if capsules_from_s is not None:
            later = seg_end[:, None] <= np.asarray(capsules_from_s, float)[None]
            dist = np.where(later, np.inf, dist)
        best = min(best, float((dist - rad[None]).min()))
    return best
