"""Prefix trie of decoded SVE orders, holding the lower level's labels (partial plans).

Times in s from sequence start; robot sites as :class:`~.costs.SiteTable` indices; see
docs/sequencing.md for the paper mapping.
"""

from __future__ import annotations

import numpy as np

_INITIAL_ROWS = 1024


class PrefixTrie:
    """Memo of decoded SVE-order prefixes: the lower-level rule is deterministic, so the
    step "prefix node, next SVE j" always yields the same labels. Node 0 is the empty
    prefix; :meth:`child` ``(nodes, sves)`` returns the child node ids (-1 = not known yet).

    Each node holds a *label set* (the lower level's beam, :meth:`~.model.Problem.expand`):
    labels ``label_start[v] .. label_stop[v] - 1`` of the label store, best first. A label
    is one partial plan of the prefix: the robots' sites ``label_robot_site`` and free times
    ``label_robot_free_s`` (R + 1 columns, the dummy robot last; s), the end of the last
    install ``label_end_s`` (s), the last SVE's direction ``label_dir``, crew bits
    ``label_crew_bits`` and crew size ``label_crew_size``, and its parent label
    ``label_parent`` with the option ``label_option`` (pool index) that made it from there
    (-1 at a root), so a label's choices are its parent chain.

    With ``snapshot_shape`` = (struts, SVEs) every node also keeps a snapshot of its prefix
    state (``snap_*``: installed / assembled / frontier sets, order, choices, SVEs placed,
    last SVE with tasks, nothing-installed flag, done flag), so a lane can be just a node.
    """

    _LABEL_FIELDS = ("label_robot_site", "label_robot_free_s", "label_end_s", "label_dir",
                     "label_crew_bits", "label_crew_size", "label_parent", "label_option")
    _SNAPSHOT_FIELDS = ("snap_installed", "snap_assembled", "snap_frontier", "snap_order",
                        "snap_choice", "snap_n_placed", "snap_last_sve", "snap_first",
                        "snap_done")

    def __init__(self, robot_columns: int, snapshot_shape=None):
        rows = _INITIAL_ROWS
        self.children: dict[tuple[int, int], int] = {}
        self.snapshot_shape = snapshot_shape
        self.has_snapshot = np.zeros(rows, bool)
        if snapshot_shape is not None:
            n_struts, n_sves = snapshot_shape
            self.snap_installed = np.zeros((rows, n_struts + 1), bool)
            self.snap_assembled = np.zeros((rows, n_sves + 1), bool)
            self.snap_frontier = np.zeros((rows, n_sves + 1), bool)
            self.snap_order = np.zeros((rows, n_sves), np.int64)
            self.snap_choice = np.zeros((rows, n_sves), np.int64)
            self.snap_n_placed = np.zeros(rows, np.int64)
            self.snap_last_sve = np.zeros(rows, np.int64)
            self.snap_first = np.zeros(rows, bool)
            self.snap_done = np.zeros(rows, bool)
        #: node -> the SVEs its step completed for free
        self.free_sves: dict[int, tuple] = {}
        self.label_start = np.zeros(rows, np.int64)
        self.label_stop = np.zeros(rows, np.int64)
        self.n_nodes = 0
        self.n_labels = 0
        self.label_robot_site = np.zeros((rows, robot_columns), np.int64)
        self.label_robot_free_s = np.zeros((rows, robot_columns))
        self.label_end_s = np.zeros(rows)
        self.label_dir = np.zeros(rows, np.int64)
        self.label_crew_bits = np.zeros(rows, np.int64)
        self.label_crew_size = np.zeros(rows, np.int64)
        self.label_parent = np.zeros(rows, np.int64)
        self.label_option = np.zeros(rows, np.int64)

    def save_snapshot(self, nodes, batch) -> None:
        """Snapshot of the prefix part of ``batch``'s lanes (lane i is at ``nodes[i]``)."""
        self.snap_installed[nodes] = batch.installed
        self.snap_assembled[nodes] = batch.assembled
        self.snap_frontier[nodes] = batch.frontier
        self.snap_order[nodes], self.snap_choice[nodes] = batch.order, batch.choice
        self.snap_n_placed[nodes] = batch.n_placed
        self.snap_last_sve[nodes] = batch.last_sve
        self.snap_first[nodes] = batch.first
        self.snap_done[nodes] = batch.assembled[:, :-1].all(axis=1)
        self.has_snapshot[nodes] = True

    def child(self, nodes, sves) -> np.ndarray:
        """Child node of each (``nodes[i]``, ``sves[i]``), -1 where not known yet."""
        get = self.children.get
        return np.array([get((node, sve), -1) for node, sve in zip(nodes.tolist(),
                                                                    sves.tolist())], np.int64)

    def best_label(self, nodes) -> np.ndarray:
        """Label id of each node's best label."""
        return self.label_start[nodes]

    def new_nodes(self, counts, *labels) -> np.ndarray:
        """Nodes with ``counts[i]`` labels each; ``labels`` are the label columns in the
        order of ``_LABEL_FIELDS``, concatenated in node order, best first within a node.
        Returns the node ids."""
        n_new, n_new_labels = len(counts), len(labels[2])
        if self.n_nodes + n_new > len(self.label_start):
            capacity = 2 * (self.n_nodes + n_new)
            self.label_start = np.resize(self.label_start, capacity)
            self.label_stop = np.resize(self.label_stop, capacity)
            self.has_snapshot = np.concatenate(
                [self.has_snapshot, np.zeros(capacity - len(self.has_snapshot), bool)])
            if self.snapshot_shape is not None:
                for name in self._SNAPSHOT_FIELDS:
                    column = getattr(self, name)
                    setattr(self, name, np.resize(column, (capacity,) + column.shape[1:]))
        if self.n_labels + n_new_labels > len(self.label_end_s):
            capacity = 2 * (self.n_labels + n_new_labels)
            for name in self._LABEL_FIELDS:
                column = getattr(self, name)
                setattr(self, name, np.resize(column, (capacity,) + column.shape[1:]))
        rows = slice(self.n_labels, self.n_labels + n_new_labels)
        for name, values in zip(self._LABEL_FIELDS, labels, strict=True):
            getattr(self, name)[rows] = values
        ids = np.arange(self.n_nodes, self.n_nodes + n_new)
        ends = self.n_labels + np.cumsum(counts)
        self.label_start[ids], self.label_stop[ids] = ends - counts, ends
        self.n_nodes += n_new
        self.n_labels += n_new_labels
        return ids

    def roots(self, batch) -> np.ndarray:
        """One fresh node per lane of ``batch``, holding the lane's state as its single
        label (the empty prefix, or a prefix no longer in the trie after a cache reset)."""
        lanes = len(batch.end_s)
        return self.new_nodes(np.ones(lanes, np.int64), batch.robot_site, batch.robot_free_s,
                              batch.end_s, batch.last_dir, batch.last_crew_bits,
                              batch.last_crew_size, np.full(lanes, -1), np.full(lanes, -1))

    def add_children(self, nodes, sves, counts, *labels) -> np.ndarray:
        """:meth:`new_nodes`, recorded as the children (``nodes[i]``, ``sves[i]``)."""
        ids = self.new_nodes(counts, *labels)
        for node, sve, kid in zip(nodes.tolist(), sves.tolist(), ids.tolist()):
            self.children[(node, sve)] = kid
        return ids

    def option_chain(self, node: int) -> list:
        """Pool options along the parent chain of ``node``'s best label, first SVE first
        (stops at a root label: after a cache reset only the tail is known)."""
        out = []
        label = int(self.label_start[node])
        while self.label_parent[label] >= 0:
            out.append(int(self.label_option[label]))
            label = int(self.label_parent[label])
        return out[::-1]
