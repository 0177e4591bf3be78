"""The lower-level options (direction, start strut, crew) of every SVE and their storage.

Within an SVE its remaining struts are ordered by polar angle about its axis
(:func:`polar_order`; +1 = clockwise = the paper's "+"); an option picks a direction, a
start strut in that cyclic order and an ordered crew of k = min(crew[type], robots,
remaining struts) distinct robots, strut q going to crew[q mod k] (round-robin: this
model's choice, so each robot's transfer overlaps the others' installs).

An *option* is one way to assemble an SVE's remaining struts; the options of one SVE and
one set of remaining struts form an *option set*. Every option built so far lives in one
:class:`OptionPool` (rows = pool indices), so the time model gathers any mix of options
with array takes. Times in s, sites as :class:`~.costs.SiteTable` indices; see
docs/sequencing.md for the paper mapping.
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.sequencing.options import CLOCKWISE, COUNTER_CLOCKWISE
from truss_assembly.core.truss import Truss


class GrowableColumns:
    """Columns (numpy arrays, one row per item) named by ``FIELDS`` that grow by doubling;
    ``size`` rows are in use."""

    FIELDS: tuple[str, ...] = ()

    def __init__(self):
        self.size = 0
        self.capacity = 0
        for name in self.FIELDS:
            setattr(self, name, None)

    def add(self, **columns) -> tuple[int, int]:
        """Append rows (every field given, equal lengths); returns their range [start, stop)."""
        count = len(columns[self.FIELDS[0]])
        if self.size + count > self.capacity:
            capacity = max(256, 2 * (self.size + count))
            for name in self.FIELDS:
                rows = columns[name]
                grown = np.empty((capacity,) + rows.shape[1:], rows.dtype)
                old = getattr(self, name)
                if old is not None:
                    grown[:self.size] = old[:self.size]
                setattr(self, name, grown)
            self.capacity = capacity
        for name in self.FIELDS:
            getattr(self, name)[self.size:self.size + count] = columns[name]
        start = self.size
        self.size += count
        return start, self.size


class OptionPool(GrowableColumns):
    """Every lower-level option built so far (all SVEs).

    Per option o (K = the largest crew, R = the robot count):
    ``crew[o, i]`` the robot (fleet index) of crew slot i, the dummy robot R padding crews
    shorter than K; ``crew_mask`` the real slots; ``first_site`` / ``last_site`` the site of
    slot i's first / last strut; ``first_index`` the index of slot i's first strut in its
    option set's ``struts``; ``maxplus[o]`` the (K+1) x (K+1) max-plus matrix of the
    option (:meth:`~.model.Problem.option_set`); ``direction`` (+1 / -1); ``crew_bits`` the
    crew set as a bit mask; ``set_index`` its option set (index into
    :attr:`~.model.Problem.all_sets`); ``n_struts`` how many struts it installs.
    """

    FIELDS = ("crew", "crew_mask", "first_site", "first_index", "last_site", "maxplus",
              "direction", "crew_bits", "set_index", "n_struts")


class OptionSet:
    """The options of SVE ``sve`` for one set of remaining struts: pool indices
    [``start``, ``stop``), ``struts`` the strut indices it installs (counter-clockwise
    order), ``crew_size``, ``n_struts``, ``key`` its cache key (the SVE and the bit mask
    of its remaining struts, enough to rebuild it) and ``row`` its row in the problem's
    :class:`OptionSetTable`."""

    __slots__ = ("sve", "start", "stop", "struts", "crew_size", "n_struts", "key", "row")

    def __init__(self, sve, start, stop, struts, crew_size, n_struts, key, row=-1):
        self.sve, self.start, self.stop, self.struts = sve, start, stop, struts
        self.crew_size, self.n_struts, self.key, self.row = crew_size, n_struts, key, row


class OptionSetTable(GrowableColumns):
    """Per-option-set columns (row = :attr:`OptionSet.row`): pool range ``start``, option
    ``count``, ``n_struts`` and ``struts`` (padded with zeros to ``max_struts``) -- so the
    time model gathers a batch of sets with four takes instead of a Python loop."""

    FIELDS = ("start", "count", "n_struts", "struts")

    def __init__(self, max_struts: int):
        super().__init__()
        self.max_struts = max_struts

    def add_set(self, option_set: OptionSet) -> int:
        struts = np.zeros((1, self.max_struts), np.int64)
        struts[0, :option_set.n_struts] = option_set.struts
        row, _ = self.add(start=np.array([option_set.start], np.int64),
                          count=np.array([option_set.stop - option_set.start], np.int64),
                          n_struts=np.array([option_set.n_struts], np.int64), struts=struts)
        return row


class OptionTemplate:
    """The parts of an option set that depend only on (remaining struts nr, crew size k).

    Option o = (direction, start strut, crew tuple), ``count`` of them: ``order[o]`` its
    execution order as indices into the remaining struts (counter-clockwise: rotations;
    clockwise: reversed rotations), ``robots[o, q]`` the crew robot (fleet index) of its
    q-th strut (round-robin over the crew tuple), ``last_of_slot`` the position of each
    crew slot's last strut, and the pool columns ``crew``, ``crew_mask``, ``first_index``,
    ``direction`` and ``crew_bits`` (:class:`OptionPool`).
    """

    __slots__ = ("count", "order", "robots", "crew", "crew_mask", "first_index",
                 "last_of_slot", "direction", "crew_bits")

    def __init__(self, n_struts: int, crew_size: int, crew_tuples: np.ndarray, max_crew: int,
                 dummy_robot: int):
        nr, k = n_struts, crew_size
        rotations = (np.arange(nr)[:, None] + np.arange(nr)[None, :]) % nr   # row s: start s
        orders = np.concatenate([rotations, (nr - 1) - rotations])           # (2 nr, nr)
        n_orders, n_tuples = len(orders), len(crew_tuples)
        count = n_orders * n_tuples
        crew = np.full((count, max_crew), dummy_robot, np.int16)
        crew[:, :k] = np.tile(crew_tuples, (n_orders, 1))
        crew_mask = np.zeros((count, max_crew), bool)
        crew_mask[:, :k] = True
        first_index = np.zeros((count, max_crew), np.int16)
        first_index[:, :k] = np.repeat(orders[:, :k], n_tuples, axis=0)
        direction = np.repeat(np.array([COUNTER_CLOCKWISE] * nr + [CLOCKWISE] * nr, np.int8),
                              n_tuples)
        self.count = count
        self.order = np.repeat(orders, n_tuples, axis=0)
        self.robots = np.tile(crew_tuples[:, np.arange(nr) % k], (n_orders, 1))
        self.crew, self.crew_mask, self.first_index = crew, crew_mask, first_index
        self.last_of_slot = np.arange(k) + k * ((nr - 1 - np.arange(k)) // k)
        self.direction = direction
        self.crew_bits = np.tile((1 << crew_tuples).sum(axis=1), n_orders).astype(np.int64)


def polar_order(truss: Truss, sve: int) -> np.ndarray:
    """Strut indices of ``sve`` in counter-clockwise polar order about its axis (pyramid:
    base centre -> apex; other types: the structure frame's +z), seen from the axis tip;
    ties by height along the axis, then strut id."""
    struts = truss.sve_struts[sve]
    nodes = truss.sve_nodes(sve)
    centre = truss.nodes[nodes].mean(axis=0)
    axis = np.array([0.0, 0.0, 1.0])
    if truss.sve_types[sve] == "pyramid":
        ends = truss.strut_nodes[struts].ravel()
        apex = int(np.argmax(np.bincount(ends, minlength=truss.n_nodes)))
        base = [v for v in nodes if v != apex]
        to_apex = truss.nodes[apex] - truss.nodes[base].mean(axis=0)
        axis = to_apex / np.linalg.norm(to_apex)
    e1 = np.array([1.0, 0.0, 0.0]) - axis[0] * axis
    if np.linalg.norm(e1) < 1e-6:
        e1 = np.array([0.0, 1.0, 0.0]) - axis[1] * axis
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    offset = truss.strut_midpoints()[struts] - centre
    angle = np.round(np.arctan2(offset @ e2, offset @ e1), 9)
    height = np.round(offset @ axis, 9)
    return struts[np.lexsort((truss.strut_ids[struts], height, angle))]
