"""Batching helpers of the vectorised search: chunks of items by useful column count and
the starts of runs of equal values. Pure index arithmetic (no units)."""

from __future__ import annotations

import numpy as np

__all__ = ["chunks_by_count", "run_starts"]

# items with a useful column count (First_Milestone pairs, pools, goal tests, K r_goal
# rows) are evaluated in this many chunks of similar count ...
_N_CHUNKS = 3
# ... but batches of fewer items than this in one (per-call cost dominates there)
_CHUNK_MIN = 48


def chunks_by_count(count: np.ndarray):
    """Yield ``(part, width)``: the indices of the items in each of up to ``_N_CHUNKS``
    chunks of items sorted by ``count`` (one chunk for fewer than ``_CHUNK_MIN`` items),
    and the chunk's largest count (chunks whose largest count is 0 are skipped) -- so each
    chunk needs only its first ``width`` columns."""
    order = np.argsort(count, kind="stable")
    n = len(order)
    n_chunks = _N_CHUNKS if n >= _CHUNK_MIN else 1
    cuts = [i * n // n_chunks for i in range(n_chunks + 1)]
    for c0, c1 in zip(cuts[:-1], cuts[1:]):
        if c1 > c0 and count[order[c1 - 1]] > 0:
            yield order[c0:c1], int(count[order[c1 - 1]])


def run_starts(a: np.ndarray) -> np.ndarray:
    """Boolean mask of the first element of each run of equal values in 1-D ``a``
    (``a`` sorted: its unique values; grouped: each group's first)."""
    first = np.empty(len(a), bool)
    if len(a):
        first[0] = True
        np.not_equal(a[1:], a[:-1], out=first[1:])
    return first
