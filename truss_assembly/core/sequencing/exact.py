"""The exact sequencer: depth-first label search over SVE orders with Pareto sets of
partial plans, giving the optimum and every SVE order that attains it.

A label is (robot sites, robot free times, end of last install, last direction, last
crew set) of one order prefix; times in s from sequence start. See docs/sequencing.md.
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.sequencing.baseline import greedy
from truss_assembly.core.sequencing.batch import Batch, plan_of
from truss_assembly.core.sequencing.local_search import local_search
from truss_assembly.core.sequencing.model import Problem

#: equal within this (s): ties of values and of label times
_TIE_S = 1e-6
#: label times compared within this (s) for dominance
_DOMINANCE_S = 1e-9
#: a polished plan must beat the incumbent by more than this (s)
_IMPROVEMENT_S = 1e-9


def pareto_front(robot_site, robot_free_s, end_s, last_dir, last_crew_bits) -> np.ndarray:
    """Indices of the labels not dominated by another with the same discrete key (robot
    sites, last direction, last crew): b dominates a when all of b's times (the end of
    the last install and the free times) are <= a's; of exactly equal ones the lowest
    index is kept. All groups at once: the pairs within each group (sizes s: sum s^2
    pairs, in blocks)."""
    n_labels = len(end_s)
    if n_labels <= 1:
        return np.arange(n_labels)
    key = np.column_stack([robot_site, last_dir, last_crew_bits])
    order = np.lexsort(key.T[::-1])                  # stable: ascending index in a group
    sorted_key = key[order]
    new_group = np.ones(n_labels, bool)
    new_group[1:] = (sorted_key[1:] != sorted_key[:-1]).any(axis=1)
    group = np.cumsum(new_group) - 1
    group_start = np.flatnonzero(new_group)
    group_size = np.diff(np.append(group_start, n_labels))
    times = np.column_stack([end_s, robot_free_s])[order]
    size = group_size[group]                         # group size of each sorted label
    dominated = np.zeros(n_labels, bool)
    candidates = np.flatnonzero(size > 1)
    block = max(1, 200_000 // max(1, int(size.max())))
    for block_start in range(0, len(candidates), block):
        a = candidates[block_start:block_start + block]   # labels tested (sorted positions)
        n_pairs = size[a]
        aa = np.repeat(a, n_pairs)                        # every (a, b) pair in a's group
        bb = group_start[group[aa]] + (np.arange(len(aa))
                                       - np.repeat(np.cumsum(n_pairs) - n_pairs, n_pairs))
        times_a, times_b = times[aa], times[bb]
        no_later = (times_b <= times_a + _DOMINANCE_S).all(axis=1)
        equal = (np.abs(times_b - times_a) <= _DOMINANCE_S).all(axis=1)
        dominates = no_later & ~(equal & (bb >= aa))
        dominated[a] = np.bincount(aa[dominates] - a[0],
                                   minlength=a[-1] - a[0] + 1)[a - a[0]] > 0
    keep = np.ones(n_labels, bool)
    keep[order[dominated]] = False
    return np.flatnonzero(keep)


class _Labels:
    """The Pareto set of labels of one prefix, as arrays (one row per label);
    ``options`` (labels, SVEs with tasks so far): each label's option per SVE."""

    __slots__ = ("robot_site", "robot_free_s", "end_s", "last_dir", "last_crew_bits",
                 "options")

    def __init__(self, robot_site, robot_free_s, end_s, last_dir, last_crew_bits, options):
        self.robot_site, self.robot_free_s, self.end_s = robot_site, robot_free_s, end_s
        self.last_dir, self.last_crew_bits, self.options = last_dir, last_crew_bits, options

    def take(self, rows) -> _Labels:
        return _Labels(*(getattr(self, name)[rows] for name in self.__slots__))


