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
from truss_assembly.core.sequencing.model import Problem, tasked_order
from truss_assembly.core.sequencing.options import MAX_TIED_PLANS

#: equal within this (s): ties of values and of label times
_TIE_S = 1e-6
#: label times compared within this (s) for dominance
_DOMINANCE_S = 1e-9
#: a polished plan must beat the incumbent by more than this (s)
_IMPROVEMENT_S = 1e-9
#: plans whose values differ by at most this fraction tie (the tie-break chooses)
TIE_RELATIVE = 1e-9


def pareto_front(robot_site, robot_free_s, end_s, last_dir, last_crew_bits) -> np.ndarray:
    """Indices (ascending) of the labels not dominated by another with the same discrete
    key (robot sites, last direction, last crew): b dominates a when all of b's times (the
    end of the last install and the free times) are <= a's; of exactly equal ones the
    lowest index is kept.

    By pivots, all groups at once: within each group the labels are sorted by the sum of
    their times (then index); the first live label of a group is dominated by no other
    (a label that dominates it has a smaller sum, or an equal one and equal times and a
    lower index) and is kept, every live label of its group it dominates is dropped, and
    this repeats until no label is live -- as many rounds as the largest group keeps
    labels, instead of every pair of a group (up to 10x faster on the exact solver's
    sets of thousands of labels)."""
    n_labels = len(end_s)
    if n_labels <= 1:
        return np.arange(n_labels)
    key = np.column_stack([robot_site, last_dir, last_crew_bits])
    times = np.column_stack([end_s, robot_free_s])
    times = times[:, np.ptp(times, axis=0) > 0]          # constant columns decide nothing
    if times.shape[1] == 0:
        times = np.zeros((n_labels, 1))
    order = np.lexsort((np.arange(n_labels), times.sum(axis=1)) + tuple(key.T[::-1]))
    sorted_key, times = key[order], times[order]
    new_group = np.ones(n_labels, bool)
    new_group[1:] = (sorted_key[1:] != sorted_key[:-1]).any(axis=1)
    group = np.cumsum(new_group)
    kept = np.zeros(n_labels, bool)
    live = np.arange(n_labels)                           # sorted positions, in order
    while len(live):
        live_group = group[live]
        first = np.ones(len(live), bool)
        first[1:] = live_group[1:] != live_group[:-1]
        pivots = live[first]
        kept[pivots] = True
        pivot_of = pivots[np.cumsum(first) - 1]          # the pivot of each live label
        rest, pivot = live[~first], pivot_of[~first]
        dominated = (times[pivot] <= times[rest] + _DOMINANCE_S).all(axis=1)
        live = rest[~dominated]
    return np.sort(order[kept])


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

    def __init__(self, prob: Problem, bound: float, orders, max_listed: int):
        self.prob, self.orders, self.max_listed = prob, orders, max_listed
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

    def _continuations(self, prefix: Batch, live) -> dict:
        """{next SVE: the (order, position after it) pairs of ``live`` that continue with
        it} for the given orders (``live``: (order index, position) pairs consistent with
        ``prefix``; SVEs ``prefix`` has already assembled are skipped)."""
        assembled, out = prefix.assembled[0], {}
        for index, position in live:
            order = self.orders[index]
            while position < len(order) and assembled[order[position]]:
                position += 1
            if position < len(order):
                out.setdefault(int(order[position]), []).append((index, position + 1))
        return out

    def search(self, prefix: Batch, labels: _Labels, live) -> None:
        """Depth-first from ``prefix`` (one lane: the SVE order so far) and its labels;
        ``live``: see :meth:`_continuations` (None: every allowed SVE may come next)."""
        prob = self.prob
        self.nodes_visited += 1
        if prefix.assembled[0].all():
            self._record(prefix, labels)
            return
        install_s = prob.bound_install_s       # (serial: install_time_s)
        remaining = int((~prefix.installed[0, :prob.n_struts]).sum())
        if live is None:
            candidates, onward = prefix.allowed(0), None
        else:
            onward = self._continuations(prefix, live)
            allowed = set(prefix.allowed(0).tolist())
            candidates = [sve for sve in sorted(onward) if sve in allowed]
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
        for least_bound, sve, child, kid_labels, bounds in kids:
            if least_bound > self.best_value + _TIE_S:
                continue
            self.search(child, kid_labels.take(bounds <= self.best_value + _TIE_S),
                        None if onward is None else onward[sve])


