"""Independent verifier of commanded robot plans against the nonlinear two-body truth.

Frame and units everywhere: the target's LVLH/Hill frame (x radial outward, y along-track,
z along the orbit angular momentum); SI units (m, m/s, s, rad); times ``t`` in s since the
target's periapsis passage; states ``[x, y, z, vx, vy, vz]``; impulses ``dv`` in m/s
(LVLH), applied instantaneously.

Why "independent". The planner checks its constraints on the *linearized* motion (the
Yamanaka-Ankersen STM) at its own step with its own padding and plume code
(:mod:`truss_assembly.core.geometry`, :class:`truss_assembly.core.planning.PlanGrid`). A
bug there would be invisible to a test that reuses that code. This module shares nothing
with it but :func:`truss_assembly.core.dynamics.propagate_nonlinear` (the two-body truth):
every commanded plan (start state, departure time, impulse list) is re-propagated with
the nonlinear model at a fine step and the geometry below is written here from scratch:

* **collision** (paper eq. 13): the robot body (a sphere of ``robot_radius_m`` around its
  centre) must not penetrate any keep-out -- static spheres, capsules (installed struts,
  each active from its install time on), moving spheres (time-stamped centres, linear
  interpolation, end centres held). Between two fine samples the path is taken as the
  chord; the chord is within ``a dt^2 / 8`` of the true arc (a ~ 1e-3 m/s^2 at these
  ranges: 1e-6 m at dt = 0.1 s), far below the tolerances. Distances are exact
  segment-to-point and segment-to-segment distances, so a keep-out cannot be missed
  between samples.
* **separation**: the centres of any two robots stay ``min_separation_m`` apart at all
  times (robots hold their position -- idealized station keeping, as in the simulator --
  before their first plan, between plans and after their last one).
* **plume** (eq. 14): the exhaust of every non-zero burn is the solid spherical sector
  with apex at the robot centre, axis ``-dv``, half-angle ``plume_half_angle_rad`` and
  slant length ``plume_length_m``; it must not touch a keep-out body, an installed strut or
  another robot's body at the burn time. The sector is convex (half-angle <= pi/2), so the
  distance from a strut's axis segment to it is a convex function along the segment and is
  minimised exactly (to 1e-9 of the length) by golden-section search.
* **delta_v** (eq. 12): every impulse ``|dv|_2 <= delta_v_max_mps``.
* **goal_miss**: the truth state right after the last burn (at ``t_end``) is within
  ``goal_tol_m`` / ``goal_tol_mps`` of the commanded goal state (the planner's linear model
  and the truth differ by ~1e-4 of the range, mm at tens of metres).
* **discontinuity**: a robot's next plan starts where its previous one (truth) arrived.
* **invalid**: a plan with non-finite numbers, impulses outside ``[t0, t_end]``, or two
  plans of one robot overlapping in time.

Each violation is one :class:`Violation` per *episode* (a maximal run of violating
samples against one body), with its worst time and amount (m of penetration, m/s of
excess, m of miss).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from truss_assembly.core.dynamics import Orbit, propagate_nonlinear
from truss_assembly.core.geometry.keepouts import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.spec import DEFAULT_ROBOT

__all__ = [
    "Scene", "Violation",
    "VerifierOptions", "VerificationResult", "Verifier", "KINDS",
    "segment_point_distance", "segment_segment_distance", "sector_point_distance",
    "sector_segment_distance",
]

KINDS = ("collision", "separation", "plume", "delta_v", "goal_miss", "discontinuity",
         "invalid")
"""Violation kinds, in report order."""


# --------------------------------------------------------------------------- geometry
# Deliberately a copy, not an import of truss_assembly.core.geometry.distance (the one
# implementation the planner, coordination and access use): the verifier is independent
# of the code it checks, so a bug there cannot hide itself here. Keep it separate.
def segment_point_distance(p0, p1, c) -> np.ndarray:
    """Distance (m) from segments ``p0``-``p1`` (..., 3) to points ``c`` (..., 3).

    Broadcasts. A degenerate segment (p0 = p1) is a point."""
    p0 = np.asarray(p0, float)
    d = np.asarray(p1, float) - p0
    w = np.asarray(c, float) - p0
    dd = np.sum(d * d, axis=-1)
    lam = np.where(dd > 0, np.sum(w * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0)
    lam = np.clip(lam, 0.0, 1.0)
    return np.linalg.norm(w - lam[..., None] * d, axis=-1)


def segment_segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Exact distance (m) between segments ``p0``-``p1`` and ``q0``-``q1`` (..., 3).

    Broadcasts. Minimises |P(s) - Q(u)| over the unit square: the unconstrained optimum
    when it lies inside (non-parallel segments), else the best of the four edges (each a
    clamped point-segment projection); degenerate and parallel segments are covered by the
    edge cases."""
    p0, p1, q0, q1 = np.broadcast_arrays(*(np.asarray(v, float) for v in (p0, p1, q0, q1)))
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.sum(d1 * d1, -1)
    e = np.sum(d2 * d2, -1)
    b = np.sum(d1 * d2, -1)
    c = np.sum(d1 * r, -1)
    f = np.sum(d2 * r, -1)
    den = a * e - b * b
    ok = den > 1e-12 * np.maximum(a * e, 1e-300)
    safe = np.where(ok, den, 1.0)
    s = (b * f - c * e) / safe
    u = (a * f - b * c) / safe
    inside = ok & (s >= 0) & (s <= 1) & (u >= 0) & (u <= 1)
    interior = np.linalg.norm(r + s[..., None] * d1 - u[..., None] * d2, axis=-1)
    best = np.minimum.reduce([
        segment_point_distance(q0, q1, p0), segment_point_distance(q0, q1, p1),
        segment_point_distance(p0, p1, q0), segment_point_distance(p0, p1, q1)])
    return np.where(inside, np.minimum(interior, best), best)


