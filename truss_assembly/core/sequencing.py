"""Mission sequencing (paper section 3): the assembly-time model, the improved ant colony
algorithm (eqs. 2-7), an exact solver and greedy / random-restart baselines.

Positions are metres in the structure frame of the :class:`~truss_assembly.core.truss.Truss`
(= the target's LVLH frame, x radial outward, y along-track, z orbit normal, unless the
cell places the truss elsewhere); times are seconds from the start of the sequence
(a sequence planned at sim time t0 runs at t0 + planned_start_s).

The decision (what a "sequence" is)
----------------------------------
1. **SVE order.** The first SVE is free; every later one must be in the *allowed set*: not
   yet assembled and sharing a node with the assembled part, so the part stays connected
   (the paper's assumption b: the reverse of a disassembly that keeps the remainder
   connected). An SVE whose struts all got installed by earlier SVEs (shared struts are
   installed once, by the first SVE that has them) is complete at once and is appended to
   the order with no tasks.
2. **Within an SVE** (its not-yet-installed struts, the "remaining" ones):
   * *assembly direction* d: the struts are ordered by polar angle about the SVE's axis
     (pyramid: base centre -> apex; other types: the structure frame's +z), seen from the
     axis tip; ``+1`` = clockwise (the paper's "+"), ``-1`` = counter-clockwise ("-");
   * *start strut*: where in that cyclic order the SVE starts;
   * *crew*: an ordered tuple of k distinct robots, ``k = min(crew[type], robots,
     remaining struts)``; strut q of the SVE is installed by crew[q mod k] (round-robin).
     The SVE's crew size is thus exactly k -- the paper's "each tetrahedron is assembled
     by two astronauts, each pentahedron by three". Round-robin is this model's choice: it
     lets each robot's transfer overlap the other crew members' installs.
   The exact solver optimises over exactly this decision space; the ACO, greedy and
   random solvers search it with the lower-level rules below.

The time model (L_k of eq. 5), :class:`TimeModel`
-------------------------------------------------
Serial strategy: one strut is installed at a time. Robot r starts at its start site at
``free_at_s``; to install strut s it transfers from its current site (its last strut's
site) as soon as it is free, taking ``cost(r, from, to)`` seconds (the pluggable
:class:`TransferCost`, default :class:`DistanceTransferCost`), so its transfer overlaps
other robots' installs. The install starts at ``max(arrival, end of the previous install
+ gap)`` and lasts ``install_time_s``; the robot is free again, at the strut's site, when
it ends. ``gap`` is 0 except before the first install of an SVE: ``crew_change_s`` if the
SVE's crew set differs from the previous SVE's, plus ``direction_change_s`` if its
direction differs. Assembly time = end of the last install (makespan).

Evaluation (how it is fast): within one SVE option the recurrence is max-plus linear in
its inputs -- ``x_0`` = end of the previous install + gap and ``x_i`` = arrival of crew
slot i at its first strut -- so each option is compiled once (per SVE and set of
remaining struts) into a (K+1) x (K+1) max-plus matrix M (K = largest crew). Applying an
option to a state is ``max_c(M[:, c] + x_c)``; all options of all lanes (ants x candidate
SVEs, or labels x options in the exact solver) are one array operation, and the only
state-dependent transfers, one per (lane, robot, remaining strut), are computed once.
The scalar replay that builds the :class:`Task` list is independent and checked against
the search value on every solve.

ACO (eqs. 2-7), :class:`AcoOptions`
-----------------------------------
Ant k at SVE i picks the next SVE j in its allowed set with probability (eq. 2)
``sigma_ij^a omega_ij^b S_ij^c eta_ij^time_beta / sum over the allowed set`` (the paper's
denominator repeats sigma three times -- a typo; the evident intent, the normalisation
of the numerator, is implemented). From the virtual start the row "start" is used;
i is the last SVE with tasks.

* omega (eq. 3, "1 if no mission, 0.1 otherwise"), read as the robot-mission conflict:
  1 when the robots SVE j needs are free for it -- the q-th earliest robot to reach j's
  centroid (free time + distance estimate) arrives no later than the q-th install could
  start, ``T + q * install_time_s``, for q < k_j -- else 0.1 (robots still busy on other
  missions or too far away).
* S (eq. 4): 1 if j's crew size is smaller than i's, 0.5 equal, 0.1 larger (0.5 first).
* eta ("assembly direction and time as heuristic information", section 3): with j's
  lower-level choice below, ``eta = 1 / (1 + idle / install_time_s)`` where idle = time
  j adds beyond its own installs (waits for robots, crew / direction-change gaps: the
  direction enters here); with the beam below, T and idle are those of the prefix's
  best label before and after j (omega reads the best label's robots too).
  ``time_beta = 0`` gives the paper's eq. 2 exactly.
* Lower level (direction, start strut, crew), a deterministic beam over the SVE order:
  each order prefix holds up to B = ``lower_level_labels`` partial plans (labels: robot
  sites and free times, end of the last install, last direction and crew). The next SVE
  j is applied to every label with every option of j; the results are ranked by the end
  of j's last install (ties: smallest sum of the crew's free times, then label / option
  order), only the best of each distinct (robot sites, direction, crew set) is kept, and
  the first B form the new prefix's labels; the order's value is its best final label.
  B = 1 is the greedy per-SVE rule (earliest end). Why a beam: options that tie (or
  nearly) on j's end time can leave the crew at different sites, and the next SVEs
  decide which was right -- on the paper case at the cell's 1.5 m site standoff every
  optimal order needs such a non-greedy start strut, and with B = 1 no seed reaches
  the optimum (B = 2: all). An ant's plan is thus a function of its SVE order; a trie
  of order prefixes memoises the steps (and, on instances of at most
  ``lower_level_max_sves`` SVEs, each prefix's state: an ant is then just a trie node,
  and eq. 2's factors omega, S, eta are computed once per node). The beam is a
  heuristic too (the exact solver keeps every Pareto-optimal label).
* Deposit (eqs. 5-7): after all m ants, ``sigma <- (1 - rho) sigma`` and each ant adds
  ``W / L_k`` on every transition (i, j) it used, with ``L_k = 1 + (T_k - T_lb) /
  install_time_s``: the assembly quality measured as the time above an admissible lower
  bound T_lb of the instance (all installs back to back after the first robot can reach
  a strut, plus the unavoidable crew changes) in install durations. The paper leaves the
  unit of L_k open; with L_k in seconds (~1600 s) W / L_k ~ 0.006 against sigma_0 = 1,
  so the pheromone never learns (the evident intent is deposits comparable to sigma_0),
  and a ratio to a fixed reference would only distinguish sequences by a few percent.
* Extensions, each documented and switchable: ``elitist_weight`` (the best-so-far
  sequence also deposits ``elitist_weight * W / L_best``; 0 = paper), ``time_beta`` (eta
  above; 0 = paper), ``seed_with_greedy`` (greedy is the initial best-so-far: never worse
  than greedy; the ants' own best is reported separately as ``ants_best_s``),
  ``candidates`` (restricted candidate list: when an ant's allowed set has more than
  2 x candidates SVEs -- large trusses -- only the ``candidates`` nearest to its last SVE
  by centroid distance are considered; the first SVE is chosen from all),
  ``local_search_ants`` ("past the paper": best-improvement local search on the SVE
  order -- insertion, swap and segment-reversal moves, every neighbour decoded with the
  same lower level and objective, a neighbour abandoned as soon as its prefix plus the
  remaining installs back to back exceeds the current value -- from the
  ``local_search_ants`` best distinct ants of every iteration; only for at most
  ``local_search_max_sves`` SVEs; 0 = ACO alone) and ``max_sve_steps`` (iterations are
  capped at ``max(1, max_sve_steps // (ants * n_sves))``: 10 at 1,000 SVEs; the paper
  case always runs the full N_max).

Exact solver: depth-first search over SVE orders with, at each prefix, the Pareto set of
partial plans (labels). A label is (robot sites, robot free times, end of last install,
last crew set, last direction); label A dominates B at the same prefix when the discrete
parts are equal and A's times are all <= B's -- the time model is monotone in them, so
every completion of B is no better than the same completion of A. A label is cut when
its lower bound ``T + remaining struts * install_time_s + unavoidable crew changes``
(the sizes the remaining SVEs surely need, see :meth:`_Problem.crew_gap_bound`) exceeds
the incumbent: greedy, improved by the local search and by the exact lower level along
its order. Children are expanded best bound first. Labels of different orders are never
merged, so the search returns the optimum and ALL SVE orders that attain it (up to
``exact_max_listed``), each with one optimal plan.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from itertools import permutations
from typing import Protocol, runtime_checkable

import numpy as np

from truss_assembly.core.access import AccessOptions, access_sites
from truss_assembly.core.truss import Truss

CLOCKWISE = 1          #: paper's "+" assembly direction
COUNTER_CLOCKWISE = -1  #: paper's "-" assembly direction
SOLVERS = ("aco", "exact", "greedy", "random")
#: options kept in the cache before the colony drops it (memory bound: ~190 bytes each,
#: ~0.4 GB; a 1,000-SVE octet beam builds ~1.1 M options: one set per SVE and set of
#: remaining struts, ~22 sets per SVE)
POOL_LIMIT = 2_000_000
#: lower-level beam: full results are computed for this many x beam earliest-ending
#: options per child before the beam is chosen among them
BEAM_SCAN = 4
#: install-site policies of :meth:`Sequencer.solve` (``sites=``)
SITE_POLICIES = ("static", "access")


# ---------------------------------------------------------------------------- options
@dataclass(frozen=True)
class TimeModel:
    """Assembly-time model parameters (SI units).

    install_time_s: s, time to install one strut (the serial resource).
    crew_change_s: s, added before an SVE whose crew set differs from the previous SVE's.
    direction_change_s: s, added before an SVE whose direction differs from the previous.
    robot_speed_mps: m/s, mean transfer speed of the default distance estimate.
    transfer_overhead_s: s, fixed time per transfer of the default estimate (release,
        capture, settling); a zero-distance "transfer" costs nothing.
    """

    install_time_s: float = 60.0
    crew_change_s: float = 30.0
    direction_change_s: float = 10.0
    robot_speed_mps: float = 0.05
    transfer_overhead_s: float = 10.0

    def __post_init__(self):
        for k in ("install_time_s", "crew_change_s", "direction_change_s",
                  "transfer_overhead_s"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"TimeModel.{k} must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.robot_speed_mps) and self.robot_speed_mps > 0):
            raise ValueError("TimeModel.robot_speed_mps must be > 0")


@dataclass(frozen=True)
class AcoOptions:
    """ACO parameters (paper section 5 defaults); see the module doc for their roles.

    ants (m), iterations (N_max), alpha (a), beta (b, omega), gamma (c, S), deposit_w (W),
    evaporation_rho (rho), initial_pheromone (sigma_0): the paper's symbols.
    time_beta: exponent of the time heuristic eta in eq. 2 (0 = the paper's eq. 2).
    elitist_weight: extra deposit of the best-so-far (multiples of W / L_best); 0 = paper.
    seed_with_greedy: start best-so-far from the greedy solution.
    local_search_ants: best distinct ants per iteration improved by local search (0 = ACO
        alone).
    local_search_max_sves: no local search on trusses with more SVEs.
    candidates: candidate-list size for large allowed sets (0 = always all).
    max_sve_steps: cap on ants * iterations * n_sves (iterations reduced above it).
    lower_level_labels: lower-level beam width B (labels kept per SVE-order prefix; 1 =
        the greedy per-SVE rule); lower_level_max_sves: beam only up to this many SVEs.
    stagnation_iterations: stop once this many iterations in a row have not improved the
        best-so-far (the usual ACO stagnation rule; random restarts stop by it too; 0 =
        always N_max iterations, the paper). The iterations before the stop are the same
        as without it (same seed, same random stream), so the answer differs only if a
        later iteration would have improved it.
    """

    ants: int = 15
    iterations: int = 100
    alpha: float = 1.0
    beta: float = 0.8
    gamma: float = 0.1
    deposit_w: float = 10.0
    evaporation_rho: float = 0.1
    initial_pheromone: float = 1.0
    time_beta: float = 4.0
    elitist_weight: float = 1.0
    seed_with_greedy: bool = True
    local_search_ants: int = 1
    local_search_max_sves: int = 12
    candidates: int = 3
    max_sve_steps: int = 150_000
    lower_level_labels: int = 2
    lower_level_max_sves: int = 12
    stagnation_iterations: int = 0

    def __post_init__(self):
        if self.ants < 1 or self.iterations < 1:
            raise ValueError("AcoOptions: ants and iterations must be >= 1")
        if not 0 <= self.evaporation_rho <= 1:
            raise ValueError("AcoOptions.evaporation_rho must be in [0, 1]")
        if self.initial_pheromone <= 0 or self.deposit_w < 0:
            raise ValueError("AcoOptions: initial_pheromone > 0 and deposit_w >= 0 required")
        for k in ("time_beta", "elitist_weight", "local_search_ants", "local_search_max_sves",
                  "candidates", "max_sve_steps", "lower_level_labels",
                  "lower_level_max_sves", "stagnation_iterations"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"AcoOptions.{k} must be finite and >= 0, got {v!r}")


@dataclass(frozen=True)
class SequencerOptions:
    """Everything the sequencer needs besides the truss and the robots.

    crew: robots each SVE type needs, e.g. ``{"tetrahedron": 2, "pyramid": 3}``
        (stored as a sorted tuple of pairs to stay hashable; pass a dict).
    exact_max_sves: the exact solver refuses larger instances (its cost is exponential).
    exact_max_listed: at most this many optimal SVE orders are listed.
    """

    crew: tuple = (("pyramid", 3), ("tetrahedron", 2))
    time: TimeModel = field(default_factory=TimeModel)
    aco: AcoOptions = field(default_factory=AcoOptions)
    exact_max_sves: int = 10
    exact_max_listed: int = 1000

    def __post_init__(self):
        crew = self.crew.items() if isinstance(self.crew, dict) else self.crew
        crew = tuple(sorted((str(k), int(v)) for k, v in crew))
        for k, v in crew:
            if v < 1:
                raise ValueError(f"SequencerOptions.crew[{k}] must be >= 1")
        object.__setattr__(self, "crew", crew)

    def crew_size(self, sve_type: str) -> int:
        for k, v in self.crew:
            if k == sve_type:
                return v
        raise ValueError(f"no crew size for SVE type {sve_type!r} (crew: {dict(self.crew)})")


@dataclass(frozen=True)
class RobotFleet:
    """The robots available: ids (>= 1, as in messages), start positions (m, structure
    frame) and the time each is free (s from sequence start)."""

    ids: tuple[int, ...]
    start_xyz: np.ndarray
    free_at_s: np.ndarray

    @classmethod
    def at(cls, start_xyz, ids=None, free_at_s=None) -> RobotFleet:
        p = np.asarray(start_xyz, float).reshape(-1, 3)
        ids = tuple(int(i) for i in (ids if ids is not None else range(1, len(p) + 1)))
        f = np.zeros(len(p)) if free_at_s is None else np.asarray(free_at_s, float)
        if len(ids) != len(p) or f.shape != (len(p),) or len(p) == 0:
            raise ValueError("RobotFleet: ids, start_xyz and free_at_s must match, >= 1 robot")
        if len(set(ids)) != len(ids) or min(ids) < 1:
            raise ValueError("RobotFleet: ids must be distinct and >= 1")
        if not (np.isfinite(p).all() and np.isfinite(f).all()):
            raise ValueError("RobotFleet: positions and times must be finite")
        return cls(ids, p, f)

    def __len__(self) -> int:
        return len(self.ids)


# ---------------------------------------------------------------------------- costs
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
        d = np.linalg.norm(sites.xyz[to_sites] - sites.xyz[from_sites], axis=-1)
        return np.where(from_sites == to_sites, 0.0, self.overhead_s + d / self.speed_mps)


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
        n = len(sites.xyz)
        if n <= self.DENSE_SITES:
            d = self._dense
            if d is None or d.shape != (len(sites.robot_ids), n, n):
                d = self._dense = np.full((len(sites.robot_ids), n, n), np.nan)
                for (r, a, b), v in self.cache.items():
                    d[r, a, b] = v
            out = d[robots, from_sites, to_sites]
            miss = np.flatnonzero(np.isnan(out))
            if len(miss):
                out[miss] = self._lookup(robots[miss], from_sites[miss], to_sites[miss],
                                         sites)
                d[robots[miss], from_sites[miss], to_sites[miss]] = out[miss]
            return out
        return self._lookup(robots, from_sites, to_sites, sites)

    def _lookup(self, robots, from_sites, to_sites, sites):
        out = np.empty(len(robots))
        for i, key in enumerate(zip(robots.tolist(), from_sites.tolist(), to_sites.tolist())):
            v = self.cache.get(key)
            if v is None:
                v = 0.0 if key[1] == key[2] else float(
                    self.fn(sites.robot_ids[key[0]], key[1], key[2], sites))
                self.cache[key] = v
            out[i] = v
        return out


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Task:
    """One strut installation (a Table 5 entry). Times in s from sequence start."""

    sve: str
    strut: int
    robot: int            # robot id (>= 1)
    direction: int        # CLOCKWISE (+1) or COUNTER_CLOCKWISE (-1)
    site: tuple[float, float, float]   # m, structure frame
    transfer_start_s: float
    transfer_s: float
    start_s: float
    duration_s: float

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


@dataclass(frozen=True)
class SequenceResult:
    """A mission sequence and how it was found.

    sve_order: SVE ids in assembly order (complete-for-free SVEs included, no tasks).
    directions: SVE id -> direction (0 for SVEs with no tasks).
    tasks: strut installations in execution order.
    assembly_time_s: makespan by the time model (L_k); evaluations: complete sequences
    evaluated; optimal_orders: (exact solver) every optimal SVE order found.
    """

    solver: str
    seed: int | None
    sve_order: tuple[str, ...]
    directions: dict
    tasks: tuple[Task, ...]
    assembly_time_s: float
    iterations: int
    best_iteration: int
    evaluations: int
    runtime_s: float
    optimal_orders: tuple[tuple[str, ...], ...] = ()
    history: tuple[float, ...] = ()
    ants_best_s: float = math.nan

    def table(self) -> str:
        """Table-5-like text: one row per SVE, ``c  (11,1), (5,2), ...`` = (strut, robot)."""
        rows = []
        by = {}
        for t in self.tasks:
            by.setdefault(t.sve, []).append(t)
        w = max((len(s) for s in self.sve_order), default=1)
        for s in self.sve_order:
            ts = by.get(s, [])
            d = {1: "+", -1: "-"}.get(self.directions.get(s, 0), " ")
            cells = ", ".join(f"({t.strut},{t.robot})" for t in ts) or "(complete)"
            rows.append(f"{s:<{w}}  {d}  {cells}")
        return "\n".join(rows)

    def to_json(self) -> dict:
        return {
            "solver": self.solver, "seed": self.seed, "sve_order": list(self.sve_order),
            "tasks": [{"sve": t.sve, "strut": t.strut, "robot": t.robot,
                       "direction": t.direction, "site": list(t.site),
                       "planned_start_s": t.start_s, "planned_transfer_s": t.transfer_s,
                       "planned_duration_s": t.duration_s} for t in self.tasks],
            "assembly_time_s": self.assembly_time_s, "iterations": self.iterations,
            "best_iteration": self.best_iteration, "evaluations": self.evaluations,
            "runtime_s": self.runtime_s,
            "optimal_orders": [list(o) for o in self.optimal_orders],
        }


# ---------------------------------------------------------------------------- problem
def _max_last(a: np.ndarray) -> np.ndarray:
    """``a.max(axis=-1)`` for the short last axis of the max-plus products (K + 1 crew
    slots): pairwise ``np.maximum`` of its columns -- the same values (max is exact; NaN
    propagates alike), 2-4x faster than numpy's reduction over a short contiguous axis
    for the (lanes, K + 1[, K + 1]) arrays of the time model (measured: 141 vs 312 us for
    4,420 lanes of K + 1 = 4, 222 vs 969 us with the extra axis)."""
    if a.shape[-1] == 1:
        return a[..., 0].copy()
    m = np.maximum(a[..., 0], a[..., 1])
    for i in range(2, a.shape[-1]):
        np.maximum(m, a[..., i], out=m)
    return m


class _Pool:
    """Growable arrays holding every lower-level option built so far (all SVEs).

    Per option o: ``crew[o, i]`` robot (fleet index; the dummy robot R pads), ``cmask``
    real crew slots, ``fsite`` / ``lsite`` the first / last strut site of slot i,
    ``fidx`` the index of slot i's first strut in the option set's ``inst`` (remaining
    struts), ``M[o]`` the (K+1) x (K+1) max-plus transfer matrix (module doc), ``dir``, ``bits``
    (crew set as a bit mask), ``low`` (direction, start strut, crew tuple id), ``st`` /
    ``rb`` the struts in execution order and their robots (padded with -1).
    """

    FIELDS = ("crew", "cmask", "fsite", "fidx", "lsite", "M", "dir", "bits", "oset", "nins")

    def __init__(self):
        self.n = 0
        self.cap = 0
        for f in self.FIELDS:
            setattr(self, f, None)

    def add(self, **arrays) -> tuple[int, int]:
        k = len(arrays[self.FIELDS[0]])
        if self.n + k > self.cap:
            cap = max(256, 2 * (self.n + k))
            for f in self.FIELDS:
                a = arrays[f]
                new = np.empty((cap,) + a.shape[1:], a.dtype)
                old = getattr(self, f)
                if old is not None:
                    new[:self.n] = old[:self.n]
                setattr(self, f, new)
            self.cap = cap
        for f in self.FIELDS:
            getattr(self, f)[self.n:self.n + k] = arrays[f]
        lo = self.n
        self.n += k
        return lo, self.n


class _OptionSet:
    """Options of SVE ``j`` for one set of remaining struts: pool indices [lo, hi),
    ``inst`` the strut indices it installs, ``k`` crew size, ``nr`` strut count, ``key``
    its cache key (SVE and remaining-strut bit mask, enough to rebuild it); ``sid`` its
    row in the problem's :class:`_SetTable`."""

    __slots__ = ("j", "lo", "hi", "inst", "k", "nr", "key", "sid")

    def __init__(self, j, lo, hi, inst, k, nr, key, sid=-1):
        self.j, self.lo, self.hi, self.inst, self.k, self.nr = j, lo, hi, inst, k, nr
        self.key, self.sid = key, sid


class _SetTable(_Pool):
    """Per-option-set arrays on the pool's growable storage (row = ``_OptionSet.sid``):
    pool range start ``lo``, option count ``cnt``, strut count ``nr`` and ``inst`` (Q,)
    zero-padded -- so the time model gathers a batch of sets with four takes instead of
    a Python loop."""

    FIELDS = ("lo", "cnt", "nr", "inst")

    def __init__(self, Q: int):
        super().__init__()
        self.Q = Q

    def add_set(self, s: _OptionSet) -> int:
        inst = np.zeros((1, self.Q), np.int64)
        inst[0, :s.nr] = s.inst
        row, _ = self.add(lo=np.array([s.lo], np.int64), cnt=np.array([s.hi - s.lo], np.int64),
                          nr=np.array([s.nr], np.int64), inst=inst)
        return row


class _Trie:
    """Memo of decoded SVE-order prefixes: the lower-level rule is deterministic, so the
    step "prefix node, next SVE j" always yields the same labels. Node 0 is the empty
    prefix; ``step(nodes, js)`` returns the child node ids (-1 = not known yet).

    Each node holds a *label set* (the lower level's beam, :meth:`_Problem.expand`):
    labels ``llo[v] .. lhi[v] - 1`` of the label store, best first. A label is one partial
    plan of the prefix: robot sites ``LP`` / free times ``LF`` (R+1 columns, dummy robot
    last; s), end of the last install ``LT`` (s), last direction ``Ld``, crew bits ``Lc``
    and size ``Lk``, and its parent label ``Lpar`` with the option ``Lopt`` (pool index)
    that made it from there (-1 at a root), so a label's choices are its parent chain.
    """

    def __init__(self, r1: int, snap_shape=None):
        self.kids: dict[tuple[int, int], int] = {}
        self.snap_shape = snap_shape        # (S, n): keep per-node snapshots
        self.has_snap = np.zeros(1024, bool)
        if snap_shape is not None:
            S, n = snap_shape
            self.S_inst = np.zeros((1024, S + 1), bool)
            self.S_asm = np.zeros((1024, n + 1), bool)
            self.S_fr = np.zeros((1024, n + 1), bool)
            self.S_order = np.zeros((1024, n), np.int64)
            self.S_choice = np.zeros((1024, n), np.int64)
            self.S_npos = np.zeros(1024, np.int64)
            self.S_last = np.zeros(1024, np.int64)
            self.S_first = np.zeros(1024, bool)
            self.S_done = np.zeros(1024, bool)
        self.free: dict[int, tuple] = {}     # node -> SVEs its step completed for free
        self.llo = np.zeros(1024, np.int64)
        self.lhi = np.zeros(1024, np.int64)
        self.n = 0
        self.nl = 0
        self.LP = np.zeros((1024, r1), np.int64)
        self.LF = np.zeros((1024, r1))
        self.LT = np.zeros(1024)
        self.Ld = np.zeros(1024, np.int64)
        self.Lc = np.zeros(1024, np.int64)
        self.Lk = np.zeros(1024, np.int64)
        self.Lpar = np.zeros(1024, np.int64)
        self.Lopt = np.zeros(1024, np.int64)

    _LAB = ("LP", "LF", "LT", "Ld", "Lc", "Lk", "Lpar", "Lopt")
    _SNAP = ("S_inst", "S_asm", "S_fr", "S_order", "S_choice", "S_npos", "S_last", "S_first",
             "S_done")

    def save_snap(self, nodes, b) -> None:
        """Snapshot of the prefix part of batch ``b``'s lanes (lane i is at ``nodes[i]``):
        installed / assembled / frontier sets, order, choices, last SVE, first flag."""
        self.S_inst[nodes], self.S_asm[nodes], self.S_fr[nodes] = (
            b.installed, b.assembled, b.frontier)
        self.S_order[nodes], self.S_choice[nodes] = b.order, b.choice
        self.S_npos[nodes], self.S_last[nodes], self.S_first[nodes] = b.npos, b.last, b.first
        self.S_done[nodes] = b.assembled[:, :-1].all(axis=1)
        self.has_snap[nodes] = True

    def step(self, nodes, js) -> np.ndarray:
        g = self.kids.get
        return np.array([g((a, b), -1) for a, b in zip(nodes.tolist(), js.tolist())],
                        np.int64)

    def best(self, nodes) -> np.ndarray:
        """Label id of each node's best label."""
        return self.llo[nodes]

    def new_nodes(self, counts, P, F, T, ld, lc, lk, par, opt) -> np.ndarray:
        """Nodes with ``counts[i]`` labels each (label arrays concatenated in node order,
        best first within a node); returns the node ids."""
        k, L = len(counts), len(T)
        if self.n + k > len(self.llo):
            cap = 2 * (self.n + k)
            self.llo = np.resize(self.llo, cap)
            self.lhi = np.resize(self.lhi, cap)
            self.has_snap = np.concatenate([self.has_snap,
                                            np.zeros(cap - len(self.has_snap), bool)])
            if self.snap_shape is not None:
                for f in self._SNAP:
                    a = getattr(self, f)
                    setattr(self, f, np.resize(a, (cap,) + a.shape[1:]))
        if self.nl + L > len(self.LT):
            cap = 2 * (self.nl + L)
            for f in self._LAB:
                a = getattr(self, f)
                setattr(self, f, np.resize(a, (cap,) + a.shape[1:]))
        sl = slice(self.nl, self.nl + L)
        for f, v in zip(self._LAB, (P, F, T, ld, lc, lk, par, opt)):
            getattr(self, f)[sl] = v
        ids = np.arange(self.n, self.n + k)
        ends = self.nl + np.cumsum(counts)
        self.llo[ids], self.lhi[ids] = ends - counts, ends
        self.n += k
        self.nl += L
        return ids

    def roots(self, b) -> np.ndarray:
        """One fresh node per lane of batch ``b``, holding the lane's state as its single
        label (the empty prefix, or a prefix no longer in the trie after a cache reset)."""
        m = len(b.T)
        return self.new_nodes(np.ones(m, np.int64), b.P, b.F, b.T, b.ldir, b.lcrew, b.lk,
                              np.full(m, -1), np.full(m, -1))

    def add_children(self, nodes, js, counts, *labels) -> np.ndarray:
        ids = self.new_nodes(counts, *labels)
        for a, b, c in zip(nodes.tolist(), js.tolist(), ids.tolist()):
            self.kids[(a, b)] = c
        return ids

    def chain(self, node: int) -> list:
        """Pool options along the parent chain of ``node``'s best label, first SVE first
        (stops at a root label: after a cache reset only the tail is known)."""
        out = []
        lab = int(self.llo[node])
        while self.Lpar[lab] >= 0:
            out.append(int(self.Lopt[lab]))
            lab = int(self.Lpar[lab])
        return out[::-1]


class _Problem:
    """Compiled instance: arrays the solvers share.

    Robot arrays (positions ``P`` as site indices, free times ``F`` in s) carry one extra
    dummy robot at index R that pads crews shorter than K (never moved, never costed).
    """

    def __init__(self, truss: Truss, fleet: RobotFleet, opts: SequencerOptions,
                 cost: TransferCost, assembled_struts):
        self.truss, self.fleet, self.opts, self.cost = truss, fleet, opts, cost
        self.tm = opts.time
        self.n, self.S, self.R = truss.n_sves, truss.n_struts, len(fleet)
        self.sites = SiteTable(truss, fleet)
        self.need = np.array([opts.crew_size(t) for t in truss.sve_types])
        self.order = [_polar_order(truss, j) for j in range(self.n)]
        self.Q = max(len(o) for o in self.order)
        if self.Q > 60:
            raise ValueError(f"SVEs of more than 60 struts are not supported ({self.Q})")
        self.order_pad = np.full((self.n, self.Q), self.S, np.int64)
        for j, o in enumerate(self.order):
            self.order_pad[j, :len(o)] = o
        self.bit_w = (1 << np.arange(self.Q)).astype(np.int64)
        self.code_base = 1 << self.Q
        self.K = int(min(self.R, self.need.max()))
        self.centroids = truss.sve_centroids()
        g = truss.sve_graph()
        self.nbrs = [g.neighbors(j) for j in range(self.n)]
        deg = max(1, max(len(x) for x in self.nbrs))
        self.nbr_pad = np.full((self.n, deg), self.n, np.int64)
        for j, x in enumerate(self.nbrs):
            self.nbr_pad[j, :len(x)] = x
        self.sve_strut_pad = np.full((self.n, self.Q), self.S, np.int64)
        for j, st in enumerate(truss.sve_struts):
            self.sve_strut_pad[j, :len(st)] = st
        # how many SVEs hold each strut (a strut of one SVE only is that SVE's own)
        self.strut_share = np.bincount(np.concatenate(truss.sve_struts), minlength=self.S)
        inst = np.zeros(self.S + 1, bool)
        inst[self.S] = True
        for sid in assembled_struts:
            inst[truss.strut_index(sid)] = True
        self.installed0 = inst
        self.tuples = {k: np.array(list(permutations(range(self.R), k)), np.int64)
                       for k in range(1, self.K + 1)}
        self.max_tuples = max(len(t) for t in self.tuples.values())
        self.n_low = 2 * self.Q * self.max_tuples
        self.pool = _Pool()
        self._opt_cache: dict = {}
        self.sets: list[_OptionSet] = []
        self.set_table = _SetTable(self.Q)
        self._templates: dict = {}
        ao = opts.aco
        #: lower-level beam width: labels kept per prefix (module doc)
        self.beam = int(ao.lower_level_labels) if self.n <= ao.lower_level_max_sves else 1
        self.beam = max(1, self.beam)
        #: snapshot mode (small instances with a beam): trie nodes keep their prefix
        #: state, so an ant or a decoded order is just a trie node (:func:`_colony`)
        self.snap = self.beam > 1
        self._hash_w = np.random.default_rng(0x5EC).integers(
            1, 2**62, self.R + 3, dtype=np.int64) | 1     # fixed: not the caller's rng
        self._new_trie()
        self.order_memo: dict = {}

    def _new_trie(self) -> None:
        self.trie = _Trie(self.R + 1, (self.S, self.n) if self.snap else None)
        b = _Batch.start(self, 1)
        self.trie.roots(b)       # node 0: the empty prefix
        if self.snap:
            self.trie.save_snap(np.zeros(1, np.int64), b)

    # -- options of SVE j given which of its struts are installed
    def option_sets(self, installed_rows: np.ndarray, js) -> list[_OptionSet]:
        """:meth:`options` of SVE ``js[i]`` given installed-strut row ``installed_rows[i]``
        (one cache key per pair computed vectorized: the SVE and the bit mask of its
        remaining struts)."""
        js = np.asarray(js, np.int64)
        if len(js) == 0:
            return []
        pad = self.order_pad[js]
        rem = ~installed_rows[np.arange(len(js))[:, None], pad]
        code = (rem * self.bit_w).sum(axis=1) + js * self.code_base
        get = self._opt_cache.get
        out = []
        for c, j, r in zip(code.tolist(), js.tolist(), range(len(js))):
            hit = get(c)
            if hit is None:
                hit = self._build_options(j, rem[r, :len(self.order[j])], c)
            out.append(hit)
        return out

    def options(self, j: int, installed: np.ndarray) -> _OptionSet:
        """Every (direction, start strut, crew tuple) option of SVE j over its remaining
        struts, with its max-plus matrix: for inputs ``x_0`` = earliest start of the SVE's
        first install (end of the previous install + gap) and ``x_i`` = arrival of crew
        slot i at its first strut (free time + transfer), the SVE's last install ends at
        ``max_c(M[0, c] + x_c)`` and slot i's robot is free at ``max_c(M[1 + i, c] + x_c)``
        -- the serial time model (module doc) is max-plus linear in these inputs."""
        return self.option_sets(installed[None, :], [j])[0]

    def _template(self, nr: int, k: int) -> dict:
        """The parts of an option set that depend only on (remaining struts, crew size):
        option o = (direction, start, crew tuple) with ``ridx[o]`` the execution order
        as indices into the remaining struts (CCW: rotations; CW: reversed rotations)."""
        key = (nr, k)
        tp = self._templates.get(key)
        if tp is not None:
            return tp
        K, R = self.K, self.R
        tup = self.tuples[k]
        rot = (np.arange(nr)[:, None] + np.arange(nr)[None, :]) % nr   # row s: start s
        ridx = np.concatenate([rot, (nr - 1) - rot])                   # (2 nr, nr)
        n_sq, n_t = len(ridx), len(tup)
        N = n_sq * n_t
        crew = np.full((N, K), R, np.int16)
        crew[:, :k] = np.tile(tup, (n_sq, 1))
        cmask = np.zeros((N, K), bool)
        cmask[:, :k] = True
        fidx = np.zeros((N, K), np.int16)
        fidx[:, :k] = np.repeat(ridx[:, :k], n_t, axis=0)
        d_arr = np.repeat(np.array([COUNTER_CLOCKWISE] * nr + [CLOCKWISE] * nr, np.int8), n_t)
        tp = dict(N=N, ridx=np.repeat(ridx, n_t, axis=0),
                  robots=np.tile(tup[:, np.arange(nr) % k], (n_sq, 1)), crew=crew,
                  cmask=cmask, fidx=fidx, qlast=np.arange(k) + k * ((nr - 1 - np.arange(k)) // k),
                  dir=d_arr, d01=(d_arr > 0).astype(np.int64),
                  bits=np.tile((1 << tup).sum(axis=1), n_sq).astype(np.int64),
                  tidx=np.tile(np.arange(n_t), n_sq))
        self._templates[key] = tp
        return tp

    def _build_options(self, j: int, rem_mask: np.ndarray, key: int) -> _OptionSet:
        order = self.order[j]
        pos = np.flatnonzero(rem_mask)          # positions in the full CCW order
        nr = len(pos)
        if nr == 0:
            raise AssertionError("internal: options of a complete SVE")
        K, R = self.K, self.R
        k = int(min(self.need[j], R, nr))
        tp = self._template(nr, k)
        N = tp["N"]
        struts = order[pos[tp["ridx"]]]                          # (N, nr)
        robots = tp["robots"]
        fsite = np.zeros((N, K), np.int32)
        fsite[:, :k] = struts[:, :k]
        qlast = tp["qlast"]
        lsite = np.zeros((N, K), np.int32)
        lsite[:, :k] = struts[:, qlast]
        # max-plus matrix by propagating unit inputs through the serial recurrence
        inst = self.tm.install_time_s
        if nr > k:
            qq = np.arange(k, nr)
            intra = self.cost(robots[:, qq].ravel(), struts[:, qq - k].ravel(),
                              struts[:, qq].ravel(), self.sites).reshape(N, nr - k)
        E = np.empty((N, nr, K + 1))
        earliest = np.full(K + 1, -np.inf)     # the first k installs: same for all options
        earliest[0] = 0.0
        for q in range(min(k, nr)):
            avail = np.full(K + 1, -np.inf)
            avail[1 + q] = 0.0
            earliest = np.maximum(avail, earliest) + inst
            E[:, q] = earliest
        for q in range(k, nr):
            E[:, q] = np.maximum(E[:, q - k] + intra[:, q - k, None], E[:, q - 1]) + inst
        M = np.full((N, K + 1, K + 1), -np.inf)
        M[:, 0, :] = E[:, nr - 1]
        M[:, 1:1 + k, :] = E[:, qlast]
        lo, hi = self.pool.add(crew=tp["crew"], cmask=tp["cmask"], fsite=fsite,
                               fidx=tp["fidx"], lsite=lsite, M=M, dir=tp["dir"],
                               bits=tp["bits"], oset=np.full(N, len(self.sets), np.int32),
                               nins=np.full(N, nr, np.int16))
        res = _OptionSet(j, lo, hi, order[pos], k, nr, key)
        res.sid = self.set_table.add_set(res)
        self.sets.append(res)
        self._opt_cache[key] = res
        return res

    def tasks_of(self, o: int):
        """(strut indices in execution order, robot of each) of pool option ``o``."""
        s = self.sets[int(self.pool.oset[o])]
        tp = self._template(s.nr, s.k)
        i = int(o) - s.lo
        return s.inst[tp["ridx"][i]], tp["robots"][i]

    # -- the cache of options (and everything holding pool indices) can be dropped
    def reset_cache(self) -> None:
        """Forget every option set, the prefix trie and the order memo (memory bound
        for large trusses; plans must be made :meth:`portable` first)."""
        self.pool = _Pool()
        self._opt_cache = {}
        self.sets = []
        self.set_table = _SetTable(self.Q)
        self._new_trie()
        self.order_memo = {}

    def portable(self, plan):
        """A plan with its options as (option-set key, index in the set)."""
        order, choices = plan
        return list(order), [self.portable_choice(c) for c in choices]

    def portable_choice(self, c: int):
        if c < 0:
            return None
        s = self.sets[int(self.pool.oset[c])]
        return s.key, int(c) - s.lo

    def resolve_choice(self, pc) -> int:
        """Pool index of a :meth:`portable_choice` with the current cache (rebuilt)."""
        if pc is None:
            return -1
        key, i = pc
        s = self._opt_cache.get(key)
        if s is None:
            jj = key >> self.Q
            mask = ((key & (self.code_base - 1)) >> np.arange(len(self.order[jj]))) & 1
            s = self._build_options(jj, mask.astype(bool), key)
        return s.lo + i

    def resolve(self, pplan):
        """Inverse of :meth:`portable` with the current cache (rebuilding option sets)."""
        order, pc = pplan
        return list(order), [self.resolve_choice(c) for c in pc]

    def initial_robots(self):
        """(P, F) rows of the start state, dummy robot included."""
        P = np.concatenate([self.S + np.arange(self.R), [self.S]]).astype(np.int64)
        F = np.concatenate([self.fleet.free_at_s.astype(float), [0.0]])
        return P, F

    def initially_assembled(self) -> np.ndarray:
        inst = self.installed0
        return inst[self.sve_strut_pad].all(axis=1)

    # -- vectorized time model: every option of G (state, option set) segments
    def evaluate_sets(self, P, F, T, last_dir, last_crew, first, sets, sidx=None):
        """Segment g = state row g (``P``, ``F`` (G, R+1), ``T``, last direction / crew
        bits, ``first``) with option set ``sets[g]`` (or ``sets[sidx[g]]`` when ``sidx``
        is given: segments sharing option sets); its lanes are all that set's options.
        Arrivals ``F_r + cost(r, P_r, s)`` are computed once per (segment, robot, remaining
        strut) -- the only state-dependent transfers -- and gathered per option.

        Returns ``idx`` (L,) pool indices, ``seg`` (L,) segment of each lane, ``x`` (L, K+1)
        max-plus inputs and ``tend`` (L,) the end of each option's last install; the full
        result of lanes ``sub`` is :meth:`full` ``(idx[sub], x[sub])``."""
        pool, tm, R, Q = self.pool, self.tm, self.R, self.Q
        sid = np.fromiter((s.sid for s in sets), np.int64, len(sets))
        if sidx is not None:
            sid = sid[np.asarray(sidx, np.int64)]
        st = self.set_table
        cnt, lo, nr = st.cnt.take(sid), st.lo.take(sid), st.nr.take(sid)
        inst = st.inst.take(sid, axis=0)
        G = len(cnt)
        seg = np.repeat(np.arange(G), cnt)
        start = np.cumsum(cnt) - cnt
        idx = lo[seg] + (np.arange(len(seg)) - start[seg])
        # arrivals (G, R, Q) at each segment's remaining struts
        valid = np.arange(Q)[None, :] < nr[:, None]
        gg, qq = np.nonzero(valid)
        rr = np.repeat(np.arange(R)[None, :], len(gg), axis=0).ravel()
        g3, q3 = np.repeat(gg, R), np.repeat(qq, R)
        c = self.cost(rr, P[g3, rr], inst[g3, q3], self.sites)
        A = np.full((G, R + 1, Q), -np.inf)
        A[g3, rr, q3] = F[g3, rr] + c
        crew = pool.crew[idx]
        x = np.empty((len(idx), self.K + 1))
        # (one flat take: a third faster than the three-array fancy index)
        x[:, 1:] = A.reshape(-1).take((seg[:, None] * (R + 1) + crew) * Q
                                      + pool.fidx.take(idx, axis=0))  # dummy robot row: -inf
        gap = (tm.crew_change_s * (pool.bits[idx] != last_crew[seg])
               + tm.direction_change_s * (pool.dir[idx] != last_dir[seg]))
        x[:, 0] = T[seg] + np.where(first[seg], 0.0, gap)
        tend = _max_last(pool.M.take(idx, axis=0)[:, 0, :] + x)
        return idx, seg, x, tend

    def full(self, idx, x):
        """(L, K+1) results of options ``idx`` with max-plus inputs ``x``: column 0 the new
        T, column 1 + i the new free time of crew slot i (see :meth:`options`)."""
        return _max_last(self.pool.M.take(idx, axis=0) + x[:, None, :])

    def best_of_sets(self, P, F, T, last_dir, last_crew, first, sets, sidx=None):
        """Per segment, the lower-level choice (:func:`_segment_best` order: earliest end,
        then smallest sum of crew free times, then lowest option): (pool index, full
        result row) for every segment; full results are computed for near-ties only."""
        idx, seg, x, tend = self.evaluate_sets(P, F, T, last_dir, last_crew, first, sets,
                                               sidx)
        G = len(sets) if sidx is None else len(sidx)
        t = np.round(tend, 6)
        tmin = np.full(G, np.inf)
        np.minimum.at(tmin, seg, t)
        near = np.flatnonzero(t <= tmin[seg])
        out = self.full(idx[near], x[near])
        sel = _segment_best(seg[near], out, G)
        return idx[near[sel]], out[sel]

    def expand(self, nodes, js, first, sets) -> np.ndarray:
        """Child label sets of trie ``nodes[g]`` assembling the SVE of option set
        ``sets[g]`` (SVE ``js[g]``; ``first[g]``: nothing installed yet), added to the
        trie as new nodes (ids returned). Every label of the node is combined
        with every option (all in one :meth:`evaluate_sets`); the children are ranked by
        the lower-level order of :func:`_segment_best` (earliest end of the SVE's last
        install, then smallest sum of the crew's free times, then lowest lane), one label
        per distinct (robot sites, direction, crew set) is kept -- the best -- and the
        first ``beam`` of them form the child's label set (beam 1: the greedy rule)."""
        tr, R = self.trie, self.R
        G = len(nodes)
        lo, cnt = tr.llo[nodes], tr.lhi[nodes] - tr.llo[nodes]
        grp = np.repeat(np.arange(G), cnt)
        lab = lo[grp] + (np.arange(len(grp)) - (np.cumsum(cnt) - cnt)[grp])
        P, F, T = tr.LP[lab], tr.LF[lab], tr.LT[lab]
        ld, lc, fst = tr.Ld[lab], tr.Lc[lab], np.asarray(first)[grp]
        if self.beam == 1:
            oi, out = self.best_of_sets(P, F, T, ld, lc, fst, sets, grp)
            rows = np.arange(G)
            src, counts = rows, np.ones(G, np.int64)
        else:
            idx, seg, x, tend = self.evaluate_sets(P, F, T, ld, lc, fst, sets, grp)
            g = grp[seg]
            # full results only for the BEAM_SCAN * beam earliest-ending lanes per child
            t = np.round(tend, 6)
            o = np.lexsort((t, g))
            near = o[np.arange(len(o)) - np.searchsorted(g[o], g[o], "left")
                     < BEAM_SCAN * self.beam]
            idx, seg, x, g, t = idx[near], seg[near], x[near], g[near], t[near]
            out = self.full(idx, x)
            P2, F2 = P[seg], F[seg]
            self.commit(P2, F2, np.arange(len(idx)), idx, out)
            fsum = np.where(np.isfinite(out[:, 1:]), out[:, 1:], 0.0).sum(axis=1)
            o = np.lexsort((np.arange(len(t)), fsum, t, g))
            # one label per (child, robot sites, direction, crew set): a 64-bit hash (a
            # collision only drops a label from the beam, never a wrong time)
            with np.errstate(over="ignore"):
                key = ((P2[:, :R] * self._hash_w[:R]).sum(axis=1)
                       + self.pool.dir[idx] * self._hash_w[R]
                       + self.pool.bits[idx] * self._hash_w[R + 1]
                       + g * self._hash_w[R + 2])
            _, firsts = np.unique(key[o], return_index=True)
            o = o[np.sort(firsts)]                       # best per key, still ranked
            go = g[o]
            rank = np.arange(len(o)) - np.searchsorted(go, go, "left")
            sel = o[rank < self.beam]
            counts = np.bincount(g[sel], minlength=G)
            oi, src = idx[sel], seg[sel]
            out = out[sel]
            P, F = P2[sel], F2[sel]
            rows = None
        if rows is not None:
            P, F = P[src].copy(), F[src].copy()
            self.commit(P, F, rows, oi, out)
        lk = self.pool.cmask[oi].sum(axis=1)
        return tr.add_children(nodes, js, counts, P, F, out[:, 0],
                               self.pool.dir[oi].astype(np.int64), self.pool.bits[oi], lk,
                               lab[src], oi)

    # -- vectorized time model over lanes (one option per lane)
    def evaluate(self, P, F, T, last_dir, last_crew, first, oi):
        """Apply option ``oi[l]`` (pool index) to state lane l: ``P``, ``F`` (L, R+1) robot
        sites / free times, ``T`` end of the last install (s), the last SVE's direction
        and crew bits, ``first`` (nothing installed yet: no gap). Returns ``out`` (L, K+1):
        column 0 the new T, column 1 + i the new free time of crew slot i."""
        pool, tm = self.pool, self.tm
        crew = pool.crew[oi]
        cm = pool.cmask[oi]
        rows = np.arange(len(oi))[:, None]
        Pc = P[rows, crew]
        x = np.empty((len(oi), self.K + 1))
        x[:, 1:] = -np.inf
        c = self.cost(crew[cm], Pc[cm], pool.fsite[oi][cm], self.sites)
        x[:, 1:][cm] = F[rows, crew][cm] + c
        gap = (tm.crew_change_s * (pool.bits[oi] != last_crew)
               + tm.direction_change_s * (pool.dir[oi] != last_dir))
        x[:, 0] = T + np.where(first, 0.0, gap)
        return _max_last(pool.M.take(oi, axis=0) + x[:, None, :])

    def commit(self, P, F, rows, oi, out):
        """Write the robot part of ``evaluate``'s result for lanes ``out`` of state rows
        ``rows`` (in place; crew padding goes to the dummy robot and is undone)."""
        pool = self.pool
        crew = pool.crew[oi]
        cm = pool.cmask[oi]
        r2 = np.broadcast_to(np.asarray(rows)[:, None], crew.shape)
        F[r2[cm], crew[cm]] = out[:, 1:][cm]
        P[r2[cm], crew[cm]] = pool.lsite[oi][cm]

    def complete_sves(self, installed, assembled, cands):
        """Of candidate SVE indices ``cands``, those not assembled but fully installed."""
        if len(cands) == 0:
            return cands
        c = cands[~assembled[cands]]
        return c[installed[self.sve_strut_pad[c]].all(axis=1)]

    def crew_gap_bound(self, installed, assembled, last_k: int) -> float:
        """Admissible lower bound on the crew-change time still to come: the SVEs still to
        be assembled that surely have tasks (a remaining strut of their own) and a surely
        known crew size ``min(need, R, remaining)`` (own struts >= that size), together with
        the last crew size (0 = none yet), take d distinct sizes, so the crew set changes
        at least d - 1 times, each costing ``crew_change_s``."""
        if self.tm.crew_change_s == 0:
            return 0.0
        todo = np.flatnonzero(~assembled)
        if len(todo) == 0:
            return 0.0
        pad = self.sve_strut_pad[todo]
        rem = ~installed[pad]
        own = (rem & (self.strut_share[np.minimum(pad, self.S - 1)] == 1)
               & (pad < self.S)).sum(axis=1)
        nr = rem.sum(axis=1)
        kmax = np.minimum(np.minimum(self.need[todo], self.R), nr)
        kmin = np.minimum(np.minimum(self.need[todo], self.R), own)
        sizes = set(kmax[(own > 0) & (kmin == kmax)].tolist())
        if last_k > 0:
            sizes.add(last_k)
        return self.tm.crew_change_s * max(0, len(sizes) - 1)


def _polar_order(truss: Truss, j: int) -> np.ndarray:
    """Strut indices of SVE j in counter-clockwise polar order about its axis."""
    st = truss.sve_struts[j]
    nodes = truss.sve_nodes(j)
    cen = truss.nodes[nodes].mean(axis=0)
    axis = np.array([0.0, 0.0, 1.0])
    if truss.sve_types[j] == "pyramid":
        ends = truss.strut_nodes[st].ravel()
        cnt = np.bincount(ends, minlength=truss.n_nodes)
        apex = int(np.argmax(cnt))
        base = [v for v in nodes if v != apex]
        a = truss.nodes[apex] - truss.nodes[base].mean(axis=0)
        axis = a / np.linalg.norm(a)
    e1 = np.array([1.0, 0.0, 0.0]) - axis[0] * axis
    if np.linalg.norm(e1) < 1e-6:
        e1 = np.array([0.0, 1.0, 0.0]) - axis[1] * axis
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    m = truss.strut_midpoints()[st] - cen
    ang = np.round(np.arctan2(m @ e2, m @ e1), 9)
    h = np.round(m @ axis, 9)
    keys = np.lexsort((truss.strut_ids[st], h, ang))
    return st[keys]


# ---------------------------------------------------------------------------- sequencer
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
        access-aware sites of its installation order, :func:`_with_access_sites`, and the
        result -- tasks' sites and times -- is that plan replayed with them); access: the
        options of the access-aware choice.
        """
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r} (one of {', '.join(SOLVERS)})")
        if sites not in SITE_POLICIES:
            raise ValueError(f"unknown site policy {sites!r} (one of "
                             f"{', '.join(SITE_POLICIES)})")
        tm = self.options.time
        cost = cost or DistanceTransferCost(tm.robot_speed_mps, tm.transfer_overhead_s)
        prob = _Problem(truss, fleet, self.options, cost, assembled)
        if rng is None:
            rng = np.random.default_rng(seed)
        t0 = time.perf_counter()
        if solver == "greedy":
            plan, val = _greedy(prob)
            info = dict(iterations=1, best_iteration=1, evaluations=1)
        elif solver == "exact":
            plan, val, info = _exact(prob)
        else:
            plan, val, info = _colony(prob, rng, uniform=(solver == "random"))
        if sites == "access":
            prob, plan, val = _with_access_sites(prob, plan, access or AccessOptions())
        runtime = time.perf_counter() - t0
        res = _build_result(prob, plan, solver, seed, runtime, info)
        if abs(res.assembly_time_s - val) > 1e-6 * max(1.0, val):
            raise AssertionError(f"internal: replay {res.assembly_time_s} != search {val}")
        return res


# ---------------------------------------------------------------------------- state
class _Batch:
    """Partial plans of m lanes (ants; m = 1 for greedy / exact / replay), as arrays.

    P, F: (m, R+1) robot sites and free times (s), dummy robot last; T: end of the last
    install (s); ldir, lcrew, lk: last SVE's direction, crew bits, crew size (0 = none);
    first: nothing installed yet; installed (m, S+1), assembled / frontier (m, n+1)
    (padding columns S and n are always True / ignored); last: last SVE with tasks (n =
    the virtual start); order / choice: the SVE order and each SVE's option (pool index,
    -1 = complete for free); npos: SVEs in the order so far.
    """

    __slots__ = ("P", "F", "T", "ldir", "lcrew", "lk", "first", "installed", "assembled",
                 "frontier", "last", "order", "choice", "npos")

    @classmethod
    def start(cls, prob: _Problem, m: int) -> _Batch:
        b = cls.__new__(cls)
        P, F = prob.initial_robots()
        n = prob.n
        b.P, b.F = np.tile(P, (m, 1)), np.tile(F, (m, 1))
        b.T = np.zeros(m)
        b.ldir = np.zeros(m, np.int64)
        b.lcrew = np.zeros(m, np.int64)
        b.lk = np.zeros(m, np.int64)
        any0 = bool(prob.installed0[:prob.S].any())
        b.first = np.full(m, not any0)
        b.installed = np.tile(prob.installed0, (m, 1))
        asm = np.concatenate([prob.initially_assembled(), [True]])
        fr = np.zeros(n + 1, bool)
        for j in np.flatnonzero(asm[:n]):
            fr[prob.nbrs[j]] = True
        if any0:        # SVEs touching already-installed struts
            nodes = np.unique(prob.truss.strut_nodes[prob.installed0[:prob.S]])
            touch = np.isin(prob.truss.strut_nodes, nodes).any(axis=1)
            for j, st in enumerate(prob.truss.sve_struts):
                if touch[st].any():
                    fr[j] = True
        fr &= ~asm
        b.assembled, b.frontier = np.tile(asm, (m, 1)), np.tile(fr, (m, 1))
        b.last = np.full(m, n, np.int64)
        b.order = np.full((m, n), -1, np.int64)
        b.choice = np.full((m, n), -1, np.int64)
        b.npos = np.zeros(m, np.int64)
        return b

    @classmethod
    def from_snap(cls, prob: _Problem, nodes) -> _Batch:
        """Lanes at trie ``nodes`` (snapshot mode): prefix state from the snapshots,
        robots and times from each node's best label."""
        tr = prob.trie
        b = cls.__new__(cls)
        lab = tr.best(nodes)
        b.P, b.F, b.T = tr.LP[lab], tr.LF[lab], tr.LT[lab]
        b.ldir, b.lcrew, b.lk = tr.Ld[lab], tr.Lc[lab], tr.Lk[lab]
        b.installed, b.assembled, b.frontier = tr.S_inst[nodes], tr.S_asm[nodes], tr.S_fr[nodes]
        b.order, b.choice = tr.S_order[nodes], tr.S_choice[nodes]
        b.npos, b.last, b.first = tr.S_npos[nodes], tr.S_last[nodes], tr.S_first[nodes]
        return b

    def take(self, rows) -> _Batch:
        """A new batch of lanes ``rows`` (copies)."""
        b = _Batch.__new__(_Batch)
        for f in self.__slots__:
            setattr(b, f, getattr(self, f)[rows])
        return b

    def copy(self) -> _Batch:
        b = _Batch.__new__(_Batch)
        for f in self.__slots__:
            setattr(b, f, getattr(self, f).copy())
        return b

    def done(self) -> np.ndarray:
        return self.assembled.all(axis=1)

    def allowed(self, row: int) -> np.ndarray:
        """Allowed set of one lane: SVEs sharing a node with the assembled part (all
        unassembled ones when nothing is assembled), ascending."""
        n = self.order.shape[1]
        fr = self.frontier[row, :n] & ~self.assembled[row, :n]
        if fr.any():
            return np.flatnonzero(fr)
        return np.flatnonzero(~self.assembled[row, :n])

    def apply(self, prob: _Problem, rows, js, ois, out) -> None:
        """Lanes ``rows`` assemble SVEs ``js`` with options ``ois`` (pool indices) whose
        ``evaluate`` results are ``out``; SVEs completed for free by it follow at once."""
        rows = np.asarray(rows, np.int64)
        js = np.asarray(js, np.int64)
        ois = np.asarray(ois, np.int64)
        prob.commit(self.P, self.F, rows, ois, out)
        self.T[rows] = out[:, 0]
        self.ldir[rows] = prob.pool.dir[ois]
        self.lcrew[rows] = prob.pool.bits[ois]
        self.lk[rows] = prob.pool.cmask[ois].sum(axis=1)
        self.first[rows] = False
        self.last[rows] = js
        self.installed[rows[:, None], prob.sve_strut_pad[js]] = True
        self._mark(prob, rows, js, ois)

    def apply_label(self, prob: _Problem, rows, js, labs) -> None:
        """Lanes ``rows`` assemble SVEs ``js`` and take trie labels ``labs`` as their
        state (robots, times, last direction / crew); free SVEs follow at once."""
        tr = prob.trie
        rows = np.asarray(rows, np.int64)
        js = np.asarray(js, np.int64)
        self.P[rows], self.F[rows], self.T[rows] = tr.LP[labs], tr.LF[labs], tr.LT[labs]
        self.ldir[rows], self.lcrew[rows], self.lk[rows] = tr.Ld[labs], tr.Lc[labs], tr.Lk[labs]
        self.first[rows] = False
        self.last[rows] = js
        self.installed[rows[:, None], prob.sve_strut_pad[js]] = True
        self._mark(prob, rows, js, tr.Lopt[labs])

    def _mark(self, prob, rows, js, ois):
        n = prob.n
        self.assembled[rows, js] = True
        self.order[rows, self.npos[rows]] = js
        self.choice[rows, self.npos[rows]] = ois
        self.npos[rows] += 1
        new_r, new_j = rows, js
        while len(new_r):
            nb = prob.nbr_pad[new_j]                        # (l, deg), padded with n
            r2 = np.broadcast_to(new_r[:, None], nb.shape)
            self.frontier[r2, nb] = True
            cand = ~self.assembled[r2, nb] & (nb < n)
            full = self.installed[r2[..., None], prob.sve_strut_pad[np.minimum(nb, n - 1)]
                                  ].all(axis=2)
            cr, cc = np.nonzero(cand & full)
            if len(cr) == 0:
                break
            rr, jj = new_r[cr], nb[cr, cc]
            key = np.unique(rr * (n + 1) + jj)               # one SVE may complete twice
            rr, jj = key // (n + 1), key % (n + 1)
            for r, j in zip(rr.tolist(), jj.tolist()):      # rare: SVEs complete for free
                self.assembled[r, j] = True
                self.order[r, self.npos[r]] = j
                self.choice[r, self.npos[r]] = -1
                self.npos[r] += 1
            new_r, new_j = rr, jj
        self.frontier[rows, :n] &= ~self.assembled[rows, :n]


def _options_of(prob: _Problem, b: _Batch, row: int, js) -> np.ndarray:
    """Pool indices of every option of SVEs ``js`` for lane ``row`` and each one's SVE."""
    sets = prob.option_sets(np.broadcast_to(b.installed[row], (len(js), b.installed.shape[1])),
                            js)
    idx = np.concatenate([np.arange(s.lo, s.hi) for s in sets])
    owner = np.repeat(np.asarray(js, np.int64), [s.hi - s.lo for s in sets])
    return idx, owner


def _greedy(prob: _Problem):
    """Time-greedy: at each step the (SVE, option) of the allowed set that ends its last
    install earliest (ties as in :func:`_segment_best`, SVEs in ascending index).
    Returns (order, choices), assembly time."""
    b = _Batch.start(prob, 1)
    while not b.assembled[0].all():
        js = b.allowed(0)
        G = len(js)
        z = np.zeros(G, np.int64)
        sets = prob.option_sets(b.installed[z], js)
        oi, out = prob.best_of_sets(b.P[z], b.F[z], b.T[z], b.ldir[z], b.lcrew[z],
                                    b.first[z], sets)
        g = int(_segment_best(z, out, 1)[0])
        b.apply(prob, [0], [js[g]], [oi[g]], out[g:g + 1])
    return _plan_of(b, 0), float(b.T[0])


def _plan_of(b: _Batch, row: int):
    k = int(b.npos[row])
    return b.order[row, :k].tolist(), b.choice[row, :k].tolist()


def _plan_at(prob: _Problem, b: _Batch, row: int, node: int):
    """Plan of lane ``row`` that walked the trie to ``node``: its order, and the choices
    of the node's best label (with a beam, the best label's parents need not be the
    labels the lane passed through; beam 1: they are, and the lane's own choices are
    kept, which stay valid across a cache reset)."""
    order, choice = _plan_of(b, row)
    if prob.beam == 1:
        return order, choice
    chain = prob.trie.chain(node)
    if len(chain) != sum(c >= 0 for c in choice):
        raise AssertionError("internal: label chain does not match the lane's order")
    it = iter(chain)
    return order, [next(it) if c >= 0 else -1 for c in choice]


# ---------------------------------------------------------------------------- colony
def _segment_choice(seg: np.ndarray, w: np.ndarray, nseg: int, rng) -> np.ndarray:
    """Roulette choice within each segment: ``seg`` (sorted) labels entries of weights
    ``w``; returns, per segment 0..nseg-1, the chosen entry index (-1 if empty)."""
    lo = np.searchsorted(seg, np.arange(nseg), "left")
    hi = np.searchsorted(seg, np.arange(nseg), "right")
    has = hi > lo
    cw = np.cumsum(w)
    before = np.where(lo > 0, cw[np.maximum(lo - 1, 0)], 0.0)
    total = np.where(has, cw[np.maximum(hi - 1, 0)] - before, 0.0)
    u = before + rng.random(nseg) * total
    idx = np.searchsorted(cw, u, "right")
    idx = np.clip(idx, lo, np.maximum(hi - 1, lo))
    return np.where(has, idx, -1)


def _segment_best(seg: np.ndarray, out: np.ndarray, nseg: int) -> np.ndarray:
    """Per segment (``seg`` sorted), the lane of :func:`_lower_key` order (the lower-level
    choice): earliest end of the SVE's last install (rounded to 1 us), then the smallest
    sum of the crew's free times, then the lowest lane; -1 for an empty segment."""
    t = np.round(out[:, 0], 6)
    fsum = np.where(np.isfinite(out[:, 1:]), out[:, 1:], 0.0).sum(axis=1)
    o = np.lexsort((np.arange(len(t)), fsum, t, seg))
    lo = np.searchsorted(seg[o], np.arange(nseg), "left")
    hi = np.searchsorted(seg[o], np.arange(nseg), "right")
    return np.where(hi > lo, o[np.minimum(lo, len(o) - 1)], -1)


def _children(prob: _Problem, b: _Batch, rows, js, nodes) -> np.ndarray:
    """Trie nodes of "lane ``rows[i]`` (at node ``nodes[i]``) assembles SVE ``js[i]``"
    with the lower-level rule (:func:`_segment_best`: every option of the SVE evaluated
    at once); unknown ones are computed, all misses in one :meth:`_Problem.evaluate`."""
    rows = np.asarray(rows, np.int64)
    js = np.asarray(js, np.int64)
    kid = prob.trie.step(nodes, js)
    miss = np.flatnonzero(kid < 0)
    if len(miss):
        mr, mj, mn = rows[miss], js[miss], nodes[miss]
        # one computation per distinct (node, SVE) among the misses
        key = mn * (prob.n + 1) + mj
        _, first, inv = np.unique(key, return_index=True, return_inverse=True)
        mr, mj, mn = mr[first], mj[first], mn[first]
        sets = prob.option_sets(b.installed[mr], mj)
        kid[miss] = prob.expand(mn, mj, b.first[mr], sets)[inv.reshape(-1)]
    return kid


def _lower_step(prob: _Problem, b: _Batch, rows, js, nodes) -> np.ndarray:
    """Lanes ``rows`` (at trie nodes ``nodes``) assemble SVEs ``js`` by the lower-level
    rule (:func:`_children`). Returns the lanes' new trie nodes."""
    rows = np.asarray(rows, np.int64)
    kid = _children(prob, b, rows, js, nodes)
    _step_to(prob, b, rows, js, kid)
    return kid


def _step_to(prob: _Problem, b: _Batch, rows, js, kid) -> None:
    """Lanes ``rows`` assemble SVEs ``js``, taking the best label of trie node ``kid``."""
    before = b.npos[rows].copy()
    b.apply_label(prob, rows, js, prob.trie.best(kid))
    _note_free(prob, b, rows, kid, before)


def _note_free(prob: _Problem, b: _Batch, rows, kid, before) -> None:
    """Remember, per trie node, the SVEs its step completed for free (for :func:`_walk`)."""
    free = prob.trie.free
    for r, k, n0 in zip(rows.tolist(), kid.tolist(), before.tolist()):
        if k not in free:
            free[k] = tuple(b.order[r, n0 + 1:b.npos[r]].tolist())


def _walk(prob: _Problem, order):
    """(value, plan) of an SVE order whose every step is already in the prefix trie (and
    that starts from scratch: nothing pre-assembled), else None."""
    trie, free, n = prob.trie, prob.trie.free, prob.n
    if prob.installed0[:prob.S].any():
        return None
    node, done, seq, ch = 0, set(), [], []
    for j in order:
        if j in done:
            continue
        k = trie.kids.get((node, j))
        if k is None or k not in free:
            return None
        node = k
        seq.append(j)
        ch.append(0)
        done.add(j)
        for x in free[k]:
            seq.append(x)
            ch.append(-1)
            done.add(x)
    if len(done) != n:
        return None
    it = iter(trie.chain(node))
    ch = [next(it) if c >= 0 else -1 for c in ch]
    return float(trie.LT[trie.best(node)]), (seq, ch)


def _decode(prob: _Problem, orders, cut: float = math.inf) -> tuple[np.ndarray, list]:
    """Assembly times of SVE orders (lists of SVE indices) with the lower level (the
    beam of :meth:`_Problem.expand`), all orders as lanes of one batch. SVEs already
    assembled when their turn comes (complete for free) are skipped; an order that names
    an SVE outside the allowed set, or leaves SVEs unassembled, gets ``inf``. ``cut``:
    a lane whose lower bound (its best label's end of the last install + every remaining
    strut back to back) exceeds it stops and gets ``inf`` too (not memoised: it is only
    known to be worse than ``cut``). Returns the times and the plans (None for
    infeasible or cut ones). Whole orders are memoised per problem."""
    memo = prob.order_memo
    T = np.full(len(orders), np.inf)
    plans: list = [None] * len(orders)
    todo = []
    for i, o in enumerate(orders):
        hit = memo.get(tuple(o))
        if hit is None:
            hit = _walk(prob, o)
        if hit is None:
            todo.append(i)
        else:
            T[i], plans[i] = hit
    if not todo:
        return T, plans
    m, n = len(todo), prob.n
    steps = max(len(orders[i]) for i in todo)
    J = np.full((m, max(steps, 1)), n, np.int64)
    for r, i in enumerate(todo):
        J[r, :len(orders[i])] = orders[i]
    if prob.snap:
        res = _decode_snap(prob, J, cut)
        for r, i in enumerate(todo):
            if res[r] is not None:
                memo[tuple(orders[i])] = res[r]
                T[i], plans[i] = res[r]
        return T, plans
    b = _Batch.start(prob, m)
    ok = np.ones(m, bool)
    node = np.zeros(m, np.int64)
    lanes = np.arange(m)
    inst_s = prob.tm.install_time_s
    was_cut = np.zeros(m, bool)
    for t in range(steps):
        if cut < math.inf and t:
            rem = (~b.installed[:, :prob.S]).sum(axis=1)
            c = ok & (b.T + inst_s * rem > cut + 1e-9)
            was_cut |= c
            ok &= ~c
        j = J[:, t]
        go = ok & (j < n)
        go &= ~b.assembled[lanes, j]                      # complete for free: skip
        fr = b.frontier[:, :n] & ~b.assembled[:, :n]
        bad = go & fr.any(axis=1) & ~fr[lanes, np.minimum(j, n - 1)]
        ok &= ~bad
        rows = np.flatnonzero(go & ~bad)
        if len(rows):
            node[rows] = _lower_step(prob, b, rows, j[rows], node[rows])
    ok &= b.done()
    for r, i in enumerate(todo):
        res = (float(b.T[r]), _plan_at(prob, b, r, node[r])) if ok[r] else (math.inf, None)
        if not was_cut[r]:
            memo[tuple(orders[i])] = res
        T[i], plans[i] = res
    return T, plans


def _decode_snap(prob: _Problem, J, cut: float) -> list:
    """:func:`_decode` in snapshot mode: lanes are trie nodes walked along the orders
    ``J`` (padded with n); returns per lane (value, plan), (inf, None) if infeasible,
    None if cut (module doc of :func:`_decode`)."""
    tr, n, S = prob.trie, prob.n, prob.S
    m = len(J)
    lanes = np.arange(m)
    node = np.zeros(m, np.int64)
    ok = np.ones(m, bool)
    was_cut = np.zeros(m, bool)
    inst_s = prob.tm.install_time_s
    for t in range(J.shape[1]):
        if cut < math.inf and t:
            rem = (~tr.S_inst[node, :S]).sum(axis=1)
            c = ok & (tr.LT[tr.best(node)] + inst_s * rem > cut + 1e-9)
            was_cut |= c
            ok &= ~c
        j = J[:, t]
        jc = np.minimum(j, n - 1)
        asm = tr.S_asm[node]
        go = ok & (j < n) & ~asm[lanes, jc]             # complete for free: skip
        fr = tr.S_fr[node, :n] & ~asm[:, :n]
        bad = go & fr.any(axis=1) & ~fr[lanes, jc]
        ok &= ~bad
        rows = np.flatnonzero(go & ~bad)
        if len(rows):
            node[rows] = _snap_children(prob, node[rows], j[rows])
    ok &= tr.S_done[node]
    T = tr.LT[tr.best(node)]
    return [None if was_cut[r] else
            ((float(T[r]), _snap_plan(prob, int(node[r]))) if ok[r] else (math.inf, None))
            for r in range(m)]


def _neighbours(seq: list, block: int) -> set:
    """Insertion (blocks of 1..``block`` consecutive SVEs moved elsewhere, kept in order),
    swap and segment-reversal neighbours of an SVE order."""
    n = len(seq)
    cands = set()
    for ln in range(1, min(block, n - 1) + 1):
        for i in range(n - ln + 1):
            blk, rest = seq[i:i + ln], seq[:i] + seq[i + ln:]
            for p in range(len(rest) + 1):
                if p != i:
                    cands.add(tuple(rest[:p] + blk + rest[p:]))
    for i in range(n):
        for q in range(i + 1, n):
            s2 = list(seq)
            s2[i], s2[q] = s2[q], s2[i]
            cands.add(tuple(s2))
            if q > i + 1:
                cands.add(tuple(seq[:i] + seq[i:q + 1][::-1] + seq[q + 1:]))
    return cands


def _local_search(prob: _Problem, plan, val: float, max_rounds: int = 50, block: int = 1):
    """Best-improvement local search on the SVE order (extension, "past the paper"): the
    neighbourhood is every insertion move (one SVE with tasks moved to another position)
    and every swap of two SVEs; all neighbours are decoded at once by :func:`_decode`
    (same objective, same lower-level rule); repeat while the best neighbour is strictly
    better. Returns (plan, value, neighbours evaluated)."""
    evals = 0
    for _ in range(max_rounds):
        seq = [j for j, c in zip(*plan) if c >= 0]
        n = len(seq)
        if n < 2:
            break
        cands = _neighbours(seq, block)
        cands.discard(tuple(seq))
        cands = sorted(cands)
        T, plans = _decode(prob, [list(c) for c in cands], cut=val)
        evals += len(cands)
        i = int(np.argmin(T))
        if not T[i] < val - 1e-9:
            break
        plan, val = plans[i], float(T[i])
    return plan, val, evals


def _transitions(plan, n: int):
    """(i, j) pheromone entries of a plan: consecutive SVEs with tasks, i = n before the
    first (the virtual start row)."""
    js = [j for j, c in zip(*plan) if c >= 0]
    return np.array([n] + js[:-1], np.int64), np.array(js, np.int64)


def _root_bound(prob: _Problem) -> float:
    """Admissible lower bound on the assembly time from the start state: every remaining
    strut installed back to back (serial strategy), no earlier than the first robot can
    reach any uninstalled strut site, plus the unavoidable crew changes
    (:meth:`_Problem.crew_gap_bound`)."""
    b = _Batch.start(prob, 1)
    todo = np.flatnonzero(~b.installed[0, :prob.S])
    if len(todo) == 0:
        return 0.0
    R = prob.R
    rr = np.repeat(np.arange(R), len(todo))
    c = prob.cost(rr, b.P[0, rr], np.tile(todo, R), prob.sites)
    first = float((b.F[0, rr] + c).min())
    return (first + prob.tm.install_time_s * len(todo)
            + prob.crew_gap_bound(b.installed[0], b.assembled[0], 0))


def _reset_cache(prob: _Problem, best_plan, b: _Batch):
    """Drop the option cache mid-run, keeping the best plan and the lanes' choices valid
    (re-expressed through portable choices). Returns the best plan."""
    pp = prob.portable(best_plan) if best_plan is not None else None
    rows, cols = np.nonzero(b.choice >= 0)
    pcs = [prob.portable_choice(int(c)) for c in b.choice[rows, cols]]
    prob.reset_cache()
    b.choice[rows, cols] = [prob.resolve_choice(c) for c in pcs]
    return prob.resolve(pp) if pp is not None else None


def _heuristics(prob: _Problem, b: _Batch, act, node, need_kid: bool):
    """The state-dependent part of eq. 2 for lanes ``act`` of ``b`` (at trie nodes
    ``node[act]``): candidate pairs (``ka`` index into act, SVE ``jj``) of the allowed
    set (restricted by the candidate list), the heuristic factor ``h = omega^b S^c
    eta^time_beta`` of each (the pheromone factor is the caller's) and the child trie
    nodes ``kid`` (computed when ``need_kid`` or the time heuristic needs them, else
    None)."""
    ao, tm, n, R = prob.opts.aco, prob.tm, prob.n, prob.R
    inst = tm.install_time_s
    fr = b.frontier[act, :n] & ~b.assembled[act, :n]
    empty = ~fr.any(axis=1)
    if empty.any():                          # first SVE free
        fr[empty] = ~b.assembled[act[empty], :n]
    ka, jj = np.nonzero(fr)
    if ao.candidates > 0 and len(ka) > ao.candidates:   # candidate list
        lastj = b.last[act][ka]
        d = np.linalg.norm(prob.centroids[jj] - prob.centroids[np.minimum(lastj, n - 1)],
                           axis=1)
        o = np.lexsort((jj, d, ka))
        ka, jj, lastj = ka[o], jj[o], lastj[o]
        rank = np.arange(len(ka)) - np.searchsorted(ka, ka, "left")
        big = np.bincount(ka, minlength=len(act))[ka] > 2 * ao.candidates
        keep = (rank < ao.candidates) | (lastj == n) | ~big   # first SVE: all
        ka, jj = ka[keep], jj[keep]
    kr = act[ka]
    dist = np.linalg.norm(prob.sites.xyz[b.P[kr, :R]] - prob.centroids[jj][:, None, :],
                          axis=2)
    arr = np.sort(b.F[kr, :R] + tm.transfer_overhead_s + dist / tm.robot_speed_mps, axis=1)
    kj = np.minimum(prob.need[jj], R)
    qs = np.arange(R)[None, :]
    ok = (arr <= b.T[kr][:, None] + qs * inst + 1e-9) | (qs >= kj[:, None])
    omega = np.where(ok.all(axis=1), 1.0, 0.1)                  # eq. 3
    lk = b.lk[kr]
    S = np.where(lk == 0, 0.5,                                    # eq. 4
                 np.where(kj < lk, 1.0, np.where(kj == lk, 0.5, 0.1)))
    h = omega ** ao.beta * S ** ao.gamma
    kid = None
    if ao.time_beta > 0 or need_kid:
        kid = _children(prob, b, kr, jj, node[kr])
    if ao.time_beta > 0:        # time heuristic: idle time the SVE adds
        bl = prob.trie.best(kid)
        nins = prob.pool.nins[prob.trie.Lopt[bl]]
        idle = prob.trie.LT[bl] - b.T[kr] - nins * inst
        h = h * (1.0 + np.maximum(idle, 0.0) / max(inst, 1e-9)) ** -ao.time_beta
    return ka, jj, h, kid


class _NodeInfo:
    """Per trie node (snapshot mode): what an ant there needs for eq. 2 -- candidate SVEs,
    heuristic factors ``h`` (no pheromone), child nodes -- computed once per node from
    the node's snapshot (all missing nodes of a step in one :func:`_heuristics`)."""

    def __init__(self):
        self.d: dict[int, tuple] = {}

    def ensure(self, prob: _Problem, nodes) -> None:
        tr, d = prob.trie, self.d
        miss = np.unique(np.fromiter((v for v in nodes.tolist() if v not in d), np.int64))
        if len(miss) == 0:
            return
        b = _Batch.from_snap(prob, miss)
        ka, jj, h, kid = _heuristics(prob, b, np.arange(len(miss)), miss, need_kid=True)
        new = ~tr.has_snap[kid]
        if new.any():                   # snapshots of the new children
            kn, first = np.unique(kid[new], return_index=True)
            src = ka[new][first]
            b2 = b.take(src)
            _step_to(prob, b2, np.arange(len(src)), jj[new][first], kn)
            tr.save_snap(kn, b2)
        cut = np.searchsorted(ka, np.arange(1, len(miss)))
        for v, a, w, k in zip(miss.tolist(), np.split(jj, cut), np.split(h, cut),
                              np.split(kid, cut)):
            d[v] = (a, w, k)


def _snap_children(prob: _Problem, nodes, js) -> np.ndarray:
    """Child trie nodes of (``nodes[i]``, SVE ``js[i]``) in snapshot mode, computing the
    missing ones (and their snapshots) from the parents' snapshots."""
    tr = prob.trie
    kid = tr.step(nodes, js)
    miss = np.flatnonzero(kid < 0)
    if len(miss):
        key = nodes[miss] * (prob.n + 1) + js[miss]
        _, first, inv = np.unique(key, return_index=True, return_inverse=True)
        mn, mj = nodes[miss][first], js[miss][first]
        b = _Batch.from_snap(prob, mn)
        rows = np.arange(len(mn))
        k = _children(prob, b, rows, mj, mn)
        _step_to(prob, b, rows, mj, k)
        tr.save_snap(k, b)
        kid[miss] = k[inv.reshape(-1)]
    return kid


def _snap_plan(prob: _Problem, node: int):
    """Plan (SVE order, choices) of trie node ``node`` from its snapshot and label chain."""
    tr = prob.trie
    k = int(tr.S_npos[node])
    order = tr.S_order[node, :k].tolist()
    free = tr.S_choice[node, :k] < 0
    it = iter(tr.chain(node))
    return order, [-1 if f else next(it) for f in free.tolist()]


def _lane_plan(prob: _Problem, b, node, r: int, uniform: bool):
    """Plan of ant ``r``: from its trie node (snapshot mode, ``b`` is None), else from
    its batch lane (random lanes: their own choices)."""
    if b is None:
        return _snap_plan(prob, int(node[r]))
    return _plan_of(b, r) if uniform else _plan_at(prob, b, r, node[r])


def _colony(prob: _Problem, rng: np.random.Generator, uniform: bool):
    """ACO (uniform=False) or random restarts (uniform=True); the m ants walk in lockstep
    so every step is one vectorized evaluation of all ants' candidate SVEs. With trie
    snapshots (small instances, :attr:`_Problem.snap`) an ant is just its trie node and
    eq. 2's state-dependent factors are computed once per node."""
    ao = prob.opts.aco
    n, m = prob.n, ao.ants
    inst = prob.tm.install_time_s
    iters = max(1, min(ao.iterations, ao.max_sve_steps // max(1, m * n)))
    sigma = np.full((n + 1, n), ao.initial_pheromone)
    t_lb = _root_bound(prob)
    snap = prob.snap and not uniform
    infos = _NodeInfo() if snap else None

    def quality(T):
        """L_k of eq. 5 (see module doc): 1 + avoidable time in install durations."""
        return 1.0 + np.maximum(T - t_lb, 0.0) / max(inst, 1e-9)

    best_plan, best_val, best_it, evals = None, math.inf, 0, 0
    if ao.seed_with_greedy and not uniform:
        best_plan, best_val = _greedy(prob)
        evals += 1
    use_ls = not uniform and ao.local_search_ants > 0 and n <= ao.local_search_max_sves
    history, ants_best = [], math.inf
    ls_memo: dict = {}
    for it in range(1, iters + 1):
        node = np.zeros(m, np.int64)
        tr_k, tr_i, tr_j = [], [], []
        b = None if snap else _Batch.start(prob, m)
        while True:
            if snap:                    # ants = trie nodes; per-node cached factors
                tr = prob.trie
                act = np.flatnonzero(~tr.S_done[node])
                if len(act) == 0:
                    break
                nodes = node[act]
                infos.ensure(prob, nodes)
                nl = nodes.tolist()
                parts = [infos.d[v] for v in nl]
                cnt = np.fromiter((len(p[0]) for p in parts), np.int64, len(nl))
                ka = np.repeat(np.arange(len(act)), cnt)
                jj = np.concatenate([p[0] for p in parts])
                h = np.concatenate([p[1] for p in parts])
                kid = np.concatenate([p[2] for p in parts])
                last = tr.S_last[nodes]
                sg = sigma[last[ka], jj]
                w = (sg if ao.alpha == 1 else sg ** ao.alpha) * h      # eq. 2
                pick = _segment_choice(ka, w, len(act), rng)
                tr_k.append(act)
                tr_i.append(last)
                tr_j.append(jj[pick])
                node[act] = kid[pick]
                continue
            act = np.flatnonzero(~b.done())
            if len(act) == 0:
                break
            if uniform:
                fr = b.frontier[act, :n] & ~b.assembled[act, :n]
                empty = ~fr.any(axis=1)
                if empty.any():                          # first SVE free
                    fr[empty] = ~b.assembled[act[empty], :n]
                ka, jj = np.nonzero(fr)
                pick = _segment_choice(ka, np.ones(len(ka)), len(act), rng)
                chosen = jj[pick]
                sets = prob.option_sets(b.installed[act], chosen)
                cnt = np.array([s.hi - s.lo for s in sets])
                oi = np.array([s.lo for s in sets]) + (rng.random(len(act)) * cnt).astype(
                    np.int64)
                out = prob.evaluate(b.P[act], b.F[act], b.T[act], b.ldir[act],
                                    b.lcrew[act], b.first[act], oi)
                b.apply(prob, act, chosen, oi, out)
                continue
            # ---- eq. 2: next SVE, numerator sigma^a omega^b S^c (eta^time_beta)
            ka, jj, h, kid = _heuristics(prob, b, act, node, need_kid=False)
            sg = sigma[b.last[act[ka]], jj]
            w = (sg if ao.alpha == 1 else sg ** ao.alpha) * h
            pick = _segment_choice(ka, w, len(act), rng)
            chosen = jj[pick]
            tr_k.append(act)
            tr_i.append(b.last[act].copy())
            tr_j.append(chosen)
            # ---- lower level: direction, start strut, crew (time, see module doc)
            if kid is None:
                node[act] = _lower_step(prob, b, act, chosen, node[act])
            else:
                kc = kid[pick]
                _step_to(prob, b, act, chosen, kc)
                node[act] = kc
            if prob.pool.n > POOL_LIMIT and prob.beam == 1:   # memory of large trusses
                best_plan = _reset_cache(prob, best_plan, b)
                node = prob.trie.roots(b)
                ls_memo.clear()
        evals += m
        T = prob.trie.LT[prob.trie.best(node)] if snap else b.T.copy()
        ib = int(np.argmin(T))
        history.append(float(T[ib]))
        ants_best = min(ants_best, float(T[ib]))
        if T[ib] < best_val - 1e-9:
            best_val, best_it = float(T[ib]), it
            best_plan = _lane_plan(prob, b, node, ib, uniform)
        if use_ls:      # the best distinct ants
            seen: set = set()
            for r in np.argsort(T, kind="stable").tolist():
                key = tuple(_lane_plan(prob, b, node, r, uniform)[0])
                if key in seen:
                    continue
                seen.add(key)
                hit = ls_memo.get(key)
                if hit is None:
                    p2, v2, e2 = _local_search(prob, _lane_plan(prob, b, node, r, uniform),
                                               float(T[r]))
                    evals += e2
                    hit = ls_memo[key] = (p2, v2)
                if hit[1] < best_val - 1e-9:
                    best_plan, best_val, best_it = hit[0], hit[1], it
                if len(seen) >= ao.local_search_ants:
                    break
        if not uniform:   # eqs. 5-7 (+ elitist deposit, see module doc)
            sigma *= 1.0 - ao.evaporation_rho
            k = np.concatenate(tr_k)
            np.add.at(sigma, (np.concatenate(tr_i), np.concatenate(tr_j)),
                      ao.deposit_w / quality(T[k]))
            if ao.elitist_weight > 0 and best_plan is not None:
                i, j = _transitions(best_plan, n)
                sigma[i, j] += ao.elitist_weight * ao.deposit_w / quality(best_val)
        if ao.stagnation_iterations and it - best_it >= ao.stagnation_iterations:
            break                        # stagnation (best_it 0: the greedy seed's)
    info = dict(iterations=it, best_iteration=best_it, evaluations=evals,
                history=tuple(history), ants_best=ants_best)
    return best_plan, best_val, info


# ---------------------------------------------------------------------------- exact
def _pareto(P, F, T, ld, lc):
    """Indices of the labels not dominated by another with the same discrete key (robot
    sites, last direction, last crew): b dominates a when all of b's times (T and the
    free times F) are <= a's; of exactly equal ones the lowest index is kept. All groups
    at once: the pairs within each group (sizes s: sum s^2 pairs, in blocks)."""
    L = len(T)
    if L <= 1:
        return np.arange(L)
    key = np.column_stack([P, ld, lc])
    order = np.lexsort(key.T[::-1])                  # stable: ascending index in a group
    ks = key[order]
    newg = np.ones(L, bool)
    newg[1:] = (ks[1:] != ks[:-1]).any(axis=1)
    gid = np.cumsum(newg) - 1
    start = np.flatnonzero(newg)
    size = np.diff(np.append(start, L))
    vec = np.column_stack([T, F])[order]
    sz = size[gid]                                   # group size of each sorted label
    dominated = np.zeros(L, bool)
    cand = np.flatnonzero(sz > 1)
    block = max(1, 200_000 // max(1, int(sz.max())))
    for c0 in range(0, len(cand), block):
        a = cand[c0:c0 + block]
        n_b = sz[a]
        aa = np.repeat(a, n_b)
        bb = start[gid[aa]] + (np.arange(len(aa)) - np.repeat(np.cumsum(n_b) - n_b, n_b))
        va, vb = vec[aa], vec[bb]
        le = (vb <= va + 1e-9).all(axis=1)
        eq = (np.abs(vb - va) <= 1e-9).all(axis=1)
        dom = le & ~(eq & (bb >= aa))
        dominated[a] = np.bincount(aa[dom] - a[0], minlength=a[-1] - a[0] + 1)[a - a[0]] > 0
    keep = np.ones(L, bool)
    keep[order[dominated]] = False
    return np.flatnonzero(keep)


def _label_search(prob: _Problem, ub: float, fixed=None, max_listed: int = 1):
    """Depth-first search over SVE orders (only ``fixed``, an SVE order, if given) with
    Pareto sets of labels per prefix, cut at the bound ``ub`` (module doc, exact solver).
    Returns (best value, {order tuple: (value, choices)} of every order reaching it (at
    most ``max_listed``), nodes visited); the dict is empty if nothing beats or ties ub."""
    inst = prob.tm.install_time_s
    eps = 1e-6
    best = {"val": ub, "found": {}}
    nodes = [0]

    def dfs(base: _Batch, P, F, T, ld, lc, hist, depth):
        nodes[0] += 1
        if base.assembled[0].all():
            i = int(np.argmin(T))
            v = float(T[i])
            if v < best["val"] - eps:
                best["val"] = v
                best["found"] = {k: x for k, x in best["found"].items() if x[0] <= v + eps}
            if v <= best["val"] + eps and len(best["found"]) < max_listed:
                order, choice = _plan_of(base, 0)
                it = iter(hist[i].tolist())
                ch = [next(it) if c >= 0 else -1 for c in choice]
                best["found"][tuple(order)] = (v, ch)
            return
        remaining = int((~base.installed[0, :prob.S]).sum())
        if fixed is None:
            cands = base.allowed(0)
        else:
            while base.assembled[0, fixed[depth]]:
                depth += 1
            cands = [fixed[depth]]
        kids = []
        L = len(T)
        for j in cands:
            s = prob.options(int(j), base.installed[0])
            idx, seg, x, tend = prob.evaluate_sets(P, F, T, ld, lc, np.full(L, base.first[0]),
                                                   [s], np.zeros(L, np.int64))
            child = base.copy()
            child.apply(prob, [0], [int(j)], [s.lo], np.zeros((1, prob.K + 1)))
            lb = tend + inst * (remaining - s.nr) + prob.crew_gap_bound(
                child.installed[0], child.assembled[0], s.k)
            ok = np.flatnonzero(lb <= best["val"] + eps)
            if ok.size == 0:
                continue
            out = prob.full(idx[ok], x[ok])
            li, oi = seg[ok], idx[ok]
            P2, F2 = P[li], F[li]
            prob.commit(P2, F2, np.arange(len(ok)), oi, out)
            T2 = out[:, 0]
            ld2, lc2 = prob.pool.dir[oi], prob.pool.bits[oi]
            keep = _pareto(P2, F2, T2, ld2, lc2)
            kids.append((float(lb[ok].min()), int(j), child, P2[keep], F2[keep], T2[keep],
                         ld2[keep], lc2[keep], np.column_stack([hist[li[keep]], oi[keep]]),
                         lb[ok[keep]]))
        kids.sort(key=lambda x: (x[0], x[1]))
        for lb0, _, child, P2, F2, T2, ld2, lc2, h2, lb2 in kids:
            if lb0 > best["val"] + eps:
                continue
            k = lb2 <= best["val"] + eps
            dfs(child, P2[k], F2[k], T2[k], ld2[k], lc2[k], h2[k], depth + 1)

    s0 = _Batch.start(prob, 1)
    dfs(s0, s0.P, s0.F, s0.T, s0.ldir, s0.lcrew, np.zeros((1, 0), np.int64), 0)
    v = best["val"]
    return v, {o: x for o, x in best["found"].items() if x[0] <= v + eps}, nodes[0]


def _polish(prob: _Problem, plans, val: float, plan):
    """Exact lower level for given SVE orders (extension): :func:`_label_search` along
    each order of ``plans`` (list of plans), cut at the best value so far. Returns the
    best (plan, value) and the nodes visited."""
    nodes = 0
    for p in plans:
        order = [j for j, c in zip(*p) if c >= 0]
        v, found, nn = _label_search(prob, val, fixed=order)
        nodes += nn
        if found and v < val - 1e-9:
            o = next(iter(found))
            plan, val = (list(o), found[o][1]), v
    return plan, val, nodes


def _exact(prob: _Problem):
    """Exact optimum and all optimal SVE orders (see module doc for the method).

    Labels of one prefix share the installed / assembled sets (they depend on the SVE
    order only) and are held as arrays, expanded and filtered vectorized. The incumbent
    (first bound) is greedy, improved by local search and the exact lower level.
    """
    if prob.n > prob.opts.exact_max_sves:
        raise ValueError(f"exact solver: {prob.n} SVEs > exact_max_sves="
                         f"{prob.opts.exact_max_sves}")
    ub_plan, ub = _greedy(prob)
    ub_plan, ub, _ = _local_search(prob, ub_plan, ub)
    ub_plan, ub, _ = _polish(prob, [ub_plan], ub, ub_plan)
    v, found, nodes = _label_search(prob, ub, max_listed=prob.opts.exact_max_listed)
    if not found:   # cannot happen (the incumbent's order is re-found), but stay safe
        found = {tuple(ub_plan[0]): (ub, ub_plan[1])}
    orders = sorted(found)
    plan = (list(orders[0]), found[orders[0]][1])
    info = dict(iterations=1, best_iteration=1, evaluations=nodes,
                optimal_orders=tuple(orders))
    return plan, float(found[orders[0]][0]), info


# ---------------------------------------------------------------------------- access
def _plan_value(prob: _Problem, plan) -> float:
    """Assembly time (s) of a plan with its lower-level choices kept as they are (the
    vectorized time model, one lane)."""
    b = _Batch.start(prob, 1)
    for j, o in zip(*plan):
        if o < 0 or b.assembled[0, j]:
            continue
        oi = np.array([o], np.int64)
        out = prob.evaluate(b.P, b.F, b.T, b.ldir, b.lcrew, b.first, oi)
        b.apply(prob, [0], [j], oi, out)
    return float(b.T[0])


def _with_access_sites(prob: _Problem, plan, options: AccessOptions):
    """The plan (same SVE order, directions, start struts and crews, so the same strut
    order) on a problem whose struts sit at the access-aware sites of that order
    (:func:`truss_assembly.core.access.access_sites`; already-installed struts keep
    theirs). Returns (problem, plan, assembly time s). The search's transfer estimates
    used the static sites; this replay is what the tasks carry, so the sequence's times,
    the coordinator's goals and the simulator's site check use the same points."""
    order, robots = [], []
    for o in plan[1]:
        if o >= 0:
            struts, crew = prob.tasks_of(o)
            order.extend(struts.tolist())
            robots.extend(crew.tolist())
    done = np.flatnonzero(prob.installed0[:prob.S])
    acc = access_sites(prob.truss, order, options, installed=done, robots=robots)
    truss = prob.truss.with_sites(acc.sites)
    assembled = [int(prob.truss.strut_ids[i]) for i in done]
    new = _Problem(truss, prob.fleet, prob.opts, prob.cost, assembled)
    plan2 = new.resolve(prob.portable(plan))
    return new, plan2, _plan_value(new, plan2)


# ---------------------------------------------------------------------------- replay
def _build_result(prob: _Problem, plan, solver, seed, runtime, info) -> SequenceResult:
    """Replay a plan with the scalar time model (independent of the max-plus one)."""
    order, choices = plan
    truss, tm, pool = prob.truss, prob.tm, prob.pool
    P, F = prob.initial_robots()
    pos, free = P.tolist(), F.tolist()
    T, ldir, lcrew = 0.0, 0, None
    first = not prob.installed0[:prob.S].any()
    tasks, directions = [], {}
    sites = prob.sites.xyz
    for j, o in zip(order, choices):
        sid = truss.sve_ids[j]
        if o < 0:
            directions[sid] = 0
            continue
        struts, robots = prob.tasks_of(o)
        crew = set(robots.tolist())
        d = int(pool.dir[o])
        directions[sid] = d
        gap = 0.0
        if not first:
            gap += tm.crew_change_s if crew != lcrew else 0.0
            gap += tm.direction_change_s if d != ldir else 0.0
        earliest = T + gap
        for sidx, r in zip(struts.tolist(), robots.tolist()):
            c = float(prob.cost(np.array([r]), np.array([pos[r]]), np.array([sidx]),
                                prob.sites)[0])
            start = max(free[r] + c, earliest)
            tasks.append(Task(sid, int(truss.strut_ids[sidx]), prob.fleet.ids[r], d,
                              tuple(float(x) for x in sites[sidx]), free[r], c, start,
                              tm.install_time_s))
            free[r] = start + tm.install_time_s
            pos[r] = sidx
            earliest = free[r]
        T = earliest
        ldir, lcrew, first = d, crew, False
    return SequenceResult(
        solver=solver, seed=seed, sve_order=tuple(truss.sve_ids[j] for j in order),
        directions=directions, tasks=tuple(tasks), assembly_time_s=float(T),
        iterations=int(info["iterations"]), best_iteration=int(info["best_iteration"]),
        evaluations=int(info["evaluations"]), runtime_s=float(runtime),
        optimal_orders=tuple(tuple(truss.sve_ids[j] for j in o)
                             for o in info.get("optimal_orders", ())),
        history=tuple(info.get("history", ())),
        ants_best_s=float(info.get("ants_best", math.nan)))


__all__ = ["CLOCKWISE", "COUNTER_CLOCKWISE", "SOLVERS", "SITE_POLICIES", "AccessOptions",
           "TimeModel", "AcoOptions",
           "SequencerOptions", "RobotFleet", "SiteTable", "TransferCost",
           "DistanceTransferCost", "PairwiseTransferCost", "Task", "SequenceResult",
           "Sequencer", "replace"]


# ---------------------------------------------------------------------------- config
def sequencer_options_from_config(cfg) -> SequencerOptions:
    """:class:`SequencerOptions` from a :class:`~truss_assembly.core.config.CellConfig`
    (``crew.*`` shared, ``aco.*``, ``time.*``, ``exact.*`` of node ``sequencer``).
    Type errors are :class:`~truss_assembly.core.errors.UserError` naming the field."""
    from truss_assembly.core.errors import UserError
    node = "sequencer"
    crew = {k.split(".", 1)[1]: cfg.get(k, kind=int) for k in cfg.shared if
            k.startswith("crew.")}
    if not crew:
        raise UserError(cfg.path, "crew", "missing (robots per SVE type)")
    d_aco, d_tm = AcoOptions(), TimeModel()

    def g(name, default, kind):
        return cfg.get(name, default, kind=kind, node=node)

    try:
        aco = AcoOptions(
            ants=g("aco.ants", d_aco.ants, int),
            iterations=g("aco.iterations", d_aco.iterations, int),
            alpha=g("aco.alpha", d_aco.alpha, float), beta=g("aco.beta", d_aco.beta, float),
            gamma=g("aco.gamma", d_aco.gamma, float),
            deposit_w=g("aco.deposit_w", d_aco.deposit_w, float),
            evaporation_rho=g("aco.evaporation_rho", d_aco.evaporation_rho, float),
            initial_pheromone=g("aco.initial_pheromone", d_aco.initial_pheromone, float),
            time_beta=g("aco.time_beta", d_aco.time_beta, float),
            elitist_weight=g("aco.elitist_weight", d_aco.elitist_weight, float),
            seed_with_greedy=g("aco.seed_with_greedy", d_aco.seed_with_greedy, bool),
            local_search_ants=g("aco.local_search_ants", d_aco.local_search_ants, int),
            local_search_max_sves=g("aco.local_search_max_sves", d_aco.local_search_max_sves,
                                    int),
            candidates=g("aco.candidates", d_aco.candidates, int),
            max_sve_steps=g("aco.max_sve_steps", d_aco.max_sve_steps, int),
            lower_level_labels=g("aco.lower_level_labels", d_aco.lower_level_labels, int),
            lower_level_max_sves=g("aco.lower_level_max_sves", d_aco.lower_level_max_sves,
                                   int),
            stagnation_iterations=g("aco.stagnation_iterations",
                                    d_aco.stagnation_iterations, int))
        tm = TimeModel(**{f: g(f"time.{f}", getattr(d_tm, f), float) for f in (
            "install_time_s", "crew_change_s", "direction_change_s", "robot_speed_mps",
            "transfer_overhead_s")})
        for k, v in crew.items():
            if v < 1:
                raise UserError(cfg.path, f"crew.{k}", f"must be >= 1, got {v}")
        return SequencerOptions(crew=crew, time=tm, aco=aco,
                                exact_max_sves=g("exact.max_sves", 10, int),
                                exact_max_listed=g("exact.max_listed", 1000, int))
    except ValueError as exc:
        if isinstance(exc, UserError):
            raise
        raise UserError(cfg.path, "sequencer", str(exc)) from None


def fleet_from_config(cfg) -> RobotFleet:
    """Robots 1..``cell.num_robots`` at their depots, free at t = 0.

    The depots are ``robots.depot_positions_m`` (m, LVLH, 3 numbers per robot, at least
    ``cell.num_robots`` robots) -- the same key the sequencer and simulator nodes read --
    expressed in the structure frame by subtracting ``cell.truss_origin_m`` (axes are
    parallel, see ``config/cell.yaml``)."""
    from truss_assembly.core.errors import UserError
    n = cfg.get("cell.num_robots", kind=int)
    xyz = cfg.get("robots.depot_positions_m", kind=list)
    origin = cfg.get("cell.truss_origin_m", [0.0, 0.0, 0.0], kind=list)
    if n < 1:
        raise UserError(cfg.path, "cell.num_robots", f"must be >= 1, got {n}")
    for name, v, size in (("robots.depot_positions_m", xyz, None),
                          ("cell.truss_origin_m", origin, 3)):
        if (len(v) % 3 if size is None else len(v) != size) or any(
                isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c)
                for c in v):
            raise UserError(cfg.path, name, f"expected finite numbers, 3 per point, got {v!r}")
    if len(xyz) < 3 * n:
        raise UserError(cfg.path, "robots.depot_positions_m",
                        f"{len(xyz) // 3} depots for cell.num_robots = {n}")
    depots = np.array(xyz[:3 * n], float).reshape(n, 3) - np.array(origin, float)
    return RobotFleet.at(depots)
