"""The robots available to the sequencer: ids, start positions (m, in the truss's
structure frame = LVLH: x radial, y along-track, z orbit normal, unless the cell places the
truss elsewhere) and the time each is free (s from sequence start)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RobotFleet:
    """The robots available: ids (>= 1, as in messages), start positions (m, structure
    frame) and the time each is free (s from sequence start)."""

    ids: tuple[int, ...]
    start_xyz: np.ndarray
    free_at_s: np.ndarray

    @classmethod
    def at(cls, start_xyz, ids=None, free_at_s=None) -> RobotFleet:
        """A validated fleet: ``start_xyz`` (R, 3) m; ids default 1..R, free times 0 s."""
        positions = np.asarray(start_xyz, float).reshape(-1, 3)
        ids = tuple(int(i) for i in (ids if ids is not None else range(1, len(positions) + 1)))
        free = np.zeros(len(positions)) if free_at_s is None else np.asarray(free_at_s, float)
        if len(ids) != len(positions) or free.shape != (len(positions),) or len(positions) == 0:
            raise ValueError("RobotFleet: ids, start_xyz and free_at_s must match, >= 1 robot")
        if len(set(ids)) != len(ids) or min(ids) < 1:
            raise ValueError("RobotFleet: ids must be distinct and >= 1")
        if not (np.isfinite(positions).all() and np.isfinite(free).all()):
            raise ValueError("RobotFleet: positions and times must be finite")
        return cls(ids, positions, free)

    def __len__(self) -> int:
        return len(self.ids)