def sector_point_distance(apex, axis, half_angle: float, length: float, points) -> np.ndarray:
    """Distance (m) from ``points`` (..., 3) to the solid spherical sector with ``apex``
    (3,) (m), unit-or-not ``axis`` (3,), ``half_angle`` in (0, pi/2] (rad) and slant
    ``length`` (m); 0 inside.

    By rotational symmetry the problem is 2-D in the meridian half-plane of the point,
    with axial coordinate ``s`` and radial ``rho``: the sector there is the circular
    sector of radius L between the axis and the ray at angle ``half_angle``. Inside the
    cone the distance is ``max(|q| - L, 0)``; outside it, the nearest point is on the
    boundary ray segment from the apex to ``L (cos a, sin a)``."""
    axis = np.asarray(axis, float)
    u = axis / np.linalg.norm(axis)
    q = np.asarray(points, float) - np.asarray(apex, float)
    s = q @ u
    rho = np.linalg.norm(q - s[..., None] * u, axis=-1)
    d = np.hypot(s, rho)
    ca, sa = math.cos(half_angle), math.sin(half_angle)
    in_cone = s >= d * ca - 1e-15
    lam = np.clip((s * ca + rho * sa) / length, 0.0, 1.0)
    out = np.hypot(s - lam * length * ca, rho - lam * length * sa)
    return np.where(in_cone, np.maximum(d - length, 0.0), out)


def sector_segment_distance(apex, axis, half_angle: float, length: float, a, b,
                            iterations: int = 60) -> np.ndarray:
    """Distance (m) from segments ``a``-``b`` (K, 3) to one sector (see
    :func:`sector_point_distance`), by golden-section search of the convex function
    ``lambda -> dist(a + lambda (b - a), sector)`` on [0, 1] (the sector is convex for
    half-angles <= pi/2). ``iterations`` = 60 shrinks the bracket by 0.618^60 ~ 3e-13."""
    a = np.asarray(a, float).reshape(-1, 3)
    b = np.asarray(b, float).reshape(-1, 3)
    if len(a) == 0:
        return np.zeros(0)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    lo = np.zeros(len(a))
    hi = np.ones(len(a))

    def f(lam):
        return sector_point_distance(apex, axis, half_angle, length,
                                     a + lam[:, None] * (b - a))

    x1 = hi - g * (hi - lo)
    x2 = lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(iterations):
        left = f1 <= f2                      # a minimiser lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        nx1 = np.where(left, hi - g * (hi - lo), x2)
        nx2 = np.where(left, x1, lo + g * (hi - lo))
        fp = f(np.where(left, nx1, nx2))     # one new probe per segment
        f1, f2 = np.where(left, fp, f2), np.where(left, f1, fp)
        x1, x2 = nx1, nx2
    ends = np.minimum(f(np.zeros(len(a))), f(np.ones(len(a))))
    return np.minimum(np.minimum(f1, f2), ends)


