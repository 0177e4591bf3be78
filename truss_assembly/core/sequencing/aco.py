"""The improved ant colony of the paper (section 3, eqs. 2-7) over SVE orders, with the
lower-level beam choosing each SVE's direction, start strut and crew.

Times in s from sequence start; pheromone ``sigma`` is indexed (previous SVE with tasks,
next SVE), row n being the virtual start. See docs/sequencing.md for the paper mapping
and the documented extensions (:class:`~.options.AcoOptions`).
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.sequencing.access_guard import (
    AccessLanes,
    candidate_deaths,
    plan_deaths,
)
from truss_assembly.core.sequencing.baseline import greedy
from truss_assembly.core.sequencing.batch import Batch, plan_at
from truss_assembly.core.sequencing.decoding import children, lower_step, snapshot_plan, step_to
from truss_assembly.core.sequencing.exact import polish, ties_value
from truss_assembly.core.sequencing.incumbent import Incumbent
from truss_assembly.core.sequencing.local_search import local_search
from truss_assembly.core.sequencing.model import Problem, segment_choice, tasked_order
from truss_assembly.core.sequencing.options import MAX_TIED_PLANS

#: options kept in the cache before the colony drops it (memory bound: ~190 bytes each,
#: ~0.4 GB; a 1,000-SVE octet beam builds ~1.1 M options: one set per SVE and set of
#: remaining struts, ~22 sets per SVE)
POOL_LIMIT = 2_000_000
#: eq. 3's omega: the robots SVE j needs are free for it / busy or too far
OMEGA_FREE, OMEGA_BUSY = 1.0, 0.1
#: no polish with more robots: the exact label search keeps a Pareto set over every
#: robot's free time (the 10-robot, 10-SVE cell of test_scale never got its sequence)
POLISH_MAX_ROBOTS = 4
#: slack (s) of eq. 3's arrival test
_ARRIVAL_SLACK_S = 1e-9


def transitions(plan, n_sves: int):
    """(i, j) pheromone entries of a plan: consecutive SVEs with tasks, i = n before the
    first (the virtual start row)."""
    sves = tasked_order(plan)
    return np.array([n_sves] + sves[:-1], np.int64), np.array(sves, np.int64)


def root_lower_bound(prob: Problem) -> float:
    """Admissible lower bound T_lb on the assembly time from the start state (s): every
    remaining strut installed back to back (serial strategy; concurrent: one install),
    no earlier than the first robot can reach any uninstalled strut site, plus the
    unavoidable crew changes
    (:meth:`~.model.Problem.crew_gap_bound`)."""
    batch = Batch.start(prob, 1)
    todo = np.flatnonzero(~batch.installed[0, :prob.n_struts])
    if len(todo) == 0:
        return 0.0
    n_robots = prob.n_robots
    robot = np.repeat(np.arange(n_robots), len(todo))
    transfer = prob.cost(robot, batch.robot_site[0, robot], np.tile(todo, n_robots),
                         prob.sites)
    first = float((batch.robot_free_s[0, robot] + transfer).min())
    installs = len(todo) if not prob.concurrent else 1     # concurrent: they may overlap
    return (first + prob.time_model.install_time_s * installs
            + prob.crew_gap_bound(batch.installed[0], batch.assembled[0], 0))


def assembly_quality(times, lower_bound_s: float, install_s: float):
    """L_k of eq. 5: 1 + the time above the admissible lower bound, in install durations.
    (The paper leaves L_k's unit open; in seconds, W / L_k ~ 0.006 against sigma_0 = 1 and
    the pheromone would never learn.)"""
    return 1.0 + np.maximum(times - lower_bound_s, 0.0) / max(install_s, 1e-9)


def reset_cache(prob: Problem, best_plan, batch: Batch):
    """Drop the option cache mid-run, keeping the best plan and the lanes' choices valid
    (re-expressed through portable choices). Returns the best plan."""
    portable_best = prob.portable(best_plan) if best_plan is not None else None
    rows, cols = np.nonzero(batch.choice >= 0)
    portable = [prob.portable_choice(int(c)) for c in batch.choice[rows, cols]]
    prob.reset_cache()
    batch.choice[rows, cols] = [prob.resolve_choice(c) for c in portable]
    return prob.resolve(portable_best) if portable_best is not None else None


def eq2_heuristics(prob: Problem, batch: Batch, active, node, need_kid: bool, dead=None,
                   candidate_list: bool = True):
    """The state-dependent part of eq. 2 for lanes ``active`` of ``batch`` (at trie nodes
    ``node[active]``): candidate pairs (``ant`` index into ``active``, SVE ``sve``) of the
    allowed set (restricted by the candidate list), the heuristic factor
    ``omega^b S^c eta^time_beta`` of each (the pheromone factor is the caller's) and the
    child trie nodes (computed when ``need_kid`` or the time heuristic needs them, else
    None).

    Eq. 3's omega ("1 if no mission, 0.1 otherwise") is read as the robot-mission
    conflict: 1 when the q-th earliest robot to reach j's centroid arrives no later than
    the q-th install could start (``T + q * install_time_s``, q < k_j), else 0.1. Eq. 4's
    S: 1 if j's crew is smaller than the last SVE's, 0.5 equal (and first), 0.1 larger.
    eta = 1 / (1 + idle / install_time_s), idle = the time j adds beyond its own installs
    (waits, crew / direction-change gaps) by the lower level; time_beta = 0 is eq. 2.
    """
    aco, time_model = prob.options.aco, prob.time_model
    n_sves, n_robots = prob.n_sves, prob.n_robots
    install_s = time_model.install_time_s
    ant, sve = np.nonzero(batch.allowed_mask(active))
    if candidate_list and aco.candidates > 0 and len(ant) > aco.candidates:
        last = batch.last_sve[active][ant]
        distance = np.linalg.norm(prob.centroids[sve]
                                  - prob.centroids[np.minimum(last, n_sves - 1)], axis=1)
        ranked = np.lexsort((sve, distance, ant))
        ant, sve, last = ant[ranked], sve[ranked], last[ranked]
        rank = np.arange(len(ant)) - np.searchsorted(ant, ant, "left")
        big = np.bincount(ant, minlength=len(active))[ant] > 2 * aco.candidates
        keep = (rank < aco.candidates) | (last == n_sves) | ~big   # first SVE: all
        ant, sve = ant[keep], sve[keep]
    lane = active[ant]
    distance = np.linalg.norm(prob.sites.xyz[batch.robot_site[lane, :n_robots]]
                              - prob.centroids[sve][:, None, :], axis=2)
    arrival = np.sort(batch.robot_free_s[lane, :n_robots] + time_model.transfer_overhead_s
                      + distance / time_model.robot_speed_mps, axis=1)
    crew_j = np.minimum(prob.crew_need[sve], n_robots)             # k_j
    q = np.arange(n_robots)[None, :]
    # (concurrent: the first install may start at the last one's start, overlap_s earlier)
    start_s = batch.end_s[lane] - prob.overlap_s if prob.concurrent else batch.end_s[lane]
    in_time = ((arrival <= start_s[:, None] + q * install_s + _ARRIVAL_SLACK_S)
               | (q >= crew_j[:, None]))
    omega = np.where(in_time.all(axis=1), OMEGA_FREE, OMEGA_BUSY)             # eq. 3
    crew_i = batch.last_crew_size[lane]
    S = np.where(crew_i == 0, 0.5,                                                # eq. 4
                 np.where(crew_j < crew_i, 1.0, np.where(crew_j == crew_i, 0.5, 0.1)))
    heuristic = omega ** aco.beta * S ** aco.gamma
    kid = None
    if aco.time_beta > 0 or need_kid:
        kid = children(prob, batch, lane, sve, node[lane], dead)
    if aco.time_beta > 0:        # eta: the idle time the SVE adds
        trie = prob.trie
        best = trie.best_label(kid)
        own_installs = prob.pool.n_struts[trie.label_option[best]]
        idle = trie.label_end_s[best] - start_s - own_installs * install_s
        heuristic = heuristic * (1.0 + np.maximum(idle, 0.0) / max(install_s, 1e-9)
                                 ) ** -aco.time_beta
    return ant, sve, heuristic, kid


class NodeHeuristics:
    """Per trie node (snapshot mode): what an ant there needs for eq. 2 -- candidate SVEs,
    heuristic factors (no pheromone), child nodes -- computed once per node from the
    node's snapshot (all missing nodes of a step in one :func:`eq2_heuristics`)."""

    def __init__(self):
        self.by_node: dict[int, tuple] = {}

    def ensure(self, prob: Problem, nodes) -> None:
        trie, known = prob.trie, self.by_node
        miss = np.unique(np.fromiter((v for v in nodes.tolist() if v not in known), np.int64))
        if len(miss) == 0:
            return
        batch = Batch.from_snapshot(prob, miss)
        ant, sve, heuristic, kid = eq2_heuristics(prob, batch, np.arange(len(miss)), miss,
                                                  need_kid=True)
        new = ~trie.has_snapshot[kid]
        if new.any():                   # snapshots of the new children
            new_nodes, first = np.unique(kid[new], return_index=True)
            source = ant[new][first]
            stepped = batch.take(source)
            step_to(prob, stepped, np.arange(len(source)), sve[new][first], new_nodes)
            trie.save_snapshot(new_nodes, stepped)
        cut = np.searchsorted(ant, np.arange(1, len(miss)))
        for node, sves, weights, kids in zip(miss.tolist(), np.split(sve, cut),
                                             np.split(heuristic, cut), np.split(kid, cut)):
            known[node] = (sves, weights, kids)


def _pheromone_weight(sigma_ij, alpha: float):
    return sigma_ij if alpha == 1 else sigma_ij ** alpha


def _snapshot_step(prob: Problem, node, heuristics: NodeHeuristics, sigma, rng):
    """One eq.-2 step of every unfinished ant, ants being trie nodes (snapshot mode):
    ``node`` is updated in place. Returns (ants moved, their pheromone rows i, SVEs j),
    or None when every ant is done."""
    trie = prob.trie
    active = np.flatnonzero(~trie.snap_done[node])
    if len(active) == 0:
        return None
    nodes = node[active]
    heuristics.ensure(prob, nodes)
    parts = [heuristics.by_node[v] for v in nodes.tolist()]
    count = np.fromiter((len(p[0]) for p in parts), np.int64, len(parts))
    ant = np.repeat(np.arange(len(active)), count)
    sve = np.concatenate([p[0] for p in parts])
    heuristic = np.concatenate([p[1] for p in parts])
    kid = np.concatenate([p[2] for p in parts])
    last = trie.snap_last_sve[nodes]
    weight = _pheromone_weight(sigma[last[ant], sve], prob.options.aco.alpha) * heuristic
    pick = segment_choice(ant, weight, len(active), rng)                       # eq. 2
    node[active] = kid[pick]
    return active, last, sve[pick]


def _batch_step(prob: Problem, batch: Batch, node, sigma, rng, dead=None):
    """One eq.-2 step of every unfinished ant of ``batch`` (``node``: their trie nodes,
    updated in place), then the lower level for the chosen SVE. With the access judge
    (``prob.access_guard``; ``dead``: the ants' :class:`~.access_guard.AccessLanes`,
    updated in place) each candidate's heuristic is multiplied by
    ``aco.access_factor`` per site its step leaves without access. Returns (ants moved,
    their pheromone rows i, SVEs j), or None when every ant is done."""
    active = np.flatnonzero(~batch.done())
    if len(active) == 0:
        return None
    guard = prob.access_guard
    ant, sve, heuristic, kid = eq2_heuristics(prob, batch, active, node,
                                              need_kid=guard is not None, dead=dead)
    deaths = None
    if guard is not None:      # the step each candidate's lower level would take
        ant, sve, heuristic, kid, deaths = _access_candidates(prob, batch, active, node, dead,
                                                              ant, sve, heuristic, kid)
    weight = _pheromone_weight(sigma[batch.last_sve[active[ant]], sve],
                               prob.options.aco.alpha) * heuristic
    pick = segment_choice(ant, weight, len(active), rng)                       # eq. 2
    chosen = sve[pick]
    last = batch.last_sve[active].copy()
    if deaths is not None:
        for lane, p in zip(active.tolist(), pick.tolist()):
            dead.commit(lane, *deaths[p])
    if kid is None:           # lower level: direction, start strut, crew
        node[active] = lower_step(prob, batch, active, chosen, node[active])
    else:
        step_to(prob, batch, active, chosen, kid[pick])
        node[active] = kid[pick]
    return active, last, chosen


def _access_candidates(prob: Problem, batch: Batch, active, node, dead, ant, sve,
                       heuristic, kid):
    """The access judge's part of a batch step: each candidate's step judged
    (:func:`~.access_guard.candidate_deaths` of the option its lower level takes), its
    heuristic multiplied by ``access_factor`` per site it leaves without access; an ant
    whose every candidate (of the candidate list) leaves some gets its whole allowed
    set instead. Returns (ant, sve, heuristic, kid, deaths), ``ant`` still sorted."""
    trie, factor = prob.trie, prob.options.aco.access_factor

    def judged(ant, kid):
        deaths = candidate_deaths(prob, batch, active[ant],
                                  trie.label_option[trie.best_label(kid)], dead)
        return deaths, np.fromiter((len(d[0]) for d in deaths), np.int64, len(deaths))

    deaths, count = judged(ant, kid)
    fewest = np.full(len(active), np.iinfo(np.int64).max)
    np.minimum.at(fewest, ant, count)
    stuck = np.flatnonzero(fewest > 0)
    if len(stuck) and prob.options.aco.candidates > 0:
        more = eq2_heuristics(prob, batch, active[stuck], node, True, dead,
                              candidate_list=False)
        keep = ~np.isin(ant, stuck)
        more_deaths, more_count = judged(stuck[more[0]], more[3])
        ant = np.concatenate([ant[keep], stuck[more[0]]])
        sve = np.concatenate([sve[keep], more[1]])
        heuristic = np.concatenate([heuristic[keep], more[2]])
        kid = np.concatenate([kid[keep], more[3]])
        count = np.concatenate([count[keep], more_count])
        deaths = [d for d, k in zip(deaths, keep) if k] + more_deaths
        order = np.argsort(ant, kind="stable")
        ant, sve, heuristic, kid, count = (ant[order], sve[order], heuristic[order],
                                           kid[order], count[order])
        deaths = [deaths[i] for i in order.tolist()]
    heuristic = heuristic * factor ** count
    lookahead = prob.options.aco.access_lookahead
    if lookahead > 0:        # steps that bring struts still to install close to dead
        narrowing = np.fromiter((d[2] for d in deaths), float, len(deaths))
        heuristic = heuristic * lookahead ** np.maximum(narrowing, 0.0)
    return ant, sve, heuristic, kid, deaths


def _lane_plan(prob: Problem, batch, node, ant: int):
    """Plan of ``ant``: from its trie node (snapshot mode, ``batch`` is None), else from
    its batch lane."""
    if batch is None:
        return snapshot_plan(prob, int(node[ant]))
    return plan_at(prob, batch, ant, node[ant])


def _improve_best_ants(prob: Problem, batch, node, times, iteration: int,
                       best: Incumbent, memo: dict) -> None:
    """Local search from the ``local_search_ants`` best distinct ants (by SVE order) of
    the iteration; results memoised per order."""
    seen: set = set()
    for ant in np.argsort(times, kind="stable").tolist():
        key = tuple(_lane_plan(prob, batch, node, ant)[0])
        if key in seen:
            continue
        seen.add(key)
        hit = memo.get(key)
        if hit is None:
            plan, value, evaluations = local_search(prob, _lane_plan(prob, batch, node, ant),
                                                    float(times[ant]))
            best.evaluations += evaluations
            hit = memo[key] = (plan, value)
        best.offer(iteration, *hit)
        if len(seen) >= prob.options.aco.local_search_ants:
            break


def best_decoded_orders(prob: Problem, count: int, with_values: bool = False) -> list:
    """Plans of the ``count`` best complete SVE orders in the prefix trie (snapshot mode:
    every order an ant built or the local search decoded is a done trie node), by their
    lower-level value, best first (ties: trie node order); (plan, value s) pairs with
    ``with_values``."""
    trie = prob.trie
    nodes = np.flatnonzero(trie.snap_done[:trie.n_nodes] & trie.has_snapshot[:trie.n_nodes])
    values = trie.label_end_s[trie.best_label(nodes)]
    ranked = np.lexsort((nodes, values))[:count]
    plans = [snapshot_plan(prob, int(node)) for node in nodes[ranked]]
    return list(zip(plans, values[ranked].tolist())) if with_values else plans


def decoded_ties(prob: Problem, best: Incumbent, count: int) -> list:
    """Up to ``count`` plans of other decoded SVE orders (snapshot mode) whose
    lower-level value ties the best-so-far's (:func:`~.exact.ties_value`), best first."""
    key = tasked_order(best.plan)
    return [plan for plan, value in best_decoded_orders(prob, count + 1, with_values=True)
            if ties_value(value, best.value) and tasked_order(plan) != key][:count]


def polish_best(prob: Problem, best: Incumbent, iteration: int):
    """The exact lower level (direction, start strut, crew: :func:`~.exact.polish`, the
    exact solver's Pareto label search along one fixed SVE order, same time model) for
    the ``aco.polish_orders`` best distinct SVE orders the colony decoded, and for the
    best-so-far plan; the best-so-far takes a strictly better result. Why: the beam keeps
    ``lower_level_labels`` partial plans per prefix, and on trusses it was not tuned on an
    optimal order's optimal plan can fall out of it (two 7-SVE octet trusses: the optimal
    order found in every seed, its plan 0.2 % / 0.5 % too long). Returns the orders
    polished and the plans of the other polished orders that tie the best's value (for
    the sequencer's tie-break)."""
    plans = best_decoded_orders(prob, prob.options.aco.polish_orders)
    if best.plan is not None:
        key = tasked_order(best.plan)
        if all(tasked_order(p) != key for p in plans):
            plans.append(best.plan)
    plan, value, _, ties = polish(prob, plans, best.value, best.plan, max_listed=len(plans))
    best.offer(iteration, plan, value)
    if best.plan is not plan:     # (not taken: ties of a value above the best's)
        ties = []
    return len(plans), ties


def colony(prob: Problem, rng: np.random.Generator):
    """The ACO: m ants build SVE orders by eq. 2, walking in lockstep so every step is one
    vectorized evaluation of all ants' candidate SVEs; then evaporation and deposit
    (eqs. 5-7). With trie snapshots (small instances, :attr:`~.model.Problem.use_snapshots`)
    an ant is just its trie node and eq. 2's state-dependent factors are computed once per
    node. Eq. 2's printed denominator repeats sigma three times (a typo): the numerator's
    normalisation is implemented. Returns (plan, assembly time s, info); ``info["ties"]``:
    up to :data:`~.options.MAX_TIED_PLANS` plans of other SVE orders with the same value
    (for :meth:`~.solver.Sequencer.solve`'s tie-break)."""
    aco = prob.options.aco
    n_sves, ants = prob.n_sves, aco.ants
    install_s = prob.time_model.install_time_s
    sigma = np.full((n_sves + 1, n_sves), aco.initial_pheromone)     # eq. 2's sigma_ij
    lower_bound_s = root_lower_bound(prob)
    snapshots = prob.use_snapshots
    heuristics = NodeHeuristics() if snapshots else None
    best = Incumbent()
    guard = prob.access_guard
    # with the access judge, values are penalised (assembly time + access_penalty_s per
    # site left without access); best_time_s is the best-so-far's assembly time
    penalty_s = aco.access_penalty_s if guard is not None else 0.0
    best_time_s = np.inf
    if aco.seed_with_greedy:
        best.plan, best_time_s = greedy(prob)
        best.value = best_time_s + (penalty_s * int(plan_deaths(prob, best.plan).sum())
                                    if guard is not None else 0.0)
        best.evaluations += 1
    use_local_search = (aco.local_search_ants > 0 and n_sves <= aco.local_search_max_sves
                        and guard is None)
    local_memo: dict = {}
    iterations = aco.iterations_for(n_sves)
    pool_floor = 0
    for iteration in range(1, iterations + 1):
        node = np.zeros(ants, np.int64)
        moves = []                        # per step: (ants, rows i, SVEs j)
        batch = None if snapshots else Batch.start(prob, ants)
        dead = AccessLanes(guard, batch.installed) if guard is not None else None
        while True:
            if snapshots:
                move = _snapshot_step(prob, node, heuristics, sigma, rng)
            else:
                move = _batch_step(prob, batch, node, sigma, rng, dead)
            if move is None:
                break
            moves.append(move)
            if not snapshots and prob.pool.size > pool_floor + POOL_LIMIT and prob.beam == 1:
                best.plan = reset_cache(prob, best.plan, batch)   # memory of large trusses
                node = prob.trie.roots(batch)
                local_memo.clear()
                # the lanes' choices so far are rebuilt into the new pool: the next reset
                # waits for POOL_LIMIT new options beyond them (an absolute limit reset at
                # every step once they alone passed it: the 1,112-strut block's 4 ants of
                # 510 SVEs with 10 robots never finished an iteration)
                pool_floor = prob.pool.size
        best.evaluations += ants
        times = (prob.trie.label_end_s[prob.trie.best_label(node)] if snapshots
                 else batch.end_s.copy())
        ant_times_s = times
        if guard is not None:
            times = times + penalty_s * dead.dead.sum(axis=1)
        new_best = best.record_iteration(iteration, times)
        if new_best is not None:
            best.plan = _lane_plan(prob, batch, node, new_best)
            best_time_s = float(ant_times_s[new_best])
        if use_local_search:
            _improve_best_ants(prob, batch, node, times, iteration, best, local_memo)
        # eqs. 5-7: evaporation, the ants' deposits W / L_k (+ the elitist deposit)
        sigma *= 1.0 - aco.evaporation_rho
        moved = np.concatenate([m[0] for m in moves])
        np.add.at(sigma, (np.concatenate([m[1] for m in moves]),
                          np.concatenate([m[2] for m in moves])),
                  aco.deposit_w / assembly_quality(times[moved], lower_bound_s, install_s))
        if aco.elitist_weight > 0 and best.plan is not None:
            rows, cols = transitions(best.plan, n_sves)
            sigma[rows, cols] += aco.elitist_weight * aco.deposit_w / assembly_quality(
                best.value, lower_bound_s, install_s)
        if best.stagnated(iteration, aco.stagnation_iterations):
            break                        # (best.iteration 0: the greedy seed's)
    info = best.info(iteration)
    if guard is not None:   # (no snapshots: no polish, no decoded ties)
        info["access_dead_sites"] = int(plan_deaths(prob, best.plan).sum())
    if (snapshots and aco.polish_orders > 0 and n_sves <= aco.polish_max_sves
            and prob.n_robots <= POLISH_MAX_ROBOTS):
        info["polished"], ties = polish_best(prob, best, iteration)
        info["best_iteration"] = best.iteration
    elif snapshots and best.plan is not None:
        ties = decoded_ties(prob, best, MAX_TIED_PLANS)
    else:
        ties = []
    info["ties"] = ties[:MAX_TIED_PLANS]
    return best.plan, (best.value if guard is None else best_time_s), info
