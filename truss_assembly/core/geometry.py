"""Keep-out geometry and plume impingement for the impulsive motion planner (paper §4).

Frame and units: every position is in the target's LVLH (Hill) frame -- x radial outward,
y along-track, z along the orbit angular momentum -- in metres; velocities in m/s; times in
seconds since the target's periapsis passage.

Keep-outs (paper eq. 13, ``Obs[r(t), t] < 0``) come in three kinds:

* **static spheres** -- obstacles (centre, radius);
* **capsules** -- installed struts: every point within ``radius`` of the segment a-b;
* **moving spheres** -- other robots' committed trajectories, given as time-stamped centres
  with linear interpolation between samples (the end centre holds before the first and
  after the last time stamp), like ``KeepOut.msg``.

A keep-out's radius is the radius of the *body* to avoid (``KeepOut.msg``, ``Capsule.msg``:
one semantics for every sender). The planner keeps the *centre* of its own robot at least
``radius + robot_radius + safety_margin`` away (plus the sampling pad below), and keeps every
burn's exhaust cone from touching the bare keep-out (eq. 14). Obstacles and struts are sent
with their body radii; the coordinator sends another robot as a body of radius
``min_separation - robot_radius - safety_margin + pad``, so the robot centres stay
``min_separation + pad`` apart (:mod:`truss_assembly.core.coordination`).

Plume model (eq. 14, ``Plu[r(t), dV, t] < 0``): the exhaust of a burn dV at robot position
p is the solid *spherical sector* {q : |q - p| <= L, angle(q - p, -dV) <= alpha} -- a cone
of half-angle ``alpha`` and slant length ``L`` with apex at the robot centre and axis
opposite to dV, closed by a spherical cap. :func:`plume_distance` gives the exact
Euclidean distance from points to that set, so a sphere is plumed iff its centre is closer
than its radius. Capsules are checked through sample points along the strut spaced ``h``
apart with the radius inflated by ``h/2``; since the distance to the sector is
1-Lipschitz this is conservative (never misses a hit).

Sampling padding (why a check at step dt is conservative). Between two samples t_k and
t_k + dt the robot is at most dt/2 (in time) from one of them, and it moves at most
``v_max * dt/2`` in that time, where ``v_max`` bounds its speed on the interval. With
sampled speeds ``|v_k|`` and an acceleration bound ``a_max`` (linearised relative motion,
:func:`relative_accel_bound`), ``v_max <= max_k |v_k| + a_max dt/2``, so

    pad = (max_k |v_k| + a_max dt / 2) * dt / 2                          (conservative pad)

added to every keep-out radius guarantees that *no* point of the continuous arc (hence no
finer independent check) is inside a keep-out when every sample clears the padded radius.
A moving keep-out moves between our samples too; its own speed bound (largest speed of
its piecewise-linear centre path) adds ``v_obs_max * dt/2``. That is the pad used by
:class:`KeepOutGrid`; it grows with dt, which is why coarse steps find fewer feasible arcs
(paper Table 7).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "MovingSphere",
    "KeepOuts",
    "KeepOutGrid",
    "point_segment_distance",
    "plume_distance",
    "plume_hits",
    "conservative_pad",
    "relative_accel_bound",
]


def _vec3(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {value!r}")
    return arr


@dataclass(frozen=True)
class MovingSphere:
    """A moving spherical keep-out: centre ``centers[i]`` (m, LVLH) at ``times[i]`` (s).

    Linear interpolation between samples; before ``times[0]`` / after ``times[-1]`` the end
    centre holds (as in ``KeepOut.msg``). ``radius`` in m. A single sample = static.
    """

    times: np.ndarray
    centers: np.ndarray
    radius: float
    label: str = ""

    def __post_init__(self):
        t = np.atleast_1d(np.asarray(self.times, dtype=float))
        c = np.asarray(self.centers, dtype=float).reshape(-1, 3)
        if t.ndim != 1 or len(t) != len(c) or len(t) == 0:
            raise ValueError("MovingSphere: need as many times as centres (at least one)")
        if np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)) or not np.all(np.isfinite(c)):
            raise ValueError("MovingSphere: times must be finite and non-decreasing")
        if not (np.isfinite(self.radius) and self.radius >= 0):
            raise ValueError("MovingSphere: radius must be finite and >= 0")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "centers", c)
        object.__setattr__(self, "radius", float(self.radius))

    def centers_at(self, t) -> np.ndarray:
        """Centres (m, LVLH) at times ``t`` (s), shape ``t.shape + (3,)``."""
        t = np.asarray(t, dtype=float)
        if len(self.times) == 1:
            return np.broadcast_to(self.centers[0], t.shape + (3,)).copy()
        flat = t.reshape(-1)
        out = np.stack([np.interp(flat, self.times, self.centers[:, i]) for i in range(3)],
                       axis=-1)
        return out.reshape(t.shape + (3,))

    @property
    def max_speed(self) -> float:
        """Largest speed (m/s) of the piecewise-linear centre path."""
        if len(self.times) < 2:
            return 0.0
        dt = np.diff(self.times)
        dx = np.linalg.norm(np.diff(self.centers, axis=0), axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.where(dt > 0, dx / np.where(dt > 0, dt, 1.0), np.where(dx > 0, np.inf, 0.0))
        return float(np.max(v))


@dataclass(frozen=True)
class KeepOuts:
    """All keep-outs of one planning request (eq. 13), in m, LVLH.

    sphere_centers (S,3), sphere_radii (S,): static obstacles.
    capsule_a, capsule_b (C,3), capsule_radii (C,): installed struts.
    moving: other robots' trajectories (:class:`MovingSphere`).
    plume_sample_spacing: spacing h (m) of the points used to test capsules against plume
    cones (radius inflated by h/2, conservative).
    """

    sphere_centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sphere_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    capsule_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    capsule_b: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    capsule_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    moving: tuple = ()
    plume_sample_spacing: float = 0.25

    def __post_init__(self):
        sc = np.asarray(self.sphere_centers, dtype=float).reshape(-1, 3)
        sr = np.asarray(self.sphere_radii, dtype=float).reshape(-1)
        ca = np.asarray(self.capsule_a, dtype=float).reshape(-1, 3)
        cb = np.asarray(self.capsule_b, dtype=float).reshape(-1, 3)
        cr = np.asarray(self.capsule_radii, dtype=float).reshape(-1)
        if len(sc) != len(sr) or len(ca) != len(cb) or len(ca) != len(cr):
            raise ValueError("KeepOuts: centre/radius or a/b/radius counts differ")
        for name, arr in (("sphere", sc), ("sphere radius", sr), ("capsule a", ca),
                          ("capsule b", cb), ("capsule radius", cr)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"KeepOuts: {name} values must be finite")
        if np.any(sr < 0) or np.any(cr < 0):
            raise ValueError("KeepOuts: radii must be >= 0")
        if not self.plume_sample_spacing > 0:
            raise ValueError("KeepOuts: plume_sample_spacing must be > 0")
        moving = tuple(self.moving)
        for m in moving:
            if not isinstance(m, MovingSphere):
                raise TypeError("KeepOuts.moving: expected MovingSphere items")
        object.__setattr__(self, "sphere_centers", sc)
        object.__setattr__(self, "sphere_radii", sr)
        object.__setattr__(self, "capsule_a", ca)
        object.__setattr__(self, "capsule_b", cb)
        object.__setattr__(self, "capsule_radii", cr)
        object.__setattr__(self, "moving", moving)
        # Sample points along each strut for the plume test (conservative, see module doc).
        pts, rad, owner = [], [], []
        h = float(self.plume_sample_spacing)
        for c, (a, b, r) in enumerate(zip(ca, cb, cr)):
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / h)) + 1)
            s = np.linspace(0.0, 1.0, n)[:, None]
            pts.append(a + s * (b - a))
            spacing = np.linalg.norm(b - a) / (n - 1)
            rad.append(np.full(n, r + 0.5 * spacing))
            owner.append(np.full(n, c))
        object.__setattr__(self, "_capsule_point_owner",
                           np.concatenate(owner) if owner else np.zeros(0, int))
        object.__setattr__(self, "_capsule_points",
                           np.concatenate(pts) if pts else np.zeros((0, 3)))
        object.__setattr__(self, "_capsule_point_radii",
                           np.concatenate(rad) if rad else np.zeros(0))

    @classmethod
    def build(cls, spheres: Iterable = (), capsules: Iterable = (), moving: Iterable = (),
              plume_sample_spacing: float = 0.25) -> KeepOuts:
        """From lists: spheres [(centre(3), radius)], capsules [(a(3), b(3), radius)],
        moving [MovingSphere or (times, centres, radius)]."""
        spheres = list(spheres)
        capsules = list(capsules)
        mv = [m if isinstance(m, MovingSphere) else MovingSphere(*m) for m in moving]
        return cls(
            sphere_centers=np.array([_vec3(c, "sphere centre") for c, _ in spheres]).reshape(-1, 3),
            sphere_radii=np.array([float(r) for _, r in spheres]),
            capsule_a=np.array([_vec3(a, "capsule a") for a, _, _ in capsules]).reshape(-1, 3),
            capsule_b=np.array([_vec3(b, "capsule b") for _, b, _ in capsules]).reshape(-1, 3),
            capsule_radii=np.array([float(r) for _, _, r in capsules]),
            moving=tuple(mv),
            plume_sample_spacing=plume_sample_spacing,
        )

    @property
    def empty(self) -> bool:
        return len(self.sphere_radii) == 0 and len(self.capsule_radii) == 0 and not self.moving

    def clearance(self, points, times) -> np.ndarray:
        """Signed distance (m) from ``points`` (...,3) at ``times`` (...) to the nearest
        keep-out surface (negative inside). ``inf`` when there are no keep-outs."""
        p = np.asarray(points, dtype=float)
        t = np.broadcast_to(np.asarray(times, dtype=float), p.shape[:-1])
        out = np.full(p.shape[:-1], np.inf)
        if len(self.sphere_radii):
            d = np.linalg.norm(p[..., None, :] - self.sphere_centers, axis=-1) - self.sphere_radii
            out = np.minimum(out, d.min(axis=-1))
        if len(self.capsule_radii):
            d = point_segment_distance(p, self.capsule_a, self.capsule_b) - self.capsule_radii
            out = np.minimum(out, d.min(axis=-1))
        for m in self.moving:
            d = np.linalg.norm(p - m.centers_at(t), axis=-1) - m.radius
            out = np.minimum(out, d)
        return out

    def plume_targets(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Centres (N,3) and radii (N,) of every body a burn at time ``t`` (s) must not
        plume: obstacle spheres, strut sample points (inflated), other robots at ``t``."""
        cs = [self.sphere_centers, self._capsule_points]
        rs = [self.sphere_radii, self._capsule_point_radii]
        for m in self.moving:
            cs.append(m.centers_at(np.asarray([t]))[0][None, :])
            rs.append(np.array([m.radius]))
        return np.concatenate(cs), np.concatenate(rs)