# --------------------------------------------------------------------------- scene
def _vec(value, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} numbers, got shape {np.shape(value)}")
    return arr


def _centers_at(moving: SphereKeepOut, t) -> np.ndarray:
    """Centres (len(t), 3) of a moving keep-out at times ``t`` (s): its own interpolation
    (linear, end centres held), not the planner's."""
    t = np.atleast_1d(np.asarray(t, float))
    times = np.atleast_1d(moving.times) if moving.moving else np.zeros(1)
    return np.stack([np.interp(t, times, moving.centers[:, i]) for i in range(3)], -1)


@dataclass(frozen=True)
class Scene:
    """Everything the robots must avoid (m, LVLH, s), in the core's shared keep-out types
    (only their numbers are read, none of their code): static ``spheres`` and moving
    ``moving`` (:class:`~truss_assembly.core.geometry.SphereKeepOut`), ``capsules``
    (:class:`~truss_assembly.core.geometry.CapsuleKeepOut`) each present for times
    ``t > capsule_from_s[i]`` (s; missing or ``-inf`` = always; typically the install
    start: the installing robot's arrival burn at that instant happens before the strut
    is there)."""

    spheres: tuple = ()
    capsules: tuple = ()
    capsule_from_s: tuple = ()
    moving: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "spheres", tuple(self.spheres))
        object.__setattr__(self, "capsules", tuple(self.capsules))
        object.__setattr__(self, "moving", tuple(self.moving))
        starts = tuple(float(t) for t in self.capsule_from_s)
        if len(starts) > len(self.capsules):
            raise ValueError("Scene: more capsule_from_s than capsules")
        starts += (-math.inf,) * (len(self.capsules) - len(starts))
        object.__setattr__(self, "capsule_from_s", starts)

    @classmethod
    def from_keepouts(cls, keepouts, capsule_active_from: Sequence[float] | None = None,
                      ) -> Scene:
        """Build from the planner's ``KeepOuts`` data attributes (``sphere_centers``,
        ``sphere_radii``, ``capsule_a``, ``capsule_b``, ``capsule_radii``, ``moving``).
        Only the numbers are read, none of its checking code."""
        sc = np.asarray(getattr(keepouts, "sphere_centers", np.zeros((0, 3))), float)
        sr = np.asarray(getattr(keepouts, "sphere_radii", np.zeros(0)), float)
        ca = np.asarray(getattr(keepouts, "capsule_a", np.zeros((0, 3))), float)
        cb = np.asarray(getattr(keepouts, "capsule_b", np.zeros((0, 3))), float)
        cr = np.asarray(getattr(keepouts, "capsule_radii", np.zeros(0)), float)
        act = (np.full(len(cr), -math.inf) if capsule_active_from is None
               else np.asarray(capsule_active_from, float))
        return cls(
            spheres=tuple(SphereKeepOut.at(c, r) for c, r in zip(sc.reshape(-1, 3), sr)),
            capsules=tuple(CapsuleKeepOut(a, b, r) for a, b, r in
                           zip(ca.reshape(-1, 3), cb.reshape(-1, 3), cr)),
            capsule_from_s=tuple(act),
            moving=tuple(getattr(keepouts, "moving", ())),
        )


