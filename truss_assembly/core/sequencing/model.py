"""The compiled sequencing problem and its vectorized (max-plus) assembly-time model.

Positions are metres in the truss's structure frame (= the target's LVLH frame, x radial
outward, y along-track, z orbit normal, unless the cell places the truss elsewhere),
robot sites are :class:`~.costs.SiteTable` indices and times are seconds from the start
of the sequence. See docs/sequencing.md for the time model and the paper mapping.
"""

from __future__ import annotations

from itertools import permutations

import numpy as np

from truss_assembly.core.sequencing.access_guard import access_best_of_sets
from truss_assembly.core.sequencing.batch import Batch
from truss_assembly.core.sequencing.costs import SiteTable, TransferCost
from truss_assembly.core.sequencing.fleet import RobotFleet
from truss_assembly.core.sequencing.option_pool import (
    OptionPool,
    OptionSet,
    OptionSetTable,
    OptionTemplate,
    polar_order,
)
from truss_assembly.core.sequencing.options import SequencerOptions
from truss_assembly.core.sequencing.trie import PrefixTrie
from truss_assembly.core.tasks import installs_conflict
from truss_assembly.core.truss import Truss

#: lower-level beam: full results are computed for this many x beam earliest-ending
#: options per child before the beam is chosen among them
BEAM_SCAN = 4
#: rows of the strut-conflict table computed at once (memory: rows x struts x 12 floats)
_CONFLICT_ROWS = 64


def conflict_table(truss: Truss, n_robots: int, separation_m: float) -> np.ndarray:
    """(S + R + 1, S + 1) bool: row i a robot site (:class:`SiteTable` index: a strut's
    install site, or a robot's start), column j a strut; True where an installation at
    site i and strut j's may not be in progress together under the concurrent strategy
    (:func:`~truss_assembly.core.tasks.installs_conflict`: sites closer than
    ``separation_m`` m, or a shared node). Start sites, the extra row and the padding
    column S conflict with nothing."""
    n_struts = truss.n_struts
    sites, ends = truss.strut_sites(), truss.strut_endpoints()
    table = np.zeros((n_struts + n_robots + 1, n_struts + 1), bool)
    for lo in range(0, n_struts, _CONFLICT_ROWS):
        hi = min(n_struts, lo + _CONFLICT_ROWS)
        table[lo:hi, :n_struts] = installs_conflict(
            sites[lo:hi, None], sites[None], ends[lo:hi, None], ends[None], separation_m)
    return table


def max_last(a: np.ndarray) -> np.ndarray:
    """``a.max(axis=-1)`` for the short last axis of the max-plus products (K + 1 crew
    slots): pairwise ``np.maximum`` of its columns -- the same values (max is exact; NaN
    propagates alike), 2-4x faster than numpy's reduction over a short contiguous axis
    for the (lanes, K + 1[, K + 1]) arrays of the time model (measured: 141 vs 312 us for
    4,420 lanes of K + 1 = 4, 222 vs 969 us with the extra axis)."""
    if a.shape[-1] == 1:
        return a[..., 0].copy()
    out = np.maximum(a[..., 0], a[..., 1])
    for i in range(2, a.shape[-1]):
        np.maximum(out, a[..., i], out=out)
    return out


def segment_best(segment: np.ndarray, results: np.ndarray, n_segments: int) -> np.ndarray:
    """The lower-level choice per segment (``segment`` sorted labels the lanes, ``results``
    their (L, K+1) :meth:`Problem.full_results`): the lane with the earliest end of the
    SVE's last install (rounded to 1 us), then the smallest sum of the crew's free times,
    then the lowest lane; -1 for an empty segment."""
    end = np.round(results[:, 0], 6)
    free_sum = np.where(np.isfinite(results[:, 1:]), results[:, 1:], 0.0).sum(axis=1)
    ranked = np.lexsort((np.arange(len(end)), free_sum, end, segment))
    lo = np.searchsorted(segment[ranked], np.arange(n_segments), "left")
    hi = np.searchsorted(segment[ranked], np.arange(n_segments), "right")
    return np.where(hi > lo, ranked[np.minimum(lo, len(ranked) - 1)], -1)


