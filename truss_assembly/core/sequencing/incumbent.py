"""The best-so-far plan of an iterated search (ACO, random restarts) and its record.

Values are assembly times in s; see docs/sequencing.md for the paper mapping.
"""

from __future__ import annotations

import math

import numpy as np

#: a plan must beat the best-so-far by more than this (s) to replace it
IMPROVEMENT_S = 1e-9


class Incumbent:
    """Best plan and value so far, the iteration that found it (0 = before the first,
    e.g. the greedy seed), evaluations counted, and per iteration the best value of its
    own lanes (``history``; ``lanes_best`` their minimum)."""

    def __init__(self, plan=None, value: float = math.inf):
        self.plan, self.value, self.iteration = plan, value, 0
        self.evaluations = 0
        self.history: list[float] = []
        self.lanes_best = math.inf

    def record_iteration(self, iteration: int, times: np.ndarray) -> int | None:
        """The lanes of ``iteration`` ended at ``times``. Returns the lane that is the new
        best-so-far (the caller then sets :attr:`plan`), else None."""
        best = int(np.argmin(times))
        self.history.append(float(times[best]))
        self.lanes_best = min(self.lanes_best, float(times[best]))
        if times[best] < self.value - IMPROVEMENT_S:
            self.value, self.iteration = float(times[best]), iteration
            return best
        return None

    def offer(self, iteration: int, plan, value: float) -> None:
        """Take ``plan`` if it improves the best-so-far."""
        if value < self.value - IMPROVEMENT_S:
            self.plan, self.value, self.iteration = plan, value, iteration

    def stagnated(self, iteration: int, limit: int) -> bool:
        """``limit`` iterations in a row without improvement (0: never)."""
        return bool(limit) and iteration - self.iteration >= limit

    def info(self, iterations: int) -> dict:
        """The run's counters for :func:`~.replay.build_result`."""
        return dict(iterations=iterations, best_iteration=self.iteration,
                    evaluations=self.evaluations, history=tuple(self.history),
                    ants_best=self.lanes_best)
