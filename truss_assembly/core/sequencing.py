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
   Every solver here optimises over exactly this decision space.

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

ACO (eqs. 2-7), :class:`AcoOptions`
-----------------------------------
Ant k at SVE i picks the next SVE j in its allowed set with probability (eq. 2)
``sigma_ij^a omega_ij^b S_ij^c / sum_{l in allowed} sigma_il^a omega_il^b S_il^c`` (the
paper's denominator repeats sigma three times -- a typo; the evident intent, the
normalisation of the numerator, is implemented). From the virtual start the row of a
virtual SVE "start" is used.

* omega (eq. 3, "1 if no mission, 0.1 otherwise"), read as the robot-mission conflict:
  1 when the robots SVE j needs are free for it -- the q-th earliest robot to reach j's
  centroid (free time + distance estimate) arrives no later than the q-th install could
  start, ``T + q * install_time_s``, for q < k_j -- else 0.1 (robots still busy on other
  missions or too far away).
* S (eq. 4): 1 if j's crew size is smaller than i's, 0.5 equal, 0.1 larger.
* Lower level ("assembly direction and time as heuristic information"): having chosen j,
  the ant evaluates every (direction, start, crew) option of j by the time model and picks
  one with probability proportional to ``tau_jo^a * (dt_min / dt_o)^time_beta`` where
  ``dt_o`` is the time option o adds (waits, gaps for crew / direction changes, installs)
  and tau a second pheromone table on (SVE, option).
* After all m ants: evaporation ``sigma <- (1 - rho) sigma`` (eq. 7) and each ant deposits
  ``W / L_k`` on every transition (i, j) of its sequence (eqs. 5, 6) and on every
  (SVE, option) it used. Extension (documented, ``elitist_weight``, 0 = pure paper): the
  best-so-far sequence also deposits ``elitist_weight * W / L_best``.
* ``seed_with_greedy`` (extension, on by default): the greedy solution is the initial
  best-so-far, so the ACO result is never worse than greedy. The greedy run is counted
  as one evaluation.
