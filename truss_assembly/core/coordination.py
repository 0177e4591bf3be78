"""Coordination of several robots under the paper's serial assembly strategy (pure numpy).

Frame and units: the target's LVLH/Hill frame (x radial outward, y along-track, z orbit
angular momentum), metres, m/s; times are seconds of simulation time since the target's
periapsis passage. A robot state is ``[x, y, z, vx, vy, vz]``.

**Serial assembly strategy** (paper section 1 and 4): the strut installations of a mission
sequence happen one at a time, in the sequence's order. Strut k's installation starts at
``max(install_end[k-1], arrive[k])``; the robot of task k leaves its previous hold point
(depot or the site of its previous strut) as soon as its own previous installation has
ended, so transfers overlap other robots' installations and transfers -- but only when the
inter-robot separation ``min_separation_m`` holds over the whole committed schedule.

**Committed schedule.** Each robot has a *track*: a piecewise-linear position history
(breakpoints = its transfers' sampled states), held constant before the first and after
the last breakpoint. Holding at a site or depot is modelled without drift (station
keeping, zero relative velocity), so the hold between two transfers is the constant piece
between them. Commits only append to a robot's track, and each commit is verified against
every other robot's *whole* track from the departure time on, including the open-ended
hold after the arrival. Invariant: every pair of tracks keeps ``min_separation_m`` at all
times; :func:`min_separation` computes the exact minimum between piecewise-linear tracks.

**Keep-out semantics** (the same in ``KeepOut.msg``, ``Capsule.msg``,
:mod:`truss_assembly.core.geometry` and here): a keep-out's radius is the radius of the
*body* to avoid; the planner keeps its own robot's centre at least ``radius +
robot_radius_m + safety_margin_m`` (plus its sampling pad) from the keep-out's centre or
axis. So obstacles are sent with their body radius and struts with the strut radius;
another robot is sent as a sphere of radius ``min_separation_m - robot_radius_m -
safety_margin_m + keep_out_pad_m`` -- a body grown so that the planner's own body radius
and margin complete the separation: the planner keeps robot centres ``min_separation_m +
keep_out_pad_m`` apart (plus its sampling pad; the exact check below is against
``min_separation_m``). ``robot_radius_m`` and ``safety_margin_m`` are the planners' values
(``robots.*`` of the cell config, one source). The scheduler's verification keeps the
robot *body* (``robot_radius_m``) out of every static keep-out and committed strut.

**Plumes between robots** (eq. 14). The planner checks its own burns against the other
robots it is given, but a robot committed *later* may come to hold inside the exhaust of
a burn committed *earlier*. So every commit is also checked both ways: the new plan's
burns against every other robot's position at the burn time, and every burn the other
robots have committed from the departure on against the new track (exhaust sector of
half-angle ``plume_half_angle_rad`` and length ``plume_length_m`` along ``-dv``, which
must stay ``robot_radius_m`` away from the other robot's centre).

**Decisions** when a candidate transfer fails verification (:class:`CellScheduler`):
1. replan with another seed (the request always carries the other robots' committed
   tracks as moving spherical keep-outs, holding robots as static spheres);
2. delay the departure by ``delay_step_s`` (up to ``max_delays`` times);
3. last resort: depart when every conflicting robot has reached its final hold;
4. a holding robot that blocks the goal site (closer than the separation to it) is first
   moved away by a verified transfer of its own ("evacuation"): to the site of its own
   next task when that site is clear of the goal site and of the other robots (the
   transfer it has to make anyway), else to a standby point near it (straight away from
   the goal site or from the structure, ``standby_distances_m`` beyond the separation
   from the goal site), and only as the last resort to its depot.
5. with ``clear_way_m`` > 0, when all of the above failed: the robots holding within that
   distance of the transfer's way (start-goal line) go to their depots, and the transfer
   is planned once more; failing that, the robot goes via its own depot (out of the
   structure, then in).
A plan that is not verified is never committed; when all options fail the task fails
with a reason.

**Lost robots.** A plan function raises :class:`RobotLost` when a robot can no longer
plan at all (its planner has stayed unreachable, not merely failed one request). The
scheduler is left as it was before the task (callers snapshot/restore around a commit);
:meth:`CellScheduler.retire` then takes the robot out of service: what it has committed
still happens (its commands are with the simulator); then it is *parked* -- sent back to
its depot, away from the structure, on a transfer planned by another robot's planner
(the robots share the dynamics) and verified like any other -- or, when no such plan is
found, it holds where its track ends, an obstacle the others keep away from. It is never
given a task or moved to make room again, and the remaining struts are sequenced again
for the robots left (the sequencer's replan, paper's allowed-set rule with the installed
and committed struts as the assembled part).
:meth:`CellExecutor.run` does that in-process with a ``replan`` function; the ROS
coordinator calls the sequencer's ``/assembly/replan``.

**Struts are keep-outs from their installation start** (not from their commit): a
transfer departing at t is planned against the struts whose installation starts before
``t + keep_out_horizon_s`` (a flight is shorter), and verified against every committed
strut over the part of its track from that strut's installation start on, the open-ended
hold at the goal included.

**Parking** (``park_after_installs`` > 0; off in the paper case): a robot whose next
installation is that many tasks away or more flies back to its depot right after
installing (:attr:`TaskRecord.retreat`, sent after the installation), and leaves its depot
at most ``park_lead_s`` before its next installation can start -- idle robots wait
outside the structure instead of inside it, where later struts close them in.

:class:`CellExecutor` runs a whole mission in-process with a plan function (the core
planner directly, no ROS); the ROS coordinator drives the same :class:`CellScheduler`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from truss_assembly.core.geometry import plume_distance

_EPS = 1e-24  # m^2: squared length below which a segment is a point


# ----------------------------------------------------------------------------- geometry
def segment_point_distance(p0: np.ndarray, p1: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance (m) from point(s) ``c`` to segment(s) ``p0``-``p1``; broadcasts ``(..., 3)``."""
    d = p1 - p0
    dd = np.einsum("...i,...i->...", d, d)
    s = np.einsum("...i,...i->...", c - p0, d) / np.where(dd > _EPS, dd, 1.0)
    s = np.clip(np.where(dd > _EPS, s, 0.0), 0.0, 1.0)
    closest = p0 + s[..., None] * d
    return np.linalg.norm(c - closest, axis=-1)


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
    cp = p0 + s[..., None] * d1
    cq = q0 + t[..., None] * d2
    dist = np.linalg.norm(cp - cq, axis=-1)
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

    def window(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """Breakpoints inside ``[t0, t1]`` plus the interpolated ends: ``(times, positions)``."""
        inner = (self.times > t0) & (self.times < t1)
        times = np.concatenate([[t0], self.times[inner], [t1]])
        return times, self.at(times)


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


# ---------------------------------------------------------------------------- keep-outs
@dataclass(frozen=True)
class SphereKeepOut:
    """Spherical keep-out. Static when ``times`` is empty (one centre), else moving:
    centres (m, LVLH) at ``times`` (s), linearly interpolated, end centres held outside.
    ``radius_m`` already padded. Mirrors ``truss_assembly_interfaces/KeepOut``."""

    label: str
    radius_m: float
    centers: np.ndarray               # (K, 3)
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def moving(self) -> bool:
        return len(self.times) > 0


@dataclass(frozen=True)
class CapsuleKeepOut:
    """All points within ``radius_m`` (m) of segment ``a``-``b`` (an installed strut)."""

    a: np.ndarray
    b: np.ndarray
    radius_m: float
    label: str = ""


def sphere_keep_outs(centres: Sequence[float], radii: Sequence[float]
                     ) -> list[SphereKeepOut]:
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
    return [SphereKeepOut(f"obstacle_{i + 1}", float(ri), ci[None].copy())
            for i, (ci, ri) in enumerate(zip(c.reshape(-1, 3), r))]


def path_clearance(track: Track, spheres: Sequence[SphereKeepOut],
                   capsules: Sequence[CapsuleKeepOut], t_from: float = -math.inf,
                   capsules_from_s: Sequence[float] | None = None) -> float:
    """Smallest distance (m) from a track's positions (times >= ``t_from``) to the surface
    of the static keep-outs (spheres, capsules); negative inside; ``inf`` when none.
    ``capsules_from_s`` (s sim time, parallel to ``capsules``): capsule i exists from then
    on (a strut from its installation start) -- only the track from then on, including
    the open-ended hold at its end, is checked against it; None: always there."""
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


# ----------------------------------------------------------------------- plan interface
@dataclass(frozen=True)
class TransferRequest:
    """What the coordinator asks a robot's planner (``PlanTrajectory.srv`` in numpy form).

    States ``[x y z vx vy vz]`` (m, m/s, LVLH) at ``start_time_s`` (s sim time).
    ``keep_outs``: static obstacles and the other robots (moving spheres);
    ``struts``: struts installed or committed, as capsules. ``0`` for a limit = the
    planner's configured value. ``planner_id``: the robot whose planner is asked (0 =
    ``robot_id``'s own; another robot's when a lost robot is parked, see
    :meth:`CellScheduler.retire` -- the robots share the dynamics, a planner plans for
    any of them).
    """

    robot_id: int
    start_state: np.ndarray
    goal_state: np.ndarray
    start_time_s: float
    keep_outs: tuple[SphereKeepOut, ...]
    struts: tuple[CapsuleKeepOut, ...]
    seed: int
    task_index: int = -1
    max_flight_time_s: float = 0.0
    delta_v_max_mps: float = 0.0
    time_budget_s: float = 0.0
    planner_id: int = 0


@dataclass
class TransferPlan:
    """A planner's answer. ``times`` (K,) s and ``states`` (K, 6) sample the arc from the
    departure to the arrival; ``impulse_times`` (M,) s and ``impulses`` (M, 3) m/s LVLH.
    ``raw`` carries the planner's own object (e.g. the ``Trajectory`` message) through to
    the commit, untouched."""

    success: bool
    reason: str = ""
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    states: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    impulse_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    impulses: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    delta_v_mps: float = 0.0          # sum over impulses of ||dv||_1 (eq. 15)
    planning_time_s: float = 0.0
    raw: object = None


PlanFunction = Callable[[TransferRequest], TransferPlan]


# -------------------------------------------------------------------------- scheduling
@dataclass(frozen=True)
class CoordinationOptions:
    """Options of the serial-strategy scheduler (SI units, sim time).

    min_separation_m: smallest allowed distance between two robots' centres (m); at
        least ``2 robot_radius_m``.
    robot_radius_m: radius of every robot's body (m; ``robots.radius_m`` of the cell
        config, the same value the planners use); the verification keeps the body out of
        static keep-outs and struts.
    safety_margin_m: the planners' extra keep-out margin (m; ``robots.safety_margin_m``).
        Robot keep-outs are sent with radius ``min_separation_m - robot_radius_m -
        safety_margin_m + keep_out_pad_m`` (module docstring).
    keep_out_pad_m: added to the robot keep-outs sent to the planner (m), so that the
        planner's own sampled check leaves margin above the exact separation check.
    clearance_tolerance_m: a plan whose robot body comes closer than ``-tolerance`` to a
        static keep-out or strut surface is rejected (m; the planner pads, this only
        absorbs rounding).
    standby_distances_m: distances (m) from the goal site of the standby points tried
        when a holding robot has to make room (beyond ``min_separation_m``: each value is
        added to it).
    arrival_tolerance_m: a plan must start and end within this distance of the request (m).
    replan_seeds: planner attempts (different seeds) per departure time.
    delay_step_s / max_delays: departure delays tried after the seeds fail (s, count).
    keep_out_horizon_s: how far beyond the departure other robots' tracks are sent as
        moving keep-outs (s); they hold their end centre after it.
    lead_time_s: smallest gap between "now" and a departure (s; ROS: covers planning and
        command latency).
    turnaround_s: smallest time between a robot's installation end or arrival and its
        next departure (s; releasing the strut, settling -- and it keeps a simulator from
        seeing a departure burn at the instant of an installation end or an arrival: a
        simulator that takes one transfer at a time needs that gap to accept the next).
    base_seed: seed of the first planner request; each request gets a distinct seed.
    plume_half_angle_rad / plume_length_m: exhaust sector of a burn (eq. 14; rad, m; a
        length of 0 turns the robot-robot plume check off; a plume must stay
        ``robot_radius_m`` away from another robot's centre).
    time_budget_max_s: a request whose planner ran out of time is tried again with twice
        the budget, up to this (s; at most ``time_budget_s`` = no growth).
    time_budget_s / max_flight_time_s / delta_v_max_mps: passed to the planner (0 =
        planner's configured value).
    park_after_installs: a robot whose next installation comes this many installations
        or more after the one it just made (or that has none left) flies back to its depot
        right after it, instead of holding inside the growing structure where later struts
        close it in and where it is in the others' way (0 = never: it holds, the paper's
        behaviour). A depot trip that finds no verified plan is skipped (it holds).
    park_lead_s: a robot leaving its depot departs no earlier than this long (s) before
        its installation can start at the earliest (the end of the installation before
        it), so it waits at home rather than at its site (0 = as soon as it is free).
    clear_way_m: when every option for a transfer failed, the holding robots within this
        distance (m) of the straight line from its start to its goal are sent to their
        depots (verified transfers, like any other) and the transfer is planned once
        more; failing that, the robot itself flies out to its depot and from there to
        the goal (0 = off: the task fails).
    """

    min_separation_m: float = 2.0
    robot_radius_m: float = 0.5
    safety_margin_m: float = 0.2
    keep_out_pad_m: float = 0.25
    clearance_tolerance_m: float = 1e-6
    arrival_tolerance_m: float = 1e-3
    replan_seeds: int = 3
    delay_step_s: float = 20.0
    max_delays: int = 6
    keep_out_horizon_s: float = 1.0e4
    lead_time_s: float = 0.0
    turnaround_s: float = 0.0
    base_seed: int = 1
    plume_half_angle_rad: float = 0.2618
    plume_length_m: float = 8.0
    time_budget_s: float = 0.0
    time_budget_max_s: float = 0.0
    max_flight_time_s: float = 0.0
    delta_v_max_mps: float = 0.0
    standby_distances_m: tuple[float, ...] = (0.5, 1.5, 3.0)
    park_after_installs: int = 0
    park_lead_s: float = 0.0
    clear_way_m: float = 0.0

    def __post_init__(self):
        for name in ("min_separation_m", "robot_radius_m", "safety_margin_m",
                     "keep_out_pad_m", "clearance_tolerance_m",
                     "arrival_tolerance_m", "delay_step_s", "keep_out_horizon_s",
                     "lead_time_s", "turnaround_s", "time_budget_s", "time_budget_max_s",
                     "max_flight_time_s", "delta_v_max_mps", "plume_length_m",
                     "park_lead_s", "clear_way_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"CoordinationOptions.{name} must be finite and >= 0, "
                                 f"got {v!r}")
        if not 0 < self.plume_half_angle_rad <= math.pi / 2:
            raise ValueError("CoordinationOptions.plume_half_angle_rad must be in (0, pi/2], "
                             f"got {self.plume_half_angle_rad!r}")
        if self.replan_seeds < 1 or self.max_delays < 0:
            raise ValueError("CoordinationOptions: replan_seeds >= 1 and max_delays >= 0")
        if self.min_separation_m < 2.0 * self.robot_radius_m:
            raise ValueError(f"CoordinationOptions.min_separation_m "
                             f"({self.min_separation_m} m) must be at least twice "
                             f"robot_radius_m ({self.robot_radius_m} m): bodies would touch")
        d = tuple(float(x) for x in self.standby_distances_m)
        if not all(math.isfinite(x) and x >= 0 for x in d):
            raise ValueError("CoordinationOptions.standby_distances_m must be finite >= 0")
        object.__setattr__(self, "standby_distances_m", d)


#: CoordinationOptions field -> (cell-config parameter, default in a cell, description).
#: The coordinator node declares exactly these (``coordination.*`` in its section, the
#: robots' body and exhaust cone from ``/**``: one source with the planners); in-process
#: runs read a config the same way (:func:`coordination_options_from_config`). The cell
#: defaults differ from the dataclass's (which suit tests) where a ROS cell needs time
#: for planning and commands (lead time, turnaround, keep-out horizon).
COORDINATION_PARAMETERS: dict[str, tuple[str, object, str]] = {
    "min_separation_m": ("coordination.min_separation_m", 2.0,
                         "m, smallest allowed robot-centre distance"),
    "robot_radius_m": ("robots.radius_m", 0.5, "m, robot body radius"),
    "safety_margin_m": ("robots.safety_margin_m", 0.2, "m, the planners' extra keep-out margin"),
    "keep_out_pad_m": ("coordination.keep_out_pad_m", 0.25,
                       "m, added to the separation in robot keep-outs"),
    "replan_seeds": ("coordination.replan_seeds", 3, "planner attempts per departure"),
    "delay_step_s": ("coordination.delay_step_s", 20.0, "s, departure delay step"),
    "max_delays": ("coordination.max_delays", 6, "departure delays tried"),
    "keep_out_horizon_s": ("coordination.keep_out_horizon_s", 2000.0,
                           "s, other robots' tracks sent to the planner"),
    "lead_time_s": ("coordination.lead_time_s", 60.0, "s sim time between now and a departure"),
    "turnaround_s": ("coordination.turnaround_s", 1.0,
                     "s between an installation end and the next departure"),
    "base_seed": ("coordination.base_seed", 1, "seed of the first plan request"),
    # robot-robot plumes across commits (eq. 14): the planners' cone (one source)
    "plume_half_angle_rad": ("robots.plume_half_angle_rad", 0.2618,
                             "rad, exhaust cone half-angle"),
    "plume_length_m": ("robots.plume_length_m", 8.0, "m, exhaust cone length (0 = no plume check)"),
    "time_budget_s": ("coordination.plan_time_budget_s", 0.0,
                      "s wall time per plan (0 = planner's value)"),
    "time_budget_max_s": ("coordination.plan_time_budget_max_s", 0.0,
                          "s, budget doubled up to this after a plan ran out of time"),
    "max_flight_time_s": ("coordination.max_flight_time_s", 0.0,
                          "s, T_max per transfer (0 = planner's value)"),
    "park_after_installs": ("coordination.park_after_installs", 0,
                            "back to the depot when the next installation is this many "
                            "tasks away (0 = never)"),
    "park_lead_s": ("coordination.park_lead_s", 0.0,
                    "s, leave the depot no earlier than this before the installation can "
                    "start (0 = when free)"),
    "clear_way_m": ("coordination.clear_way_m", 0.0,
                    "m, after a failed transfer, robots holding this close to its way go "
                    "home and it is planned again (0 = off)"),
}


def coordination_options_from_config(cfg, node: str = "coordinator",
                                     **overrides) -> CoordinationOptions:
    """:class:`CoordinationOptions` of a cell config (:class:`truss_assembly.core.config.
    CellConfig`) as the coordinator node ``node`` reads them (its section over ``/**``,
    :data:`COORDINATION_PARAMETERS` defaults); ``overrides`` (field=value) win. Raises
    ValueError for values the options refuse."""
    params = cfg.params_for(node)
    kw = {f: params.get(name, default)
          for f, (name, default, _text) in COORDINATION_PARAMETERS.items()}
    kw.update(overrides)
    return CoordinationOptions(**kw)


@dataclass(frozen=True)
class Task:
    """One strut installation of the sequence: ``index`` = position in execution order,
    ``site`` (m, LVLH) where the robot holds to install, ``install_s`` install time (s)."""

    index: int
    strut_id: int
    robot_id: int
    site: np.ndarray
    install_s: float
    sve_id: str = ""
    strut: CapsuleKeepOut | None = None   # the strut once installed (for later keep-outs)


@dataclass
class CommittedTransfer:
    """A verified transfer on the schedule (``plan.raw`` is what to send the simulator)."""

    robot_id: int
    task_index: int                   # the task it serves; -1: only making room
    t_start_s: float
    t_end_s: float
    plan: TransferPlan
    min_separation_m: float           # over [t_start, inf) against the other robots
    min_clearance_m: float            # robot body to static keep-outs and committed struts


@dataclass
class TaskRecord:
    """A committed task (times in s of sim time; ``transfer`` None when already at site)."""

    task: Task
    transfer_start_s: float
    arrive_s: float
    install_start_s: float
    install_end_s: float
    delta_v_mps: float
    transfer: CommittedTransfer | None
    evacuations: list[CommittedTransfer] = field(default_factory=list)
    attempts: int = 0
    decisions: list[str] = field(default_factory=list)
    retreat: CommittedTransfer | None = None   # back to the depot after the installation


class SchedulingError(RuntimeError):
    """A task could not be committed: every option failed (``reasons`` lists why)."""

    def __init__(self, task: Task, reasons: list[str]):
        self.task = task
        self.reasons = reasons
        last = "; ".join(reasons[-3:])
        super().__init__(f"task {task.index} (strut {task.strut_id}, robot {task.robot_id}) "
                         f"could not be scheduled after {len(reasons)} attempts: {last}")


class RobotLost(RuntimeError):
    """Raised by a plan function: robot ``robot_id`` cannot plan any more (e.g. its
    planner process has stayed unreachable longer than the coordinator's deadline).
    Unlike a failed plan, trying other seeds or departures cannot help: the robot is
    retired and its remaining tasks go to the others (module docstring)."""

    def __init__(self, robot_id: int, why: str = ""):
        self.robot_id = int(robot_id)
        self.why = why
        super().__init__(f"robot {robot_id} lost" + (f": {why}" if why else ""))


class CellScheduler:
    """The committed schedule plus the serial-strategy decisions (see module docstring).

    ``depots``: robot id -> hold position (m, LVLH) at ``t0_s``; ``static_keep_outs``:
    fixed obstacles; ``struts_installed``: capsules of struts already in place;
    ``homes``: robot id -> depot (m, LVLH) a robot may be sent back to and whose
    neighbourhood stays free (default: ``depots``; differs when a mission resumes with the
    robots held elsewhere, e.g. after a coordinator crash).
    :meth:`commit_task` plans, verifies and commits one task, in sequence order.
    """

    def __init__(self, options: CoordinationOptions, depots: dict[int, Sequence[float]],
                 plan_fn: PlanFunction, t0_s: float = 0.0,
                 static_keep_outs: Sequence[SphereKeepOut] = (),
                 struts_installed: Sequence[CapsuleKeepOut] = (),
                 homes: dict[int, Sequence[float]] | None = None):
        self.options = options
        self.plan_fn = plan_fn
        self.t0_s = float(t0_s)
        starts = {int(r): np.asarray(p, float) for r, p in depots.items()}
        self.depots = dict(starts) if homes is None else \
            {int(r): np.asarray(homes.get(r, starts[r]), float) for r in starts}
        self.tracks: dict[int, Track] = {r: Track.hold(p, t0_s) for r, p in starts.items()}
        self.busy_until: dict[int, float] = {r: self.t0_s for r in self.depots}
        self.static_keep_outs = tuple(static_keep_outs)
        self.struts = list(struts_installed)
        # s sim time from which each strut is in place (its installation start; -inf for
        # struts installed before): transfers ending before it do not meet it
        self.strut_from_s: list[float] = [-math.inf] * len(self.struts)
        self.records: list[TaskRecord] = []
        self.transfers: list[CommittedTransfer] = []
        self.last_install_end_s = self.t0_s
        self._prepositioned: dict[int, CommittedTransfer] = {}  # robot -> move to next site
        self.rejected: list[str] = []       # why planner answers failed verification
        self.lost: set[int] = set()          # retired robots (hold where their tracks end)
        self._proxy: dict[int, int] = {}     # lost robot -> robot whose planner plans it
        self._seed = int(options.base_seed)
        for r, p in starts.items():          # the start must satisfy the invariant
            for q, pq in starts.items():
                if q > r and np.linalg.norm(p - pq) < options.min_separation_m:
                    raise ValueError(f"depots of robots {r} and {q} are "
                                     f"{np.linalg.norm(p - pq):.3f} m apart, less than the "
                                     f"separation {options.min_separation_m} m")

    # -- keep-outs ---------------------------------------------------------------------
    def struts_by(self, t_s: float) -> tuple[CapsuleKeepOut, ...]:
        """The committed struts whose installation starts before ``t_s`` (s sim time):
        what a transfer departing at ``t`` can meet when ``t_s = t + keep_out_horizon_s``
        covers its flight (a strut installed later is not there yet; the verification
        checks every strut from its installation start, the hold included)."""
        return tuple(c for c, t in zip(self.struts, self.strut_from_s) if t < t_s)

    @property
    def robot_keep_out_radius_m(self) -> float:
        """m, radius of the sphere another robot is sent as: ``min_separation_m -
        robot_radius_m - safety_margin_m + keep_out_pad_m`` (the planner adds its own body
        radius and safety margin, see the module docstring), at least 0."""
        o = self.options
        return max(0.0, o.min_separation_m - o.robot_radius_m - o.safety_margin_m
                   + o.keep_out_pad_m)

    @property
    def room_m(self) -> float:
        """m, a holding robot closer than this to a goal site is moved away first, and a
        standby point keeps this distance: ``min_separation_m + 2 keep_out_pad_m`` (the
        planner needs ``min_separation_m + keep_out_pad_m`` at the goal)."""
        return self.options.min_separation_m + 2.0 * self.options.keep_out_pad_m

    def robot_keep_outs(self, robot_id: int, t_from: float) -> list[SphereKeepOut]:
        """Other robots' committed tracks over ``[t_from, t_from + horizon]`` as spheres of
        radius :attr:`robot_keep_out_radius_m`: static when the robot holds from
        ``t_from`` on, moving otherwise -- sampled up to the end of its track or of the
        horizon, whichever comes first (a keep-out's end centre holds after its last time,
        ``KeepOut.msg``; the horizon should cover a transfer's longest flight time)."""
        radius = self.robot_keep_out_radius_m
        out = []
        t1 = t_from + self.options.keep_out_horizon_s
        for r, tr in sorted(self.tracks.items()):
            if r == robot_id:
                continue
            if tr.t_end <= t_from:
                out.append(SphereKeepOut(f"robot_{r}", radius, tr.final_position[None].copy()))
            else:
                times, pos = tr.window(t_from, min(t1, tr.t_end))   # end centre holds
                out.append(SphereKeepOut(f"robot_{r}", radius, pos, times))
        return out

    def _next_seed(self) -> int:
        self._seed += 1
        return self._seed - 1

    def retire(self, robot_id: int, now_s: float = -math.inf, park: bool = True
               ) -> CommittedTransfer | None:
        """Take robot ``robot_id`` out of service (it can no longer plan): its committed
        track stays, it gets no task and is never moved to make room again
        (:meth:`commit_task` fails a task whose site it blocks). With ``park``, it is
        sent to its depot once its committed work is done (departure no earlier than
        ``now_s + lead_time_s``), on a transfer planned by the lowest-numbered active
        robot's planner (``TransferRequest.planner_id``) and verified and committed like
        any other; returns that transfer (to be sent to the simulator), or None when it
        is already there, no robot is left to plan, or no verified plan was found -- it
        then holds where its track ends, for good. ``KeyError`` for an unknown robot."""
        r = int(robot_id)
        if r not in self.tracks:
            raise KeyError(f"unknown robot {robot_id}")
        self.lost.add(r)
        # robots moved ahead to "their next task's site" were moved for the old sequence;
        # the replan that follows may give them other tasks
        self._prepositioned.clear()
        home = self.depots[r]
        active = self.active_robots
        if not park or not active or \
                np.linalg.norm(self.tracks[r].final_position - home) <= \
                self.options.arrival_tolerance_m:
            return None
        self._proxy[r] = active[0]
        snap = self.snapshot()
        try:
            t_dep = max(self.busy_until[r], now_s + self.options.lead_time_s)
            ct = self._transfer_with_fallbacks(r, home, t_dep, -1, [], [])
        except RobotLost:                    # the proxy's planner is gone as well
            self.restore(snap)
            ct = None
        finally:
            self._proxy.pop(r, None)
        return ct

    @property
    def active_robots(self) -> list[int]:
        """Robot ids still in service, ascending."""
        return sorted(r for r in self.tracks if r not in self.lost)

    # -- verification ------------------------------------------------------------------
    def verify(self, robot_id: int, plan: TransferPlan, start: np.ndarray, goal: np.ndarray,
               t_dep: float) -> tuple[bool, str, float, float, list[int], Track | None,
                                      bool]:
        """Check a plan against the schedule: shape, endpoints, separation from every other
        robot over ``[t_dep, inf)``, clearance of the robot body (``robot_radius_m``) to
        static keep-outs and committed struts.
        Returns ``(ok, reason, min_sep, clearance, conflicting_robots, new_track,
        hold_conflict)``; ``hold_conflict``: every separation conflict happens after the
        arrival, while the robot holds at the goal (another robot's committed track passes
        by later) -- no other plan from the same departure can avoid it."""
        opt = self.options
        if len(plan.times) < 2 or np.asarray(plan.states).shape != (len(plan.times), 6):
            return False, "plan has no sampled states", math.nan, math.nan, [], None, False
        times, pos = clean_samples(plan.times, plan.states)
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(pos))):
            return False, "plan has non-finite samples", math.nan, math.nan, [], None, False
        if abs(times[0] - t_dep) > 1e-6:
            return (False, f"plan starts at {times[0]:.3f} s, not at {t_dep:.3f} s",
                    math.nan, math.nan, [], None, False)
        if np.linalg.norm(pos[0] - start[:3]) > opt.arrival_tolerance_m:
            return (False, "plan does not start at the robot", math.nan, math.nan, [], None,
                    False)
        miss = float(np.linalg.norm(pos[-1] - goal[:3]))
        if miss > opt.arrival_tolerance_m:
            return (False, f"plan ends {miss:.4f} m from the site", math.nan, math.nan, [],
                    None, False)
        track = self.tracks[robot_id].appended(times, pos)
        closest = {r: min_separation(track, tr, t_dep)
                   for r, tr in self.tracks.items() if r != robot_id}
        seps = {r: d for r, (d, _t) in closest.items()}
        sep = min(seps.values(), default=math.inf)
        conflicts = [r for r, d in seps.items() if d < opt.min_separation_m]
        # the closest approach is the first time the separation is broken, or after it
        hold = bool(conflicts) and all(
            min_separation(track, self.tracks[r], t_dep, track.t_end)[0]
            >= opt.min_separation_m for r in conflicts)
        clear = path_clearance(track, self.static_keep_outs, self.struts, t_dep,
                               self.strut_from_s) - opt.robot_radius_m
        if conflicts:
            return (False, f"separation {sep:.3f} m < {opt.min_separation_m} m from robot(s) "
                    f"{conflicts}{' after the arrival' if hold else ''}", sep, clear,
                    conflicts, track, hold)
        plume_gaps = self._plume_gaps(robot_id, plan, track, t_dep)
        hit = sorted(r for r, g in plume_gaps.items() if g < 0)
        if hit:
            return (False, f"plume impingement with robot(s) {hit} (gap "
                    f"{min(plume_gaps[r] for r in hit):.3f} m)", sep, clear, hit, track,
                    False)
        if clear < -opt.clearance_tolerance_m:
            return (False, f"enters a keep-out (clearance {clear:.3f} m)", sep, clear, [],
                    track, False)
        return True, "", sep, clear, [], track, False

    def site_clear_from(self, site: np.ndarray, robot_id: int) -> float:
        """s, time from which every other robot's committed track stays at least
        :attr:`room_m` from ``site`` (``-inf``: always; ``inf``: a robot holds there for
        good): the end of the last breakpoint interval that comes closer."""
        need = self.room_m
        site = np.asarray(site, float)
        t_clear = -math.inf
        for q, tr in self.tracks.items():
            if q == robot_id:
                continue
            if np.linalg.norm(tr.final_position - site) < need:
                return math.inf
            if len(tr.times) < 2:
                continue
            close = segment_point_distance(tr.positions[:-1], tr.positions[1:], site) < need
            if close.any():
                t_clear = max(t_clear, float(tr.times[1:][close][-1]))
        return t_clear

    def _plume_gaps(self, robot_id: int, plan: TransferPlan, track: Track,
                    t_dep: float) -> dict[int, float]:
        """Least gap (m; < 0: impingement) per other robot between a burn's exhaust sector
        and a robot body, for the new plan's burns and the others' burns from ``t_dep``."""
        opt = self.options
        gaps: dict[int, float] = {}
        if opt.plume_length_m <= 0:
            return gaps

        def gap(apex_track: Track, times, dvs, body_track: Track) -> float:
            times = np.asarray(times, float).reshape(-1)
            dvs = np.asarray(dvs, float).reshape(-1, 3)
            keep = (times >= t_dep - 1e-9) & np.any(dvs != 0.0, axis=1)
            if not keep.any():
                return math.inf
            t = times[keep]
            d = plume_distance(apex_track.at(t), -dvs[keep], opt.plume_half_angle_rad,
                               opt.plume_length_m, body_track.at(t))
            return float(np.min(d)) - opt.robot_radius_m

        for r, tr in self.tracks.items():
            if r != robot_id:
                gaps[r] = gap(track, plan.impulse_times, plan.impulses, tr)
        for ct in self.transfers:
            if ct.robot_id != robot_id:
                g = gap(self.tracks[ct.robot_id], ct.plan.impulse_times, ct.plan.impulses,
                        track)
                gaps[ct.robot_id] = min(gaps.get(ct.robot_id, math.inf), g)
        return gaps

    # -- decisions ---------------------------------------------------------------------
    def _try_transfer(self, robot_id: int, goal_pos: np.ndarray, t_dep: float,
                      task_index: int, reasons: list[str]) -> tuple[
                          CommittedTransfer | None, list[int], bool]:
        """Up to ``replan_seeds`` plans departing at ``t_dep``; commit the first verified.
        A planner that ran out of its time budget gets twice the budget on the next seed
        (up to ``time_budget_max_s``). Returns ``(transfer or None, conflicting robots,
        wait)``: on a conflict after the arrival (see :meth:`verify`) or a goal the
        planner finds blocked all along (``goal_in_keepout``: another robot holds near it)
        no other seed is tried -- ``wait`` is then True."""
        start = np.concatenate([self.tracks[robot_id].final_position, np.zeros(3)])
        goal = np.concatenate([goal_pos, np.zeros(3)])
        conflicts: list[int] = []
        budget = self.options.time_budget_s
        for _ in range(self.options.replan_seeds):
            req = TransferRequest(
                robot_id=robot_id, start_state=start, goal_state=goal, start_time_s=t_dep,
                keep_outs=tuple(self.static_keep_outs) + tuple(
                    self.robot_keep_outs(robot_id, t_dep)),
                struts=self.struts_by(t_dep + self.options.keep_out_horizon_s),
                seed=self._next_seed(), task_index=task_index,
                max_flight_time_s=self.options.max_flight_time_s,
                delta_v_max_mps=self.options.delta_v_max_mps,
                time_budget_s=budget, planner_id=self._proxy.get(robot_id, 0))
            plan = self.plan_fn(req)
            if not plan.success:
                reasons.append(f"t={t_dep:.1f}s seed={req.seed}: planner: {plan.reason}")
                if plan.reason.startswith("budget_exhausted") and budget > 0:
                    budget = max(budget, min(2.0 * budget, self.options.time_budget_max_s))
                if plan.reason.startswith("goal_in_keepout"):
                    return None, conflicts, True
                continue
            ok, why, sep, clear, conf, track, hold = self.verify(robot_id, plan, start, goal,
                                                                 t_dep)
            if not ok:
                reasons.append(f"t={t_dep:.1f}s seed={req.seed}: {why}")
                self.rejected.append(f"robot {robot_id} task {task_index} t={t_dep:.1f}s: {why}")
                conflicts = sorted(set(conflicts) | set(conf))
                if hold:
                    return None, conflicts, True
                continue
            self.tracks[robot_id] = track
            ct = CommittedTransfer(robot_id, task_index, t_dep, float(track.t_end), plan,
                                   sep, clear)
            self.transfers.append(ct)
            self.busy_until[robot_id] = ct.t_end_s + self.options.turnaround_s
            return ct, conflicts, False
        return None, conflicts, False

    def _transfer_with_fallbacks(self, robot_id: int, goal_pos: np.ndarray, t_ready: float,
                                 task_index: int, reasons: list[str],
                                 decisions: list[str]) -> CommittedTransfer | None:
        opt = self.options
        conflicts: set[int] = set()
        tried: list[float] = []
        for k in range(opt.max_delays + 1):
            t_dep = t_ready + k * opt.delay_step_s
            tried.append(t_dep)
            ct, conf, hold = self._try_transfer(robot_id, goal_pos, t_dep, task_index,
                                                reasons)
            if ct is not None:
                if k:
                    decisions.append(f"delayed departure by {k * opt.delay_step_s:.1f} s")
                return ct
            conflicts |= set(conf)
            if hold:       # another robot is at or passes the goal later: wait for it
                t_clear = self.site_clear_from(goal_pos, robot_id)
                if conf or not math.isfinite(t_clear) or t_clear <= t_dep:
                    break
                t_dep = t_clear                    # the goal was blocked: leave when clear
                tried.append(t_dep)
                ct, conf, _ = self._try_transfer(robot_id, goal_pos, t_dep, task_index,
                                                 reasons)
                if ct is not None:
                    decisions.append(f"waited for the site to clear (departure {t_dep:.1f} s)")
                    return ct
                conflicts |= set(conf)
                break
        if conflicts:  # last resort: depart once every conflicting robot holds for good
            t_dep = max([t_ready] + [self.tracks[r].t_end for r in conflicts])
            if np.min(np.abs(np.asarray(tried) - t_dep)) > 1e-6:
                ct, _, _ = self._try_transfer(robot_id, goal_pos, t_dep, task_index, reasons)
                if ct is not None:
                    decisions.append(f"waited for robot(s) {sorted(conflicts)} to hold "
                                     f"(departure {t_dep:.1f} s)")
                    return ct
        return None

    def _standby_targets(self, q: int, r: int, site: np.ndarray,
                         upcoming: Sequence[Task]) -> list[tuple[str, np.ndarray, int]]:
        """Where holding robot ``q`` may go to make room at ``site`` for robot ``r``:
        ``(label, position, task_index)`` candidates in order of preference (module
        docstring; ``task_index`` is the next task's when the target is its site, else -1).
        Each is at least :attr:`room_m` from ``site`` and from the other robots' final
        positions, its body clear of the static keep-outs and struts
        by ``keep_out_pad_m``; the depot is always the last candidate."""
        opt = self.options
        need = self.room_m
        p_q = self.tracks[q].final_position
        others = [tr.final_position for k, tr in self.tracks.items() if k not in (q, r)]

        def free(p: np.ndarray) -> bool:
            if np.linalg.norm(p - site) < need or any(
                    np.linalg.norm(p - o) < need for o in others):
                return False
            clear = path_clearance(Track.hold(p), self.static_keep_outs, self.struts)
            return clear - opt.robot_radius_m >= opt.keep_out_pad_m

        out: list[tuple[str, np.ndarray, int]] = []
        nxt = next((t for t in upcoming if int(t.robot_id) == q), None)
        if nxt is not None and free(np.asarray(nxt.site, float)):
            out.append((f"the site of its next task {nxt.index}", np.asarray(nxt.site, float),
                        int(nxt.index)))
        mids = [0.5 * (c.a + c.b) for c in self.struts]
        centre = np.mean(mids, axis=0) if mids else site
        dirs = []
        for v in (p_q - site, p_q - centre):
            n = np.linalg.norm(v)
            if n > 1e-9:
                dirs.append(v / n)
        if len(dirs) == 2 and np.linalg.norm(dirs[0] + dirs[1]) > 1e-9:
            dirs.insert(1, (dirs[0] + dirs[1]) / np.linalg.norm(dirs[0] + dirs[1]))
        for extra in opt.standby_distances_m:
            for u in dirs:
                p = site + (need + extra) * u
                if free(p):
                    out.append(("a standby point", p, -1))
                    break
            if len(out) >= 3:
                break
        out.append(("its depot", self.depots[q], -1))
        return out

    def commit_task(self, task: Task, now_s: float = -math.inf,
                    upcoming: Sequence[Task] = ()) -> TaskRecord:
        """Plan, verify and commit ``task`` (the next one in sequence order).

        ``now_s``: current sim time (s); departures are never earlier than
        ``now_s + lead_time_s``. ``upcoming``: the tasks after this one, in order (a robot
        that has to make room goes to its next task's site when it can). Raises
        :class:`SchedulingError` when every option fails.
        """
        opt = self.options
        r = int(task.robot_id)
        if r not in self.tracks:
            raise SchedulingError(task, [f"unknown robot {r}"])
        if r in self.lost:
            raise SchedulingError(task, [f"robot {r} is lost (retired)"])
        site = np.asarray(task.site, float)
        reasons: list[str] = []
        decisions: list[str] = []
        evacuations: list[CommittedTransfer] = []
        earliest = max(self.busy_until[r], now_s + opt.lead_time_s)
        if opt.park_lead_s > 0 and np.linalg.norm(
                self.tracks[r].final_position - self.depots[r]) <= opt.arrival_tolerance_m:
            earliest = max(earliest, self.last_install_end_s - opt.park_lead_s)
        # Make room: move holding robots that sit within the separation of the goal site.
        for q, tr in sorted(self.tracks.items()):
            if q == r or np.linalg.norm(tr.final_position - site) >= self.room_m:
                continue
            if q in self.lost:
                raise SchedulingError(task, [f"site of strut {task.strut_id} is within "
                                             f"{self.room_m:.2f} m of lost robot {q}, which "
                                             f"holds there for good"])
            if np.linalg.norm(self.depots[q] - site) < opt.min_separation_m:
                raise SchedulingError(task, [f"site of strut {task.strut_id} is within the "
                                             f"separation of robot {q}'s depot"])
            t_q = max(self.busy_until[q], now_s + opt.lead_time_s)
            ev = None
            for label, target, index in self._standby_targets(q, r, site, upcoming):
                ev = self._transfer_with_fallbacks(q, target, t_q, index, reasons, decisions)
                if ev is not None:
                    if index >= 0:
                        self._prepositioned[q] = ev
                    decisions.append(f"moved robot {q} to {label} ({ev.t_start_s:.1f} s)")
                    break
            if ev is None:
                raise SchedulingError(task, reasons + [f"could not move robot {q} away"])
            evacuations.append(ev)
        pre = self._prepositioned.pop(r, None)
        if np.linalg.norm(self.tracks[r].final_position - site) <= opt.arrival_tolerance_m:
            ct = None
            t_dep = arrive = max(earliest, self.tracks[r].t_end)
            if pre is not None and pre.task_index == task.index:   # moved here earlier
                t_dep, arrive = pre.t_start_s, pre.t_end_s
        else:
            ct = self._transfer_with_fallbacks(r, site, earliest, task.index, reasons,
                                               decisions)
            if ct is None and opt.clear_way_m > 0:
                moved = self._clear_the_way(r, site, now_s, reasons, decisions)
                evacuations.extend(moved)
                if moved:
                    ct = self._transfer_with_fallbacks(r, site, earliest, task.index,
                                                       reasons, decisions)
                home = self.depots[r]
                if ct is None and np.linalg.norm(
                        self.tracks[r].final_position - home) > opt.arrival_tolerance_m:
                    # the way through the structure is shut: out to the depot, then in
                    leg = self._transfer_with_fallbacks(r, home, earliest, -1, reasons,
                                                        decisions)
                    if leg is not None:
                        evacuations.append(leg)
                        decisions.append(f"robot {r} goes via its depot "
                                         f"({leg.t_start_s:.1f} s)")
                        ct = self._transfer_with_fallbacks(r, site, self.busy_until[r],
                                                           task.index, reasons, decisions)
            if ct is None:
                raise SchedulingError(task, reasons)
            t_dep, arrive = ct.t_start_s, ct.t_end_s
        start = max(arrive, self.last_install_end_s)
        end = start + float(task.install_s)
        self.last_install_end_s = end
        self.busy_until[r] = end + opt.turnaround_s
        if task.strut is not None:
            self.struts.append(task.strut)
            self.strut_from_s.append(start)
        dv = ct.plan.delta_v_mps if ct else (
            pre.plan.delta_v_mps if pre is not None and pre.task_index == task.index else 0.0)
        retreat = self._park(r, site, end, task.index, upcoming, decisions)
        rec = TaskRecord(task, t_dep, arrive, start, end, float(dv), ct, evacuations,
                         attempts=len(reasons) + 1, decisions=decisions, retreat=retreat)
        self.records.append(rec)
        return rec

    def _clear_the_way(self, r: int, site: np.ndarray, now_s: float, reasons: list[str],
                       decisions: list[str]) -> list[CommittedTransfer]:
        """Send the robots holding within ``clear_way_m`` of robot ``r``'s way (the line
        from its final position to ``site``) to their depots; the transfers made."""
        opt = self.options
        start = self.tracks[r].final_position
        moved = []
        for q, tr in sorted(self.tracks.items()):
            home = self.depots[q]
            if q == r or np.linalg.norm(tr.final_position - home) <= opt.arrival_tolerance_m:
                continue
            if float(segment_point_distance(start, site, tr.final_position)) > opt.clear_way_m:
                continue
            t_q = max(self.busy_until[q], now_s + opt.lead_time_s)
            ev = self._transfer_with_fallbacks(q, home, t_q, -1, reasons, decisions)
            if ev is not None:
                self._prepositioned.pop(q, None)
                decisions.append(f"sent robot {q} to its depot to clear the way "
                                 f"({ev.t_start_s:.1f} s)")
                moved.append(ev)
        return moved

    def _park(self, r: int, site: np.ndarray, end: float, index: int,
              upcoming: Sequence[Task], decisions: list[str]) -> CommittedTransfer | None:
        """Robot ``r`` just installed at ``site`` (ending at ``end`` s): back to its depot
        when its next installation is ``park_after_installs`` or more tasks away
        (:class:`CoordinationOptions`); None when it stays."""
        opt = self.options
        if opt.park_after_installs <= 0:
            return None
        ahead = next((j for j, t in enumerate(upcoming) if int(t.robot_id) == r), None)
        if ahead is not None and ahead + 1 < opt.park_after_installs:
            return None
        home = self.depots[r]
        if np.linalg.norm(home - site) <= opt.arrival_tolerance_m:
            return None
        why: list[str] = []
        ct = self._transfer_with_fallbacks(r, home, self.busy_until[r], -1, why, decisions)
        if ct is None:
            decisions.append(f"robot {r} holds at the site of task {index}: no plan to its "
                             f"depot ({why[-1] if why else 'no attempt'})")
            return None
        decisions.append(f"robot {r} back to its depot after task {index} "
                         f"({ct.t_start_s:.1f} s)")
        return ct

    # -- rollback ------------------------------------------------------------------------
    def snapshot(self) -> tuple:
        """The schedule's state, for :meth:`restore` (e.g. when a commit turned out stale
        because planning took longer than the lead time)."""
        return (dict(self.tracks), dict(self.busy_until), list(self.struts),
                len(self.records), len(self.transfers), self.last_install_end_s,
                dict(self._prepositioned), list(self.strut_from_s))

    def restore(self, snap: tuple) -> None:
        """Undo every commit made since ``snap`` was taken (seeds keep counting up)."""
        tracks, busy, struts, n_rec, n_tr, last, pre, from_s = snap
        self.tracks, self.busy_until, self.struts = dict(tracks), dict(busy), list(struts)
        self.strut_from_s = list(from_s)
        self._prepositioned = dict(pre)
        del self.records[n_rec:]
        del self.transfers[n_tr:]
        self.last_install_end_s = last

    # -- whole-schedule measures ---------------------------------------------------------
    def min_separation_all(self, t_to: float = math.inf, t_from: float | None = None
                           ) -> tuple[float, tuple[int, int], float]:
        """Smallest inter-robot distance over the committed schedule from ``t_from``
        (default its start) up to ``t_to`` (s): ``(distance_m, (robot_a, robot_b),
        time_s)``; inf with fewer than two robots."""
        best = (math.inf, (0, 0), math.nan)
        t_from = self.t0_s if t_from is None else t_from
        ids = sorted(self.tracks)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                d, t = min_separation(self.tracks[a], self.tracks[b], t_from, t_to)
                if d < best[0]:
                    best = (d, (a, b), t)
        return best

    def min_clearance_all(self, t_to: float = math.inf) -> float:
        """Smallest distance (m) of the robot body on the committed transfers departing by
        ``t_to`` (s) to the static keep-outs and the struts committed before them (the
        planner's constraint set)."""
        return min((t.min_clearance_m for t in self.transfers if t.t_start_s <= t_to),
                   default=math.inf)