def tasked_order(plan) -> list[int]:
    """The SVE order of ``plan`` (``(SVE order, choices)``) without the SVEs that get no
    task (choice -1): what tells two plans' orders apart."""
    return [sve for sve, choice in zip(*plan) if choice >= 0]


def segment_choice(segment: np.ndarray, weights: np.ndarray, n_segments: int,
                   rng: np.random.Generator) -> np.ndarray:
    """Roulette choice within each segment: ``segment`` (sorted) labels entries of
    ``weights``; returns, per segment 0..n_segments-1, the chosen entry index (-1 if
    empty). One ``rng.random(n_segments)`` draw."""
    lo = np.searchsorted(segment, np.arange(n_segments), "left")
    hi = np.searchsorted(segment, np.arange(n_segments), "right")
    has = hi > lo
    cumulative = np.cumsum(weights)
    before = np.where(lo > 0, cumulative[np.maximum(lo - 1, 0)], 0.0)
    total = np.where(has, cumulative[np.maximum(hi - 1, 0)] - before, 0.0)
    draw = before + rng.random(n_segments) * total
    idx = np.searchsorted(cumulative, draw, "right")
    idx = np.clip(idx, lo, np.maximum(hi - 1, lo))
    return np.where(has, idx, -1)


class Problem:
    """Compiled instance: arrays the solvers share.

    Robot arrays (sites as :class:`SiteTable` indices, free times in s) carry one extra
    dummy robot at index ``n_robots`` that pads crews shorter than ``max_crew`` (never
    moved, never costed). ``ccw_struts[j]``: SVE j's struts in counter-clockwise polar
    order (:func:`polar_order`), ``max_struts`` the most struts of one SVE;
    ``*_pad`` arrays pad per-SVE lists with ``n_struts`` / ``n_sves``.
    """

    def __init__(self, truss: Truss, fleet: RobotFleet, options: SequencerOptions,
                 cost: TransferCost, assembled_struts):
        self.truss, self.fleet, self.options, self.cost = truss, fleet, options, cost
        self.time_model = options.time
        self.n_sves, self.n_struts, self.n_robots = truss.n_sves, truss.n_struts, len(fleet)
        n_sves, n_struts = self.n_sves, self.n_struts
        self.sites = SiteTable(truss, fleet)
        #: concurrent strategy (SequencerOptions.strategy): an install may start
        #: ``overlap_s`` before the previous one's end (starts stay in sequence order, all
        #: installs last install_time_s) unless it conflicts (``conflicts``); each install
        #: still to come adds at least ``bound_install_s`` to the makespan (lower bounds)
        self.concurrent = options.strategy == "concurrent"
        install_s = options.time.install_time_s
        self.overlap_s = install_s if self.concurrent else 0.0
        self.bound_install_s = 0.0 if self.concurrent else install_s
        self.conflicts = (conflict_table(truss, self.n_robots, options.concurrent_separation_m)
                          if self.concurrent else None)
        self.crew_need = np.array([options.crew_size(t) for t in truss.sve_types])
        self.ccw_struts = [polar_order(truss, sve) for sve in range(n_sves)]
        self.max_struts = max(len(struts) for struts in self.ccw_struts)
        if self.max_struts > 60:
            raise ValueError(f"SVEs of more than 60 struts are not supported "
                             f"({self.max_struts})")
        self.ccw_struts_pad = np.full((n_sves, self.max_struts), n_struts, np.int64)
        for sve, struts in enumerate(self.ccw_struts):
            self.ccw_struts_pad[sve, :len(struts)] = struts
        # option-set cache keys: SVE * code_base + bit mask of its remaining struts
        self.bit_weights = (1 << np.arange(self.max_struts)).astype(np.int64)
        self.code_base = 1 << self.max_struts
        self.max_crew = int(min(self.n_robots, self.crew_need.max()))
        self.centroids = truss.sve_centroids()
        graph = truss.sve_graph()
        self.neighbours = [graph.neighbors(sve) for sve in range(n_sves)]
        degree = max(1, max(len(nbrs) for nbrs in self.neighbours))
        self.neighbour_pad = np.full((n_sves, degree), n_sves, np.int64)
        for sve, nbrs in enumerate(self.neighbours):
            self.neighbour_pad[sve, :len(nbrs)] = nbrs
        self.sve_strut_pad = np.full((n_sves, self.max_struts), n_struts, np.int64)
        for sve, struts in enumerate(truss.sve_struts):
            self.sve_strut_pad[sve, :len(struts)] = struts
        # how many SVEs hold each strut (a strut of one SVE only is that SVE's own)
        self.strut_share = np.bincount(np.concatenate(truss.sve_struts), minlength=n_struts)
        installed = np.zeros(n_struts + 1, bool)
        installed[n_struts] = True
        for strut_id in assembled_struts:
            installed[truss.strut_index(strut_id)] = True
        self.installed_at_start = installed
        self.crew_tuples = {k: np.array(list(permutations(range(self.n_robots), k)), np.int64)
                            for k in range(1, self.max_crew + 1)}
        self.pool = OptionPool()
        self._option_cache: dict = {}
        self.all_sets: list[OptionSet] = []
        self.set_table = OptionSetTable(self.max_struts)
        self._templates: dict = {}
        aco = options.aco
        #: lower-level beam width: labels kept per prefix. Options that tie on an SVE's end
        #: can leave the crew at different sites and later SVEs decide which was right:
        #: on the paper case at 1.5 m every optimal order needs a non-greedy start strut
        #: (beam 1 reaches no optimum, beam 2 does)
        self.beam = int(aco.lower_level_labels) if n_sves <= aco.lower_level_max_sves else 1
        self.beam = max(1, self.beam) if not aco.access_aware else 1
        #: the access judge of the access-aware colony (:mod:`~.access_guard`; set by
        #: :meth:`~.solver.Sequencer.solve` when ``aco.access_aware``), else None
        self.access_guard = None
        #: snapshot mode (small instances with a beam): trie nodes keep their prefix
        #: state, so an ant or a decoded order is just a trie node (:func:`~.aco.colony`)
        self.use_snapshots = self.beam > 1
        self._hash_weights = np.random.default_rng(0x5EC).integers(
            1, 2**62, self.n_robots + 3, dtype=np.int64) | 1     # fixed: not the caller's rng
        self.new_trie()
        self.order_memo: dict = {}

    def new_trie(self) -> None:
        """A fresh prefix trie whose node 0 is the empty prefix."""
        self.trie = PrefixTrie(self.n_robots + 1, (self.n_struts, self.n_sves)
                               if self.use_snapshots else None)
        batch = Batch.start(self, 1)
        self.trie.roots(batch)
        if self.use_snapshots:
            self.trie.save_snapshot(np.zeros(1, np.int64), batch)

    # -- options of SVE j given which of its struts are installed
    def option_sets(self, installed_rows: np.ndarray, sves) -> list[OptionSet]:
        """:meth:`option_set` of ``sves[i]`` given installed-strut row ``installed_rows[i]``
        (one cache key per pair computed vectorized: the SVE and the bit mask of its
        remaining struts)."""
        sves = np.asarray(sves, np.int64)
        if len(sves) == 0:
            return []
        remaining = ~installed_rows[np.arange(len(sves))[:, None], self.ccw_struts_pad[sves]]
        codes = (remaining * self.bit_weights).sum(axis=1) + sves * self.code_base
        get = self._option_cache.get
        out = []
        for code, sve, row in zip(codes.tolist(), sves.tolist(), range(len(sves))):
            hit = get(code)
            if hit is None:
                hit = self._build_options(sve, remaining[row, :len(self.ccw_struts[sve])],
                                          code)
            out.append(hit)
        return out

    def option_set(self, sve: int, installed: np.ndarray) -> OptionSet:
        """Every (direction, start strut, crew tuple) option of ``sve`` over its remaining
        struts, with its max-plus matrix M: for inputs ``x_0`` = earliest start of the
        SVE's first install (end of the previous install + gap) and ``x_i`` = arrival of
        crew slot i at its first strut (free time + transfer), the SVE's last install ends
        at ``max_c(M[0, c] + x_c)`` and slot i's robot is free at ``max_c(M[1 + i, c] +
        x_c)`` -- the serial time model is max-plus linear in these inputs."""
        return self.option_sets(installed[None, :], [sve])[0]

    def _template(self, n_struts: int, crew_size: int) -> OptionTemplate:
        key = (n_struts, crew_size)
        template = self._templates.get(key)
        if template is None:
            template = self._templates[key] = OptionTemplate(
                n_struts, crew_size, self.crew_tuples[crew_size], self.max_crew,
                self.n_robots)
        return template

    def _build_options(self, sve: int, remaining_mask: np.ndarray, key: int) -> OptionSet:
        ccw = self.ccw_struts[sve]
        positions = np.flatnonzero(remaining_mask)          # positions in the full CCW order
        nr = len(positions)                                 # remaining struts
        if nr == 0:
            raise AssertionError("internal: options of a complete SVE")
        K = self.max_crew                                   # crew slots (largest crew)
        k = int(min(self.crew_need[sve], self.n_robots, nr))   # this SVE's crew size
        template = self._template(nr, k)
        count = template.count
        struts = ccw[positions[template.order]]             # (count, nr) in execution order
        robots = template.robots
        first_site = np.zeros((count, K), np.int32)
        first_site[:, :k] = struts[:, :k]
        last_site = np.zeros((count, K), np.int32)
        last_site[:, :k] = struts[:, template.last_of_slot]
        # max-plus matrix by propagating unit inputs through the serial recurrence:
        # E[:, q, c] = end of the q-th install as a function of input c
        install_s = self.time_model.install_time_s
        if nr > k:
            later = np.arange(k, nr)
            intra = self.cost(robots[:, later].ravel(), struts[:, later - k].ravel(),
                              struts[:, later].ravel(), self.sites).reshape(count, nr - k)
        if self.concurrent:
            E = self._concurrent_ends(struts, intra if nr > k else None, k, install_s)
        else:
            E = np.empty((count, nr, K + 1))
            earliest = np.full(K + 1, -np.inf)     # the first k installs: same for all options
            earliest[0] = 0.0
            for q in range(min(k, nr)):
                available = np.full(K + 1, -np.inf)
                available[1 + q] = 0.0
                earliest = np.maximum(available, earliest) + install_s
                E[:, q] = earliest
            for q in range(k, nr):
                E[:, q] = np.maximum(E[:, q - k] + intra[:, q - k, None],
                                     E[:, q - 1]) + install_s
        M = np.full((count, K + 1, K + 1), -np.inf)
        M[:, 0, :] = E[:, nr - 1]
        M[:, 1:1 + k, :] = E[:, template.last_of_slot]
        start, stop = self.pool.add(
            crew=template.crew, crew_mask=template.crew_mask, first_site=first_site,
            first_index=template.first_index, last_site=last_site, maxplus=M,
            direction=template.direction, crew_bits=template.crew_bits,
            set_index=np.full(count, len(self.all_sets), np.int32),
            n_struts=np.full(count, nr, np.int16))
        option_set = OptionSet(sve, start, stop, ccw[positions], k, nr, key)
        option_set.row = self.set_table.add_set(option_set)
        self.all_sets.append(option_set)
        self._option_cache[key] = option_set
        return option_set

    def _concurrent_ends(self, struts, intra, k: int, install_s: float) -> np.ndarray:
        """(count, nr, K+1) max-plus ends of the options' installs (``struts`` (count, nr)
        in execution order, ``intra`` (count, nr - k) the crew's moves between them, or
        None) under the concurrent rule: install q starts at the latest of its robot's
        arrival, the previous install's start (``x_0`` for the first) and the end of every
        earlier install of the option it conflicts with (:attr:`conflicts`)."""
        count, nr = struts.shape
        K = self.max_crew
        conflict = self.conflicts[struts[:, :, None], struts[:, None, :]]   # [o, p, q]
        E = np.empty((count, nr, K + 1))
        previous_start = np.full((count, K + 1), -np.inf)
        previous_start[:, 0] = 0.0
        for q in range(nr):
            if q < k:
                ready = np.full((count, K + 1), -np.inf)
                ready[:, 1 + q] = 0.0
            else:
                ready = E[:, q - k] + intra[:, q - k, None]
            start = np.maximum(ready, previous_start)
            for p in range(q):
                start = np.where(conflict[:, p, q, None], np.maximum(start, E[:, p]), start)
            E[:, q] = start + install_s
            previous_start = start
        return E

    def conflict_free_s(self, robot_site, robot_free_s, struts, valid) -> np.ndarray:
        """(G,) s, concurrent strategy: the latest free time (= end of its last install)
        of the robots of state row g (``robot_site``, ``robot_free_s`` (G, R+1)) whose last
        install conflicts with any of the struts ``struts[g]`` where ``valid[g]`` ((G, Q));
        -inf where none does. Only a robot's last install can still be in progress when a
        later one starts (a robot installs one strut at a time and starts keep sequence
        order), so these are every install the struts must wait for."""
        R, S = self.n_robots, self.n_struts
        columns = np.where(valid, struts, S)[:, None, :]                 # (G, 1, Q)
        hit = self.conflicts[robot_site[:, :R, None], columns].any(axis=2)   # (G, R)
        return np.where(hit, robot_free_s[:, :R], -np.inf).max(axis=1, initial=-np.inf)

    def earliest_start(self, end_s, gap, first, conflict_s=None):
        """x_0 of the max-plus model, the earliest start of an SVE's first install (s):
        serial ``end_s + gap`` (the end of the last install); concurrent ``max(end_s -
        install, conflict_s) + gap`` (the last install's start, and the ends of the
        installs it conflicts with, :meth:`conflict_free_s`); no gap before the very
        first install (``first``)."""
        if not self.concurrent:
            return end_s + np.where(first, 0.0, gap)
        return np.where(first, end_s, np.maximum(end_s - self.overlap_s, conflict_s) + gap)

    def tasks_of(self, option: int):
        """(strut indices in execution order, robot of each) of pool ``option``."""
        option_set = self.all_sets[int(self.pool.set_index[option])]
        template = self._template(option_set.n_struts, option_set.crew_size)
        i = int(option) - option_set.start
        return option_set.struts[template.order[i]], template.robots[i]

    # -- the cache of options (and everything holding pool indices) can be dropped
    def reset_cache(self) -> None:
        """Forget every option set, the prefix trie and the order memo (memory bound
        for large trusses; plans must be made :meth:`portable` first)."""
        self.pool = OptionPool()
        self._option_cache = {}
        self.all_sets = []
        self.set_table = OptionSetTable(self.max_struts)
        self.new_trie()
        self.order_memo = {}

    def portable(self, plan):
        """A plan with its options as (option-set key, index in the set)."""
        order, choices = plan
        return list(order), [self.portable_choice(c) for c in choices]

    def portable_choice(self, option: int):
        if option < 0:
            return None
        option_set = self.all_sets[int(self.pool.set_index[option])]
        return option_set.key, int(option) - option_set.start

    def resolve_choice(self, portable_choice) -> int:
        """Pool index of a :meth:`portable_choice` with the current cache (rebuilt)."""
        if portable_choice is None:
            return -1
        key, i = portable_choice
        option_set = self._option_cache.get(key)
        if option_set is None:
            sve = key >> self.max_struts
            mask = ((key & (self.code_base - 1)) >> np.arange(len(self.ccw_struts[sve]))) & 1
            option_set = self._build_options(sve, mask.astype(bool), key)
        return option_set.start + i

    def resolve(self, portable_plan):
        """Inverse of :meth:`portable` with the current cache (rebuilding option sets)."""
        order, choices = portable_plan
        return list(order), [self.resolve_choice(c) for c in choices]

    def initial_robots(self):
        """(robot sites, robot free times) rows of the start state, dummy robot included."""
        robot_site = np.concatenate([self.n_struts + np.arange(self.n_robots),
                                     [self.n_struts]]).astype(np.int64)
        robot_free_s = np.concatenate([self.fleet.free_at_s.astype(float), [0.0]])
        return robot_site, robot_free_s

    def initially_assembled(self) -> np.ndarray:
        return self.installed_at_start[self.sve_strut_pad].all(axis=1)

    # -- vectorized time model: every option of G (state, option set) segments
    def evaluate_sets(self, robot_site, robot_free_s, end_s, last_dir, last_crew_bits, first,
                      sets, set_of_segment=None):
        """Segment g = state row g (``robot_site``, ``robot_free_s`` (G, R+1), ``end_s``,
        last direction / crew bits, ``first``) with option set ``sets[g]`` (or
        ``sets[set_of_segment[g]]``: segments sharing option sets); its lanes are all that
        set's options. Arrivals ``free_r + cost(r, site_r, s)`` are computed once per
        (segment, robot, remaining strut) -- the only state-dependent transfers -- and
        gathered per option.

        Returns ``idx`` (L,) pool indices, ``seg`` (L,) segment of each lane, ``x`` (L, K+1)
        max-plus inputs and ``tend`` (L,) the end of each option's last install; the full
        result of lanes ``sub`` is :meth:`full_results` ``(idx[sub], x[sub])``."""
        pool = self.pool
        R, Q = self.n_robots, self.max_struts       # robots, struts per SVE (padded)
        rows = np.fromiter((s.row for s in sets), np.int64, len(sets))
        if set_of_segment is not None:
            rows = rows[np.asarray(set_of_segment, np.int64)]
        table = self.set_table
        count, start = table.count.take(rows), table.start.take(rows)
        n_rem = table.n_struts.take(rows)                # remaining struts per segment
        struts = table.struts.take(rows, axis=0)
        G = len(count)                                  # segments
        seg = np.repeat(np.arange(G), count)
        seg_first = np.cumsum(count) - count
        idx = start[seg] + (np.arange(len(seg)) - seg_first[seg])
        # arrivals (G, R, Q) at each segment's remaining struts
        valid = np.arange(Q)[None, :] < n_rem[:, None]
        valid_seg, valid_q = np.nonzero(valid)
        robot = np.repeat(np.arange(R)[None, :], len(valid_seg), axis=0).ravel()
        seg3, q3 = np.repeat(valid_seg, R), np.repeat(valid_q, R)
        transfer = self.cost(robot, robot_site[seg3, robot], struts[seg3, q3], self.sites)
        arrival = np.full((G, R + 1, Q), -np.inf)
        arrival[seg3, robot, q3] = robot_free_s[seg3, robot] + transfer
        crew = pool.crew[idx]
        x = np.empty((len(idx), self.max_crew + 1))      # max-plus inputs (option_set())
        # (one flat take: a third faster than the three-array fancy index)
        x[:, 1:] = arrival.reshape(-1).take((seg[:, None] * (R + 1) + crew) * Q
                                            + pool.first_index.take(idx, axis=0))  # dummy: -inf
        gap = self._gap_s(idx, last_dir[seg], last_crew_bits[seg])
        conflict_s = None
        if self.concurrent:
            conflict_s = self.conflict_free_s(robot_site, robot_free_s, struts, valid)[seg]
        x[:, 0] = self.earliest_start(end_s[seg], gap, first[seg], conflict_s)
        tend = max_last(pool.maxplus.take(idx, axis=0)[:, 0, :] + x)
        return idx, seg, x, tend

    def _gap_s(self, options, last_dir, last_crew_bits):
        """Gap (s) before the first install of an SVE done by ``options`` after an SVE of
        ``last_dir`` / ``last_crew_bits``: ``crew_change_s`` if the crew set differs, plus
        ``direction_change_s`` if the direction does (the caller drops it for the very
        first install)."""
        time_model = self.time_model
        return (time_model.crew_change_s * (self.pool.crew_bits[options] != last_crew_bits)
                + time_model.direction_change_s * (self.pool.direction[options] != last_dir))

    def full_results(self, idx, x):
        """(L, K+1) results of options ``idx`` with max-plus inputs ``x``: column 0 the new
        end of the last install, column 1 + i the new free time of crew slot i."""
        return max_last(self.pool.maxplus.take(idx, axis=0) + x[:, None, :])

    def best_of_sets(self, robot_site, robot_free_s, end_s, last_dir, last_crew_bits, first,
                     sets, set_of_segment=None):
        """Per segment of :meth:`evaluate_sets`, the lower-level choice
        (:func:`segment_best`): (pool index, full result row) for every segment; full
        results are computed for near-ties only."""
        idx, seg, x, tend = self.evaluate_sets(robot_site, robot_free_s, end_s, last_dir,
                                               last_crew_bits, first, sets, set_of_segment)
        n_segments = len(sets) if set_of_segment is None else len(set_of_segment)
        return self.time_best(idx, seg, x, tend, n_segments)

    def time_best(self, idx, seg, x, tend, n_segments: int):
        """Of :meth:`evaluate_sets`'s answer (pool indices ``idx``, segments ``seg``,
        ``x``, ends ``tend`` s), per segment the lower-level choice
        (:func:`segment_best`): (pool index, full result row); full results are
        computed for near-ties (ends equal to 1e-6 s) only."""
        end = np.round(tend, 6)
        end_min = np.full(n_segments, np.inf)
        np.minimum.at(end_min, seg, end)
        near = np.flatnonzero(end <= end_min[seg])
        results = self.full_results(idx[near], x[near])
        chosen = segment_best(seg[near], results, n_segments)
        return idx[near[chosen]], results[chosen]

    def expand(self, nodes, sves, first, sets, access=None) -> np.ndarray:
        """The lower-level beam: child label sets of trie ``nodes[g]`` assembling the SVE of
        option set ``sets[g]`` (SVE ``sves[g]``; ``first[g]``: nothing installed yet),
        added to the trie as new nodes (ids returned). Every label of the node is combined
        with every option (all in one :meth:`evaluate_sets`); the children are ranked by
        the order of :func:`segment_best` (earliest end of the SVE's last install, then
        smallest sum of the crew's free times, then lowest lane), one label per distinct
        (robot sites, direction, crew set) is kept -- the best -- and the first ``beam``
        of them form the child's label set (beam 1: the greedy rule). ``access`` =
        (installed struts (G, S+), dead sites (G, S)) of each child's lane: with the
        access judge (beam 1), the option is :func:`~.access_guard.access_best_of_sets`'s."""
        trie, pool, R = self.trie, self.pool, self.n_robots
        G = len(nodes)                                               # children
        lo, count = trie.label_start[nodes], trie.label_stop[nodes] - trie.label_start[nodes]
        child = np.repeat(np.arange(G), count)
        label = lo[child] + (np.arange(len(child)) - (np.cumsum(count) - count)[child])
        site, free = trie.label_robot_site[label], trie.label_robot_free_s[label]
        state = (site, free, trie.label_end_s[label], trie.label_dir[label],
                 trie.label_crew_bits[label], np.asarray(first)[child])
        if self.beam == 1:
            if access is not None and self.access_guard is not None:
                chosen, results = access_best_of_sets(self, state, sets, child, *access)
            else:
                chosen, results = self.best_of_sets(*state, sets, child)
            source, counts = np.arange(G), np.ones(G, np.int64)
            site, free = site[source].copy(), free[source].copy()
            self.commit(site, free, np.arange(G), chosen, results)
        else:
            idx, seg, x, tend = self.evaluate_sets(*state, sets, child)
            lane_child = child[seg]
            # full results only for the BEAM_SCAN * beam earliest-ending lanes per child
            end = np.round(tend, 6)
            ranked = np.lexsort((end, lane_child))
            near = ranked[np.arange(len(ranked)) - np.searchsorted(
                lane_child[ranked], lane_child[ranked], "left") < BEAM_SCAN * self.beam]
            idx, seg, x = idx[near], seg[near], x[near]
            lane_child, end = lane_child[near], end[near]
            results = self.full_results(idx, x)
            site, free = site[seg], free[seg]
            self.commit(site, free, np.arange(len(idx)), idx, results)
            free_sum = np.where(np.isfinite(results[:, 1:]), results[:, 1:], 0.0).sum(axis=1)
            ranked = np.lexsort((np.arange(len(end)), free_sum, end, lane_child))
            # one label per (child, robot sites, direction, crew set): a 64-bit hash (a
            # collision only drops a label from the beam, never a wrong time)
            weights = self._hash_weights
            with np.errstate(over="ignore"):
                key = ((site[:, :R] * weights[:R]).sum(axis=1)
                       + pool.direction[idx] * weights[R]
                       + pool.crew_bits[idx] * weights[R + 1]
                       + lane_child * weights[R + 2])
            _, firsts = np.unique(key[ranked], return_index=True)
            ranked = ranked[np.sort(firsts)]                 # best per key, still ranked
            ranked_child = lane_child[ranked]
            rank = np.arange(len(ranked)) - np.searchsorted(ranked_child, ranked_child, "left")
            kept = ranked[rank < self.beam]
            counts = np.bincount(lane_child[kept], minlength=G)
            chosen, source = idx[kept], seg[kept]
            results = results[kept]
            site, free = site[kept], free[kept]
        crew_size = pool.crew_mask[chosen].sum(axis=1)
        return trie.add_children(nodes, sves, counts, site, free, results[:, 0],
                                 pool.direction[chosen].astype(np.int64),
                                 pool.crew_bits[chosen], crew_size, label[source], chosen)

    # -- vectorized time model over lanes (one option per lane)
    def evaluate(self, robot_site, robot_free_s, end_s, last_dir, last_crew_bits, first,
                 options):
        """Apply option ``options[l]`` (pool index) to state lane l: robot sites / free
        times (L, R+1), end of the last install (s), the last SVE's direction and crew
        bits, ``first`` (nothing installed yet: no gap). Returns (L, K+1): column 0 the new
        end of the last install, column 1 + i the new free time of crew slot i."""
        pool = self.pool
        crew = pool.crew[options]
        real = pool.crew_mask[options]
        rows = np.arange(len(options))[:, None]
        crew_site = robot_site[rows, crew]
        x = np.empty((len(options), self.max_crew + 1))      # max-plus inputs (option_set())
        x[:, 1:] = -np.inf
        transfer = self.cost(crew[real], crew_site[real], pool.first_site[options][real],
                             self.sites)
        x[:, 1:][real] = robot_free_s[rows, crew][real] + transfer
        conflict_s = None
        if self.concurrent:
            rows_of_set = np.fromiter((self.all_sets[i].row for i in
                                       pool.set_index[options].tolist()), np.int64,
                                      len(options))
            struts = self.set_table.struts.take(rows_of_set, axis=0)
            valid = (np.arange(self.max_struts)[None, :]
                     < self.set_table.n_struts.take(rows_of_set)[:, None])
            conflict_s = self.conflict_free_s(robot_site, robot_free_s, struts, valid)
        x[:, 0] = self.earliest_start(end_s, self._gap_s(options, last_dir, last_crew_bits),
                                      first, conflict_s)
        return max_last(pool.maxplus.take(options, axis=0) + x[:, None, :])

    def commit(self, robot_site, robot_free_s, rows, options, results) -> None:
        """Write the robot part of :meth:`evaluate`'s ``results`` of ``options`` into state
        rows ``rows`` (in place; crew padding goes to the dummy robot and is undone)."""
        pool = self.pool
        crew = pool.crew[options]
        real = pool.crew_mask[options]
        lane = np.broadcast_to(np.asarray(rows)[:, None], crew.shape)
        robot_free_s[lane[real], crew[real]] = results[:, 1:][real]
        robot_site[lane[real], crew[real]] = pool.last_site[options][real]

    def crew_gap_bound(self, installed, assembled, last_crew_size: int) -> float:
        """Admissible lower bound on the crew-change time still to come: the SVEs still to
        be assembled that surely have tasks (a remaining strut of their own) and a surely
        known crew size ``min(need, R, remaining)`` (own struts >= that size), together with
        the last crew size (0 = none yet), take d distinct sizes, so the crew set changes
        at least d - 1 times, each costing ``crew_change_s``."""
        if self.time_model.crew_change_s == 0:
            return 0.0
        todo = np.flatnonzero(~assembled)
        if len(todo) == 0:
            return 0.0
        pad = self.sve_strut_pad[todo]
        remaining = ~installed[pad]
        own = (remaining & (self.strut_share[np.minimum(pad, self.n_struts - 1)] == 1)
               & (pad < self.n_struts)).sum(axis=1)
        need = np.minimum(self.crew_need[todo], self.n_robots)
        size_max = np.minimum(need, remaining.sum(axis=1))
        size_min = np.minimum(need, own)
        sizes = set(size_max[(own > 0) & (size_min == size_max)].tolist())
        if last_crew_size > 0:
            sizes.add(last_crew_size)
        return self.time_model.crew_change_s * max(0, len(sizes) - 1)