* ``max_sve_steps`` (scaling, documented): iterations are capped at
  ``max(1, max_sve_steps // (ants * n_sves))`` so a 1,000-SVE run stays within its time
  goal; the paper case (7 SVEs) always runs the full N_max.

Exact solver: depth-first search over SVE orders with, at each prefix, the Pareto set of
partial plans (labels). A label is (robot sites, robot free times, end of last install,
last crew set, last direction); label A dominates B at the same prefix when the discrete
parts are equal and A's times are all <= B's -- the time model is monotone in them, so
every completion of B is no better than the same completion of A. Prefixes whose lower
bound ``T + remaining struts * install_time_s`` exceeds the best known value (greedy to
start) are cut. This returns the optimum and ALL SVE orders that attain it (up to
``exact_max_listed``), each with one optimal plan.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from itertools import permutations
from typing import Protocol, runtime_checkable

import numpy as np

from truss_assembly.core.truss import Truss

CLOCKWISE = 1          #: paper's "+" assembly direction
COUNTER_CLOCKWISE = -1  #: paper's "-" assembly direction
SOLVERS = ("aco", "exact", "greedy", "random")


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
    time_beta: exponent of the lower-level time heuristic (dt_min / dt_o).
    elitist_weight: extra deposit of the best-so-far (multiples of W / L_best); 0 = paper.
    seed_with_greedy: start best-so-far from the greedy solution.
    max_sve_steps: cap on ants * iterations * n_sves (iterations reduced above it).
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
    elitist_weight: float = 0.0
    seed_with_greedy: bool = True
    max_sve_steps: int = 300_000

    def __post_init__(self):
        if self.ants < 1 or self.iterations < 1:
            raise ValueError("AcoOptions: ants and iterations must be >= 1")
        if not 0 <= self.evaporation_rho <= 1:
            raise ValueError("AcoOptions.evaporation_rho must be in [0, 1]")
        if self.initial_pheromone <= 0 or self.deposit_w < 0:
            raise ValueError("AcoOptions: initial_pheromone > 0 and deposit_w >= 0 required")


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
    an expensive planner is queried once per (robot, from, to)."""

    def __init__(self, fn):
        self.fn = fn
        self.cache: dict[tuple[int, int, int], float] = {}

    def __call__(self, robots, from_sites, to_sites, sites):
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
class _Problem:
    """Compiled instance: arrays the solvers share."""

    def __init__(self, truss: Truss, fleet: RobotFleet, opts: SequencerOptions,
                 cost: TransferCost, assembled_struts):
        self.truss, self.fleet, self.opts, self.cost = truss, fleet, opts, cost
        self.tm = opts.time
        self.n, self.S, self.R = truss.n_sves, truss.n_struts, len(fleet)
        self.sites = SiteTable(truss, fleet)
        self.need = np.array([opts.crew_size(t) for t in truss.sve_types])
        self.order = [_polar_order(truss, j) for j in range(self.n)]
        self.Q = max(len(o) for o in self.order)
        self.centroids = truss.sve_centroids()
        g = truss.sve_graph()
        self.nbrs = [g.neighbors(j) for j in range(self.n)]
        self.nb_ptr = np.concatenate([[0], np.cumsum([len(x) for x in self.nbrs])])
        self.nb_idx = (np.concatenate(self.nbrs) if self.n > 1 else np.zeros(0, int)
                       ).astype(np.int64)
        self.sve_strut_pad = np.full((self.n, self.Q), self.S, np.int64)
        for j, st in enumerate(truss.sve_struts):
            self.sve_strut_pad[j, :len(st)] = st
        inst = np.zeros(self.S + 1, bool)
        inst[self.S] = True
        for sid in assembled_struts:
            inst[truss.strut_index(sid)] = True
        self.installed0 = inst
        self.tuples = {}
        self.max_tuples = 1
        # crews of k robots, k <= the largest crew an SVE of this truss needs (k = min(
        # crew, robots, remaining struts)): permutations of all R robots would be R! rows
        for k in range(1, min(self.R, int(self.need.max(initial=1))) + 1):
            self.tuples[k] = np.array(list(permutations(range(self.R), k)), np.int64)
            self.max_tuples = max(self.max_tuples, len(self.tuples[k]))
        self.n_low = 2 * self.Q * self.max_tuples
        self._opt_cache: dict = {}
        self.max_steps = (self.installed0[:self.S] == 0).sum()

    # -- options of SVE j given which of its struts are installed
    def options(self, j: int, installed: np.ndarray):
        order = self.order[j]
        rem_mask = ~installed[order]
        key = (j, rem_mask.tobytes())
        hit = self._opt_cache.get(key)
        if hit is not None:
            return hit
        pos = np.flatnonzero(rem_mask)          # positions in the full CCW order
        nr = len(pos)
        Q = self.Q
        if nr == 0:
            res = (np.full((1, Q), 0, np.int64), np.zeros((1, Q), np.int64),
                   np.zeros((1, Q), bool), np.zeros(1, np.int64), np.zeros(1, np.int64),
                   np.zeros(1, np.int64))
            self._opt_cache[key] = res
            return res
        k = int(min(self.need[j], self.R, nr))
        tup = self.tuples[k]
        seqs, dirs, starts = [], [], []
        for d in (COUNTER_CLOCKWISE, CLOCKWISE):
            p = pos if d == COUNTER_CLOCKWISE else pos[::-1]
            for s in range(nr):
                seqs.append(np.roll(p, -s))
                dirs.append(d)
                starts.append(p[s])
        seqs = np.array(seqs)                    # (2 nr, nr) positions
        n_sq, n_t = len(seqs), len(tup)
        st = np.zeros((n_sq * n_t, Q), np.int64)
        rb = np.zeros((n_sq * n_t, Q), np.int64)
        val = np.zeros((n_sq * n_t, Q), bool)
        st[:, :nr] = np.repeat(order[seqs], n_t, axis=0)
        rb[:, :nr] = np.tile(tup[:, np.arange(nr) % k], (n_sq, 1))
        val[:, :nr] = True
        d_arr = np.repeat(np.array(dirs), n_t)
        crew_bits = np.tile((1 << tup).sum(axis=1), n_sq)
        d01 = (d_arr > 0).astype(np.int64)
        low = (d01 * Q + np.repeat(np.array(starts), n_t)) * self.max_tuples + np.tile(
            np.arange(n_t), n_sq)
        res = (st, rb, val, d_arr.astype(np.int64), crew_bits.astype(np.int64), low)
        self._opt_cache[key] = res
        return res

    def initial_state(self):
        P = (self.S + np.arange(self.R))[None, :].copy()
        F = self.fleet.free_at_s[None, :].astype(float).copy()
        return P, F

    def initially_assembled(self) -> np.ndarray:
        inst = self.installed0
        return inst[self.sve_strut_pad].all(axis=1)

    # -- vectorized time model over lanes
    def simulate(self, P, F, T, last_dir, last_crew, first, st, rb, val, dirs, crew,
                 record=False):
        tm = self.tm
        L = len(T)
        P = P.copy()
        F = F.copy()
        lanes = np.arange(L)
        has = val[:, 0]
        gap = np.where(first | ~has, 0.0,
                       tm.crew_change_s * (crew != last_crew)
                       + tm.direction_change_s * (dirs != last_dir))
        earliest = T + gap
        rec = [] if record else None
        for q in range(st.shape[1]):
            v = val[:, q]
            if not v.any():
                break
            r = rb[:, q]
            s = st[:, q]
            frm = P[lanes, r]
            c = self.cost(r, frm, s, self.sites)
            f0 = F[lanes, r]
            start = np.maximum(f0 + c, earliest)
            end = start + tm.install_time_s
            lv, rv = lanes[v], r[v]
            F[lv, rv] = end[v]
            P[lv, rv] = s[v]
            earliest = np.where(v, end, earliest)
            if record:
                rec.append((f0, c, start))
        T_new = np.where(has, earliest, T)
        new_dir = np.where(has, dirs, last_dir)
        new_crew = np.where(has, crew, last_crew)
        return P, F, T_new, new_dir, new_crew, rec

    def complete_sves(self, installed, assembled, cands):
        """Of candidate SVE indices ``cands``, those not assembled but fully installed."""
        if len(cands) == 0:
            return cands
        c = cands[~assembled[cands]]
        return c[installed[self.sve_strut_pad[c]].all(axis=1)]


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
              assembled=(), seed: int | None = None) -> SequenceResult:
        """Plan a mission sequence.

        truss: the structure; fleet: robots (ids, start sites in m, free times in s);
        solver: ``aco``, ``exact``, ``greedy`` or ``random``; rng: the randomness (ACO,
        random) -- default ``np.random.default_rng(seed)``; cost: transfer costs (default
        :class:`DistanceTransferCost` from the time model); assembled: strut ids already
        installed (not re-planned; SVEs complete with them count as assembled).
        """
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r} (one of {', '.join(SOLVERS)})")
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
        runtime = time.perf_counter() - t0
        res = _build_result(prob, plan, solver, seed, runtime, info)
        if abs(res.assembly_time_s - val) > 1e-6 * max(1.0, val):
            raise AssertionError(f"internal: replay {res.assembly_time_s} != search {val}")
        return res


# ---------------------------------------------------------------------------- state
class _State:
    """One partial plan (scalar, used by greedy / exact / result replay)."""

    __slots__ = ("P", "F", "T", "ldir", "lcrew", "first", "installed", "assembled",
                 "frontier", "order", "choices")

    def copy(self):
        s = _State.__new__(_State)
        s.P, s.F = self.P.copy(), self.F.copy()
        s.T, s.ldir, s.lcrew, s.first = self.T, self.ldir, self.lcrew, self.first
        s.installed, s.assembled = self.installed.copy(), self.assembled.copy()
        s.frontier = self.frontier.copy()
        s.order, s.choices = list(self.order), list(self.choices)
        return s


def _start_state(prob: _Problem) -> _State:
    s = _State.__new__(_State)
    P, F = prob.initial_state()
    s.P, s.F = P[0], F[0]
    s.T, s.ldir, s.lcrew, s.first = 0.0, 0, 0, True
    s.installed = prob.installed0.copy()
    s.assembled = prob.initially_assembled()
    s.frontier = np.zeros(prob.n, bool)
    for j in np.flatnonzero(s.assembled):
        s.frontier[prob.nbrs[j]] = True
    # SVEs touching already-installed struts
    if (prob.installed0[:prob.S]).any():
        nodes = np.unique(prob.truss.strut_nodes[prob.installed0[:prob.S]])
        touch = np.isin(prob.truss.strut_nodes, nodes).any(axis=1)
        for j, st in enumerate(prob.truss.sve_struts):
            if touch[st].any():
                s.frontier[j] = True
    s.frontier &= ~s.assembled
    s.first = not prob.installed0[:prob.S].any()
    s.order, s.choices = [], []
    return s


def _allowed(prob: _Problem, s: _State) -> np.ndarray:
    """Allowed set: SVEs sharing a node with the assembled part; all if nothing is."""
    if s.frontier.any():
        return np.flatnonzero(s.frontier)
    return np.flatnonzero(~s.assembled)


def _apply(prob: _Problem, s: _State, j: int, o: int, out) -> None:
    """Commit option o of SVE j (with simulate() outputs ``out`` at lane o) to s."""
    P, F, T, nd, nc, _ = out
    if prob.options(j, s.installed)[2][o, 0]:
        s.first = False
    s.P, s.F, s.T, s.ldir, s.lcrew = P[o], F[o], float(T[o]), int(nd[o]), int(nc[o])
    st, _, val, _, _, _ = prob.options(j, s.installed)
    s.installed[st[o][val[o]]] = True
    _mark(prob, s, j, o)


def _mark(prob, s, j, o):
    s.assembled[j] = True
    s.order.append(j)
    s.choices.append(o)
    new = [j]
    while new:
        nb = np.unique(np.concatenate([prob.nbrs[x] for x in new]))
        s.frontier[nb] = True
        done = prob.complete_sves(s.installed, s.assembled, nb)
        for x in done:
            s.assembled[x] = True
            s.order.append(int(x))
            s.choices.append(-1)
        new = list(done)
    s.frontier &= ~s.assembled


def _expand(prob, s: _State, j: int):
    st, rb, val, d, c, low = prob.options(j, s.installed)
    L = len(d)
    out = prob.simulate(np.broadcast_to(s.P, (L, prob.R)), np.broadcast_to(s.F, (L, prob.R)),
                        np.full(L, s.T), np.full(L, s.ldir), np.full(L, s.lcrew),
                        np.full(L, s.first), st, rb, val, d, c)
    return out


def _greedy(prob: _Problem):
    """Time-greedy: at each step the (SVE, option) in the allowed set that ends its last
    install earliest (ties: lowest SVE index, then option index)."""
    s = _start_state(prob)
    while not s.assembled.all():
        best = None
        for j in _allowed(prob, s):
            out = _expand(prob, s, int(j))
            o = int(np.argmin(out[2]))
            if best is None or out[2][o] < best[0] - 1e-9:
                best = (out[2][o], int(j), o, out)
        _, j, o, out = best
        _apply(prob, s, j, o, out)
    return (s.order, s.choices), s.T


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


def _colony(prob: _Problem, rng: np.random.Generator, uniform: bool):
    """ACO (uniform=False) or random restarts (uniform=True); the m ants walk in lockstep
    so every step is one vectorized evaluation of all ants' options."""
    ao = prob.opts.aco
    n, R, m = prob.n, prob.R, ao.ants
    tm = prob.tm
    iters = max(1, min(ao.iterations, ao.max_sve_steps // max(1, m * n)))
    sigma = np.full((n + 1, n), ao.initial_pheromone)
    tau = np.full((n, prob.n_low), ao.initial_pheromone)
    best_plan, best_val, best_it, evals, best_marks = None, math.inf, 0, 0, None
    if ao.seed_with_greedy and not uniform:
        best_plan, best_val = _greedy(prob)
        best_marks = _marks_of(prob, best_plan)
        evals += 1
    s0 = _start_state(prob)
    history = []
    for it in range(1, iters + 1):
        P = np.tile(s0.P, (m, 1))
        F = np.tile(s0.F, (m, 1))
        T = np.full(m, s0.T)
        ldir = np.zeros(m, np.int64)
        lcrew = np.zeros(m, np.int64)
        first = np.full(m, s0.first)
        installed = np.tile(s0.installed, (m, 1))
        assembled = np.tile(s0.assembled, (m, 1))
        frontier = np.tile(s0.frontier, (m, 1))
        last = np.full(m, n)             # n = the virtual start row of sigma
        lastk = np.zeros(m, np.int64)
        orders = [[] for _ in range(m)]
        choices = [[] for _ in range(m)]
        marks = [([], [], []) for _ in range(m)]   # sigma rows, cols; tau (j, low)
        while True:
            active = ~assembled.all(axis=1)
            if not active.any():
                break
            fr = frontier & active[:, None]
            empty = active & ~fr.any(axis=1)
            if empty.any():                          # first SVE free
                fr[empty] = ~assembled[empty]
            ka, jj = np.nonzero(fr)
            # ---- eq. 2: next SVE
            if uniform:
                w = np.ones(len(ka))
            else:
                sg = sigma[last[ka], jj]
                w = sg if ao.alpha == 1 else sg ** ao.alpha
                dist = np.linalg.norm(prob.sites.xyz[P[ka]] - prob.centroids[jj][:, None, :],
                                      axis=2)
                arr = np.sort(F[ka] + tm.transfer_overhead_s + dist / tm.robot_speed_mps,
                              axis=1)
                kj = np.minimum(prob.need[jj], R)
                qs = np.arange(R)[None, :]
                ok = (arr <= T[ka][:, None] + qs * tm.install_time_s + 1e-9) | (
                    qs >= kj[:, None])
                omega = np.where(ok.all(axis=1), 1.0, 0.1)          # eq. 3
                lk = lastk[ka]
                S = np.where(last[ka] == n, 0.5,                      # eq. 4
                             np.where(kj < lk, 1.0, np.where(kj == lk, 0.5, 0.1)))
                w = w * omega ** ao.beta * S ** ao.gamma
            pick = _segment_choice(ka, w, m, rng)
            act = np.flatnonzero(pick >= 0)
            chosen = jj[pick[act]]
            # ---- lower level: direction, start strut, crew
            opts = [prob.options(int(j), installed[k]) for k, j in zip(act, chosen)]
            counts = np.array([len(o[3]) for o in opts])
            off = np.concatenate([[0], np.cumsum(counts)[:-1]])
            cat = [np.concatenate([o[f] for o in opts]) for f in range(6)]
            if uniform:
                oi = (rng.random(len(act)) * counts).astype(np.int64)
                lanes = off + oi
                st, rb, val, dd, cc, lo = (x[lanes] for x in cat)
                ak = act
                out = prob.simulate(P[ak], F[ak], T[ak], ldir[ak], lcrew[ak], first[ak],
                                    st, rb, val, dd, cc)
                sel = np.arange(len(act))
            else:
                st, rb, val, dd, cc, lo = cat
                owner = np.repeat(np.arange(len(act)), counts)
                ak = act[owner]
                out = prob.simulate(P[ak], F[ak], T[ak], ldir[ak], lcrew[ak], first[ak],
                                    st, rb, val, dd, cc)
                dt = np.maximum(out[2] - T[ak], 1e-9)
                dtmin = np.minimum.reduceat(dt, off)
                eta = (dtmin[owner] / dt) ** ao.time_beta
                tw = tau[chosen[owner], lo]
                wl = (tw if ao.alpha == 1 else tw ** ao.alpha) * eta
                sel = _segment_choice(owner, wl, len(act), rng)
                oi = sel - off
            P[act], F[act], T[act] = out[0][sel], out[1][sel], out[2][sel]
            ldir[act], lcrew[act] = out[3][sel], out[4][sel]
            first[act] &= ~val[sel, 0]
            for idx, k in enumerate(act):
                j = int(chosen[idx])
                li = sel[idx]
                installed[k, st[li][val[li]]] = True
                mk = marks[k]
                mk[0].append(int(last[k]))
                mk[1].append(j)
                mk[2].append(int(lo[li]))
                orders[k].append(j)
                choices[k].append(int(oi[idx]))
                assembled[k, j] = True
                new = [j]
                while new:
                    nb = np.unique(np.concatenate([prob.nbrs[x] for x in new]))
                    frontier[k, nb] = True
                    done = prob.complete_sves(installed[k], assembled[k], nb)
                    for x in done:
                        assembled[k, x] = True
                        orders[k].append(int(x))
                        choices[k].append(-1)
                    new = list(done)
                frontier[k] &= ~assembled[k]
                last[k] = j
                lastk[k] = min(prob.need[j], R)
        evals += m
        ib = int(np.argmin(T))
        history.append(float(T[ib]))
        if T[ib] < best_val - 1e-9:
            best_val, best_plan, best_it = float(T[ib]), (orders[ib], choices[ib]), it
            best_marks = marks[ib]
        if not uniform:   # eqs. 5-7 (+ elitist deposit, see module doc)
            sigma *= 1.0 - ao.evaporation_rho
            tau *= 1.0 - ao.evaporation_rho
            for k in range(m):
                dep = ao.deposit_w / T[k]
                rows, cols, lows = marks[k]
                np.add.at(sigma, (np.array(rows), np.array(cols)), dep)
                np.add.at(tau, (np.array(cols), np.array(lows)), dep)
            if ao.elitist_weight > 0 and best_marks is not None:
                dep = ao.elitist_weight * ao.deposit_w / best_val
                rows, cols, lows = best_marks
                np.add.at(sigma, (np.array(rows), np.array(cols)), dep)
                np.add.at(tau, (np.array(cols), np.array(lows)), dep)
    info = dict(iterations=iters, best_iteration=best_it, evaluations=evals,
                history=tuple(history))
    return best_plan, best_val, info


def _marks_of(prob: _Problem, plan):
    """sigma / tau entries a plan uses (for the elitist deposit of a greedy seed)."""
    order, choices = plan
    s = _start_state(prob)
    rows, cols, lows = [], [], []
    last = prob.n
    for j, o in zip(order, choices):
        if o < 0:
            continue
        opt = prob.options(j, s.installed)
        rows.append(last)
        cols.append(j)
        lows.append(int(opt[5][o]))
        s.installed[opt[0][o][opt[2][o]]] = True
        last = j
    return rows, cols, lows


# ---------------------------------------------------------------------------- exact
def _pareto(P, F, T, ld, lc):
    """Indices of the labels not dominated by another with the same discrete key."""
    L = len(T)
    if L <= 1:
        return np.arange(L)
    key = np.column_stack([P, ld, lc])
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    vec = np.column_stack([T, F])
    keep = np.ones(L, bool)
    order = np.argsort(inv, kind="stable")
    bounds = np.flatnonzero(np.diff(inv[order])) + 1
    for g in np.split(order, bounds):
        if len(g) == 1:
            continue
        v = vec[g]
        # dominated[a, b]: b dominates a (b <= a everywhere); break exact ties by index
        le = (v[None, :, :] <= v[:, None, :] + 1e-9).all(axis=2)
        eq = (np.abs(v[None, :, :] - v[:, None, :]) <= 1e-9).all(axis=2)
        idx = np.arange(len(g))
        dom = le & ~(eq & (idx[None, :] >= idx[:, None]))
        keep[g[dom.any(axis=1)]] = False
    return np.flatnonzero(keep)


def _exact(prob: _Problem):
    """Exact optimum and all optimal SVE orders (see module doc for the method).

    Labels of one prefix share the installed / assembled sets (they depend on the SVE
    order only) and are held as arrays, expanded and filtered vectorized.
    """
    if prob.n > prob.opts.exact_max_sves:
        raise ValueError(f"exact solver: {prob.n} SVEs > exact_max_sves="
                         f"{prob.opts.exact_max_sves}")
    ub_plan, ub = _greedy(prob)
    inst = prob.tm.install_time_s
    eps = 1e-6
    max_listed = prob.opts.exact_max_listed
    best = {"val": ub, "found": {}}      # order tuple -> (value, choices)
    nodes = [0]
    s0 = _start_state(prob)

    def dfs(base: _State, P, F, T, ld, lc, hist):
        nodes[0] += 1
        if base.assembled.all():
            i = int(np.argmin(T))
            v = float(T[i])
            if v < best["val"] - eps:
                best["val"] = v
                best["found"] = {k: x for k, x in best["found"].items() if x[0] <= v + eps}
            if v <= best["val"] + eps and len(best["found"]) < max_listed:
                it = iter(hist[i].tolist())
                ch = [next(it) if c >= 0 else -1 for c in base.choices]
                best["found"][tuple(base.order)] = (v, ch)
            return
        remaining = int((~base.installed[:prob.S]).sum())
        for j in _allowed(prob, base):
            j = int(j)
            st, rb, val, d, c, _ = prob.options(j, base.installed)
            n_opt, L = len(d), len(T)
            li = np.repeat(np.arange(L), n_opt)
            oi = np.tile(np.arange(n_opt), L)
            out = prob.simulate(P[li], F[li], T[li], ld[li], lc[li],
                                np.full(L * n_opt, base.first), st[oi], rb[oi], val[oi],
                                d[oi], c[oi])
            left = remaining - int(val[0].sum())
            ok = np.flatnonzero(out[2] + inst * left <= best["val"] + eps)
            if ok.size == 0:
                continue
            keep = ok[_pareto(out[0][ok], out[1][ok], out[2][ok], out[3][ok], out[4][ok])]
            child = base.copy()
            child.installed[st[0][val[0]]] = True
            child.first = base.first and not bool(val[0, 0])
            _mark(prob, child, j, 0)
            dfs(child, out[0][keep], out[1][keep], out[2][keep], out[3][keep], out[4][keep],
                np.column_stack([hist[li[keep]], oi[keep]]))

    P0, F0 = s0.P[None, :], s0.F[None, :]
    dfs(s0, P0, F0, np.array([s0.T]), np.zeros(1, np.int64), np.zeros(1, np.int64),
        np.zeros((1, 0), np.int64))
    v = best["val"]
    found = {o: x for o, x in best["found"].items() if x[0] <= v + eps}
    if not found:   # the greedy bound was already optimal and nothing beat it strictly
        found = {tuple(ub_plan[0]): (ub, ub_plan[1])}
    orders = sorted(found)
    plan = (list(orders[0]), found[orders[0]][1])
    info = dict(iterations=1, best_iteration=1, evaluations=nodes[0],
                optimal_orders=tuple(orders))
    return plan, float(found[orders[0]][0]), info


# ---------------------------------------------------------------------------- replay
def _build_result(prob: _Problem, plan, solver, seed, runtime, info) -> SequenceResult:
    """Replay a plan with the scalar time model (independent of the vectorized one)."""
    order, choices = plan
    truss, tm = prob.truss, prob.tm
    s = _start_state(prob)
    pos = list(s.P.tolist())
    free = list(s.F.tolist())
    T, ldir, lcrew, first = 0.0, 0, None, s.first
    tasks, directions = [], {}
    sites = prob.sites.xyz
    for j, o in zip(order, choices):
        sid = truss.sve_ids[j]
        if o < 0:
            directions[sid] = 0
            continue
        st, rb, val, d, c, _ = prob.options(j, s.installed)
        struts = st[o][val[o]]
        robots = rb[o][val[o]]
        crew = set(robots.tolist())
        d = int(d[o])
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
            s.installed[sidx] = True
        T = earliest
        ldir, lcrew, first = d, crew, False
    return SequenceResult(
        solver=solver, seed=seed, sve_order=tuple(truss.sve_ids[j] for j in order),
        directions=directions, tasks=tuple(tasks), assembly_time_s=float(T),
        iterations=int(info["iterations"]), best_iteration=int(info["best_iteration"]),
        evaluations=int(info["evaluations"]), runtime_s=float(runtime),
        optimal_orders=tuple(tuple(truss.sve_ids[j] for j in o)
                             for o in info.get("optimal_orders", ())),
        history=tuple(info.get("history", ())))


__all__ = ["CLOCKWISE", "COUNTER_CLOCKWISE", "SOLVERS", "TimeModel", "AcoOptions",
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
            max_sve_steps=g("aco.max_sve_steps", d_aco.max_sve_steps, int))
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