# ----------------------------------------------------------------------------- executor
@dataclass
class MissionResult:
    """Outcome of a mission (times s sim time, ΔV m/s as sum of ||dv||_1)."""

    success: bool
    message: str
    records: list[TaskRecord]
    struts_total: int
    min_separation_m: float
    min_obstacle_clearance_m: float
    total_delta_v_mps: float
    makespan_s: float
    tracks: dict[int, Track]

    @property
    def struts_assembled(self) -> int:
        return len(self.records)

    def task_log(self) -> list[dict]:
        """Per strut in execution order: the ``summary.json`` ``task_log`` entries."""
        return [task_log_entry(r) for r in self.records]


def task_log_entry(rec: TaskRecord) -> dict:
    """One ``summary.json`` ``task_log`` entry of a committed task."""
    return {"index": rec.task.index, "strut": rec.task.strut_id, "sve": rec.task.sve_id,
            "robot": rec.task.robot_id, "transfer_start_s": rec.transfer_start_s,
            "arrive_s": rec.arrive_s, "install_start_s": rec.install_start_s,
            "install_end_s": rec.install_end_s, "delta_v_mps": rec.delta_v_mps,
            "decisions": list(rec.decisions)}


ReplanFunction = Callable[[list[int], list[int]], Sequence[Task]]
"""``replan(robot_ids, assembled_strut_ids) -> tasks``: a new sequence of the struts not in
``assembled_strut_ids`` (installed or committed, in order) for the robots ``robot_ids``
(e.g. :meth:`truss_assembly.core.sequencing.Sequencer.solve` with ``assembled``)."""


