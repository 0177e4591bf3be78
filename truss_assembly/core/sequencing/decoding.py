"""The lower level along SVE orders: trie steps (next SVE by the lower-level beam) and the
decoding of whole SVE orders into assembly times and plans.

A *plan* is (SVE order, choices): SVE indices and, per SVE, its option (pool index; -1 =
complete for free, no tasks). Times in s from sequence start; see docs/sequencing.md for
the paper mapping.
"""

from __future__ import annotations

import math

import numpy as np

from truss_assembly.core.sequencing.batch import Batch, plan_at
from truss_assembly.core.sequencing.model import Problem

#: slack of the ``cut`` bound (s): a lane is cut only when surely worse
_CUT_SLACK_S = 1e-9


def children(prob: Problem, batch: Batch, rows, sves, nodes, dead=None) -> np.ndarray:
    """Trie nodes of "lane ``rows[i]`` (at node ``nodes[i]``) assembles ``sves[i]``" with
    the lower-level rule (:meth:`~.model.Problem.expand`: every option of the SVE
    evaluated at once); unknown ones are computed, all misses in one expansion.
    ``dead``: the lanes' :class:`~.access_guard.AccessLanes` (the access judge's lower
    level; a node's prefix fixes them, so the trie memo stays exact)."""
    rows = np.asarray(rows, np.int64)
    sves = np.asarray(sves, np.int64)
    kid = prob.trie.child(nodes, sves)
    miss = np.flatnonzero(kid < 0)
    if len(miss):
        miss_rows, miss_sves, miss_nodes = rows[miss], sves[miss], nodes[miss]
        # one computation per distinct (node, SVE) among the misses
        key = miss_nodes * (prob.n_sves + 1) + miss_sves
        _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
        miss_rows, miss_sves, miss_nodes = miss_rows[first], miss_sves[first], miss_nodes[first]
        sets = prob.option_sets(batch.installed[miss_rows], miss_sves)
        access = None if dead is None else (batch.installed[miss_rows],
                                            dead.take(miss_rows))
        kid[miss] = prob.expand(miss_nodes, miss_sves, batch.first[miss_rows],
                                sets, access)[inverse.reshape(-1)]
    return kid


def lower_step(prob: Problem, batch: Batch, rows, sves, nodes) -> np.ndarray:
    """Lanes ``rows`` (at trie ``nodes``) assemble ``sves`` by the lower-level rule
    (:func:`children`). Returns the lanes' new trie nodes."""
    rows = np.asarray(rows, np.int64)
    kid = children(prob, batch, rows, sves, nodes)
    step_to(prob, batch, rows, sves, kid)
    return kid


def step_to(prob: Problem, batch: Batch, rows, sves, kid) -> None:
    """Lanes ``rows`` assemble ``sves``, taking the best label of trie node ``kid``."""
    placed_before = batch.n_placed[rows].copy()
    batch.apply_label(prob, rows, sves, prob.trie.best_label(kid))
    _note_free(prob, batch, rows, kid, placed_before)


def _note_free(prob: Problem, batch: Batch, rows, kid, placed_before) -> None:
    """Remember, per trie node, the SVEs its step completed for free (for :func:`_walk`)."""
    free = prob.trie.free_sves
    for row, node, placed in zip(rows.tolist(), kid.tolist(), placed_before.tolist()):
        if node not in free:
            free[node] = tuple(batch.order[row, placed + 1:batch.n_placed[row]].tolist())


def _walk(prob: Problem, order):
    """(value, plan) of an SVE order whose every step is already in the prefix trie (and
    that starts from scratch: nothing pre-assembled), else None."""
    trie, free = prob.trie, prob.trie.free_sves
    if prob.installed_at_start[:prob.n_struts].any():
        return None
    node, done, sequence, has_tasks = 0, set(), [], []
    for sve in order:
        if sve in done:
            continue
        kid = trie.children.get((node, sve))
        if kid is None or kid not in free:
            return None
        node = kid
        sequence.append(sve)
        has_tasks.append(True)
        done.add(sve)
        for free_sve in free[kid]:
            sequence.append(free_sve)
            has_tasks.append(False)
            done.add(free_sve)
    if len(done) != prob.n_sves:
        return None
    options = iter(trie.option_chain(node))
    choices = [next(options) if tasks else -1 for tasks in has_tasks]
    return float(trie.label_end_s[trie.best_label(node)]), (sequence, choices)


