"""Plume-free access judged while the sequencer orders: per-site blocker tables and the
per-step judge the access-aware colony (``aco.access_aware``) scores candidate steps by.

Frame and units: the truss's structure frame (= the target's LVLH frame, x radial
outward, y along-track, z orbit normal, unless the cell places the truss elsewhere), m.

What is judged is the property :func:`truss_assembly.core.access.access_sites` chooses
sites by and ``bench/access.py`` counts (``AccessSites.inaccessible(departure=True)``):
a strut's site is *accessible* when one of its standoff directions (the site
``site_standoff_m`` off the axis) is at least ``clearance_m`` from every strut axis in
place and has a straight corridor of half-width ``corridor_m`` to open space that also
misses the strut itself and whose exhaust cone (apex at the site, axis against the
corridor, ``plume_length_m``, ``plume_half_angle_rad``) misses every strut in place -- on
arrival (struts installed before it) and while its robot holds and leaves (struts
installed until that robot's next installation, the strut itself in the cone too).

Why it can be incremental. Every test is monotone in the set of struts in place: a
(standoff direction a, corridor direction d) pair blocked by a strut stays blocked. So
:class:`AccessGuard` computes once, per site k, which (a, d) pairs each strut s blocks --
the packed bit masks ``by_strut[s, k]`` (clearance blocks all d of an a; the strut's own
pairs apart) -- and a lane's state is every site's blocked pairs, the OR of the masks of
the struts in place: a new strut ORs in its row, and a site it blocks nothing of (far
from the site's corridors, cone and standoff) does not change. A site is *dead* once
every (a, d) pair is blocked; dead stays dead. The tables are vectorised over (a, strut,
d), with exact half-line--segment distances for the corridors (after a bound on the
strut's midpoint) and the same sampled cone test as :mod:`~truss_assembly.core.access`
(after a bound on the strut's angular extent). The guard may use every
``angle_stride``-th standoff direction and ``dir_stride``-th corridor direction of the
access options' sets (a subset: "accessible" here is then accessible there too; cheaper).

The per-step judge (:meth:`AccessGuard.step_deaths`): an SVE assembled with one
lower-level option installs its struts in order, strut q by robot r_q. Robot r_q's
previous site is judged for departure against the struts in place before strut q; strut
q's site is judged on arrival; after the SVE, every site still held (the robots' latest
sites) and every strut still to install (a site with no free pair left now never gets
one) is judged for departure against the struts then in place. Sites already dead in
the lane are not counted again.
"""

from __future__ import annotations

import math

import numpy as np

from truss_assembly.core.access import (
    AccessOptions,
    _perp_basis,
    _strut_points,
    fibonacci_directions,
)
from truss_assembly.core.geometry import point_segment_distance
from truss_assembly.core.truss import Truss


