"""The mission sequencer's entry point: :class:`Sequencer` dispatches to a solver (ACO,
exact, greedy, random restarts) and replays the plan into a :class:`~.result.SequenceResult`.

Positions in m in the truss's structure frame (= LVLH: x radial, y along-track, z orbit
normal, unless the cell places the truss elsewhere); times in s from sequence start. See
docs/sequencing.md for the decision, the time model and the paper mapping.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from truss_assembly.core.access import AccessOptions
from truss_assembly.core.sequencing.access_guard import AccessGuard, plan_deaths
from truss_assembly.core.sequencing.aco import colony
from truss_assembly.core.sequencing.baseline import greedy, random_restarts
from truss_assembly.core.sequencing.costs import (
    DistanceTransferCost,
    TransferCost,
    ViaStartTransferCost,
)
from truss_assembly.core.sequencing.disassembly import Disassembler
from truss_assembly.core.sequencing.exact import exact_optimum, ties_value
from truss_assembly.core.sequencing.fleet import RobotFleet
from truss_assembly.core.sequencing.model import Problem
from truss_assembly.core.sequencing.options import SITE_POLICIES, SOLVERS, SequencerOptions
from truss_assembly.core.sequencing.replay import build_result, with_access_sites
from truss_assembly.core.sequencing.result import SequenceResult
from truss_assembly.core.truss import Truss


class Sequencer:
    """``Sequencer(options).solve(truss, fleet, ...)`` -> :class:`SequenceResult`."""

    def __init__(self, options: SequencerOptions | None = None):
        self.options = options or SequencerOptions()

    def solve(self, truss: Truss, fleet: RobotFleet, solver: str = "aco",
              rng: np.random.Generator | None = None, cost: TransferCost | None = None,
              assembled=(), seed: int | None = None, sites: str = "static",
              access: AccessOptions | None = None,
              tie_break: Callable[[SequenceResult], float] | None = None) -> SequenceResult:
        """Plan a mission sequence.

        truss: the structure; fleet: robots (ids, start sites in m, free times in s);
        solver: ``aco``, ``exact``, ``greedy``, ``random`` or ``disassembly`` (an SVE
        order that keeps sites accessible, :mod:`~.disassembly`, its options chosen by
        the greedy with the access judge -- always on for it); rng: the randomness (ACO,
        random) -- default ``np.random.default_rng(seed)``; cost: transfer costs (default
        :class:`DistanceTransferCost` from the time model; through the robots' starts
        with ``transfers_via_start``); assembled: strut ids already
        installed (not re-planned; SVEs complete with them count as assembled);
        sites: ``static`` (every strut at :meth:`Truss.strut_sites`, the paper case) or
        ``access`` (the search runs on the static sites, then the plan's struts get the
        access-aware sites of its installation order, :func:`~.replay.with_access_sites`,
        and the result -- tasks' sites and times -- is that plan replayed with them);
        access: the options of the access-aware choice and, with ``aco.access_aware``,
        of the access the colony (and the greedy solver) judges while ordering
        (:mod:`~.access_guard`; ``info`` / ``access_dead_sites``: the sites its order
        leaves without access by that judge);
        tie_break: a key (s, smaller first) of a candidate result, e.g. its execution
        model's predicted makespan (:meth:`~.execution.ExecutionModel.makespan_key`):
        with ``aco.tie_break: execution`` the result is, of the solver's plan and the
        plans it found with the same value (``info["ties"]``, at most
        :data:`~.options.MAX_TIED_PLANS`), the one of the smallest key (first of equal
        keys: the solver's own choice first). The candidates are compared on the static
        sites, before ``sites="access"`` moves the chosen one's.
        """
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r} (one of {', '.join(SOLVERS)})")
        if sites not in SITE_POLICIES:
            raise ValueError(f"unknown site policy {sites!r} (one of "
                             f"{', '.join(SITE_POLICIES)})")
        time_model = self.options.time
        cost = cost or DistanceTransferCost(time_model.robot_speed_mps,
                                            time_model.transfer_overhead_s)
        if self.options.transfers_via_start:
            cost = ViaStartTransferCost(cost)
        prob = Problem(truss, fleet, self.options, cost, assembled)
        aco = self.options.aco
        if (aco.access_aware and solver in ("aco", "greedy")) or solver == "disassembly":
            prob.access_guard = AccessGuard(truss, access or AccessOptions(),
                                            aco.access_stride, aco.access_stride,
                                            lookahead=aco.access_lookahead > 0)
        if rng is None:
            rng = np.random.default_rng(seed)
        started = time.perf_counter()
        if solver == "greedy":
            plan, value = greedy(prob)
            info = dict(iterations=1, best_iteration=1, evaluations=1)
            if prob.access_guard is not None:
                info["access_dead_sites"] = int(plan_deaths(prob, plan).sum())
        elif solver == "disassembly":
            plan, value, info = peeled(prob, rng)
        elif solver == "exact":
            plan, value, info = exact_optimum(prob)
        elif solver == "random":
            plan, value, info = random_restarts(prob, rng)
        else:
            plan, value, info = colony(prob, rng)
        ties = info.pop("ties", ())
        chosen = None
        if tie_break is not None and ties and self.options.aco.tie_break == "execution":
            chosen = break_tie(prob, [plan, *ties], solver, seed, info, tie_break)
            plan = chosen[0]
        if sites == "access":
            prob, plan, value = with_access_sites(prob, plan, access or AccessOptions())
        runtime_s = time.perf_counter() - started
        result = build_result(prob, plan, solver, seed, runtime_s, info)
        if chosen is not None:
            result = replace(result, tie_break_candidates=chosen[1],
                             tie_break_keys=chosen[2])
        if abs(result.assembly_time_s - value) > 1e-6 * max(1.0, value):
            raise AssertionError(f"internal: replay {result.assembly_time_s} != search "
                                 f"{value}")
        return result


def peeled(prob: Problem, rng: np.random.Generator):
    """The disassembly solver: ``aco.access_peels`` peels (:mod:`~.disassembly`), each
    SVE order's options chosen by the greedy with the access judge; the plan of fewest
    sites without access by the judge, then the shortest assembly time (first of
    equals). Returns (plan, assembly time s, info)."""
    peeler = Disassembler(prob.access_guard, prob.truss.sve_struts, prob.ccw_struts,
                          prob.neighbours, prob.initially_assembled())
    best, best_key, best_at = None, None, 0
    peels = prob.options.aco.access_peels
    for attempt in range(1, peels + 1):
        order = peeler.peel(rng)
        plan, value = greedy(prob, order.order)
        key = (int(plan_deaths(prob, plan).sum()), round(value, 6))
        if best_key is None or key < best_key:
            best, best_key, best_at = (plan, value), key, attempt
    return best[0], best[1], dict(iterations=peels, best_iteration=best_at,
                                  evaluations=peels, access_dead_sites=best_key[0])


def break_tie(prob: Problem, plans, solver: str, seed, info, key):
    """(plan of the smallest ``key`` of its result, number of plans, their keys) of the
    tied ``plans``: the first (the solver's own first) whose key is within the relative
    :data:`~.exact.TIE_RELATIVE` of the smallest, so rounding never decides."""
    keys = tuple(float(key(build_result(prob, plan, solver, seed, 0.0, info)))
                 for plan in plans)
    best = min(keys)
    return (plans[next(i for i, k in enumerate(keys) if ties_value(k, best))], len(plans),
            keys)
