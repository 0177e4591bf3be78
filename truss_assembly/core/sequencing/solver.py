"""The mission sequencer's entry point: :class:`Sequencer` dispatches to a solver (ACO,
exact, greedy, random restarts) and replays the plan into a :class:`~.result.SequenceResult`.

Positions in m in the truss's structure frame (= LVLH: x radial, y along-track, z orbit
normal, unless the cell places the truss elsewhere); times in s from sequence start. See
docs/sequencing.md for the decision, the time model and the paper mapping.
"""

from __future__ import annotations

import time

import numpy as np

from truss_assembly.core.access import AccessOptions
from truss_assembly.core.sequencing.aco import colony
from truss_assembly.core.sequencing.baseline import greedy, random_restarts
from truss_assembly.core.sequencing.costs import DistanceTransferCost, TransferCost
from truss_assembly.core.sequencing.exact import exact_optimum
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
              access: AccessOptions | None = None) -> SequenceResult:
        """Plan a mission sequence.

        truss: the structure; fleet: robots (ids, start sites in m, free times in s);
        solver: ``aco``, ``exact``, ``greedy`` or ``random``; rng: the randomness (ACO,
        random) -- default ``np.random.default_rng(seed)``; cost: transfer costs (default
        :class:`DistanceTransferCost` from the time model); assembled: strut ids already
        installed (not re-planned; SVEs complete with them count as assembled);
        sites: ``static`` (every strut at :meth:`Truss.strut_sites`, the paper case) or
        ``access`` (the search runs on the static sites, then the plan's struts get the
        access-aware sites of its installation order, :func:`~.replay.with_access_sites`,
        and the result -- tasks' sites and times -- is that plan replayed with them);
        access: the options of the access-aware choice.
        """
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r} (one of {', '.join(SOLVERS)})")
        if sites not in SITE_POLICIES:
            raise ValueError(f"unknown site policy {sites!r} (one of "
                             f"{', '.join(SITE_POLICIES)})")
        time_model = self.options.time
        cost = cost or DistanceTransferCost(time_model.robot_speed_mps,
                                            time_model.transfer_overhead_s)
        prob = Problem(truss, fleet, self.options, cost, assembled)
        if rng is None:
            rng = np.random.default_rng(seed)
        started = time.perf_counter()
        if solver == "greedy":
            plan, value = greedy(prob)
            info = dict(iterations=1, best_iteration=1, evaluations=1)
        elif solver == "exact":
            plan, value, info = exact_optimum(prob)
        elif solver == "random":
            plan, value, info = random_restarts(prob, rng)
        else:
            plan, value, info = colony(prob, rng)
        if sites == "access":
            prob, plan, value = with_access_sites(prob, plan, access or AccessOptions())
        runtime_s = time.perf_counter() - started
        result = build_result(prob, plan, solver, seed, runtime_s, info)
        if abs(result.assembly_time_s - value) > 1e-6 * max(1.0, value):
            raise AssertionError(f"internal: replay {result.assembly_time_s} != search "
                                 f"{value}")
        return result