class CellExecutor:
    """Runs a whole mission in-process: every task of ``tasks`` (in order) through a
    :class:`CellScheduler` with ``plan_fn`` -- the same decisions the ROS coordinator makes,
    without ROS. ``on_task(record)`` is called after each commit."""

    def __init__(self, options: CoordinationOptions, depots: dict[int, Sequence[float]],
                 plan_fn: PlanFunction, t0_s: float = 0.0,
                 static_keep_outs: Sequence[SphereKeepOut] = (),
                 struts_installed: Sequence[CapsuleKeepOut] = ()):
        self.scheduler = CellScheduler(options, depots, plan_fn, t0_s, static_keep_outs,
                                       struts_installed)
        self.replans: list[tuple[int, list[int]]] = []   # (lost robot, assembled then)
        self.parked: list[CommittedTransfer | None] = []  # each lost robot's way home

    def run(self, tasks: Sequence[Task],
            on_task: Callable[[TaskRecord], None] | None = None,
            replan: ReplanFunction | None = None,
            assembled: Sequence[int] = ()) -> MissionResult:
        """Commit ``tasks`` in order. When the plan function raises :class:`RobotLost`,
        the task's partial commit is undone, the robot retired and -- with ``replan`` --
        the rest of the mission sequenced again for the robots left, with the struts of
        ``assembled`` (in place before the mission) and of every committed task as the
        assembled part; without ``replan`` the mission fails there."""
        s = self.scheduler
        message = "all struts installed"
        ok = True
        todo = list(tasks)
        total = len(todo)
        i = 0
        while i < len(todo):
            task = todo[i]
            snap = s.snapshot()
            try:
                rec = s.commit_task(task, upcoming=todo[i + 1:])
            except SchedulingError as exc:
                ok, message = False, str(exc)
                break
            except RobotLost as lost:
                s.restore(snap)
                parked = s.retire(lost.robot_id)
                self.parked.append(parked)
                done = list(assembled) + [r.task.strut_id for r in s.records]
                self.replans.append((lost.robot_id, done))
                if replan is None or not s.active_robots:
                    ok, message = False, f"{lost} at task {task.index} (no replan)"
                    break
                todo = [*todo[:i], *replan(s.active_robots, done)]
                continue
            if on_task:
                on_task(rec)
            i += 1
        return mission_result(s, total, ok, message)


