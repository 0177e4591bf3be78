"""Keep-outs of one planning request (paper eq. 13, ``Obs[r(t), t] < 0``).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal), m, m/s;
times in s since the target's periapsis passage. Three kinds:

* **static spheres** -- obstacles (centre, radius);
* **capsules** -- installed struts: every point within ``radius`` of the segment a-b;
* **moving spheres** -- other robots' committed trajectories: time-stamped centres,
  linear between samples, the end centre held before the first and after the last
  (like ``KeepOut.msg``).

A keep-out's radius is the radius of the *body* to avoid (one semantics for every
sender); the planner adds its own robot radius, safety margin and sampling pad. See
docs/planning.md.
"""

from __future__ import annotations

import hashlib
import math
import threading
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from truss_assembly.core.geometry.distance import point_segment_distance

__all__ = ["SphereKeepOut", "CapsuleKeepOut", "sphere_keep_outs", "KeepOuts"]


def _vec3(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {value!r}")
    return arr


@dataclass(frozen=True)
class SphereKeepOut:
    """A spherical keep-out: the body of radius ``radius_m`` (m) around ``centers`` (K, 3)
    (m, LVLH). Static when ``times`` is empty (its one centre), else moving: centre
    ``centers[i]`` at ``times[i]`` (s), linear between samples, the end centres held
    before the first and after the last (``KeepOut.msg``). The radius is the body's: a
    planner adds its own robot radius, margin and pad."""

    label: str
    radius_m: float
    centers: np.ndarray
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        centers = np.asarray(self.centers, dtype=float).reshape(-1, 3)
        times = np.asarray(self.times, dtype=float).reshape(-1)
        if len(centers) == 0:
            raise ValueError(f"keep_out {self.label!r}: needs at least one centre")
        if len(times) not in (0, len(centers)):
            raise ValueError(f"keep_out {self.label!r}: {len(times)} times for "
                             f"{len(centers)} centres")
        if len(times) == 0 and len(centers) != 1:
            raise ValueError(f"keep_out {self.label!r}: a static keep-out has one centre")
        if not (np.all(np.isfinite(centers)) and np.all(np.isfinite(times))):
            raise ValueError(f"keep_out {self.label!r}: centres and times must be finite")
        if np.any(np.diff(times) < 0):
            raise ValueError(f"keep_out {self.label!r}: times must be non-decreasing")
        if not (np.isfinite(self.radius_m) and self.radius_m >= 0):
            raise ValueError(f"keep_out {self.label!r}: radius_m must be finite >= 0, got "
                             f"{self.radius_m}")
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "radius_m", float(self.radius_m))

    @classmethod
    def at(cls, center, radius_m: float, label: str = "") -> SphereKeepOut:
        """A static sphere at ``center`` (3,) m."""
        return cls(label, radius_m, np.asarray(center, float).reshape(1, 3))

    @classmethod
    def along(cls, times, centers, radius_m: float, label: str = "") -> SphereKeepOut:
        """A moving sphere through ``centers`` (K, 3) m at ``times`` (K,) s."""
        return cls(label, radius_m, centers, np.atleast_1d(np.asarray(times, float)))

    @property
    def moving(self) -> bool:
        return len(self.times) > 0

    def centers_at(self, t) -> np.ndarray:
        """Centres (m, LVLH) at times ``t`` (s), shape ``t.shape + (3,)``."""
        t = np.asarray(t, dtype=float)
        if len(self.times) < 2:
            return np.broadcast_to(self.centers[0], t.shape + (3,)).copy()
        flat = t.reshape(-1)
        out = np.stack([np.interp(flat, self.times, self.centers[:, i]) for i in range(3)],
                       axis=-1)
        return out.reshape(t.shape + (3,))

    @property
    def max_speed(self) -> float:
        """Largest speed (m/s) of the piecewise-linear centre path (0 when static)."""
        if len(self.times) < 2:
            return 0.0
        dt = np.diff(self.times)
        dx = np.linalg.norm(np.diff(self.centers, axis=0), axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.where(dt > 0, dx / np.where(dt > 0, dt, 1.0), np.where(dx > 0, np.inf, 0.0))
        return float(np.max(v))


@dataclass(frozen=True)
class CapsuleKeepOut:
    """All points within ``radius_m`` (m) of segment ``a``-``b`` (m, LVLH): an installed
    strut (``Capsule.msg``)."""

    a: np.ndarray
    b: np.ndarray
    radius_m: float
    label: str = ""

    def __post_init__(self):
        object.__setattr__(self, "a", _vec3(self.a, f"capsule {self.label!r} a"))
        object.__setattr__(self, "b", _vec3(self.b, f"capsule {self.label!r} b"))
        if not (np.isfinite(self.radius_m) and self.radius_m >= 0):
            raise ValueError(f"capsule {self.label!r}: radius must be finite and >= 0")
        object.__setattr__(self, "radius_m", float(self.radius_m))


def sphere_keep_outs(centres, radii) -> list[SphereKeepOut]:
    """Static obstacles from the cell config's flat lists: ``keep_outs.centers_m`` (x y z
    per sphere, m LVLH) and ``keep_outs.radii_m`` (body radius of each, m). Both ``[]``,
    ``[0.0]`` or ``[nan]`` = none (a ROS array parameter cannot be an empty typed list).
    Labels ``obstacle_<k>`` from 1. Raises ``ValueError`` for malformed lists."""
    c = np.asarray(list(centres), float).reshape(-1)
    r = np.asarray(list(radii), float).reshape(-1)

    def none(v):
        return v.size == 0 or (v.size == 1 and (v[0] == 0.0 or math.isnan(v[0])))

    if none(c) and none(r):
        return []
    if c.size % 3 or c.size // 3 != r.size or not np.all(np.isfinite(c)) or \
            not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ValueError(f"need 3 finite numbers per sphere and one finite radius >= 0 "
                         f"each, got {c.size} numbers and {r.size} radii")
    return [SphereKeepOut.at(ci, float(ri), f"obstacle_{i + 1}")
            for i, (ci, ri) in enumerate(zip(c.reshape(-1, 3), r))]


class _Bounded(OrderedDict):
    """A least-recently-used dict of at most ``size`` entries, safe to share between
    threads (a planner node may plan in several callbacks at once)."""

    def __init__(self, size: int):
        super().__init__()
        self.size = size
        self._lock = threading.Lock()

    def lookup(self, key):
        with self._lock:
            value = self.get(key)
            if value is not None:
                self.move_to_end(key)
            return value

    def store(self, key, value):
        with self._lock:
            self[key] = value
            while len(self) > self.size:
                self.popitem(last=False)
            return value


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


# one strut's plume samples by (a, b, radius, h); every strut set's samples by its digest.
# Why: a planning request carries every installed strut (~1,000 at scale) and the samples
# were rebuilt for each one (~30 ms per request); consecutive requests differ by a strut
_ONE_STRUT_SAMPLES = _Bounded(1 << 14)
_STRUT_SET_SAMPLES = _Bounded(8)


def capsule_set_key(cap_a: np.ndarray, cap_b: np.ndarray, cap_radii: np.ndarray,
                    h: float) -> bytes:
    """Digest of a strut set (ends (C,3) m, radii (C,) m, in order) and the plume sample
    spacing ``h`` (m): equal keys, equal arrays (SHA-256 of their float64 bytes)."""
    d = hashlib.sha256(np.float64(h).tobytes())
    for arr in (cap_a, cap_b, cap_radii):
        d.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
        d.update(b"|")
    return d.digest()


#: m, spacing of the struts' plume-test sample points (their radius grows by half of it)
PLUME_SAMPLE_SPACING_M = 0.25


def strut_samples(cap_a: np.ndarray, cap_b: np.ndarray, cap_radii: np.ndarray, h: float
                  ) -> tuple[bytes, np.ndarray, np.ndarray, np.ndarray]:
    """The plume-test sample points of struts ``cap_a``-``cap_b`` (C,3) m with radii (C,)
    m: each strut's ``n = max(2, ceil(|b-a|/h) + 1)`` evenly spaced points a..b, radius
    grown by half their spacing. Returns ``(key, points (P,3) m, radii (P,) m, owner
    (P,) strut index)`` with ``key`` = :func:`capsule_set_key`; the arrays are read-only
    and shared by every call with the same struts (cached, the same values bit for bit
    as computing them afresh)."""
    key = capsule_set_key(cap_a, cap_b, cap_radii, h)
    hit = _STRUT_SET_SAMPLES.lookup(key)
    if hit is not None:
        return hit
    points, point_radii, counts = [], [], []
    for a, b, r in zip(cap_a, cap_b, cap_radii):
        one_key = (a.tobytes(), b.tobytes(), float(r), h)
        one = _ONE_STRUT_SAMPLES.lookup(one_key)
        if one is None:
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / h)) + 1)
            s = np.linspace(0.0, 1.0, n)[:, None]
            spacing = np.linalg.norm(b - a) / (n - 1)
            one = _ONE_STRUT_SAMPLES.store(one_key, (a + s * (b - a),
                                                     np.full(n, r + 0.5 * spacing)))
        points.append(one[0])
        point_radii.append(one[1])
        counts.append(len(one[1]))
    if points:
        out = (key, _readonly(np.concatenate(points)), _readonly(np.concatenate(point_radii)),
               _readonly(np.repeat(np.arange(len(counts)), counts)))
    else:
        out = (key, _readonly(np.zeros((0, 3))), _readonly(np.zeros(0)),
               _readonly(np.zeros(0, int)))
    return _STRUT_SET_SAMPLES.store(key, out)


