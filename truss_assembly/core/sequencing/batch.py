"""Partial plans of several lanes (ants, or one lane for greedy / exact / replay) as arrays.

Times in s from sequence start; robot sites as :class:`~.costs.SiteTable` indices; see
docs/sequencing.md for the paper mapping.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from truss_assembly.core.sequencing.model import Problem


class Batch:
    """Partial plans of m lanes, one row each (R robots, S struts, n SVEs).

    robot_site, robot_free_s: (m, R+1) robot sites and free times (s), the dummy robot
    last; end_s: end of the last install (s); last_dir, last_crew_bits, last_crew_size:
    the last SVE's direction, crew bits and crew size (0 = none yet); first: nothing
    installed yet (no gap before the first install); installed (m, S+1), assembled /
    frontier (m, n+1) (padding columns S and n are always True / ignored); last_sve: the
    last SVE with tasks (n = the virtual start); order / choice: the SVE order and each
    SVE's option (pool index, -1 = complete for free); n_placed: SVEs in the order so far.
    """

    __slots__ = ("robot_site", "robot_free_s", "end_s", "last_dir", "last_crew_bits",
                 "last_crew_size", "first", "installed", "assembled", "frontier", "last_sve",
                 "order", "choice", "n_placed")

    @classmethod
    def start(cls, prob: Problem, lanes: int) -> Batch:
        """``lanes`` lanes at the start state (nothing planned yet)."""
        batch = cls.__new__(cls)
        robot_site, robot_free_s = prob.initial_robots()
        n_sves, n_struts = prob.n_sves, prob.n_struts
        batch.robot_site = np.tile(robot_site, (lanes, 1))
        batch.robot_free_s = np.tile(robot_free_s, (lanes, 1))
        batch.end_s = np.zeros(lanes)
        batch.last_dir = np.zeros(lanes, np.int64)
        batch.last_crew_bits = np.zeros(lanes, np.int64)
        batch.last_crew_size = np.zeros(lanes, np.int64)
        any_installed = bool(prob.installed_at_start[:n_struts].any())
        batch.first = np.full(lanes, not any_installed)
        batch.installed = np.tile(prob.installed_at_start, (lanes, 1))
        assembled = np.concatenate([prob.initially_assembled(), [True]])
        frontier = np.zeros(n_sves + 1, bool)
        for sve in np.flatnonzero(assembled[:n_sves]):
            frontier[prob.neighbours[sve]] = True
        if any_installed:        # SVEs touching already-installed struts
            truss = prob.truss
            nodes = np.unique(truss.strut_nodes[prob.installed_at_start[:n_struts]])
            touch = np.isin(truss.strut_nodes, nodes).any(axis=1)
            for sve, struts in enumerate(truss.sve_struts):
                if touch[struts].any():
                    frontier[sve] = True
        frontier &= ~assembled
        batch.assembled = np.tile(assembled, (lanes, 1))
        batch.frontier = np.tile(frontier, (lanes, 1))
        batch.last_sve = np.full(lanes, n_sves, np.int64)
        batch.order = np.full((lanes, n_sves), -1, np.int64)
        batch.choice = np.full((lanes, n_sves), -1, np.int64)
        batch.n_placed = np.zeros(lanes, np.int64)
        return batch

    @classmethod
    def from_snapshot(cls, prob: Problem, nodes) -> Batch:
        """Lanes at trie ``nodes`` (snapshot mode): prefix state from the snapshots,
        robots and times from each node's best label."""
        trie = prob.trie
        batch = cls.__new__(cls)
        label = trie.best_label(nodes)
        batch.robot_site = trie.label_robot_site[label]
        batch.robot_free_s = trie.label_robot_free_s[label]
        batch.end_s = trie.label_end_s[label]
        batch.last_dir = trie.label_dir[label]
        batch.last_crew_bits = trie.label_crew_bits[label]
        batch.last_crew_size = trie.label_crew_size[label]
        batch.installed = trie.snap_installed[nodes]
        batch.assembled = trie.snap_assembled[nodes]
        batch.frontier = trie.snap_frontier[nodes]
        batch.order, batch.choice = trie.snap_order[nodes], trie.snap_choice[nodes]
        batch.n_placed = trie.snap_n_placed[nodes]
        batch.last_sve = trie.snap_last_sve[nodes]
        batch.first = trie.snap_first[nodes]
        return batch

    def take(self, rows) -> Batch:
        """A new batch of lanes ``rows`` (copies)."""
        batch = Batch.__new__(Batch)
        for name in self.__slots__:
            setattr(batch, name, getattr(self, name)[rows])
        return batch

    def copy(self) -> Batch:
        batch = Batch.__new__(Batch)
        for name in self.__slots__:
            setattr(batch, name, getattr(self, name).copy())
        return batch

    def done(self) -> np.ndarray:
        return self.assembled.all(axis=1)

    def allowed_mask(self, rows) -> np.ndarray:
        """(len(rows), n) allowed sets of lanes ``rows``: the SVEs not yet assembled that
        share a node with the assembled part, so it stays connected (the paper's
        assumption b: the reverse of a disassembly that keeps the remainder connected);
        all unassembled ones when nothing is assembled (the first SVE is free)."""
        n_sves = self.order.shape[1]
        allowed = self.frontier[rows, :n_sves] & ~self.assembled[rows, :n_sves]
        empty = ~allowed.any(axis=1)
        if empty.any():
            allowed[empty] = ~self.assembled[np.asarray(rows)[empty], :n_sves]
        return allowed

    def allowed(self, row: int) -> np.ndarray:
        """Allowed set of one lane (:meth:`allowed_mask`), ascending SVE indices."""
        return np.flatnonzero(self.allowed_mask(np.array([row]))[0])

    def apply(self, prob: Problem, rows, sves, options, results) -> None:
        """Lanes ``rows`` assemble ``sves`` with ``options`` (pool indices) whose
        :meth:`~.model.Problem.evaluate` results are ``results``; SVEs completed for free
        by it follow at once."""
        rows = np.asarray(rows, np.int64)
        sves = np.asarray(sves, np.int64)
        options = np.asarray(options, np.int64)
        pool = prob.pool
        prob.commit(self.robot_site, self.robot_free_s, rows, options, results)
        self.end_s[rows] = results[:, 0]
        self.last_dir[rows] = pool.direction[options]
        self.last_crew_bits[rows] = pool.crew_bits[options]
        self.last_crew_size[rows] = pool.crew_mask[options].sum(axis=1)
        self.first[rows] = False
        self.last_sve[rows] = sves
        self.installed[rows[:, None], prob.sve_strut_pad[sves]] = True
        self._mark(prob, rows, sves, options)

    def apply_label(self, prob: Problem, rows, sves, labels) -> None:
        """Lanes ``rows`` assemble ``sves`` and take trie ``labels`` as their state
        (robots, times, last direction / crew); free SVEs follow at once."""
        trie = prob.trie
        rows = np.asarray(rows, np.int64)
        sves = np.asarray(sves, np.int64)
        self.robot_site[rows] = trie.label_robot_site[labels]
        self.robot_free_s[rows] = trie.label_robot_free_s[labels]
        self.end_s[rows] = trie.label_end_s[labels]
        self.last_dir[rows] = trie.label_dir[labels]
        self.last_crew_bits[rows] = trie.label_crew_bits[labels]
        self.last_crew_size[rows] = trie.label_crew_size[labels]
        self.first[rows] = False
        self.last_sve[rows] = sves
        self.installed[rows[:, None], prob.sve_strut_pad[sves]] = True
        self._mark(prob, rows, sves, trie.label_option[labels])

    def _mark(self, prob: Problem, rows, sves, options) -> None:
        """Record ``sves`` as assembled with ``options``, grow the frontier, and append
        the neighbours that are now complete for free (no struts left), repeatedly."""
        n_sves = prob.n_sves
        self.assembled[rows, sves] = True
        self.order[rows, self.n_placed[rows]] = sves
        self.choice[rows, self.n_placed[rows]] = options
        self.n_placed[rows] += 1
        new_rows, new_sves = rows, sves
        while len(new_rows):
            nbrs = prob.neighbour_pad[new_sves]               # (lanes, degree), padded with n
            lane = np.broadcast_to(new_rows[:, None], nbrs.shape)
            self.frontier[lane, nbrs] = True
            candidate = ~self.assembled[lane, nbrs] & (nbrs < n_sves)
            complete = self.installed[lane[..., None],
                                      prob.sve_strut_pad[np.minimum(nbrs, n_sves - 1)]
                                      ].all(axis=2)
            hit_row, hit_col = np.nonzero(candidate & complete)
            if len(hit_row) == 0:
                break
            free_rows, free_sves = new_rows[hit_row], nbrs[hit_row, hit_col]
            key = np.unique(free_rows * (n_sves + 1) + free_sves)   # one SVE may complete twice
            free_rows, free_sves = key // (n_sves + 1), key % (n_sves + 1)
            for row, sve in zip(free_rows.tolist(), free_sves.tolist()):  # rare
                self.assembled[row, sve] = True
                self.order[row, self.n_placed[row]] = sve
                self.choice[row, self.n_placed[row]] = -1
                self.n_placed[row] += 1
            new_rows, new_sves = free_rows, free_sves
        self.frontier[rows, :n_sves] &= ~self.assembled[rows, :n_sves]


def plan_of(batch: Batch, row: int):
    """The plan (SVE order, option of each SVE) of lane ``row``."""
    placed = int(batch.n_placed[row])
    return batch.order[row, :placed].tolist(), batch.choice[row, :placed].tolist()


def plan_at(prob: Problem, batch: Batch, row: int, node: int):
    """Plan of lane ``row`` that walked the trie to ``node``: its order, and the choices
    of the node's best label (with a beam, the best label's parents need not be the
    labels the lane passed through; beam 1: they are, and the lane's own choices are
    kept, which stay valid across a cache reset)."""
    order, choice = plan_of(batch, row)
    if prob.beam == 1:
        return order, choice
    chain = prob.trie.option_chain(node)
    if len(chain) != sum(c >= 0 for c in choice):
        raise AssertionError("internal: label chain does not match the lane's order")
    options = iter(chain)
    return order, [next(options) if c >= 0 else -1 for c in choice]
