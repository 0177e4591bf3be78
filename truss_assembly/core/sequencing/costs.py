"""Transfer costs of the time model: the sites a robot can be at and the seconds a move
between two of them takes (the default distance estimate, or a cached pairwise function
such as the motion planners' flight times).

Positions in m in the truss's structure frame (= LVLH: x radial, y along-track, z orbit
normal, unless the cell places the truss elsewhere); costs in s. See docs/sequencing.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from truss_assembly.core.sequencing.fleet import RobotFleet
from truss_assembly.core.truss import Truss


class SiteTable:
    """Sites a robot can be at: index i < S is strut index i's install site, S + r is
    robot r's (index into the fleet) start position. ``xyz``: (S + R, 3) m."""

    def __init__(self, truss: Truss, fleet: RobotFleet):
        self.n_struts = truss.n_struts
        self.strut_ids = truss.strut_ids
        self.robot_ids = fleet.ids
        self.xyz = np.vstack([truss.strut_sites(), fleet.start_xyz])

    def label(self, site: int) -> str:
        """``"strut 7"`` or ``"start of robot 2"``."""
        if site < self.n_struts:
            return f"strut {int(self.strut_ids[site])}"
        return f"start of robot {self.robot_ids[site - self.n_struts]}"


@runtime_checkable
class TransferCost(Protocol):
    """The seam for transfer costs: seconds for ``robots[i]`` (fleet index) to move from
    site ``from_sites[i]`` to ``to_sites[i]`` (indices into ``sites``, a
    :class:`SiteTable`). Vectorized: arrays of equal length in, float array out.
    Staying at a site must cost 0. The node graph replaces the default with planner
    costs (e.g. :class:`PairwiseTransferCost` around a cached motion-planner query)."""

    def __call__(self, robots: np.ndarray, from_sites: np.ndarray, to_sites: np.ndarray,
                 sites: SiteTable) -> np.ndarray: ...


@dataclass(frozen=True)
class DistanceTransferCost:
    """Default estimate: ``overhead_s + distance / speed_mps`` (0 for no move)."""

    speed_mps: float = 0.05
    overhead_s: float = 10.0

    def __call__(self, robots, from_sites, to_sites, sites):
        distance = np.linalg.norm(sites.xyz[to_sites] - sites.xyz[from_sites], axis=-1)
        return np.where(from_sites == to_sites, 0.0,
                        self.overhead_s + distance / self.speed_mps)


@dataclass(frozen=True)
class ViaStartTransferCost:
    """Transfers of robots that fly back to their start (depot) after every installation
    (the coordinator's ``park_after_installs: 1``): a move from a strut's site to another
    site is ``base`` from the site to the robot's start plus ``base`` from there on; a
    move from the start, or staying, is ``base``'s own. s; sites as :class:`SiteTable`
    indices (robot r's start is ``S + r``)."""

    base: TransferCost

    def __call__(self, robots, from_sites, to_sites, sites):
        robots = np.asarray(robots, np.int64)
        from_sites = np.asarray(from_sites, np.int64)
        to_sites = np.asarray(to_sites, np.int64)
        direct = self.base(robots, from_sites, to_sites, sites)
        home = sites.n_struts + robots
        away = (from_sites < sites.n_struts) & (from_sites != to_sites) & (to_sites != home)
        if not away.any():
            return direct
        via = (self.base(robots[away], from_sites[away], home[away], sites)
               + self.base(robots[away], home[away], to_sites[away], sites))
        out = np.array(direct, float)
        out[away] = via
        return out


class PairwiseTransferCost:
    """Adapter from a scalar function ``fn(robot_id, from_site, to_site, sites) -> s``
    (robot ids as in the fleet, site indices as in :class:`SiteTable`) with a cache, so
    an expensive planner is queried once per (robot, from, to). ``cache`` maps (robot
    fleet index, from, to) -> s; with at most ``DENSE_SITES`` sites the lookups are also
    mirrored in a dense array (vectorized hits, only misses call ``fn``)."""

    DENSE_SITES = 512

    def __init__(self, fn):
        self.fn = fn
        self.cache: dict[tuple[int, int, int], float] = {}
        self._dense = None

    def __call__(self, robots, from_sites, to_sites, sites):
        robots = np.asarray(robots, np.int64)
        from_sites = np.asarray(from_sites, np.int64)
        to_sites = np.asarray(to_sites, np.int64)
        n_sites = len(sites.xyz)
        if n_sites <= self.DENSE_SITES:
            dense = self._dense
            shape = (len(sites.robot_ids), n_sites, n_sites)
            if dense is None or dense.shape != shape:
                dense = self._dense = np.full(shape, np.nan)
                for (robot, from_site, to_site), seconds in self.cache.items():
                    dense[robot, from_site, to_site] = seconds
            out = dense[robots, from_sites, to_sites]
            miss = np.flatnonzero(np.isnan(out))
            if len(miss):
                out[miss] = self._lookup(robots[miss], from_sites[miss], to_sites[miss],
                                         sites)
                dense[robots[miss], from_sites[miss], to_sites[miss]] = out[miss]
            return out
        return self._lookup(robots, from_sites, to_sites, sites)

    def _lookup(self, robots, from_sites, to_sites, sites):
        out = np.empty(len(robots))
        for i, key in enumerate(zip(robots.tolist(), from_sites.tolist(), to_sites.tolist())):
            seconds = self.cache.get(key)
            if seconds is None:
                robot, from_site, to_site = key
                seconds = 0.0 if from_site == to_site else float(
                    self.fn(sites.robot_ids[robot], from_site, to_site, sites))
                self.cache[key] = seconds
            out[i] = seconds
        return out