# --------------------------------------------------------------------------- plans
@dataclass(frozen=True)
class _Plan:
    """The verifier's own reading of one commanded transfer (a
    :class:`~truss_assembly.core.trajectory.Trajectory`, only its numbers): robot
    ``robot_id``, ``start_state`` (6,) at ``t0`` (s), ``impulses`` ((t_s, dv[3]) ...) in
    m/s LVLH, ``goal_state`` (6,) required right after the last burn at ``t_end`` (s)."""

    robot_id: int
    t0: float
    start_state: np.ndarray
    impulses: tuple
    goal_state: np.ndarray
    t_end: float
    label: str = ""

    @classmethod
    def of(cls, trajectory) -> _Plan:
        return cls(robot_id=int(trajectory.robot_id), t0=float(trajectory.t_start_s),
                   start_state=np.asarray(trajectory.start_state, float).reshape(-1),
                   impulses=tuple((float(t), np.asarray(dv, float).reshape(-1)) for t, dv in
                                  zip(trajectory.impulse_times_s, trajectory.impulse_dv)),
                   goal_state=np.asarray(trajectory.goal_state, float).reshape(-1),
                   t_end=float(trajectory.t_end_s), label=str(trajectory.label))

    def problem(self) -> str:
        """'' if well-formed, else why not."""
        if self.start_state.shape != (6,) or not np.all(np.isfinite(self.start_state)):
            return "start_state must be 6 finite numbers"
        if not (math.isfinite(self.t0) and math.isfinite(self.t_end)):
            return "t0/t_end must be finite"
        if self.t_end < self.t0:
            return "t_end before t0"
        if self.goal_state.shape != (6,) or not np.all(np.isfinite(self.goal_state)):
            return "goal_state must be 6 finite numbers"
        for k, (t, dv) in enumerate(self.impulses):
            if dv.shape != (3,) or not np.all(np.isfinite(dv)) or not math.isfinite(t):
                return f"impulse {k} must be a finite time and 3 finite numbers"
            if not (self.t0 - 1e-9 <= t <= self.t_end + 1e-9):
                return f"impulse {k} at t={t:g} s is outside [t0, t_end]"
        return ""


@dataclass(frozen=True)
class Violation:
    """One violated constraint episode.

    kind: one of :data:`KINDS`; robot: robot id; time_s: worst time (s); amount: size of
    the violation (collision/separation/plume: m of penetration; delta_v: m/s above the
    limit; goal_miss/discontinuity: m or m/s of miss; invalid: nan); other: the body
    involved (keep-out label, ``robot_<j>``, ``impulse_<k>``, ...); detail: text."""

    kind: str
    robot: int
    time_s: float
    amount: float
    other: str = ""
    detail: str = ""

    def __str__(self) -> str:
        unit = "m/s" if self.kind == "delta_v" or "velocity" in self.detail else "m"
        return (f"{self.kind}: robot {self.robot} at t={self.time_s:.3f} s, "
                f"{self.amount:.4g} {unit}" + (f" ({self.other})" if self.other else "")
                + (f" {self.detail}" if self.detail else ""))


@dataclass(frozen=True)
class VerifierOptions:
    """Options of :class:`Verifier` (SI units).

    robot_radius_m: body radius of every robot (m); min_separation_m: least centre-to-centre
    distance of two robots (m); delta_v_max_mps: per-impulse limit |dv|_2 (m/s, eq. 12);
    plume_half_angle_rad in (0, pi/2] and plume_length_m: exhaust sector (eq. 14);
    step_s: fine re-propagation step (s); goal_tol_m / goal_tol_mps: allowed miss of the
    goal position / velocity; tol_m / tol_mps: numerical slack before a geometric /
    delta-v excess counts; rtol: integrator tolerance of the truth propagation.
    """

    # the limits are the cell's (core/spec.py); the checks are this module's own code
    robot_radius_m: float = DEFAULT_ROBOT.radius_m
    min_separation_m: float = 2.0
    delta_v_max_mps: float = DEFAULT_ROBOT.delta_v_max_mps
    plume_half_angle_rad: float = DEFAULT_ROBOT.plume_half_angle_rad
    plume_length_m: float = DEFAULT_ROBOT.plume_length_m
    step_s: float = 0.1
    goal_tol_m: float = 0.05
    goal_tol_mps: float = 1e-3
    tol_m: float = 1e-6
    tol_mps: float = 1e-9
    rtol: float = 1e-10

    def __post_init__(self):
        for name in ("robot_radius_m", "min_separation_m", "delta_v_max_mps", "plume_length_m",
                     "goal_tol_m", "goal_tol_mps", "tol_m", "tol_mps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"VerifierOptions.{name} must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.step_s) and self.step_s > 0):
            raise ValueError("VerifierOptions.step_s must be finite and > 0")
        if not 0 < self.plume_half_angle_rad <= math.pi / 2:
            raise ValueError("VerifierOptions.plume_half_angle_rad must be in (0, pi/2]")
        if not 0 < self.rtol < 1e-3:
            raise ValueError("VerifierOptions.rtol must be in (0, 1e-3)")