@dataclass(frozen=True)
class KeepOuts:
    """All keep-outs of one planning request (eq. 13), in m, LVLH.

    sphere_centers (S,3), sphere_radii (S,): static obstacles.
    capsule_a, capsule_b (C,3), capsule_radii (C,): installed struts.
    moving: other robots' trajectories (moving :class:`SphereKeepOut`).
    plume_sample_spacing: spacing h (m) of the points used to test capsules against plume
    cones (radius inflated by h/2, conservative).
    """

    sphere_centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sphere_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    capsule_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    capsule_b: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    capsule_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    moving: tuple = ()
    plume_sample_spacing: float = PLUME_SAMPLE_SPACING_M

    def __post_init__(self):
        centers = np.asarray(self.sphere_centers, dtype=float).reshape(-1, 3)
        radii = np.asarray(self.sphere_radii, dtype=float).reshape(-1)
        cap_a = np.asarray(self.capsule_a, dtype=float).reshape(-1, 3)
        cap_b = np.asarray(self.capsule_b, dtype=float).reshape(-1, 3)
        cap_radii = np.asarray(self.capsule_radii, dtype=float).reshape(-1)
        if len(centers) != len(radii) or not len(cap_a) == len(cap_b) == len(cap_radii):
            raise ValueError("KeepOuts: centre/radius or a/b/radius counts differ")
        for name, arr in (("sphere", centers), ("sphere radius", radii), ("capsule a", cap_a),
                          ("capsule b", cap_b), ("capsule radius", cap_radii)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"KeepOuts: {name} values must be finite")
        if np.any(radii < 0) or np.any(cap_radii < 0):
            raise ValueError("KeepOuts: radii must be >= 0")
        if not self.plume_sample_spacing > 0:
            raise ValueError("KeepOuts: plume_sample_spacing must be > 0")
        moving = tuple(self.moving)
        for m in moving:
            if not isinstance(m, SphereKeepOut):
                raise TypeError("KeepOuts.moving: expected SphereKeepOut items")
        object.__setattr__(self, "sphere_centers", centers)
        object.__setattr__(self, "sphere_radii", radii)
        object.__setattr__(self, "capsule_a", cap_a)
        object.__setattr__(self, "capsule_b", cap_b)
        object.__setattr__(self, "capsule_radii", cap_radii)
        object.__setattr__(self, "moving", moving)
        # Sample points along each strut for the plume test, h apart with the radius grown
        # by h/2: conservative, the sector distance is 1-Lipschitz (geometry.plume).
        # capsule_samples (P,3) m, their grown radii (P,) m and capsule index (P,); shared
        # (read-only) between requests with the same struts (:func:`strut_samples`)
        key, points, point_radii, owner = strut_samples(cap_a, cap_b, cap_radii,
                                                        float(self.plume_sample_spacing))
        object.__setattr__(self, "capsule_key", key)
        object.__setattr__(self, "capsule_sample_owner", owner)
        object.__setattr__(self, "capsule_samples", points)
        object.__setattr__(self, "capsule_sample_radii", point_radii)

    @classmethod
    def build(cls, spheres: Iterable = (), capsules: Iterable = (), moving: Iterable = (),
              plume_sample_spacing: float = PLUME_SAMPLE_SPACING_M) -> KeepOuts:
        """From the shared keep-out types: ``spheres`` (:class:`SphereKeepOut`, static or
        moving, or ``(centre(3), radius)``), ``capsules`` (:class:`CapsuleKeepOut` or
        ``(a(3), b(3), radius)``), ``moving`` (more moving :class:`SphereKeepOut`)."""
        static, mv = [], list(moving)
        for sphere in spheres:
            if isinstance(sphere, SphereKeepOut):
                if sphere.moving:
                    mv.append(sphere)
                else:
                    static.append((sphere.centers[0], sphere.radius_m))
            else:
                static.append(sphere)
        # (a CapsuleKeepOut's ends are validated 3-vectors already)
        caps = [(c.a, c.b, c.radius_m) if isinstance(c, CapsuleKeepOut) else
                (_vec3(c[0], "capsule a"), _vec3(c[1], "capsule b"), c[2]) for c in capsules]
        return cls(
            sphere_centers=np.array([_vec3(c, "sphere centre") for c, _ in static]).reshape(-1, 3),
            sphere_radii=np.array([float(r) for _, r in static]),
            capsule_a=np.array([a for a, _, _ in caps]).reshape(-1, 3),
            capsule_b=np.array([b for _, b, _ in caps]).reshape(-1, 3),
            capsule_radii=np.array([float(r) for _, _, r in caps]),
            moving=tuple(mv),
            plume_sample_spacing=plume_sample_spacing,
        )

    @property
    def empty(self) -> bool:
        return len(self.sphere_radii) == 0 and len(self.capsule_radii) == 0 and not self.moving

    def _distances(self, p: np.ndarray, t: np.ndarray):
        """Per keep-out family with members: (its name, the signed distances (m) from
        points ``p`` (...,3) at times ``t`` (...) to each member's surface, (..., B))."""
        if len(self.sphere_radii):
            yield "sphere", (np.linalg.norm(p[..., None, :] - self.sphere_centers, axis=-1)
                             - self.sphere_radii)
        if len(self.capsule_radii):
            yield "strut capsule", (point_segment_distance(p, self.capsule_a, self.capsule_b)
                                    - self.capsule_radii)
        if self.moving:
            yield "moving", np.stack([np.linalg.norm(p - m.centers_at(t), axis=-1)
                                      - m.radius_m for m in self.moving], axis=-1)

    def clearance(self, points, times) -> np.ndarray:
        """Signed distance (m) from ``points`` (...,3) at ``times`` (...) to the nearest
        keep-out surface (negative inside). ``inf`` when there are no keep-outs."""
        p = np.asarray(points, dtype=float)
        t = np.broadcast_to(np.asarray(times, dtype=float), p.shape[:-1])
        out = np.full(p.shape[:-1], np.inf)
        for _, d in self._distances(p, t):
            out = np.minimum(out, d.min(axis=-1))
        return out

    def nearest_kind(self, point, t: float) -> str:
        """Which keep-out is nearest ``point`` (3,) at ``t`` (s): ``"sphere i"``, ``"strut
        capsule i"`` or ``"moving i (label)"`` (0-based, in this object's order), for
        messages; ``"none"`` without keep-outs."""
        p = np.asarray(point, dtype=float).reshape(3)
        best, name = np.inf, "none"
        for family, d in self._distances(p, np.asarray(float(t))):
            i = int(d.argmin())
            if d[i] < best:
                best, name = float(d[i]), f"{family} {i}"
                if family == "moving" and self.moving[i].label:
                    name += f" ({self.moving[i].label})"
        return name

    def plume_targets(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Centres (N,3) and radii (N,) of every body a burn at time ``t`` (s) must not
        plume: obstacle spheres, strut sample points (inflated), other robots at ``t``."""
        centers = [self.sphere_centers, self.capsule_samples]
        radii = [self.sphere_radii, self.capsule_sample_radii]
        for m in self.moving:
            centers.append(m.centers_at(np.asarray([t]))[0][None, :])
            radii.append(np.array([m.radius_m]))
        return np.concatenate(centers), np.concatenate(radii)