def point_segment_distance(points, a, b) -> np.ndarray:
    """Distance (m) from points (...,3) to segments a-b (C,3): shape (..., C)."""
    p = np.asarray(points, dtype=float)[..., None, :]
    a = np.asarray(a, dtype=float)
    ab = np.asarray(b, dtype=float) - a
    denom = np.einsum("ci,ci->c", ab, ab)
    s = np.einsum("...ci,ci->...c", p - a, ab) / np.where(denom > 0, denom, 1.0)
    s = np.clip(s, 0.0, 1.0)
    closest = a + s[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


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
    u = np.asarray(axis, dtype=float)
    un = np.linalg.norm(u, axis=-1, keepdims=True)
    u = u / np.where(un > 0, un, 1.0)
    q = np.asarray(points, dtype=float) - apex
    q, u = np.broadcast_arrays(q, u)
    d2 = np.einsum("...i,...i->...", q, q)
    along = np.einsum("...i,...i->...", q, u)
    return _sector_distance(d2, along, half_angle, length)


def _sector_distance(d2, along, half_angle: float, length: float) -> np.ndarray:
    """Distance (m) to the plume sector of :func:`plume_distance` from the squared
    distance ``d2`` (m^2) of each point to the apex and its component ``along`` (m) the
    unit exhaust axis (same shapes)."""
    d = np.sqrt(d2)
    perp = np.sqrt(np.maximum(d2 - along * along, 0.0))
    ca, sa = math.cos(half_angle), math.sin(half_angle)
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
    nud = np.sqrt(mu / p**3) * (1.0 + e) ** 2
    rmin = a * (1.0 - e)
    nudd = 2.0 * e * np.sqrt(mu / p) * nud / rmin
    k_r = nudd + nud * nud + 2.0 * mu / rmin**3
    return 1.5 * (2.0 * nud * np.asarray(v_max, float) + k_r * np.asarray(r_max, float))


class KeepOutGrid:
    """Keep-outs evaluated on the planner's time grid ``t_j = t0 + j*dt`` (j = 0..J).

    Moving centres are interpolated once at every grid time, so checking arcs sampled on
    the grid is one vectorised distance computation. ``clearance(points, j)`` returns the
    signed distance (m) to the nearest keep-out surface at grid indices ``j``, with moving
    keep-outs already shrunk by their own motion pad ``v_obs_max*dt/2`` (module doc).
    """

    def __init__(self, keepouts: KeepOuts, t0: float, dt: float, n_steps: int):
        self.keepouts = keepouts
        self.t0 = float(t0)
        self.dt = float(dt)
        self.n_steps = int(n_steps)
        times = self.t0 + self.dt * np.arange(self.n_steps + 1)
        if keepouts.moving:
            self.moving_centers = np.stack([m.centers_at(times) for m in keepouts.moving],
                                           axis=1)                     # (J+1, M, 3)
            self.moving_radii = np.array(
                [m.radius + 0.5 * self.dt * min(m.max_speed, 1e6) for m in keepouts.moving])
        else:
            self.moving_centers = np.zeros((self.n_steps + 1, 0, 3))
            self.moving_radii = np.zeros(0)
        self.moving_bare_radii = np.array([m.radius for m in keepouts.moving])
        # moving centres per keep-out, component-major: (M, 3, J+1)
        self._moving_soa = np.ascontiguousarray(self.moving_centers.transpose(1, 2, 0))
        self.max_moving_speed = max([min(m.max_speed, 1e6) for m in keepouts.moving],
                                    default=0.0)
        self.static_targets = np.concatenate([keepouts.sphere_centers,
                                              keepouts._capsule_points])
        self.static_target_radii = np.concatenate([keepouts.sphere_radii,
                                                   keepouts._capsule_point_radii])
        # bounding sphere of all struts (capsules and their plume sample points): points
        # farther than a cutoff from it need no per-strut distance (see clearance)
        if len(keepouts.capsule_radii):
            ends = np.concatenate([keepouts.capsule_a, keepouts.capsule_b])
            self.strut_center = 0.5 * (ends.min(axis=0) + ends.max(axis=0))
            self.strut_radius = float(np.max(np.linalg.norm(ends - self.strut_center, axis=1))
                                      + keepouts.capsule_radii.max()
                                      + 0.5 * keepouts.plume_sample_spacing)
        else:
            self.strut_center = np.zeros(3)
            self.strut_radius = 0.0
        # segment data for the BLAS form of point-segment distances (clearance), in
        # spatial groups of <= 6 struts (median splits) with bounding spheres
        self._ab = keepouts.capsule_b - keepouts.capsule_a                 # (C,3)
        self._den = np.maximum(np.einsum("ci,ci->c", self._ab, self._ab), 1e-300)
        self._a_ab = np.einsum("ci,ci->c", keepouts.capsule_a, self._ab)
        self._aa = np.einsum("ci,ci->c", keepouts.capsule_a, keepouts.capsule_a)
        self._groups = []
        if len(keepouts.capsule_radii):
            mids = 0.5 * (keepouts.capsule_a + keepouts.capsule_b)
            todo = [np.arange(len(mids))]
            while todo:
                ids = todo.pop()
                if len(ids) <= 6:
                    ends = np.concatenate([keepouts.capsule_a[ids], keepouts.capsule_b[ids]])
                    c = 0.5 * (ends.min(axis=0) + ends.max(axis=0))
                    r = float(np.max(np.linalg.norm(ends - c, axis=1))
                              + keepouts.capsule_radii[ids].max())
                    self._groups.append((ids, c, r))
                    continue
                ax = int(np.argmax(np.ptp(mids[ids], axis=0)))
                order = ids[np.argsort(mids[ids, ax], kind="stable")]
                todo += [order[:len(order) // 2], order[len(order) // 2:]]
        # per strut group: its plume sample points and their bounding sphere (centre,
        # radius including the points' inflated radii), for the plume test
        self._plume_groups = []
        owner = keepouts._capsule_point_owner
        for ids, _, _ in self._groups:
            sel = np.isin(owner, ids)
            pts = keepouts._capsule_points[sel]
            prad = keepouts._capsule_point_radii[sel]
            c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            r = float(np.max(np.linalg.norm(pts - c, axis=1) + prad))
            self._plume_groups.append((pts, prad, c, r))
        # their bounding spheres as arrays (G,3), (G,)
        self._plume_group_c = np.array([c for _, _, c, _ in self._plume_groups]).reshape(-1, 3)
        self._plume_group_r = np.array([r for _, _, _, r in self._plume_groups])
        n_sph = len(keepouts.sphere_radii)
        # bodies a plume must miss that are single spheres -- obstacles and other
        # robots (bare radius) -- as one table per grid time: (J+1, S+M, 3), (S+M,)
        self.body_targets = np.concatenate(
            [np.broadcast_to(keepouts.sphere_centers, (self.n_steps + 1, n_sph, 3)),
             self.moving_centers], axis=1)
        self.body_target_radii = np.concatenate([keepouts.sphere_radii,
                                                 self.moving_bare_radii])
        self.sphere_targets = self.static_targets[:n_sph]
        self.sphere_target_radii = self.static_target_radii[:n_sph]
        self.strut_targets = self.static_targets[n_sph:]
        self.strut_target_radii = self.static_target_radii[n_sph:]
        # few spheres and moving keep-outs (the usual case): all of them as one table of
        # centres per grid time, component-major (T*3, J+1) (T = spheres + moving), and
        # their radii (T,) -- clearance() then needs one gather and five array ops
        n_mov = len(self.moving_radii)
        self._few = 0 < n_sph + n_mov and n_sph <= 4 and n_mov <= 8
        if self._few:
            static = np.broadcast_to(keepouts.sphere_centers.reshape(n_sph, 3, 1),
                                     (n_sph, 3, self.n_steps + 1))
            self._pt_soa = np.ascontiguousarray(
                np.concatenate([static, self._moving_soa]).reshape(3 * (n_sph + n_mov), -1))
            self._pt_static = keepouts.sphere_centers.reshape(n_sph, 3, 1).copy()
            self._pt_r = np.concatenate([keepouts.sphere_radii, self.moving_radii])[:, None]

    def plume_body_gap(self, points, j) -> np.ndarray:
        """Lower bound (m) of the distance from each point (A,3) at grid index j (A,)
        (clipped to 0..n_steps) to the surface of every body a plume must miss: obstacle
        spheres, other robots (bare radius) and the strut groups' bounding spheres; inf
        if there is none. A plume of length L fired from the point is clear by at least
        this bound - L (its sector lies in the ball of radius L around the apex), so
        :meth:`plume_clearance` there is >= bound - L whatever the burn."""
        p = np.asarray(points, float).reshape(-1, 3)
        out = np.full(len(p), np.inf)
        if len(self.body_target_radii):
            q = self.body_targets.take(np.asarray(j).reshape(-1), axis=0, mode="clip") \
                - p[:, None, :]
            out = (np.sqrt(np.einsum("bti,bti->bt", q, q)) - self.body_target_radii).min(1)
        if len(self._plume_group_r):
            q = p[:, None, :] - self._plume_group_c
            g = (np.sqrt(np.einsum("bgi,bgi->bg", q, q)) - self._plume_group_r).min(1)
            out = np.minimum(out, g)
        return out

    def plume_clearance(self, apex, dv, j, half_angle: float, length: float,
                        cutoff: float = np.inf) -> np.ndarray:
        """Smallest gap (m) between the plume of each burn and any keep-out body.

        Burns (A,): positions ``apex`` (A,3) m, impulses ``dv`` (A,3) m/s, grid indices
        ``j`` (A,) (other robots are taken at the burn's grid time, bare radius). Negative
        = the exhaust cone touches a body (eq. 14 violated); ``inf`` for a zero burn.
        Exact wherever it is below ``cutoff`` (m); elsewhere it may be a lower bound that
        is itself >= cutoff (a strut group whose bounding sphere is at least ``cutoff``
        from the plume sector -- the sector distance is 1-Lipschitz -- is not sampled).
        """
        apex = np.asarray(apex, float).reshape(-1, 3)
        dv = np.asarray(dv, float).reshape(-1, 3)
        j = np.asarray(j)
        if j.shape != (len(apex),):
            j = np.broadcast_to(j, (len(apex),))
        if length <= 0:
            return np.full(len(apex), np.inf)
        n2 = np.einsum("ai,ai->a", dv, dv)
        live = n2 > 1e-24                                # |dv| > 1e-12 m/s
        all_live = bool(live.all())
        if not all_live and not live.any():
            return np.full(len(apex), np.inf)
        if all_live:
            jj, a3, dv3 = j, apex, dv
        else:
            jj, a3, dv3, n2 = j[live], apex[live], dv[live], n2[live]
        best = np.inf
        if len(self.body_target_radii):                 # obstacle spheres, other robots
            # plume_distance's arithmetic on (B, T) arrays without broadcasting copies;
            # grid indices outside 0..n_steps are clipped (np.take mode)
            u = dv3 / -np.sqrt(n2)[:, None]                                   # unit axis
            q = self.body_targets.take(jj, axis=0, mode="clip") - a3[:, None, :]
            d = _sector_distance(np.einsum("bti,bti->bt", q, q),
                                 np.einsum("bti,bi->bt", q, u), half_angle, length)
            best = (d - self.body_target_radii).min(axis=-1)
        if self._plume_groups:
            a, u = a3[:, None, :], -dv3[:, None, :]
            # per strut group: the exact sector distance to its bounding sphere is a lower
            # bound of every point's gap; only groups closer than `cutoff` are sampled
            lb = (plume_distance(a, u, half_angle, length, self._plume_group_c[None])
                  - self._plume_group_r)                                          # (B,G)
            for k, (pts, prad, _, _) in enumerate(self._plume_groups):
                near = lb[:, k] < cutoff
                best = np.minimum(best, np.where(near, np.inf, lb[:, k]))
                if np.any(near):
                    d = plume_distance(a[near], u[near], half_angle, length, pts[None])
                    best[near] = np.minimum(best[near], (d - prad).min(axis=-1))
        if np.ndim(best) == 0:                           # no bodies, no struts
            best = np.full(len(jj), best)
        if all_live:
            return best
        out = np.full(len(apex), np.inf)
        out[live] = best
        return out

    def clearance(self, points, j, cutoff: float = np.inf) -> np.ndarray:
        """Signed clearance (m) of points (...,3) at grid indices j (...) (module doc).

        Exact wherever it is below ``cutoff`` (m); elsewhere it may be replaced by a lower
        bound that is itself >= cutoff (points far from every strut skip the per-strut
        distances) -- so any comparison against a threshold <= cutoff is unchanged.
        Few spheres / moving keep-outs are handled one at a time on component arrays
        (contiguous, no tiny trailing axes); many by one matrix product."""
        p = np.asarray(points, dtype=float)
        shape = p.shape[:-1]
        flat = p.reshape(-1, 3)
        n = len(flat)
        ko = self.keepouts
        if self._few:
            return self.clearance_soa(np.ascontiguousarray(flat.T), j, shape, cutoff)
        out = np.full(n, np.inf)
        comp = None
        if len(ko.sphere_radii) or len(self.moving_radii):
            comp = np.ascontiguousarray(flat.T)                       # (3, n)
        if 0 < len(ko.sphere_radii) <= 4:
            for c, r in zip(ko.sphere_centers, ko.sphere_radii):
                d = comp - c[:, None]
                np.minimum(out, np.sqrt(np.einsum("in,in->n", d, d)) - r, out=out)
        elif len(ko.sphere_radii):
            c = ko.sphere_centers
            d2 = (np.einsum("in,in->n", comp, comp)[:, None] - 2.0 * (flat @ c.T)
                  + np.einsum("ci,ci->c", c, c))
            out = np.minimum(out, (np.sqrt(np.maximum(d2, 0.0)) - ko.sphere_radii).min(axis=1))
        if len(ko.capsule_radii):
            out = np.minimum(out, self._capsule_clearance(flat, cutoff))
        if len(self.moving_radii):
            # grid indices outside 0..n_steps are clipped (np.take mode="clip")
            jj = np.asarray(j)
            if jj.shape != shape:
                jj = np.broadcast_to(jj, shape)
            jj = jj.reshape(-1)
            if len(self.moving_radii) <= 8:
                for m, r in enumerate(self.moving_radii):
                    d = comp - self._moving_soa[m].take(jj, axis=1, mode="clip")  # (3, n)
                    np.minimum(out, np.sqrt(np.einsum("in,in->n", d, d)) - r, out=out)
            else:
                diff = flat[:, None, :] - self.moving_centers.take(jj, axis=0, mode="clip")
                d = np.sqrt(np.einsum("nci,nci->nc", diff, diff)) - self.moving_radii
                out = np.minimum(out, d.min(axis=-1))
        return out.reshape(shape)


def _clearance_soa_impl(grid, comp, j, shape, cutoff=np.inf):
    """:meth:`KeepOutGrid.clearance` for few spheres and moving keep-outs (``_few``),
    from component-major points ``comp`` (3, n) at grid indices ``j`` (``shape`` or
    broadcastable to it, n = prod(shape)); returns the clearance (m) of shape ``shape``."""
    n = comp.shape[1]
    if len(grid.moving_radii):
        # grid indices outside 0..n_steps are clipped (np.take mode="clip")
        jj = np.asarray(j)
        if jj.shape != shape:
            jj = np.broadcast_to(jj, shape)
        c = grid._pt_soa.take(jj.reshape(-1), axis=1, mode="clip")
        d = comp - c.reshape(-1, 3, n)                                # (T, 3, n)
    else:
        d = comp - grid._pt_static
    out = (np.sqrt(np.einsum("tin,tin->tn", d, d)) - grid._pt_r).min(axis=0)
    if len(grid.keepouts.capsule_radii):
        out = np.minimum(out, grid._capsule_clearance(comp.T, cutoff))
    return out.reshape(shape)


KeepOutGrid.clearance_soa = _clearance_soa_impl


def _capsule_clearance_impl(grid, p, cutoff=np.inf):
    """min over capsules of (distance to segment - radius) for points p (...,3), exact
    below ``cutoff`` (a strut group whose bounding sphere is farther contributes that
    lower bound instead). Per group by matrix products: |p-a|^2 - 2 s e + s^2 |ab|^2
    with e = (p-a).ab, s = clip(e/|ab|^2, 0, 1)."""
    ko = grid.keepouts
    flat = p.reshape(-1, 3)
    out = np.full(len(flat), np.inf)
    pp = np.einsum("ni,ni->n", flat, flat)
    for ids, c, r in grid._groups:
        bound = np.sqrt(np.einsum("ni,ni->n", flat - c, flat - c)) - r
        near = bound < cutoff
        out = np.minimum(out, np.where(near, np.inf, bound))
        if not np.any(near):
            continue
        q = flat[near]
        pa = q @ ko.capsule_a[ids].T                              # (n,g)
        e = q @ grid._ab[ids].T - grid._a_ab[ids]
        den = grid._den[ids]
        sgm = np.clip(e / den, 0.0, 1.0)
        d2 = pp[near, None] - 2.0 * pa + grid._aa[ids] - 2.0 * sgm * e + sgm * sgm * den
        d = (np.sqrt(np.maximum(d2, 0.0)) - ko.capsule_radii[ids]).min(axis=-1)
        out[near] = np.minimum(out[near], d)
    return out.reshape(p.shape[:-1])


KeepOutGrid._capsule_clearance = _capsule_clearance_impl


def as_points(values: Sequence) -> np.ndarray:
    """Helper: a list of 3-vectors as an (N,3) float array."""
    return np.asarray(values, dtype=float).reshape(-1, 3)
