"""Mission sequencing (paper section 3): the assembly-time model, the improved ant colony
(eqs. 2-7), an exact solver and greedy / random-restart baselines.

One algorithm per module: ``options`` (TimeModel, AcoOptions, SequencerOptions), ``fleet``,
``costs`` (sites and transfer costs), ``model`` (the compiled problem and its max-plus time
model), ``option_pool`` / ``trie`` / ``batch`` (the search's data), ``decoding`` (the
lower-level beam along SVE orders), ``aco``, ``exact``, ``baseline`` (greedy, random
restarts), ``local_search``, ``replay`` (scalar replay into tasks, access-aware sites),
``solver`` (:class:`Sequencer`), ``cell_config``. This package re-exports the public API.

Positions in m in the truss's structure frame (= the target's LVLH frame: x radial outward,
y along-track, z orbit normal, unless the cell places the truss elsewhere); times in s from
the start of the sequence. See docs/sequencing.md for the decision space, the time model
and the paper-to-code map.
"""

from dataclasses import replace

from truss_assembly.core.access import AccessOptions
from truss_assembly.core.sequencing.costs import (
    DistanceTransferCost,
    PairwiseTransferCost,
    SiteTable,
    TransferCost,
)
from truss_assembly.core.sequencing.fleet import RobotFleet
from truss_assembly.core.sequencing.options import (
    CLOCKWISE,
    COUNTER_CLOCKWISE,
    SITE_POLICIES,
    SOLVERS,
    AcoOptions,
    SequencerOptions,
    TimeModel,
)
from truss_assembly.core.sequencing.result import SequenceResult
from truss_assembly.core.sequencing.solver import Sequencer

__all__ = ["CLOCKWISE", "COUNTER_CLOCKWISE", "SOLVERS", "SITE_POLICIES", "AccessOptions",
           "TimeModel", "AcoOptions", "SequencerOptions", "RobotFleet", "SiteTable",
           "TransferCost", "DistanceTransferCost", "PairwiseTransferCost",
           "SequenceResult", "Sequencer", "replace"]
