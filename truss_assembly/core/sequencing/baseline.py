"""Baselines of the sequencer: the time-greedy rule and random restarts.

Plans are (SVE order, choices) as in :mod:`~.decoding`; times in s from sequence start.
See docs/sequencing.md.
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.sequencing.access_guard import (
    AccessLanes,
    access_best_of_sets,
    candidate_deaths,
)
from truss_assembly.core.sequencing.batch import Batch, plan_of
from truss_assembly.core.sequencing.incumbent import Incumbent
from truss_assembly.core.sequencing.model import Problem, segment_best, segment_choice


def greedy(prob: Problem, order=None):
    """Time-greedy: at each step the (SVE, option) of the allowed set that ends its last
    install earliest (ties as in :func:`~.model.segment_best`, SVEs in ascending index).
    With the access judge (``prob.access_guard``), of the candidates whose step leaves
    fewest sites without access. ``order`` (SVE indices): the SVEs are taken in this
    order (those assembled for free on the way skipped), only the options chosen.
    Returns (order, choices), assembly time."""
    batch = Batch.start(prob, 1)
    guard = prob.access_guard
    access = AccessLanes(guard, batch.installed) if guard is not None else None
    upcoming = iter(() if order is None else order)
    while not batch.assembled[0].all():
        if order is None:
            sves = batch.allowed(0)
        else:
            sve = next(upcoming)
            while batch.assembled[0, sve]:
                sve = next(upcoming)
            sves = np.array([sve], np.int64)
        lane = np.zeros(len(sves), np.int64)        # every candidate from lane 0
        sets = prob.option_sets(batch.installed[lane], sves)
        state = (batch.robot_site[lane], batch.robot_free_s[lane], batch.end_s[lane],
                 batch.last_dir[lane], batch.last_crew_bits[lane], batch.first[lane])
        if guard is None:
            options, results = prob.best_of_sets(*state, sets)
            pick = int(segment_best(lane, results, 1)[0])
        else:
            options, results = access_best_of_sets(prob, state, sets, np.arange(len(sves)),
                                                   batch.installed[lane], access.take(lane))
            deaths = candidate_deaths(prob, batch, lane, options, access)
            count = np.array([len(d[0]) for d in deaths])
            fewest = np.flatnonzero(count == count.min())
            pick = int(fewest[segment_best(np.zeros(len(fewest), np.int64),
                                           results[fewest], 1)[0]])
            access.commit(0, *deaths[pick])
        batch.apply(prob, [0], [sves[pick]], [options[pick]], results[pick:pick + 1])
    return plan_of(batch, 0), float(batch.end_s[0])


def _random_step(prob: Problem, batch: Batch, rng: np.random.Generator) -> bool:
    """Every unfinished lane assembles a uniformly random SVE of its allowed set with a
    uniformly random option of it. False when every lane is done."""
    active = np.flatnonzero(~batch.done())
    if len(active) == 0:
        return False
    lane, sve = np.nonzero(batch.allowed_mask(active))
    chosen = sve[segment_choice(lane, np.ones(len(lane)), len(active), rng)]
    sets = prob.option_sets(batch.installed[active], chosen)
    count = np.array([s.stop - s.start for s in sets])
    options = np.array([s.start for s in sets]) + (rng.random(len(active)) * count).astype(
        np.int64)
    results = prob.evaluate(batch.robot_site[active], batch.robot_free_s[active],
                            batch.end_s[active], batch.last_dir[active],
                            batch.last_crew_bits[active], batch.first[active], options)
    batch.apply(prob, active, chosen, options, results)
    return True


def random_restarts(prob: Problem, rng: np.random.Generator):
    """Random restarts with the colony's budget: per iteration ``ants`` uniformly random
    sequences (:func:`_random_step`), stopping early by ``stagnation_iterations`` like the
    colony. Returns (plan, assembly time s, info)."""
    aco = prob.options.aco
    lanes = aco.ants
    best = Incumbent()
    for iteration in range(1, aco.iterations_for(prob.n_sves) + 1):
        batch = Batch.start(prob, lanes)
        while _random_step(prob, batch, rng):
            pass
        best.evaluations += lanes
        new_best = best.record_iteration(iteration, batch.end_s.copy())
        if new_best is not None:
            best.plan = plan_of(batch, new_best)
        if best.stagnated(iteration, aco.stagnation_iterations):
            break
    return best.plan, best.value, best.info(iteration)
