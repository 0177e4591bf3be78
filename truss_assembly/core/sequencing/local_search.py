"""Best-improvement local search on the SVE order (an extension "past the paper").

Every neighbour is decoded with the same lower level and objective as the colony
(:func:`~.decoding.decode`); times in s from sequence start. See docs/sequencing.md.
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.sequencing.decoding import decode
from truss_assembly.core.sequencing.model import Problem, tasked_order

#: a neighbour must beat the current value by more than this (s) to be taken
_IMPROVEMENT_S = 1e-9


def neighbours(order: list, block: int) -> set:
    """Insertion (blocks of 1..``block`` consecutive SVEs moved elsewhere, kept in order),
    swap and segment-reversal neighbours of an SVE order."""
    n = len(order)
    out = set()
    for length in range(1, min(block, n - 1) + 1):
        for i in range(n - length + 1):
            moved, rest = order[i:i + length], order[:i] + order[i + length:]
            for position in range(len(rest) + 1):
                if position != i:
                    out.add(tuple(rest[:position] + moved + rest[position:]))
    for i in range(n):
        for q in range(i + 1, n):
            swapped = list(order)
            swapped[i], swapped[q] = swapped[q], swapped[i]
            out.add(tuple(swapped))
            if q > i + 1:
                out.add(tuple(order[:i] + order[i:q + 1][::-1] + order[q + 1:]))
    return out


def local_search(prob: Problem, plan, value: float, max_rounds: int = 50, block: int = 1):
    """Best-improvement local search on the order of the SVEs with tasks: the
    neighbourhood (:func:`neighbours`) is every insertion move, every swap of two SVEs and
    every segment reversal; all neighbours are decoded at once by
    :func:`~.decoding.decode`, each abandoned as soon as its prefix plus the remaining
    installs back to back exceeds the current value; repeat while the best neighbour is
    strictly better. Returns (plan, value, neighbours evaluated)."""
    evaluations = 0
    for _ in range(max_rounds):
        order = tasked_order(plan)
        if len(order) < 2:
            break
        candidates = neighbours(order, block)
        candidates.discard(tuple(order))
        candidates = sorted(candidates)
        times, plans = decode(prob, [list(c) for c in candidates], cut=value)
        evaluations += len(candidates)
        best = int(np.argmin(times))
        if not times[best] < value - _IMPROVEMENT_S:
            break
        plan, value = plans[best], float(times[best])
    return plan, value, evaluations