def decode(prob: Problem, orders, cut: float = math.inf) -> tuple[np.ndarray, list]:
    """Assembly times of SVE orders (lists of SVE indices) with the lower level (the
    beam of :meth:`~.model.Problem.expand`), all orders as lanes of one batch. SVEs
    already assembled when their turn comes (complete for free) are skipped; an order that
    names an SVE outside the allowed set, or leaves SVEs unassembled, gets ``inf``.
    ``cut``: a lane whose lower bound (its best label's end of the last install + every
    remaining strut back to back) exceeds it stops and gets ``inf`` too (not memoised: it
    is only known to be worse than ``cut``). Returns the times and the plans (None for
    infeasible or cut ones). Whole orders are memoised per problem."""
    memo = prob.order_memo
    times = np.full(len(orders), np.inf)
    plans: list = [None] * len(orders)
    todo = []
    for i, order in enumerate(orders):
        hit = memo.get(tuple(order))
        if hit is None:
            hit = _walk(prob, order)
        if hit is None:
            todo.append(i)
        else:
            times[i], plans[i] = hit
    if not todo:
        return times, plans
    lanes, n_sves = len(todo), prob.n_sves
    steps = max(len(orders[i]) for i in todo)
    order_table = np.full((lanes, max(steps, 1)), n_sves, np.int64)
    for row, i in enumerate(todo):
        order_table[row, :len(orders[i])] = orders[i]
    if prob.use_snapshots:
        decoded = _decode_snapshots(prob, order_table, cut)
        for row, i in enumerate(todo):
            if decoded[row] is not None:
                memo[tuple(orders[i])] = decoded[row]
                times[i], plans[i] = decoded[row]
        return times, plans
    batch = Batch.start(prob, lanes)
    ok = np.ones(lanes, bool)
    node = np.zeros(lanes, np.int64)
    lane = np.arange(lanes)
    install_s = prob.bound_install_s       # (serial: install_time_s)
    was_cut = np.zeros(lanes, bool)
    for step in range(steps):
        if cut < math.inf and step:
            remaining = (~batch.installed[:, :prob.n_struts]).sum(axis=1)
            cut_now = ok & (batch.end_s + install_s * remaining > cut + _CUT_SLACK_S)
            was_cut |= cut_now
            ok &= ~cut_now
        sve = order_table[:, step]
        go = ok & (sve < n_sves)
        go &= ~batch.assembled[lane, sve]                   # complete for free: skip
        frontier = batch.frontier[:, :n_sves] & ~batch.assembled[:, :n_sves]
        bad = go & frontier.any(axis=1) & ~frontier[lane, np.minimum(sve, n_sves - 1)]
        ok &= ~bad
        rows = np.flatnonzero(go & ~bad)
        if len(rows):
            node[rows] = lower_step(prob, batch, rows, sve[rows], node[rows])
    ok &= batch.done()
    for row, i in enumerate(todo):
        result = ((float(batch.end_s[row]), plan_at(prob, batch, row, node[row])) if ok[row]
                  else (math.inf, None))
        if not was_cut[row]:
            memo[tuple(orders[i])] = result
        times[i], plans[i] = result
    return times, plans


def _decode_snapshots(prob: Problem, order_table, cut: float) -> list:
    """:func:`decode` in snapshot mode: lanes are trie nodes walked along the orders
    ``order_table`` (padded with n); returns per lane (value, plan), (inf, None) if
    infeasible, None if cut."""
    trie, n_sves, n_struts = prob.trie, prob.n_sves, prob.n_struts
    lanes = len(order_table)
    lane = np.arange(lanes)
    node = np.zeros(lanes, np.int64)
    ok = np.ones(lanes, bool)
    was_cut = np.zeros(lanes, bool)
    install_s = prob.bound_install_s       # (serial: install_time_s)
    for step in range(order_table.shape[1]):
        if cut < math.inf and step:
            remaining = (~trie.snap_installed[node, :n_struts]).sum(axis=1)
            cut_now = ok & (trie.label_end_s[trie.best_label(node)] + install_s * remaining
                            > cut + _CUT_SLACK_S)
            was_cut |= cut_now
            ok &= ~cut_now
        sve = order_table[:, step]
        sve_clipped = np.minimum(sve, n_sves - 1)
        assembled = trie.snap_assembled[node]
        go = ok & (sve < n_sves) & ~assembled[lane, sve_clipped]   # complete for free: skip
        frontier = trie.snap_frontier[node, :n_sves] & ~assembled[:, :n_sves]
        bad = go & frontier.any(axis=1) & ~frontier[lane, sve_clipped]
        ok &= ~bad
        rows = np.flatnonzero(go & ~bad)
        if len(rows):
            node[rows] = snapshot_children(prob, node[rows], sve[rows])
    ok &= trie.snap_done[node]
    end_s = trie.label_end_s[trie.best_label(node)]
    return [None if was_cut[row] else
            ((float(end_s[row]), snapshot_plan(prob, int(node[row]))) if ok[row]
             else (math.inf, None))
            for row in range(lanes)]


def snapshot_children(prob: Problem, nodes, sves) -> np.ndarray:
    """Child trie nodes of (``nodes[i]``, ``sves[i]``) in snapshot mode, computing the
    missing ones (and their snapshots) from the parents' snapshots."""
    trie = prob.trie
    kid = trie.child(nodes, sves)
    miss = np.flatnonzero(kid < 0)
    if len(miss):
        key = nodes[miss] * (prob.n_sves + 1) + sves[miss]
        _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
        miss_nodes, miss_sves = nodes[miss][first], sves[miss][first]
        batch = Batch.from_snapshot(prob, miss_nodes)
        rows = np.arange(len(miss_nodes))
        new = children(prob, batch, rows, miss_sves, miss_nodes)
        step_to(prob, batch, rows, miss_sves, new)
        trie.save_snapshot(new, batch)
        kid[miss] = new[inverse.reshape(-1)]
    return kid


def snapshot_plan(prob: Problem, node: int):
    """Plan (SVE order, choices) of trie ``node`` from its snapshot and label chain."""
    trie = prob.trie
    placed = int(trie.snap_n_placed[node])
    order = trie.snap_order[node, :placed].tolist()
    free = trie.snap_choice[node, :placed] < 0
    options = iter(trie.option_chain(node))
    return order, [-1 if is_free else next(options) for is_free in free.tolist()]