def halfline_segment_distance(p, d, a, b):
    """Distance (m) from the half-line ``p + t d`` (t >= 0, ``d`` unit) to the segment
    a-b, broadcast over the leading axes of the (..., 3) arrays. Exact: the squared
    distance along the segment, ``|x|^2 - max(x.d, 0)^2`` with x = a + l (b - a) - p, is
    piecewise quadratic in l, so its minimum on [0, 1] is at an end, at the piece break
    (x.d = 0) or at one piece's stationary point."""
    w = a - p
    e = b - a
    alpha = np.einsum("...i,...i->...", w, d)
    beta = np.einsum("...i,...i->...", e, d)
    c0 = np.einsum("...i,...i->...", w, w)
    c1 = np.einsum("...i,...i->...", w, e)
    c2 = np.maximum(np.einsum("...i,...i->...", e, e), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        q2 = c2 - beta * beta
        lam_perp = np.where(q2 > 1e-12, -(c1 - alpha * beta) / q2, 0.0)
        lam_break = np.where(np.abs(beta) > 1e-12, -alpha / beta, 0.0)
    lam_point = -c1 / c2

    def g(lam):
        lam = np.clip(lam, 0.0, 1.0)
        along = np.maximum(alpha + lam * beta, 0.0)
        return c0 + lam * (2.0 * c1 + lam * c2) - along * along

    best = np.minimum(g(0.0), g(1.0))
    for lam in (lam_perp, lam_break, lam_point):
        best = np.minimum(best, g(lam))
    return np.sqrt(np.maximum(best, 0.0))


class AccessGuard:
    """Per-site access tables of ``truss`` under ``options`` (module doc)."""

    def __init__(self, truss: Truss, options: AccessOptions, angle_stride: int = 1,
                 dir_stride: int = 1, lookahead: bool = False):
        if angle_stride < 1 or dir_stride < 1:
            raise ValueError("AccessGuard: strides must be >= 1")
        self.truss, self.options = truss, options
        #: step_deaths also returns how much closer the struts still to install came to
        #: dead (:meth:`narrowing`)
        self.lookahead = lookahead
        #: every robot flies home right after each installation (the coordinator's
        #: park_after_installs = 1): a site is left with only the struts up to it in place.
        #: (Larger values park only robots whose next installation is far off, which a
        #: step cannot know: judged as holding, the conservative side.)
        self.parks = options.park_after_installs == 1
        self.n_struts = truss.n_struts
        self.ends = truss.strut_endpoints()
        self.mids = truss.strut_midpoints()
        self.half_length = 0.5 * np.linalg.norm(self.ends[:, 1] - self.ends[:, 0], axis=1)
        self.standoff = float(truss.site_standoff_m)
        self.angles = (2.0 * math.pi * np.arange(options.n_angles) / options.n_angles
                       )[::angle_stride]
        self.dirs = fibonacci_directions(options.n_corridor_dirs)[::dir_stride]
        self.n_bits = len(self.angles) * len(self.dirs)
        self.n_words = -(-self.n_bits // 64)
        # bits past n_bits are set: never a free pair
        tail = np.zeros(self.n_words * 64, bool)
        tail[self.n_bits:] = True
        self._tail = _pack(tail[None])[0]
        self.plume = options.plume_length_m > 0
        if self.plume:
            self.points, gap = _strut_points(self.ends)          # (S, M, 3)
            self.plume_pad = float(truss.strut_radius_m) + gap
            flat = self.points.reshape(-1, 3)
            self._point_dirs = flat @ self.dirs.T                         # (S M, D)
            self._point_sq = np.einsum("pi,pi->p", flat, flat)
        self._tables()

    # ---------------------------------------------------------------- the tables
    def sites(self, k: int) -> np.ndarray:
        """(A, 3) the guard's candidate sites of strut ``k`` (m)."""
        axis = self.ends[k, 1] - self.ends[k, 0]
        axis = axis / np.linalg.norm(axis)
        e1, e2 = _perp_basis(axis)
        u = np.cos(self.angles)[:, None] * e1 + np.sin(self.angles)[:, None] * e2
        return self.mids[k] + self.standoff * u

    def _tables(self) -> None:
        """Every site's table, as the dense (S, S, W) ``by_strut[s, k]`` = the pairs of
        site k strut s blocks (own strut: zero; its pairs are ``own_arrival[k]`` /
        ``own_departure[k]``, with the unused tail bits set)."""
        S = self.n_struts
        self.by_strut = np.zeros((S, S, self.n_words), np.uint64)
        self.own_arrival = np.zeros((S, self.n_words), np.uint64)
        self.own_departure = np.zeros((S, self.n_words), np.uint64)
        for k in range(S):
            rows, self.own_arrival[k], self.own_departure[k] = self._build(k)
            self.by_strut[:, k] = rows

    def _build(self, k: int) -> tuple:
        """(S, W) packed pairs of site ``k`` each strut blocks (own row zero), own masks
        on arrival and departure (W,)."""
        o = self.options
        sites = self.sites(k)                                    # (A, 3)
        A, D, S = len(sites), len(self.dirs), self.n_struts
        dirs = self.dirs
        a_end, b_end = self.ends[:, 0], self.ends[:, 1]
        blocked = np.zeros((S, A, D), bool)
        # clearance: a site closer than clearance_m to an axis loses every direction
        close = point_segment_distance(sites, a_end, b_end) < o.clearance_m      # (A, S)
        close[:, k] = False
        blocked |= close.T[:, :, None]
        # corridor: exact half-line--axis distance where the midpoint bound allows a hit
        rel = self.mids[None] - sites[:, None]                                  # (A, S, 3)
        along = (self.mids @ dirs.T)[None] - (sites @ dirs.T)[:, None]        # (A, S, D)
        r2 = np.einsum("asi,asi->as", rel, rel)
        near = (r2[:, :, None] - np.maximum(along, 0.0) ** 2
                < (o.corridor_m + self.half_length[None, :, None]) ** 2)
        ia, is_, id_ = np.nonzero(near)
        if len(ia):
            dist = halfline_segment_distance(sites[ia], dirs[id_], a_end[is_], b_end[is_])
            hit = dist < o.corridor_m
            blocked[is_[hit], ia[hit], id_[hit]] = True
        own_corridor = blocked[k].copy()
        blocked[k] = False
        own_plume = np.zeros((A, D), bool)
        if self.plume:
            plume_hit = self._plume(sites, rel, along, r2)
            own_plume = plume_hit[k].copy()
            plume_hit[k] = False
            blocked |= plume_hit
        blocked[k] = False
        rows = _pack(blocked.reshape(S, A * D))
        own_arrival = _pack(own_corridor.reshape(1, -1))[0] | self._tail
        own_departure = _pack((own_corridor | own_plume).reshape(1, -1))[0] | self._tail
        return rows, own_arrival, own_departure

    def _plume(self, sites, rel, along, r2) -> np.ndarray:
        """(S, A, D) the exhaust cone of a burn with dv along d at site a (apex there,
        axis -d) comes within the pad of one of strut s's sampled axis points: the test
        of :mod:`~truss_assembly.core.access` (``along`` in (-pad, slant cos + pad),
        ``radial cos - along sin < pad``), on the (a, s, d) triples a bound on the
        strut's midpoint leaves: a point x of s is within ``h`` (half the strut) of the
        midpoint c, so, seen from the site, its angle from the axis is at least c's minus
        ``asin(h / |c|)``, and a hit needs it below ``theta + asin(pad / |x|)``
        (``rel``, ``along``, ``r2``: midpoint offsets, their components along d and
        squared lengths, (A, S, 3), (A, S, D), (A, S))."""
        o = self.options
        theta = o.plume_half_angle_rad
        ca, sa = math.cos(theta), math.sin(theta)
        pad, slant = self.plume_pad, o.plume_length_m
        top = slant * ca + pad
        reach = math.hypot(top, (pad + top * sa) / ca)
        A, S, D = along.shape
        out = np.zeros((S, A, D), bool)
        h = self.half_length[None, :]
        rho = np.sqrt(r2)                                             # (A, S)
        inner = np.maximum(rho - h, 1e-9)
        with np.errstate(invalid="ignore"):
            spread = (theta + np.arcsin(np.minimum(pad / inner, 1.0))
                      + np.arcsin(np.minimum(h / np.maximum(rho, 1e-9), 1.0)))
        cos_min = np.where((rho > h + pad) & (spread < math.pi), np.cos(spread), -2.0)
        cos_min = np.where(inner > reach, 2.0, cos_min)               # out of reach
        # cos of the angle between the cone axis -d and the midpoint offset
        cos_angle = -along / np.maximum(rho, 1e-9)[..., None]
        ia, is_, id_ = np.nonzero(cos_angle > cos_min[..., None])
        if len(ia) == 0:
            return out
        # along / squared distance of the sampled points by gathers of precomputed
        # products (points . dirs once per guard, points . sites once per site)
        point_site = self.points.reshape(-1, 3) @ sites.T                 # (S M, A)
        M = self.points.shape[1]
        rows = is_[:, None] * M + np.arange(M)[None]                      # (K, M)
        ex = (sites @ self.dirs.T)[ia, id_][:, None] - self._point_dirs[rows, id_[:, None]]
        r2p = (self._point_sq[rows] - 2.0 * point_site[rows, ia[:, None]]
               + np.einsum("ai,ai->a", sites, sites)[ia][:, None])
        rhs = pad + ex * sa
        hit = ((ex > -pad) & (ex < top) & (rhs > 0)
               & ((r2p - ex * ex) * (ca * ca) < rhs * rhs)).any(axis=1)
        out[is_[hit], ia[hit], id_[hit]] = True
        return out

    # ------------------------------------------------------------------ the judge
    def blocked_by(self, installed: np.ndarray) -> np.ndarray:
        """(S, W) every site's blocked pairs with the struts ``installed`` (bool, strut
        index, S or more) in place: a lane's state, updated by OR-ing
        ``by_strut[s]`` as strut s goes in."""
        rows = self.by_strut[np.flatnonzero(installed[:self.n_struts])]
        if len(rows) == 0:
            return np.zeros((self.n_struts, self.n_words), np.uint64)
        return np.bitwise_or.reduce(rows, axis=0)

    def narrowing(self, before: np.ndarray, after: np.ndarray, sites) -> float:
        """How much closer ``sites`` came to dead from state ``before`` to ``after``:
        the sum over them of ``max(0, NARROW_PAIRS - free pairs)`` after minus before,
        in units of NARROW_PAIRS (free pairs: of the departure test, own cone included)."""
        if len(sites) == 0:
            return 0.0
        own = self.own_departure[sites]

        def short(state):
            free = self.n_words * 64 - np.bitwise_count(state[sites] | own).sum(axis=1)
            return np.maximum(NARROW_PAIRS - free.astype(np.int64), 0).sum()

        return float(short(after) - short(before)) / NARROW_PAIRS

    def dead_sites(self, blocked: np.ndarray, sites, departure: bool) -> np.ndarray:
        """(len(sites),) bool: every (standoff, corridor) pair of each of ``sites`` is
        blocked (``blocked``: the lane's (S, W) state; ``departure``: the strut itself
        in the cone too)."""
        own = self.own_departure if departure else self.own_arrival
        return ((blocked[sites] | own[sites]) == _ALL).all(axis=-1)

    def step_deaths(self, installed: np.ndarray, blocked: np.ndarray,
                    robot_site: np.ndarray, dead: np.ndarray, struts, robots):
        """(sites that die, the lane's new (S, W) state) when ``struts`` (strut indices, in
        order) are installed by ``robots`` (fleet indices) into a lane with struts
        ``installed`` (bool, strut index), state ``blocked`` and robots at ``robot_site``
        (site indices: < S = holding at that strut's site); ``dead`` (bool, strut index)
        the lane's sites already dead (not counted again). Strut q's robot's previous
        site is judged for departure before strut q goes in, strut q's on arrival; after
        the step every held site and every strut still to install (a site with no free
        pair left can never get one) for departure. Module doc. With :attr:`parks` each
        strut's site is judged for departure right after it goes in and no site is held.
        """
        S = self.n_struts
        state = blocked.copy()
        done = installed[:S].copy()
        held = {} if self.parks else {r: int(site) for r, site in
                                      enumerate(robot_site.tolist()) if site < S}
        lost = dead.copy()
        for k, r in zip(np.asarray(struts).tolist(), np.asarray(robots).tolist()):
            h = held.pop(r, None)
            if h is not None and not lost[h] and self.dead_sites(state, h, True):
                lost[h] = True
            if not lost[k] and self.dead_sites(state, k, False):
                lost[k] = True
            state |= self.by_strut[k]
            done[k] = True
            if self.parks:
                if not lost[k] and self.dead_sites(state, k, True):
                    lost[k] = True
            else:
                held[r] = k
        judge = ~done
        judge[list(held.values())] = True
        judge &= ~lost
        sites = np.flatnonzero(judge)
        lost[sites[self.dead_sites(state, sites, True)]] = True
        if not self.lookahead:
            return np.flatnonzero(lost & ~dead), state
        alive = np.flatnonzero(~done & ~lost)
        return np.flatnonzero(lost & ~dead), state, self.narrowing(blocked, state, alive)


_ALL = np.uint64(0xFFFFFFFFFFFFFFFF)
#: a site with fewer free (standoff, corridor) pairs than this is "narrow"
NARROW_PAIRS = 16


def _pack(bits: np.ndarray) -> np.ndarray:
    """(N, B) bool -> (N, ceil(B / 64)) uint64 bit masks (bit order: numpy's packbits,
    the same for every mask, which is all the OR and the all-set test need)."""
    n, b = bits.shape
    words = -(-b // 64)
    padded = np.zeros((n, words * 64), bool)
    padded[:, :b] = bits
    return np.packbits(padded, axis=1).view(np.uint64).reshape(n, words)


def _unpack(words: np.ndarray, n_bits: int) -> np.ndarray:
    """(..., W) uint64 masks -> (..., n_bits) bool: the inverse of :func:`_pack`."""
    raw = np.ascontiguousarray(words).view(np.uint8)
    return np.unpackbits(raw, axis=-1)[..., :n_bits].astype(bool)


class AccessLanes:
    """The access judge's state of m lanes: ``dead`` (m, S) bool the sites each lane has
    left without access, ``blocked`` (m, S, W) each site's blocked pairs."""

    def __init__(self, guard: AccessGuard, installed: np.ndarray):
        lanes = len(installed)
        self.dead = np.zeros((lanes, guard.n_struts), bool)
        start = guard.blocked_by(installed[0]) if lanes else None
        self.blocked = np.repeat(start[None], lanes, axis=0) if lanes else np.zeros(
            (0, guard.n_struts, guard.n_words), np.uint64)
        for lane in range(1, lanes):       # (lanes share the start state; checked)
            if not np.array_equal(installed[lane], installed[0]):
                self.blocked[lane] = guard.blocked_by(installed[lane])

    def take(self, rows) -> AccessLanes:
        out = AccessLanes.__new__(AccessLanes)
        out.dead, out.blocked = self.dead[rows], self.blocked[rows]
        return out

    def commit(self, lane: int, deaths, state, *_narrowing) -> None:
        self.dead[lane, deaths] = True
        self.blocked[lane] = state


def candidate_deaths(prob, batch, lanes, options, access: AccessLanes) -> list:
    """Per candidate i: (sites that die, new state) when lane ``lanes[i]`` of ``batch``
    assembles an SVE with pool option ``options[i]`` (:meth:`AccessGuard.step_deaths`
    with the option's strut order and robots; ``access``: the batch's judge state)."""
    guard, R = prob.access_guard, prob.n_robots
    out = []
    for lane, option in zip(np.asarray(lanes).tolist(), np.asarray(options).tolist()):
        struts, robots = prob.tasks_of(option)
        out.append(guard.step_deaths(batch.installed[lane], access.blocked[lane],
                                     batch.robot_site[lane, :R], access.dead[lane],
                                     struts, robots))
    return out


def plan_deaths(prob, plan) -> np.ndarray:
    """(S,) bool: the sites a plan (SVE order, choices) leaves without access, judged
    step by step as the colony judges them (from the problem's start state)."""
    from truss_assembly.core.sequencing.batch import Batch

    guard = prob.access_guard
    batch = Batch.start(prob, 1)
    installed = batch.installed[0].copy()
    robot_site = batch.robot_site[0, :prob.n_robots].copy()
    dead = np.zeros(prob.n_struts, bool)
    blocked = guard.blocked_by(installed)
    for option in plan[1]:
        if option < 0:
            continue
        struts, robots = prob.tasks_of(option)
        deaths, blocked = guard.step_deaths(installed, blocked, robot_site, dead, struts,
                                            robots)[:2]
        dead[deaths] = True
        installed[struts] = True
        for strut, robot in zip(struts.tolist(), robots.tolist()):
            robot_site[robot] = strut
    return dead


#: lower level with the access judge: when the time-best option of an SVE leaves sites
#: without access, the best ``ALTERNATIVES_PER_ORDER`` options (by end) of every strut
#: order (direction, start strut) and set of the robots (holding a site that would die)
#: in its crew are judged too
ALTERNATIVES_PER_ORDER = 2


def access_best_of_sets(prob, state, sets, set_of_segment, installed, access):
    """:meth:`~.model.Problem.best_of_sets` with the access judge: per segment g (state
    row g, option set c = ``set_of_segment[g]``, struts ``installed[c]``, judge state
    ``access`` row c) the time-best option unless its step leaves sites without access;
    then, of the alternatives (:data:`ALTERNATIVES_PER_ORDER` per strut order), the one
    leaving fewest, then the earliest end, smallest crew free-time sum, lowest lane.
    Returns (pool index, full result row) per segment."""
    guard, R = prob.access_guard, prob.n_robots
    set_of_segment = np.asarray(set_of_segment, np.int64)
    robot_site = state[0]
    idx, seg, x, tend = prob.evaluate_sets(*state, sets, set_of_segment)
    n_segments = len(set_of_segment)
    end = np.round(tend, 6)
    chosen, rows = prob.time_best(idx, seg, x, tend, n_segments)
    lo = np.searchsorted(seg, np.arange(n_segments), "left")
    hi = np.searchsorted(seg, np.arange(n_segments), "right")

    def deaths_of(g, option):
        c = int(set_of_segment[g])
        struts, robots = prob.tasks_of(int(option))
        return guard.step_deaths(installed[c], access.blocked[c], robot_site[g, :R],
                                 access.dead[c], struts, robots)[0]

    for g in range(n_segments):
        lost = deaths_of(g, chosen[g])
        worst = len(lost)
        if worst == 0:
            continue
        option_set = sets[int(set_of_segment[g])]
        lanes = np.arange(lo[g], hi[g])
        n_tuples = len(prob.crew_tuples[option_set.crew_size])
        group = (idx[lanes] - option_set.start) // n_tuples     # strut order of each option
        # robots whose held site dies: options whose crew takes them away first
        trapped = np.flatnonzero(np.isin(robot_site[g, :R], lost))
        crew = prob.pool.crew[idx[lanes]]
        for r in trapped.tolist():
            group = np.where((crew == r).any(axis=1), group + (r + 1) * 1_000_000, group)
        ranked = lanes[np.lexsort((lanes, end[lanes], group))]
        ranked_group = group[ranked - lo[g]]
        rank = np.arange(len(ranked)) - np.searchsorted(ranked_group, ranked_group, "left")
        alt = ranked[rank < ALTERNATIVES_PER_ORDER]
        alt_results = prob.full_results(idx[alt], x[alt])
        alt_deaths = np.array([len(deaths_of(g, option)) for option in idx[alt].tolist()])
        free_sum = np.where(np.isfinite(alt_results[:, 1:]), alt_results[:, 1:], 0.0
                            ).sum(axis=1)
        best = int(np.lexsort((alt, free_sum, np.round(alt_results[:, 0], 6),
                               alt_deaths))[0])
        if alt_deaths[best] < worst:
            chosen[g], rows[g] = idx[alt[best]], alt_results[best]
    return chosen, rows


__all__ = ["AccessGuard", "AccessLanes", "access_best_of_sets", "candidate_deaths",
           "halfline_segment_distance", "plan_deaths"]