@dataclass
class VerificationResult:
    """Outcome of :meth:`Verifier.verify`.

    violations: every :class:`Violation` (time order within each kind); n_robots, n_plans,
    n_burns, n_samples (fine samples over all robots); min_clearance_m: least gap between a
    robot body and a keep-out surface (m, inf without keep-outs); min_separation_m: least
    centre distance of two robots (m); min_plume_gap_m: least gap between a plume sector
    and a body (m); max_dv_mps: largest |dv|_2; max_goal_miss_m: largest position miss;
    wall_time_s."""

    violations: list = field(default_factory=list)
    n_robots: int = 0
    n_plans: int = 0
    n_burns: int = 0
    n_samples: int = 0
    min_clearance_m: float = math.inf
    min_separation_m: float = math.inf
    min_plume_gap_m: float = math.inf
    max_dv_mps: float = 0.0
    max_goal_miss_m: float = 0.0
    wall_time_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.violations

    def of_kind(self, kind: str) -> list:
        return [v for v in self.violations if v.kind == kind]

    def counts(self) -> dict:
        return {k: len(self.of_kind(k)) for k in KINDS}

    def summary(self) -> str:
        if self.ok:
            return (f"ok: {self.n_plans} plans of {self.n_robots} robots, {self.n_burns} burns;"
                    f" min clearance {self.min_clearance_m:.3g} m, min separation "
                    f"{self.min_separation_m:.3g} m, min plume gap {self.min_plume_gap_m:.3g} m")
        return f"{len(self.violations)} violations: " + "; ".join(map(str, self.violations))