def label_search(prob: Problem, bound: float, fixed=None, max_listed: int = 1, orders=None):
    """Depth-first search over SVE orders (only ``fixed``, an SVE order, if given, or only
    ``orders``, a list of them, sharing their common prefixes; SVEs an order names after
    they are complete are skipped) with
    the Pareto set of labels per prefix (:func:`pareto_front`: the time model is monotone
    in a label's times, so a dominated label's completions are no better), cut where a
    label's lower bound ``T + remaining struts * install_time_s + unavoidable crew
    changes`` exceeds ``bound``; children are expanded best bound first, and labels of
    different orders are never merged. Returns (best value, {order tuple: (value,
    choices)} of every order reaching it (at most ``max_listed``), nodes visited); the
    dict is empty if nothing beats or ties ``bound``."""
    if fixed is not None:
        orders = [fixed]
    orders = None if orders is None else [list(order) for order in orders]
    state = _LabelSearch(prob, bound, orders, max_listed)
    start = Batch.start(prob, 1)
    state.search(start, _Labels(start.robot_site, start.robot_free_s, start.end_s,
                                start.last_dir, start.last_crew_bits,
                                np.zeros((1, 0), np.int64)),
                 None if orders is None else [(index, 0) for index in range(len(orders))])
    value = state.best_value
    return (value, {o: x for o, x in state.found.items() if x[0] <= value + _TIE_S},
            state.nodes_visited)


def polish(prob: Problem, plans, value: float, plan, max_listed: int = 1):
    """Exact lower level for given SVE orders (extension): one :func:`label_search` over
    the orders of ``plans`` (list of plans; common prefixes searched once), cut at
    ``value``, the value of ``plan``. Returns the best (plan, value) -- ``plan`` unless
    an order's exact lower level beats it --, the nodes visited and the ties: the plans
    of the other orders (at most ``max_listed`` orders searched for them) that reach the
    returned value within :func:`ties_value` (the caller's tie-break chooses among
    them)."""
    orders = [tasked_order(candidate) for candidate in plans]
    found_value, found, nodes = label_search(prob, value, orders=orders,
                                             max_listed=max(1, max_listed))
    if found and found_value < value - _IMPROVEMENT_S:
        best_order = min(found)
        plan, value = (list(best_order), found[best_order][1]), found_value
    key = tasked_order(plan)
    ties = [(list(order), choices) for order, (order_value, choices) in sorted(found.items())
            if ties_value(order_value, value) and tasked_order((order, choices)) != key]
    return plan, value, nodes, ties


def ties_value(value: float, best: float) -> bool:
    """``value`` ties ``best`` (s): equal within the relative :data:`TIE_RELATIVE`."""
    return abs(value - best) <= TIE_RELATIVE * max(1.0, abs(best))


def exact_optimum(prob: Problem):
    """Exact optimum and all optimal SVE orders (up to ``exact_max_listed``), each with
    one optimal plan: :func:`label_search` from an incumbent (first bound) that is
    greedy, improved by local search and by the exact lower level along its order. Labels
    of one prefix share the installed / assembled sets (they depend on the SVE order
    only) and are held as arrays, expanded and filtered vectorized. Returns (plan,
    assembly time s, info): the first optimal order (SVE indices ascending) and its plan;
    ``info["ties"]``: the plans of the next :data:`~.options.MAX_TIED_PLANS` optimal
    orders (for :meth:`~.solver.Sequencer.solve`'s tie-break)."""
    limit = prob.options.exact_max_sves
    if prob.n_sves > limit:
        raise ValueError(f"exact solver: {prob.n_sves} SVEs > exact_max_sves={limit}")
    incumbent_plan, incumbent = greedy(prob)
    incumbent_plan, incumbent, _ = local_search(prob, incumbent_plan, incumbent)
    incumbent_plan, incumbent, _, _ = polish(prob, [incumbent_plan], incumbent, incumbent_plan)
    _, found, nodes = label_search(prob, incumbent, max_listed=prob.options.exact_max_listed)
    if not found:   # cannot happen (the incumbent's order is re-found), but stay safe
        found = {tuple(incumbent_plan[0]): (incumbent, incumbent_plan[1])}
    orders = sorted(found)
    plan = (list(orders[0]), found[orders[0]][1])
    value = float(found[orders[0]][0])
    ties = [(list(order), found[order][1]) for order in orders[1:]
            if ties_value(found[order][0], value)][:MAX_TIED_PLANS]
    info = dict(iterations=1, best_iteration=1, evaluations=nodes,
                optimal_orders=tuple(orders), ties=ties)
    return plan, value, info
