"""An SVE order that keeps every site accessible, found by disassembly (assembly by
disassembly: the reverse of a disassembly is an assembly).

Frame and units: the truss's structure frame (= the target's LVLH frame, x radial
outward, y along-track, z orbit normal, unless the cell places the truss elsewhere), m.

Why. Plume-free access (:mod:`~.access_guard`) is monotone in the struts in place: a
site blocked stays blocked as struts go in. An ordering rule that looks forward, one step
at a time (the colony's or the greedy's judge), sees a site close only once it is too
late -- late in the order every candidate step dooms some site, because the choices that
doomed it were made long before (docs/benchmarks.md, "Access judged while ordering").
Backwards the same property helps: starting from the whole truss and taking SVEs *out*,
the struts in place only get fewer, so an SVE whose struts can be installed with access
against what is still there now stays removable as more comes out. The reverse of the
removal order is an assembly order in which every SVE's struts have access when they go
in, as far as the peel could keep it so.

What. :meth:`Disassembler.peel` peels the truss an SVE at a time. An SVE is *removable*
when the remaining SVEs stay connected (shared nodes: the forward order then keeps the
part connected, the paper's assumption b, the same allowed set as the colony's) and one of
its strut orders -- each direction and start strut of its counter-clockwise cycle, the
orders its lower-level options install in -- gives each of its struts (those it installs:
the ones no remaining SVE has) access: on arrival against the rest of the truss still in
place and its own struts before it; for departure right after it goes in when the robots
park after each installation (``AccessGuard.parks``), else against the whole SVE (the
robot holds while its crew finishes). Of the removable SVEs the peel takes one with the
fewest neighbours still in place -- it peels from the outside in, so what remains stays
compact and few SVEs are the only link between others (a peel that followed its last
removal instead, so that the forward order moves between neighbours, cut the remainder
thin and got stuck: 72 of the 1,112-strut block's sites against 12) -- ties at random
(``rng``). When no SVE is removable, the one with the fewest struts without access is
taken (counted in ``doomed``). Peels differ by their ties; :class:`~.solver.Sequencer`
tries ``aco.access_peels`` of them (on the 1,112-strut block, 3 of 6 reached 0).

Cost: per-site counts of the blocking struts still in place (an (S, B) table of the
guard's B (standoff, corridor) pairs, decremented as struts come out), and an SVE is
re-judged only when a strut that blocked one of its sites came out or its own struts
changed: O(S^2 B) to set up, about that again over the whole peel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from truss_assembly.core.sequencing.access_guard import AccessGuard, _unpack


@dataclass(frozen=True)
class DisassemblyOrder:
    """An SVE order (SVE indices, assembly order) and ``doomed``: the struts the peel
    could not give access by its judge (0 when every SVE was removable in its turn)."""

    order: tuple[int, ...]
    doomed: int


def _articulation_points(present: np.ndarray, neighbours) -> set[int]:
    """SVEs whose removal disconnects the present ones (iterative Tarjan)."""
    nodes = np.flatnonzero(present).tolist()
    if len(nodes) <= 2:
        return set()
    disc: dict[int, int] = {}
    low: dict[int, int] = {}
    cut: set[int] = set()
    timer = 0
    for root in nodes:
        if root in disc:
            continue
        disc[root] = low[root] = timer
        timer += 1
        children = 0
        stack = [(root, -1, iter(neighbours[root]))]
        while stack:
            node, parent, it = stack[-1]
            advanced = False
            for nxt in it:
                if not present[nxt]:
                    continue
                if nxt not in disc:
                    disc[nxt] = low[nxt] = timer
                    timer += 1
                    if node == root:
                        children += 1
                    stack.append((nxt, node, iter(neighbours[nxt])))
                    advanced = True
                    break
                if nxt != parent:
                    low[node] = min(low[node], disc[nxt])
            if advanced:
                continue
            stack.pop()
            if stack:
                up = stack[-1][0]
                low[up] = min(low[up], low[node])
                if up != root and low[node] >= disc[up]:
                    cut.add(up)
        if children > 1:
            cut.add(root)
    return cut


class Disassembler:
    """The peels of one truss under one judge (module doc): the blocker counts of the
    whole truss are built once, each :meth:`peel` starts from a copy.

    guard: the access judge (its tables, strides and parking); ``sve_struts`` /
    ``ccw_struts`` per SVE its strut indices (any order / counter-clockwise);
    ``neighbours`` per SVE its adjacent SVEs (shared node); ``assembled`` (N,) bool the
    SVEs already in place (never taken out, and not in the orders)."""

    def __init__(self, guard: AccessGuard, sve_struts, ccw_struts, neighbours,
                 assembled: np.ndarray | None = None):
        self.guard = guard
        self.n_bits = guard.n_bits
        S = guard.n_struts
        self.sve_struts = [np.asarray(s, np.int64) for s in sve_struts]
        n_sves = len(self.sve_struts)
        self.ccw = [np.asarray(s, np.int64).tolist() for s in ccw_struts]
        self.neighbours = [np.asarray(n, np.int64) for n in neighbours]
        self.neighbour_lists = [n.tolist() for n in self.neighbours]
        self.keep = (np.zeros(n_sves, bool) if assembled is None
                     else np.asarray(assembled, bool)[:n_sves])
        self.own_arrival = _unpack(guard.own_arrival, self.n_bits)
        self.own_departure = _unpack(guard.own_departure, self.n_bits)
        # counts[k, b]: struts of the whole truss that block pair b of site k
        self.counts0 = np.zeros((S, self.n_bits), np.int32)
        for k in range(S):
            self.counts0[k] = _unpack(guard.by_strut[:, k], self.n_bits).sum(axis=0)
        self.share0 = np.bincount(np.concatenate(self.sve_struts), minlength=S)
        # which SVEs hold each strut, to re-judge the SVEs of the sites a removal frees
        self.sves_of: list[list[int]] = [[] for _ in range(S)]
        for j, struts in enumerate(self.sve_struts):
            for k in struts.tolist():
                self.sves_of[k].append(j)

    def peel(self, rng: np.random.Generator) -> DisassemblyOrder:
        """One peel (module doc); ``rng`` breaks the ties of its rule (its only
        randomness)."""
        self.present = np.ones(len(self.sve_struts), bool)
        self.counts = self.counts0.copy()
        self.share = self.share0.copy()
        bad: dict[int, int] = {}
        taken: list[int] = []
        doomed = 0
        while True:
            movable = self.present & ~self.keep
            if not movable.any():
                break
            cut = _articulation_points(self.present, self.neighbour_lists)
            candidates = [j for j in np.flatnonzero(movable).tolist() if j not in cut]
            if not candidates:             # (only SVEs that hold the part together)
                candidates = np.flatnonzero(movable).tolist()
            for j in candidates:
                if j not in bad:
                    bad[j] = self.judge(j)
            scores = np.array([bad[j] for j in candidates])
            # fewest struts without access, then fewest neighbours still in place (the
            # outside first: the rest stays compact, with few SVEs that hold it
            # together), then at random
            degree = np.array([int(self.present[self.neighbours[j]].sum())
                               for j in candidates])
            pick = candidates[int(np.lexsort((rng.random(len(candidates)), degree,
                                              scores))[0])]
            doomed += bad[pick]
            taken.append(pick)
            for j in self.remove(pick):
                bad.pop(j, None)
            bad.pop(pick, None)
        return DisassemblyOrder(tuple(reversed(taken)), int(doomed))

    def own(self, sve: int) -> list[int]:
        """The struts ``sve`` installs if it is the last of the present SVEs, in its
        counter-clockwise order."""
        return [k for k in self.ccw[sve] if self.share[k] == 1]

    def judge(self, sve: int) -> int:
        """Fewest struts of ``sve`` without access over its strut orders (module doc)."""
        own = self.own(sve)
        if not own:
            return 0
        by = self.guard.by_strut
        # (q, k) pairs strut own[q] blocks of site own[k], and each site's state without
        # the SVE's own struts
        mutual = _unpack(by[np.ix_(own, own)], self.n_bits)                 # (n, n, B)
        before = (self.counts[own] - mutual.sum(axis=0)) > 0               # (n, B)
        n = len(own)
        best = n
        for cycle in (list(range(n)), list(range(n - 1, -1, -1))):
            for start in range(n):
                seq = cycle[start:] + cycle[:start]
                bad = 0
                for q, k in enumerate(seq):
                    state = before[k].copy()
                    for p in seq[:q]:
                        state |= mutual[p, k]
                    if (state | self.own_arrival[own[k]]).all():
                        bad += 1
                        continue
                    if not self.guard.parks:          # holds while its crew finishes
                        state = before[k] | mutual[:, k].any(axis=0)
                    if (state | self.own_departure[own[k]]).all():
                        bad += 1
                best = min(best, bad)
                if best == 0:
                    return 0
        return best

    def remove(self, sve: int) -> list[int]:
        """Take ``sve`` out; returns the SVEs whose judgement may have changed."""
        own = self.own(sve)
        self.present[sve] = False
        self.share[self.sve_struts[sve]] -= 1
        touched = set(self.neighbours[sve].tolist())
        for s in self.sve_struts[sve].tolist():          # own sets grow
            touched.update(self.sves_of[s])
        by = self.guard.by_strut
        for s in own:
            rows = by[s]                                   # (S, W): sites s blocked
            hit = np.flatnonzero(rows.any(axis=1))
            if len(hit):
                self.counts[hit] -= _unpack(rows[hit], self.n_bits)
                for k in hit.tolist():
                    touched.update(self.sves_of[k])
        return [j for j in touched if self.present[j]]


__all__ = ["Disassembler", "DisassemblyOrder"]