# --------------------------------------------------------------------------- verifier
def _episodes(bad: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs [i, j) of True in a 1-D bool array."""
    if not bad.any():
        return []
    b = np.concatenate([[False], bad, [False]]).astype(np.int8)
    d = np.diff(b)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


@dataclass
class _Track:
    """Truth positions (K, 3) of one robot on the global grid, burns and plan records."""

    positions: np.ndarray
    burns: list  # (t, index in grid, dv, plan label)


class Verifier:
    """``Verifier(options, orbit).verify(plans, scene)`` -> :class:`VerificationResult`."""

    def __init__(self, options: VerifierOptions | None = None, orbit: Orbit | None = None):
        self.options = options or VerifierOptions()
        if orbit is None:
            raise ValueError("Verifier: an Orbit is required")
        self.orbit = orbit

    def verify(self, plans: Iterable, scene: Scene | None = None,
               initial_positions: Mapping[int, Sequence[float]] | None = None,
               t_begin: float | None = None, t_finish: float | None = None,
               ) -> VerificationResult:
        """Re-propagate ``plans`` (:class:`~truss_assembly.core.trajectory.Trajectory`:
        start state, burns and goal are read, nothing else) with the nonlinear two-body
        model and check them.

        ``initial_positions``: robot id -> position (3,) m where a robot holds before its
        first plan (default its first plan's start; robots with no plan but a position
        here are holding all the time). ``t_begin``/``t_finish``: time window (s) of the
        check; default from the earliest plan start to the latest plan end.
        """
        import time as _time

        wall = _time.perf_counter()
        o = self.options
        scene = scene or Scene()
        res = VerificationResult()
        viol = res.violations
        by_robot: dict[int, list[_Plan]] = {}
        for p in map(_Plan.of, plans):
            why = p.problem()
            if why:
                viol.append(Violation("invalid", p.robot_id, p.t0 if math.isfinite(p.t0)
                                      else math.nan, math.nan, p.label, why))
                continue
            by_robot.setdefault(int(p.robot_id), []).append(p)
        for r, ps in by_robot.items():
            ps.sort(key=lambda p: p.t0)
            keep = [ps[0]]
            for p in ps[1:]:
                if p.t0 < keep[-1].t_end - 1e-9:
                    viol.append(Violation("invalid", r, p.t0, keep[-1].t_end - p.t0, p.label,
                                          "overlaps the robot's previous plan"))
                else:
                    keep.append(p)
            by_robot[r] = keep
        holders = dict(initial_positions or {})
        robots = sorted(set(by_robot) | set(holders))
        res.n_robots = len(robots)
        res.n_plans = sum(len(v) for v in by_robot.values())
        all_plans = [p for ps in by_robot.values() for p in ps]
        if not robots:
            res.wall_time_s = _time.perf_counter() - wall
            return res
        t_a = t_begin if t_begin is not None else min((p.t0 for p in all_plans), default=0.0)
        t_b = t_finish if t_finish is not None else max((p.t_end for p in all_plans),
                                                        default=t_a)
        t_b = max(t_b, t_a)
        extra = [p.t0 for p in all_plans] + [p.t_end for p in all_plans]
        extra += [t for p in all_plans for t, _ in p.impulses]
        extra += [t for t in scene.capsule_from_s if math.isfinite(t)]
        for m in scene.moving:
            extra += list(m.times)
        n = max(1, int(math.ceil((t_b - t_a) / o.step_s)))
        grid = np.concatenate([np.linspace(t_a, t_b, n + 1), np.asarray(extra, float)])
        grid = np.unique(grid[(grid >= t_a) & (grid <= t_b)])
        # merge near-duplicates (below 1 ns) so no zero-length segments appear
        grid = grid[np.concatenate([[True], np.diff(grid) > 1e-9])]
        tracks = {r: self._track(r, by_robot.get(r, []), holders.get(r), grid, res)
                  for r in robots}
        res.n_samples = len(grid) * len(robots)
        res.n_burns = sum(len(tr.burns) for tr in tracks.values())
        for dv_plan in all_plans:
            for k, (t, dv) in enumerate(dv_plan.impulses):
                mag = float(np.linalg.norm(dv))
                res.max_dv_mps = max(res.max_dv_mps, mag)
                if mag > o.delta_v_max_mps + o.tol_mps:
                    viol.append(Violation("delta_v", dv_plan.robot_id, t,
                                          mag - o.delta_v_max_mps, f"impulse_{k}",
                                          f"|dv| = {mag:.6g} m/s > {o.delta_v_max_mps:g}"))
        self._collisions(grid, tracks, scene, res)
        self._separation(grid, tracks, res)
        self._plumes(grid, tracks, scene, res)
        order = {k: i for i, k in enumerate(KINDS)}
        viol.sort(key=lambda v: (order.get(v.kind, 99), v.robot,
                                 v.time_s if math.isfinite(v.time_s) else -math.inf))
        res.wall_time_s = _time.perf_counter() - wall
        return res

    def verify_flown(self, tracks: Mapping[int, tuple], burns: Iterable = (),
                     scene: Scene | None = None) -> VerificationResult:
        """Check what the robots truly flew (a simulation's record, not its plans):
        ``tracks`` robot id -> ``(times (K,) s, positions (K, 3) m)`` sampled densely
        enough that linear interpolation between samples is the path (a simulator's
        ticks plus every event), ``burns`` ``(robot_id, t_s, dv (3,) m/s, label)`` every
        executed burn (dispersed, station keeping and corrections included). Collisions,
        separation, plume impingement (eq. 14, of every burn) and the Delta-V limit (eq.
        12), with this module's own geometry on a grid of ``step_s`` plus every sample;
        no propagation (the record is the truth)."""
        import time as _time

        wall = _time.perf_counter()
        o = self.options
        scene = scene or Scene()
        res = VerificationResult()
        recorded = {int(r): (np.asarray(t, float).reshape(-1),
                             np.asarray(p, float).reshape(-1, 3)) for r, (t, p) in tracks.items()}
        recorded = {r: tp for r, tp in recorded.items() if len(tp[0])}
        if not recorded:
            res.wall_time_s = _time.perf_counter() - wall
            return res
        t_a = min(float(t[0]) for t, _ in recorded.values())
        t_b = max(float(t[-1]) for t, _ in recorded.values())
        n = max(1, int(math.ceil((t_b - t_a) / o.step_s)))
        extra = np.concatenate([t for t, _ in recorded.values()]
                               + [np.asarray([t for t in scene.capsule_from_s
                                              if math.isfinite(t)], float)])
        grid = np.unique(np.concatenate([np.linspace(t_a, t_b, n + 1), extra]))
        grid = grid[(grid >= t_a) & (grid <= t_b)]
        flown = {r: _Track(np.stack([np.interp(grid, t, p[:, k]) for k in range(3)], -1), [])
                 for r, (t, p) in recorded.items()}
        for robot, t_s, dv, label in burns:
            robot, dv = int(robot), np.asarray(dv, float).reshape(3)
            if robot not in flown:
                continue
            j = int(np.argmin(np.abs(grid - float(t_s))))
            flown[robot].burns.append((float(t_s), flown[robot].positions[j].copy(), dv,
                                       str(label)))
            mag = float(np.linalg.norm(dv))
            res.max_dv_mps = max(res.max_dv_mps, mag)
            if mag > o.delta_v_max_mps + o.tol_mps:
                res.violations.append(Violation(
                    "delta_v", robot, float(t_s), mag - o.delta_v_max_mps, str(label),
                    f"|dv| = {mag:.6g} m/s > {o.delta_v_max_mps:g}"))
        res.n_robots = len(flown)
        res.n_samples = len(grid) * len(flown)
        res.n_burns = sum(len(tr.burns) for tr in flown.values())
        self._collisions(grid, flown, scene, res)
        self._separation(grid, flown, res)
        self._plumes(grid, flown, scene, res)
        order = {k: i for i, k in enumerate(KINDS)}
        res.violations.sort(key=lambda v: (order.get(v.kind, 99), v.robot,
                                           v.time_s if math.isfinite(v.time_s) else -math.inf))
        res.wall_time_s = _time.perf_counter() - wall
        return res

    # ---------------------------------------------------------------- truth tracks
    def _track(self, robot: int, plans: list, hold0, grid: np.ndarray,
               res: VerificationResult) -> _Track:
        o = self.options
        viol = res.violations
        pos = np.empty((len(grid), 3))
        if hold0 is not None:
            here = _vec(hold0, 3, f"initial_positions[{robot}]")
        elif plans:
            here = plans[0].start_state[:3].copy()
        else:  # pragma: no cover - robots come from plans or holders
            here = np.zeros(3)
        burns = []
        cursor = 0  # first grid index not yet filled
        for p in plans:
            if np.linalg.norm(p.start_state[:3] - here) > o.goal_tol_m:
                viol.append(Violation("discontinuity", robot, p.t0,
                                      float(np.linalg.norm(p.start_state[:3] - here)), p.label,
                                      "plan starts away from where the robot is"))
            i0 = int(np.searchsorted(grid, p.t0 - 1e-9))
            i1 = int(np.searchsorted(grid, p.t_end + 1e-9))  # grid[i0:i1] in [t0, t_end]
            pos[cursor:i0] = here
            t_eval = np.unique(np.concatenate([grid[i0:i1], [p.t0, p.t_end]]))
            imps = [(t, dv) for t, dv in p.impulses]
            states = propagate_nonlinear(self.orbit, p.start_state, p.t0, t_eval, imps,
                                         rtol=o.rtol)
            pos[i0:i1] = states[np.searchsorted(t_eval, grid[i0:i1])][:, :3]
            final = states[-1]
            miss = float(np.linalg.norm(final[:3] - p.goal_state[:3]))
            vmiss = float(np.linalg.norm(final[3:] - p.goal_state[3:]))
            res.max_goal_miss_m = max(res.max_goal_miss_m, miss)
            if miss > o.goal_tol_m:
                viol.append(Violation("goal_miss", robot, p.t_end, miss, p.label, "position"))
            if vmiss > o.goal_tol_mps:
                viol.append(Violation("goal_miss", robot, p.t_end, vmiss, p.label, "velocity"))
            for k, (t, dv) in enumerate(p.impulses):
                if np.any(dv != 0):
                    j = int(np.argmin(np.abs(t_eval - t)))
                    burns.append((t, states[j, :3].copy(), dv, f"{p.label}impulse_{k}"))
            here = final[:3].copy()
            cursor = i1
        pos[cursor:] = here
        return _Track(positions=pos, burns=burns)

    # ---------------------------------------------------------------- eq. 13
    def _collisions(self, grid, tracks, scene: Scene, res: VerificationResult) -> None:
        o = self.options
        r_body = o.robot_radius_m
        mid = 0.5 * (grid[:-1] + grid[1:]) if len(grid) > 1 else grid
        for robot, tr in tracks.items():
            P = tr.positions
            p0, p1 = (P[:-1], P[1:]) if len(P) > 1 else (P, P)
            for s_i, sph in enumerate(scene.spheres):
                gap = segment_point_distance(p0, p1, sph.centers[0]) - sph.radius_m - r_body
                self._report(res, "collision", robot, mid, gap, sph.label or f"sphere_{s_i}")
            for c_i, (cap, t_from) in enumerate(zip(scene.capsules, scene.capsule_from_s)):
                gap = segment_segment_distance(p0, p1, cap.a, cap.b) - cap.radius_m - r_body
                seg_t0 = grid[:-1] if len(grid) > 1 else grid
                gap = np.where(seg_t0 >= t_from - 1e-12, gap, np.inf)
                self._report(res, "collision", robot, mid, gap, cap.label or f"strut_{c_i}")
            for m_i, mov in enumerate(scene.moving):
                C = _centers_at(mov, grid)
                D = P - C
                d0, d1 = (D[:-1], D[1:]) if len(D) > 1 else (D, D)
                gap = segment_point_distance(d0, d1, np.zeros(3)) - mov.radius_m - r_body
                self._report(res, "collision", robot, mid, gap, mov.label or f"moving_{m_i}")

    def _report(self, res, kind, robot, times, gap, other, detail="") -> None:
        if kind in ("collision",):
            res.min_clearance_m = min(res.min_clearance_m, float(np.min(gap, initial=np.inf)))
        elif kind == "separation":
            res.min_separation_m = min(res.min_separation_m,
                                       float(np.min(gap, initial=np.inf))
                                       + self.options.min_separation_m)
        bad = gap < -self.options.tol_m
        for i, j in _episodes(bad):
            w = i + int(np.argmin(gap[i:j]))
            res.violations.append(Violation(kind, robot, float(times[w]), float(-gap[w]),
                                            other, detail or f"from t={times[i]:.3f} s to "
                                            f"t={times[j - 1]:.3f} s"))

    # ---------------------------------------------------------------- separation
    def _separation(self, grid, tracks, res: VerificationResult) -> None:
        o = self.options
        ids = sorted(tracks)
        mid = 0.5 * (grid[:-1] + grid[1:]) if len(grid) > 1 else grid
        for ii, a in enumerate(ids):
            for b in ids[ii + 1:]:
                D = tracks[a].positions - tracks[b].positions
                d0, d1 = (D[:-1], D[1:]) if len(D) > 1 else (D, D)
                gap = segment_point_distance(d0, d1, np.zeros(3)) - o.min_separation_m
                self._report(res, "separation", a, mid, gap, f"robot_{b}")

    # ---------------------------------------------------------------- eq. 14
    def _plumes(self, grid, tracks, scene: Scene, res: VerificationResult) -> None:
        o = self.options
        ha, L = o.plume_half_angle_rad, o.plume_length_m
        if L <= 0:
            return
        for robot, tr in tracks.items():
            for t, apex, dv, label in tr.burns:
                axis = -dv
                gaps, names = [], []
                if scene.spheres:
                    cs = np.array([s.centers[0] for s in scene.spheres])
                    rs = np.array([s.radius_m for s in scene.spheres])
                    gaps.append(sector_point_distance(apex, axis, ha, L, cs) - rs)
                    names += [s.label or f"sphere_{i}" for i, s in enumerate(scene.spheres)]
                live = [c for c, t_from in zip(scene.capsules, scene.capsule_from_s)
                        if t_from < t]
                if live:
                    a = np.array([c.a for c in live])
                    b = np.array([c.b for c in live])
                    rs = np.array([c.radius_m for c in live])
                    gaps.append(sector_segment_distance(apex, axis, ha, L, a, b) - rs)
                    names += [c.label or f"strut_{scene.capsules.index(c)}" for c in live]
                if scene.moving:
                    cs = np.concatenate([_centers_at(m, [t]) for m in scene.moving])
                    rs = np.array([m.radius_m for m in scene.moving])
                    gaps.append(sector_point_distance(apex, axis, ha, L, cs) - rs)
                    names += [m.label or f"moving_{i}" for i, m in enumerate(scene.moving)]
                others = [r for r in tracks if r != robot]
                if others:
                    j = int(np.argmin(np.abs(grid - t)))
                    cs = np.array([tracks[r].positions[j] for r in others])
                    gaps.append(sector_point_distance(apex, axis, ha, L, cs) - o.robot_radius_m)
                    names += [f"robot_{r}" for r in others]
                if not gaps:
                    continue
                g = np.concatenate(gaps)
                res.min_plume_gap_m = min(res.min_plume_gap_m, float(g.min()))
                for k in np.flatnonzero(g < -o.tol_m):
                    res.violations.append(Violation("plume", robot, float(t), float(-g[k]),
                                                    names[k], f"burn {label}, "
                                                    f"|dv| = {np.linalg.norm(dv):.4g} m/s"))
