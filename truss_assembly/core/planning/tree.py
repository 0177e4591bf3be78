"""The milestone tree V of one planning request (paper Table 1).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); m, m/s;
a milestone's time is a grid index j of its :class:`~.grid.PlanGrid` (t = t0 + j dt).
See docs/planning.md.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MilestoneTree", "ROOT", "FIRST", "SECOND"]

# milestone kinds: the root x_init, first milestones x_fms, second milestones x_sms
ROOT, FIRST, SECOND = 0, 1, 2


class MilestoneTree:
    """Milestones V: root x_init, first (x_fms) and second (x_sms) milestones, in arrays
    of ``size`` rows (capacity doubles as needed). Per node: ``pos`` position (m),
    ``vel`` arrival velocity before any burn (m/s), ``grid_index`` of its time,
    ``cost`` cost-to-come (sum |dv|_1 of the burns before it + k * elapsed), ``parent``,
    ``burn`` the burn at the parent that started its incoming arc (m/s), ``depth``,
    ``kind`` (ROOT, FIRST, SECOND) and ``arc_steps``, its incoming arc's flight steps."""

    _COLUMNS = ("pos", "vel", "grid_index", "cost", "parent", "burn", "depth", "kind",
                "arc_steps")

    def __init__(self, capacity: int = 256):
        self.size = 0
        self.pos = np.zeros((capacity, 3))
        self.vel = np.zeros((capacity, 3))
        self.grid_index = np.zeros(capacity, int)
        self.cost = np.zeros(capacity)
        self.parent = np.full(capacity, -1)
        self.burn = np.zeros((capacity, 3))
        self.depth = np.zeros(capacity, int)
        self.kind = np.zeros(capacity, int)
        self.arc_steps = np.zeros(capacity, int)

    def _grow(self, need: int) -> None:
        while need > len(self.grid_index):
            for name in self._COLUMNS:
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.zeros_like(arr)]))

    def add(self, pos, vel, grid_index, cost, parent, burn, depth, kind, arc_steps) -> int:
        """Append one milestone; returns its index."""
        self._grow(self.size + 1)
        i = self.size
        self.pos[i], self.vel[i], self.grid_index[i], self.cost[i] = pos, vel, grid_index, cost
        self.parent[i], self.burn[i], self.depth[i] = parent, burn, depth
        self.kind[i], self.arc_steps[i] = kind, arc_steps
        self.size += 1
        return i

    def add_many(self, pos, vel, grid_index, cost, parent, burn, depth, kind,
                 arc_steps) -> list[int]:
        """Append n milestones at once (arrays of n rows, as in :meth:`add`); returns
        their indices."""
        n = len(grid_index)
        self._grow(self.size + n)
        sl = slice(self.size, self.size + n)
        self.pos[sl], self.vel[sl], self.grid_index[sl], self.cost[sl] = (pos, vel, grid_index,
                                                                           cost)
        self.parent[sl], self.burn[sl], self.depth[sl] = parent, burn, depth
        self.kind[sl], self.arc_steps[sl] = kind, arc_steps
        self.size += n
        return list(range(sl.start, sl.stop))

    def neighbours(self, point, k: int) -> np.ndarray:
        """Indices of the k nearest milestones to ``point`` (m) -- (3,) or (X,3) --
        nearest first: (k,) or (X, k). Exact squared distances to every milestone (the
        tree has at most a few hundred; faster than building a k-d tree every round)."""
        pts = np.asarray(point, float)
        one = pts.ndim == 1
        pts = pts.reshape(-1, 3)
        d2, cand = self._nearest_sets(pts, k)
        row = np.arange(len(d2))[:, None]
        # nearest first; equal distances by index (a stable sort of index-sorted ones)
        order = d2[row, cand].argsort(axis=1, kind="stable")
        ids = cand[row, order]
        return ids[0] if one else ids

    def neighbour_sets(self, points, k: int) -> np.ndarray:
        """The milestones of :meth:`neighbours` (X, k) for points (X,3) m, each row in
        index order (not sorted by distance; :meth:`squared_distances` orders them)."""
        pts = np.asarray(points, float).reshape(-1, 3)
        if k >= self.size:                  # every milestone: no distance needed
            return np.broadcast_to(np.arange(self.size), (len(pts), self.size))
        return self._nearest_sets(pts, k)[1]

    def squared_distances(self, points, ids) -> np.ndarray:
        """Squared distances (m^2) of points (X,3) to milestones ``ids`` (X, k), with the
        bits :meth:`neighbours` orders by."""
        diff = points[:, 0:1] - self.pos[ids, 0]
        d2 = diff * diff
        for c in (1, 2):
            diff = points[:, c:c + 1] - self.pos[ids, c]
            diff *= diff
            d2 += diff
        return d2

    def _nearest_sets(self, pts, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(squared distances (X, size) of points (X,3) to every milestone, the k nearest
        milestones (X, k) in index order)."""
        milestones = self.pos[:self.size]
        k = min(k, self.size)
        # squared distances component by component on (X, n) arrays (no (X, n, 3)
        # temporary)
        diff = pts[:, 0:1] - milestones[:, 0]
        d2 = diff * diff
        for c in (1, 2):
            diff = pts[:, c:c + 1] - milestones[:, c]
            diff *= diff
            d2 += diff
        if k < self.size:
            cand = d2.argpartition(k - 1, axis=1)[:, :k]
            cand.sort(axis=1)
        else:
            cand = np.broadcast_to(np.arange(self.size), d2.shape)
        return d2, cand

    def path(self, i: int) -> list[int]:
        """Milestone indices from the root to ``i``."""
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return out[::-1]
