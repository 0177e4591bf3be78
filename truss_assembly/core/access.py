"""Access-aware install sites: where a robot can hold to install each strut, given the order.

Frame and units: the structure frame of the :class:`~truss_assembly.core.truss.Truss`
(= the target's LVLH frame, x radial outward, y along-track, z orbit normal, unless the
cell places the truss elsewhere), metres.

Why. :meth:`Truss.strut_sites` puts a strut's site ``site_standoff_m`` off its axis, in a
fixed direction (away from the SVEs that hold it). That is fine for a single layer (the
paper case), but in a 3-D block (an octet truss of 2 x 2 x 2 cells) the fixed site of an
inner strut ends up behind struts installed before it: a triangular face of 4 m struts
leaves a hole of 1.15 m in-radius for a robot that needs 0.75 m from every strut axis
(body 0.5 + margin 0.2 + strut radius 0.05), and the transfer planner finds no way in.

What. Since every strut is installed exactly once, "the site chosen when the strut is
installed" is still one site per strut -- a function of the installation order.
:func:`access_sites` walks the order and, for each strut, tries ``n_angles`` standoff
directions perpendicular to its axis and keeps the best by, in this order:

1. *clear*: the site is at least ``clearance_m`` from the axis of every strut installed
   before it;
2. *corridor*: a straight corridor of half-width ``corridor_m`` leads from the site to
   outside the bounding sphere of the struts installed so far (plus ``corridor_m``),
   missing every installed strut and the strut itself -- the way in from open space;
3. *score*: clearance (capped at ``2 clearance_m``) plus ``outward_weight`` times the
   cosine between the standoff direction and the direction from the installed part's
   centroid to the strut's midpoint (away from the assembled part).

The sequencer (:meth:`truss_assembly.core.sequencing.Sequencer.solve` with
``sites="access"``) replays its plan with these sites, so its transfer estimates, the
tasks' sites (what the coordinator flies to) and the simulator's site check are the same
points. :func:`access_report` is the diagnostic: for any sites and order, each strut's
clearance and whether a corridor exists.

Deterministic: no randomness; ties go to the smallest direction index.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from truss_assembly.core.geometry import pairwise_segment_distance as _segments_segments
from truss_assembly.core.geometry import point_segment_distance as _point_segments
from truss_assembly.core.spec import DEFAULT_ROBOT
from truss_assembly.core.truss import Truss


@dataclass(frozen=True)
class AccessOptions:
    """Access-aware site choice (m unless noted).

    clearance_m: a site must be this far from the axis of every installed strut (the
        robot body radius + safety margin + strut radius: 0.5 + 0.2 + 0.05 = 0.75 m in the
        cell, + the coordinator's keep_out_pad_m 0.25).
    corridor_m: wanted half-width of the straight corridor from the site to open space
        (axis distance to installed struts and the strut itself; 0.75 m + 0.55 m of room
        for the planner's drifting arcs; widths are compared capped at this value).
    n_angles: standoff directions tried around each strut's axis (evenly spaced).
    n_corridor_dirs: corridor directions tried (a Fibonacci sphere; those pointing back
        into the standoff half-space are skipped).
    candidates: corridors are only searched for the best ``candidates`` directions by
        clearance and score (cost bound; the rest are used only if none of them has one).
    outward_weight: weight of the outward cosine in the score (m per unit cosine).
    separation_m: a site should be this far from the latest site of every other robot
        (where it may still hold: the coordinator's ``min_separation_m`` + 2 x
        ``keep_out_pad_m``; closer means that robot has to be moved away first).
    plume_length_m, plume_half_angle_rad: the robots' exhaust cone (eq. 14; the cell's
        ``robots.plume_length_m`` / ``robots.plume_half_angle_rad``). With
        ``plume_length_m`` > 0 a corridor direction d counts only if it is also
        *plume-free*: a robot leaving the site along d burns with ΔV along d, and one
        arriving along -d brakes with ΔV along d, so the cone with its apex at the site
        and its axis along -d must miss every installed strut (axes sampled every
        0.5 m, padded by the strut radius + half a sample step). Without it a robot
        that installed a strut in a pocket can be trapped there: every way out points
        its plume at the struts behind it (seen on the 2 x 2 x 2 octet block). 0: the
        body corridor only.
    park_after_installs: the coordinator's ``coordination.park_after_installs`` (one
        source: the cell's sequencer passes it): a robot whose next installation comes
        this many installations or more after one (or that has none left) flies back to
        its depot right after it, so that site is held -- and left -- with only the
        struts up to it in place, and it is no other robot's obstacle afterwards. 0: the
        robot holds at its site until its next installation (the paper's behaviour).
    """

    clearance_m: float = 1.0
    corridor_m: float = 1.3
    n_angles: int = 24
    n_corridor_dirs: int = 96
    candidates: int = 6
    outward_weight: float = 0.6
    separation_m: float = 2.5
    plume_length_m: float = 0.0           # (off; the cell's sequencer passes its robots')
    plume_half_angle_rad: float = DEFAULT_ROBOT.plume_half_angle_rad
    park_after_installs: int = 0

    def __post_init__(self):
        if not (isinstance(self.plume_half_angle_rad, (int, float))
                and 0.0 < self.plume_half_angle_rad < math.pi / 2):
            raise ValueError("AccessOptions.plume_half_angle_rad must be in (0, pi/2), got "
                             f"{self.plume_half_angle_rad!r}")
        for name in ("clearance_m", "corridor_m", "outward_weight", "separation_m",
                     "plume_length_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"AccessOptions.{name} must be a finite number >= 0, got {v!r}")
        for name in ("n_angles", "n_corridor_dirs", "candidates"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"AccessOptions.{name} must be an integer >= 1, got {v!r}")
        v = self.park_after_installs
        if not (isinstance(v, int) and v >= 0):
            raise ValueError(f"AccessOptions.park_after_installs must be an integer >= 0, "
                             f"got {v!r}")


@dataclass(frozen=True)
class AccessSites:
    """Sites chosen by :func:`access_sites` or judged by :func:`access_report` (arrays by
    strut *index*, structure frame, m; nan / False for struts not in the order).

    sites: (S, 3) install site of every strut (struts not in the order keep the sites
        given / :meth:`Truss.strut_sites`).
    clearance_m: (S,) distance from the site to the nearest axis of a strut installed
        before it (inf for the first).
    hold_clearance_m: (S,) the same against every strut installed until its robot's next
        installation (= ``clearance_m`` without robots).
    corridor_width_m: (S,) half-width of the widest straight corridor from the site to
        open space past the struts installed before it (and the strut itself): the way in
        (plume-free directions only when ``AccessOptions.plume_length_m`` > 0).
    departure_width_m: (S,) the same when its robot leaves (struts installed until its
        next installation; the last installation of a robot: until the end).
    corridor_dir: (S, 3) direction of the way in.
    robot_gap_m: (S,) distance from the site to the latest site of every other robot
        (inf when there is none; without robots: nan).
    order: strut indices in installation order.
    """

    sites: np.ndarray
    clearance_m: np.ndarray
    hold_clearance_m: np.ndarray
    corridor_width_m: np.ndarray
    departure_width_m: np.ndarray
    corridor_dir: np.ndarray
    robot_gap_m: np.ndarray
    order: np.ndarray

    @property
    def corridor(self) -> np.ndarray:
        """(S,) bool: a corridor of positive width exists (use :meth:`inaccessible`)."""
        return self.corridor_width_m > 0

    def inaccessible(self, options: AccessOptions, departure: bool = False) -> np.ndarray:
        """Positions in the order whose site is closer than ``clearance_m`` to a strut
        installed before it or has no corridor of half-width ``corridor_m`` in (with
        ``departure``: also while held / on leaving)."""
        o = self.order
        bad = (self.clearance_m[o] < options.clearance_m) | \
            (self.corridor_width_m[o] < options.corridor_m)
        if departure:
            bad |= (self.hold_clearance_m[o] < options.clearance_m) | \
                (self.departure_width_m[o] < options.corridor_m)
        return np.flatnonzero(bad)


def fibonacci_directions(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly on the sphere (deterministic)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _perp_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ref = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(axis, ref)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def _corridor(site: np.ndarray, out_dir: np.ndarray, a: np.ndarray, b: np.ndarray,
              centre: np.ndarray, radius: float, dirs: np.ndarray, half_width: float
              ) -> np.ndarray | None:
    """Unit direction of a straight corridor from ``site`` to outside the sphere
    (``centre``, ``radius``) that keeps ``half_width`` from segments a-b; the direction
    closest to ``out_dir`` among the free ones; None if none is free."""
    width, d = _corridor_width(site, out_dir, a, b, centre, radius, dirs)
    return d if width >= half_width else None


def _corridor_width(site: np.ndarray, out_dir: np.ndarray, a: np.ndarray, b: np.ndarray,
                    centre: np.ndarray, radius: float, dirs: np.ndarray,
                    plume: tuple | None = None) -> tuple[float, np.ndarray]:
    """The widest straight corridor from ``site`` to outside the sphere (``centre``,
    ``radius`` + 1.5 m) among directions ``dirs``: (half-width m = smallest distance from
    the ray to segments a-b, its direction); ties go to the direction closest to
    ``out_dir``. ``plume`` = (points (P, 3) m, half-angle rad, slant length m, pad m):
    only directions whose exhaust cone (apex ``site``, axis -d) keeps ``pad`` from every
    point count (:func:`_plume_free`); (0, the widest body corridor's direction) when
    none is free."""
    rel = site - centre
    proj = dirs @ rel
    disc = proj ** 2 - (rel @ rel) + (radius + 1.5) ** 2
    length = np.maximum(-proj + np.sqrt(np.maximum(disc, 0.0)), 1.5)
    ends = site + length[:, None] * dirs
    if not len(a):
        return math.inf, dirs[int(np.argmax(dirs @ out_dir))]
    starts = np.broadcast_to(site, ends.shape)
    w = _segments_segments(starts, ends, a, b).min(axis=1)
    ranked = np.lexsort((-(dirs @ out_dir), -np.round(w, 3)))
    if plume is None or not len(plume[0]):
        return float(w[ranked[0]]), dirs[ranked[0]]
    pts, half_angle, slant, pad = plume
    # widest first: the first plume-free direction in rank order is the answer, so the
    # cone test runs on a few directions at a time, not all of them
    for lo in range(0, len(ranked), 8):
        chunk = ranked[lo:lo + 8]
        free = _plume_free(site, dirs[chunk], pts, half_angle, slant, pad)
        if free.any():
            j = chunk[int(np.argmax(free))]
            return float(w[j]), dirs[j]
    return 0.0, dirs[ranked[0]]


def _plume_free(site: np.ndarray, dirs: np.ndarray, pts: np.ndarray, half_angle: float,
                slant: float, pad: float) -> np.ndarray:
    """(D,) bool: the exhaust cone of a burn with ΔV along each of ``dirs`` (apex ``site``,
    axis -d, ``half_angle`` rad, slant length ``slant`` m) keeps ``pad`` (m) from every
    point ``pts`` (P, 3). A point at axial distance s and radial distance q from the
    axis is ``q cos a - s sin a`` from the cone's mantle; the cone is padded by ``pad``
    on the mantle and at both ends."""
    v = pts - site
    along = -(v @ dirs.T)                                    # (P, D) along the exhaust
    radial = np.sqrt(np.maximum(np.einsum("ij,ij->i", v, v)[:, None] - along ** 2, 0.0))
    ca, sa = math.cos(half_angle), math.sin(half_angle)
    hit = ((along > -pad) & (along < slant * ca + pad)
           & (radial * ca - along * sa < pad))
    return ~hit.any(axis=0)


def _strut_points(ends: np.ndarray, spacing: float = 0.5) -> tuple[np.ndarray, float]:
    """(S, M, 3) points along every strut axis (ends included, at most ``spacing`` m
    apart) and the pad (m) that makes a test against them conservative: half the
    largest gap."""
    lengths = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    m = max(2, int(math.ceil(float(lengths.max(initial=0.0)) / spacing)) + 1)
    f = np.linspace(0.0, 1.0, m)
    pts = ends[:, 0][:, None] + f[None, :, None] * (ends[:, 1] - ends[:, 0])[:, None]
    return pts, 0.5 * float(lengths.max(initial=0.0)) / (m - 1)


def _horizons(order: np.ndarray, robots, park_after_installs: int = 0
              ) -> tuple[np.ndarray, np.ndarray]:
    """Per position i of the order, the position until which its robot holds at the
    site: the same robot's next installation (``len(order)`` when it has none), i + 1
    when it parks (``park_after_installs`` > 0 and that is this many installations
    away or more; :class:`AccessOptions`) or when ``robots`` is None; and whether it
    parks (bool)."""
    n = len(order)
    if robots is None:
        return np.arange(1, n + 1), np.zeros(n, bool)
    robots = list(robots)
    if len(robots) != n:
        raise ValueError(f"access_sites: {len(robots)} robots for {n} struts")
    out = np.full(n, n, np.int64)
    nxt: dict = {}
    for i in range(n - 1, -1, -1):
        out[i] = nxt.get(robots[i], n)
        nxt[robots[i]] = i
    if park_after_installs <= 0:
        return out, np.zeros(n, bool)
    # no installation left counts as far away: it flies home too (the coordinator's rule)
    parked = np.where(out == n, True, out - np.arange(n) >= park_after_installs)
    return np.where(parked, np.arange(1, n + 1), out), parked


def _bounds(a: np.ndarray, b: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, float]:
    if not len(a):
        return fallback, 0.0
    pts = np.vstack([a, b])
    centre = pts.mean(axis=0)
    return centre, float(np.linalg.norm(pts - centre, axis=1).max())


def access_sites(truss: Truss, order: Sequence[int], options: AccessOptions | None = None,
                 installed: Sequence[int] = (), robots: Sequence[int] | None = None
                 ) -> AccessSites:
    """Access-aware sites for struts installed in ``order`` (strut indices), after the
    struts ``installed`` (indices, already in place); see the module docstring.

    ``robots`` (the robot of each installation, parallel to ``order``): a robot holds at
    its site until its next installation, so each direction is judged both against the
    struts installed before it (arrival) and against those installed until the robot
    leaves (hold and departure). Preference, lexicographic: clear while held, clear on
    arrival, a way in (arrival corridor of ``corridor_m``), a way out (departure corridor
    of ``corridor_m``), separation from the other robots' sites, departure corridor
    width, arrival corridor width (both capped at ``corridor_m``), score. Without
    ``robots`` the hold is one installation long, and so it is for a robot that parks
    (``options.park_after_installs``)."""
    o = options or AccessOptions()
    order = np.asarray(list(order), np.int64)
    return _judge(truss, order, *_horizons(order, robots, o.park_after_installs), o,
                  installed, None, robots)


def access_report(truss: Truss, order: Sequence[int], sites: np.ndarray,
                  options: AccessOptions | None = None, installed: Sequence[int] = (),
                  robots: Sequence[int] | None = None) -> AccessSites:
    """Diagnostic: for given ``sites`` ((S, 3), structure frame, m) and installation
    ``order`` (strut indices; ``robots`` as in :func:`access_sites`), each strut's
    clearance and corridor widths, measured as :func:`access_sites` does, sites not
    chosen."""
    o = options or AccessOptions()
    order = np.asarray(list(order), np.int64)
    return _judge(truss, order, *_horizons(order, robots, o.park_after_installs), o,
                  installed, np.asarray(sites, float), robots)


def sequence_access(truss: Truss, tasks, options: AccessOptions | None = None,
                    installed: Sequence[int] = ()) -> AccessSites:
    """:func:`access_report` of a mission sequence as it will be flown: its installation
    order, the robot of each installation and the sites its tasks name (structure frame,
    m; struts it does not install keep :meth:`Truss.strut_sites`), after the struts
    ``installed`` (strut *ids*, in place before it). ``tasks``: objects with ``strut_id``,
    ``robot_id`` and ``site`` (3,) m (:class:`~truss_assembly.core.tasks.Task`, in
    execution order). ``len(result.inaccessible(options, departure=True))`` is the
    number of its sites without (plume-free, with the options' cone) access in and out
    against the struts in place at that moment -- what ``bench/access.py`` counts."""
    order = [truss.strut_index(t.strut_id) for t in tasks]
    sites = np.array(truss.strut_sites(), dtype=float)
    for k, t in zip(order, tasks):
        sites[k] = np.asarray(t.site, float)
    return access_report(truss, order, sites, options,
                         installed=[truss.strut_index(s) for s in installed],
                         robots=[t.robot_id for t in tasks])


def _judge(truss: Truss, order: np.ndarray, horizon: np.ndarray, parked: np.ndarray,
           o: AccessOptions, installed, given: np.ndarray | None, robots=None
           ) -> AccessSites:
    S = truss.n_struts
    ends = truss.strut_endpoints()
    mids = truss.strut_midpoints()
    standoff = float(truss.site_standoff_m)
    sites = np.array(truss.strut_sites() if given is None else given, dtype=float)
    nan = np.full(S, np.nan)
    clear, hold, w_in, w_out = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    gap = nan.copy()
    latest: dict = {}                  # robot -> strut index of its latest site
    cdir = np.full((S, 3), np.nan)
    dirs = fibonacci_directions(o.n_corridor_dirs)
    ang = 2.0 * math.pi * np.arange(o.n_angles) / o.n_angles
    pre = np.zeros(S, bool)
    pre[np.asarray(list(installed), np.int64)] = True
    cap = o.corridor_m
    if o.plume_length_m > 0:
        spts, gap_pad = _strut_points(ends)
        pad = float(truss.strut_radius_m) + gap_pad

    def plume(mask: np.ndarray, own: int | None = None):
        """The cone test's arguments for the struts in ``mask`` (+ strut ``own``)."""
        if o.plume_length_m <= 0:
            return None
        if own is not None:
            mask = mask.copy()
            mask[own] = True
        return (spts[mask].reshape(-1, 3), o.plume_half_angle_rad, o.plume_length_m, pad)

    for i, k in enumerate(order.tolist()):
        if given is None:
            axis = ends[k, 1] - ends[k, 0]
            axis /= np.linalg.norm(axis)
            e1, e2 = _perp_basis(axis)
            u = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2   # (A, 3)
            cand = mids[k] + standoff * u
        else:
            cand = sites[k][None]
            u = cand - mids[k]
            u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
        before = pre.copy()
        before[order[:i]] = True
        until = pre.copy()
        until[order[:horizon[i]]] = True
        until[k] = False
        a0, b0 = ends[before, 0], ends[before, 1]
        a1, b1 = ends[until, 0], ends[until, 1]
        inf = np.full(len(cand), np.inf)
        cl_in = _point_segments(cand, a0, b0).min(axis=1) if len(a0) else inf
        cl_hold = _point_segments(cand, a1, b1).min(axis=1) if len(a1) else inf
        c0, r0 = _bounds(a0, b0, mids[k])
        c1, r1 = _bounds(a1, b1, mids[k])
        away = mids[k] - c0
        n_away = np.linalg.norm(away)
        outward = u @ (away / n_away) if n_away > 1e-9 else np.zeros(len(u))
        score = np.minimum(cl_hold, 2.0 * o.clearance_m) + o.outward_weight * outward
        ok_hold = cl_hold >= o.clearance_m
        ok_in = cl_in >= o.clearance_m
        if robots is not None:
            others = [sites[j] for q, j in latest.items() if q != robots[i]]
            g = np.linalg.norm(cand[:, None] - np.array(others)[None], axis=2).min(axis=1) \
                if others else inf
        else:
            g = np.full(len(cand), np.nan)
        ok_sep = ~(g < o.separation_m)
        rank = np.lexsort((np.arange(len(u)), -score, ~ok_in, ~ok_hold))[:o.candidates]
        # the strut itself is an obstacle for the corridors too
        own_a, own_b = ends[k, 0][None], ends[k, 1][None]
        best, best_key = None, None
        # plumes: on arrival the strut is not there yet; on leaving it is
        p_in, p_out = plume(before), plume(until, own=k)
        for c in rank.tolist():
            wi, di = _corridor_width(cand[c], u[c], np.vstack([a0, own_a]),
                                     np.vstack([b0, own_b]), c0, r0, dirs, p_in)
            if horizon[i] > i + 1 or p_out is not None:
                wo, _ = _corridor_width(cand[c], u[c], np.vstack([a1, own_a]),
                                        np.vstack([b1, own_b]), c1, r1, dirs, p_out)
            else:
                wo = wi
            # a way out (departure corridor) before the separation preference: a robot
            # too close to another is moved away by the coordinator, one without a way
            # out is trapped
            key = (bool(ok_hold[c]), bool(ok_in[c]), wi >= cap, wo >= cap, bool(ok_sep[c]),
                   min(wo, cap), min(wi, cap), float(score[c]))
            if best_key is None or key > best_key:
                best, best_key = (c, wi, wo, di), key
            if wo >= cap and wi >= cap and ok_sep[c]:
                break       # ranked by (clear, score): no later direction beats this one
        c, wi, wo, di = best
        sites[k] = cand[c]
        clear[k], hold[k], w_in[k], w_out[k], gap[k] = cl_in[c], cl_hold[c], wi, wo, g[c]
        cdir[k] = di
        if robots is not None:
            if parked[i]:
                latest.pop(robots[i], None)      # gone home: nobody's obstacle there
            else:
                latest[robots[i]] = k
    return AccessSites(sites, clear, hold, w_in, w_out, cdir, gap, order)


__all__ = ["AccessOptions", "AccessSites", "access_sites", "access_report",
           "sequence_access", "fibonacci_directions"]