def mission_result(s: CellScheduler, struts_total: int, ok: bool, message: str
                   ) -> MissionResult:
    """Summarise a scheduler's committed schedule."""
    sep = s.min_separation_all()[0]
    dv = float(sum(t.plan.delta_v_mps for t in s.transfers))
    makespan = (s.last_install_end_s - s.t0_s) if s.records else 0.0
    return MissionResult(ok and len(s.records) == struts_total, message, list(s.records),
                         struts_total, sep, s.min_clearance_all(), dv, makespan,
                         dict(s.tracks))


def planner_plan_function(planner) -> PlanFunction:
    """A :data:`PlanFunction` calling a :class:`truss_assembly.core.planning.Planner`
    directly (no ROS): the request's static spheres, moving spheres (other robots) and
    struts become its :class:`~truss_assembly.core.geometry.KeepOuts`, the seed its
    ``np.random.default_rng(seed)``. Used by :class:`CellExecutor` for in-process runs."""
    from truss_assembly.core.geometry import KeepOuts, MovingSphere

    def plan(req: TransferRequest) -> TransferPlan:
        spheres, moving = [], []
        for k in req.keep_outs:
            if k.moving:
                moving.append(MovingSphere(k.times, k.centers, k.radius_m, k.label))
            else:
                spheres.append((np.asarray(k.centers, float).reshape(-1, 3)[0], k.radius_m))
        capsules = [(c.a, c.b, c.radius_m) for c in req.struts]
        keepouts = KeepOuts.build(spheres=spheres, capsules=capsules, moving=moving)
        res = planner.plan(req.start_state, req.goal_state, t0=req.start_time_s,
                           keepouts=keepouts, rng=np.random.default_rng(req.seed),
                           time_budget_s=req.time_budget_s or None,
                           t_max_s=req.max_flight_time_s or None,
                           delta_v_max_mps=req.delta_v_max_mps or None)
        if not res.success:
            return TransferPlan(False, res.reason, planning_time_s=res.planning_time_s,
                                raw=res)
        return TransferPlan(True, "", np.asarray(res.sample_times, float),
                            np.asarray(res.sample_states, float),
                            np.asarray(res.impulse_times, float),
                            np.asarray(res.impulse_dvs, float), float(res.delta_v),
                            float(res.planning_time_s), raw=res)

    return plan