class _LabelSearch:
    """State of one :func:`label_search`: the bound, the orders found and the nodes
    visited."""

    def __init__(self, prob: Problem, bound: float, fixed, max_listed: int):
        self.prob, self.fixed, self.max_listed = prob, fixed, max_listed
        self.best_value = bound
        self.found: dict = {}
        self.nodes_visited = 0

    def _record(self, prefix: Batch, labels: _Labels) -> None:
        best = int(np.argmin(labels.end_s))
        value = float(labels.end_s[best])
        if value < self.best_value - _TIE_S:
            self.best_value = value
            self.found = {k: x for k, x in self.found.items() if x[0] <= value + _TIE_S}
        if value <= self.best_value + _TIE_S and len(self.found) < self.max_listed:
            order, choice = plan_of(prefix, 0)
            options = iter(labels.options[best].tolist())
            self.found[tuple(order)] = (value, [next(options) if c >= 0 else -1
                                                for c in choice])

    def search(self, prefix: Batch, labels: _Labels, depth: int) -> None:
        """Depth-first from ``prefix`` (one lane: the SVE order so far) and its labels."""
        prob = self.prob
        self.nodes_visited += 1
        if prefix.assembled[0].all():
            self._record(prefix, labels)
            return
        install_s = prob.time_model.install_time_s
        remaining = int((~prefix.installed[0, :prob.n_struts]).sum())
        if self.fixed is None:
            candidates = prefix.allowed(0)
        else:
            while prefix.assembled[0, self.fixed[depth]]:
                depth += 1
            candidates = [self.fixed[depth]]
        kids = []
        n_labels = len(labels.end_s)
        for sve in candidates:
            option_set = prob.option_set(int(sve), prefix.installed[0])
            idx, seg, x, tend = prob.evaluate_sets(
                labels.robot_site, labels.robot_free_s, labels.end_s, labels.last_dir,
                labels.last_crew_bits, np.full(n_labels, prefix.first[0]), [option_set],
                np.zeros(n_labels, np.int64))
            child = prefix.copy()       # (robot state unused: the labels hold it)
            child.apply(prob, [0], [int(sve)], [option_set.start],
                        np.zeros((1, prob.max_crew + 1)))
            bound = tend + install_s * (remaining - option_set.n_struts) + prob.crew_gap_bound(
                child.installed[0], child.assembled[0], option_set.crew_size)
            ok = np.flatnonzero(bound <= self.best_value + _TIE_S)
            if ok.size == 0:
                continue
            results = prob.full_results(idx[ok], x[ok])
            source, options = seg[ok], idx[ok]
            site, free = labels.robot_site[source], labels.robot_free_s[source]
            prob.commit(site, free, np.arange(len(ok)), options, results)
            end_s = results[:, 0]
            last_dir, last_crew = prob.pool.direction[options], prob.pool.crew_bits[options]
            keep = pareto_front(site, free, end_s, last_dir, last_crew)
            kid_labels = _Labels(site[keep], free[keep], end_s[keep], last_dir[keep],
                                 last_crew[keep], np.column_stack(
                                     [labels.options[source[keep]], options[keep]]))
            kids.append((float(bound[ok].min()), int(sve), child, kid_labels, bound[ok[keep]]))
        kids.sort(key=lambda kid: (kid[0], kid[1]))      # best bound first
        for least_bound, _, child, kid_labels, bounds in kids:
            if least_bound > self.best_value + _TIE_S:
                continue
            self.search(child, kid_labels.take(bounds <= self.best_value + _TIE_S), depth + 1)


def label_search(prob: Problem, bound: float, fixed=None, max_listed: int = 1):
    """Depth-first search over SVE orders (only ``fixed``, an SVE order, if given) with
    the Pareto set of labels per prefix (:func:`pareto_front`: the time model is monotone
    in a label's times, so a dominated label's completions are no better), cut where a
    label's lower bound ``T + remaining struts * install_time_s + unavoidable crew
    changes`` exceeds ``bound``; children are expanded best bound first, and labels of
    different orders are never merged. Returns (best value, {order tuple: (value,
    choices)} of every order reaching it (at most ``max_listed``), nodes visited); the
    dict is empty if nothing beats or ties ``bound``."""
    state = _LabelSearch(prob, bound, fixed, max_listed)
    start = Batch.start(prob, 1)
    state.search(start, _Labels(start.robot_site, start.robot_free_s, start.end_s,
                                start.last_dir, start.last_crew_bits,
                                np.zeros((1, 0), np.int64)), 0)
    value = state.best_value
    return (value, {o: x for o, x in state.found.items() if x[0] <= value + _TIE_S},
            state.nodes_visited)


def polish(prob: Problem, plans, value: float, plan):
    """Exact lower level for given SVE orders (extension): :func:`label_search` along
    each order of ``plans`` (list of plans), cut at the best value so far. Returns the
    best (plan, value) and the nodes visited."""
    nodes = 0
    for candidate in plans:
        order = [sve for sve, choice in zip(*candidate) if choice >= 0]
        found_value, found, visited = label_search(prob, value, fixed=order)
        nodes += visited
        if found and found_value < value - _IMPROVEMENT_S:
            best_order = next(iter(found))
            plan, value = (list(best_order), found[best_order][1]), found_value
    return plan, value, nodes


def exact_optimum(prob: Problem):
    """Exact optimum and all optimal SVE orders (up to ``exact_max_listed``), each with
    one optimal plan: :func:`label_search` from an incumbent (first bound) that is
    greedy, improved by local search and by the exact lower level along its order. Labels
    of one prefix share the installed / assembled sets (they depend on the SVE order
    only) and are held as arrays, expanded and filtered vectorized. Returns (plan,
    assembly time s, info)."""
    limit = prob.options.exact_max_sves
    if prob.n_sves > limit:
        raise ValueError(f"exact solver: {prob.n_sves} SVEs > exact_max_sves={limit}")
    incumbent_plan, incumbent = greedy(prob)
    incumbent_plan, incumbent, _ = local_search(prob, incumbent_plan, incumbent)
    incumbent_plan, incumbent, _ = polish(prob, [incumbent_plan], incumbent, incumbent_plan)
    _, found, nodes = label_search(prob, incumbent, max_listed=prob.options.exact_max_listed)
    if not found:   # cannot happen (the incumbent's order is re-found), but stay safe
        found = {tuple(incumbent_plan[0]): (incumbent, incumbent_plan[1])}
    orders = sorted(found)
    plan = (list(orders[0]), found[orders[0]][1])
    info = dict(iterations=1, best_iteration=1, evaluations=nodes,
                optimal_orders=tuple(orders))
    return plan, float(found[orders[0]][0]), info
