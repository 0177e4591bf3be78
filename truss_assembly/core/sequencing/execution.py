"""A time model that predicts execution (issue 25): planner-surrogate transfer times and
the coordinator's serial rules, replayed along a sequence.

Frame and units: positions in m (any frame with LVLH axes: x radial outward, y
along-track, z orbit normal -- the structure frame or LVLH itself; only differences
matter), times in s from the sequence's start.

Why. The sequencer's time model (``TimeModel``, ``DistanceTransferCost``) prices a
transfer at ``overhead + distance / speed`` -- ~10-100 s on the paper case -- while the
robots' planners fly them in 40-400 s (eq. 15's J-optimal flight time, detours round the
struts and the other robots), and the coordinator adds what the model knows nothing of: a
``turnaround_s`` after every installation and arrival, and make-room moves of robots that
hold where another must install. The paper case's model says 1754.68 s; in-process runs
take ~2,700-2,900 s.

What.

* :class:`SurrogateTransferCost` -- the planner's choice without obstacles, cheaply: the
  two-impulse arc at rest to at rest (Clohessy-Wiltshire STM of the orbit's mean motion,
  eqs. 9-11) for ``n_flight_times`` flight times in ``[t_min_s, t_max_s]``, the one that
  minimises ``J = |dv_1|_1 + |dv_2|_1 + k T`` (eq. 15) with both impulses within
  ``delta_v_max_mps``; its cost is ``overhead_s + factor * T*`` (a fitted line: the
  planner's detours grow with T*). A :class:`~.costs.TransferCost` (the sequencer can
  search with it); one table per set of sites, computed once.
* :func:`predict_execution` -- a scalar replay of a sequence's tasks under the serial
  rules of :class:`~truss_assembly.core.coordination.CellScheduler` (in-process: no
  clock): a robot departs for its next site ``turnaround_s`` after its installation (or
  arrival), a robot holding within ``room_m`` of the next site is moved first -- to the
  site of its own next task when that is free, else to a standby point ``room_m +
  standby_m`` away -- and the installing robot arrives no earlier than
  ``clear_s`` after it left; with ``park_after_installs`` a robot flies back to its depot
  after installing and leaves it no earlier than ``park_lead_s`` before the previous
  installation's end; installations one at a time in sequence order.

Deterministic; no randomness.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from truss_assembly.core.dynamics import cw_stm
from truss_assembly.core.tasks import installs_conflict


class SurrogateTransferCost:
    """Transfer seconds from a two-impulse surrogate of the planner (module docstring).

    mean_motion_radps: the target orbit's mean motion n (rad/s, ``sqrt(mu / a^3)``).
    k_weight: eq. 15's k ((m/s)/s), the planners' ``k_weight``.
    t_min_s, t_max_s: flight times tried (s; the planners' ``t_edge_min_s``, ``t_max_s``).
    delta_v_max_mps: largest impulse (m/s, 2-norm; the robots' eq. 12 limit).
    n_flight_times: flight times tried, evenly spaced.
    factor, overhead_s: cost = ``overhead_s + factor * T*`` (s), fitted against planner
        answers (``bench/time_model.py``); 0 for staying at a site.
    """

    def __init__(self, mean_motion_radps: float, k_weight: float = 2.0e-3,
                 t_min_s: float = 10.0, t_max_s: float = 400.0,
                 delta_v_max_mps: float = 0.5, n_flight_times: int = 96,
                 factor: float = 1.0, overhead_s: float = 0.0):
        values = dict(mean_motion_radps=mean_motion_radps, k_weight=k_weight,
                      t_min_s=t_min_s, t_max_s=t_max_s, delta_v_max_mps=delta_v_max_mps,
                      factor=factor, overhead_s=overhead_s)
        for name, v in values.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SurrogateTransferCost.{name} must be finite and >= 0, "
                                 f"got {v!r}")
        if not (0 < t_min_s < t_max_s) or mean_motion_radps <= 0 or delta_v_max_mps <= 0:
            raise ValueError("SurrogateTransferCost: need 0 < t_min_s < t_max_s, "
                             "mean_motion_radps > 0 and delta_v_max_mps > 0")
        if int(n_flight_times) < 2:
            raise ValueError("SurrogateTransferCost.n_flight_times must be >= 2")
        self.mean_motion_radps = float(mean_motion_radps)
        self.k_weight = float(k_weight)
        self.delta_v_max_mps = float(delta_v_max_mps)
        self.factor = float(factor)
        self.overhead_s = float(overhead_s)
        self.flight_times_s = np.linspace(t_min_s, t_max_s, int(n_flight_times))
        phi = cw_stm(self.mean_motion_radps, self.flight_times_s)          # (G, 6, 6)
        self._p11 = phi[:, :3, :3]
        self._p12_inv = np.linalg.inv(phi[:, :3, 3:])
        self._p21 = phi[:, 3:, :3]
        self._p22 = phi[:, 3:, 3:]
        self._tables: dict[bytes, np.ndarray] = {}

    @classmethod
    def of_planner(cls, options, factor: float = 1.0, overhead_s: float = 0.0,
                   n_flight_times: int = 96) -> SurrogateTransferCost:
        """The surrogate of a planner's :class:`~truss_assembly.core.planning.
        PlannerOptions` (orbit, k, flight-time range, impulse limit)."""
        n = math.sqrt(options.orbit_mu / options.orbit_a_m ** 3)
        return cls(n, options.k_weight, options.t_edge_min_s, options.t_max_s,
                   options.delta_v_max_mps, n_flight_times, factor, overhead_s)

    def flight_time(self, r0, r1) -> np.ndarray:
        """s, the J-optimal flight time T* of each at-rest move ``r0`` -> ``r1`` ((M, 3) m);
        ``t_max_s`` when no tried time keeps both impulses within the limit."""
        r0 = np.atleast_2d(np.asarray(r0, float))
        r1 = np.atleast_2d(np.asarray(r1, float))
        rhs = r1[:, None, :] - np.einsum("gij,mj->mgi", self._p11, r0)      # (M, G, 3)
        v_dep = np.einsum("gij,mgj->mgi", self._p12_inv, rhs)
        v_arr = np.einsum("gij,mj->mgi", self._p21, r0) + \
            np.einsum("gij,mgj->mgi", self._p22, v_dep)
        cost = np.abs(v_dep).sum(-1) + np.abs(v_arr).sum(-1) + \
            self.k_weight * self.flight_times_s[None]
        over = (np.linalg.norm(v_dep, axis=-1) > self.delta_v_max_mps) | \
            (np.linalg.norm(v_arr, axis=-1) > self.delta_v_max_mps)
        cost = np.where(over, np.inf, cost)
        best = np.argmin(cost, axis=1)
        out = self.flight_times_s[best]
        return np.where(np.isfinite(cost[np.arange(len(best)), best]), out,
                        self.flight_times_s[-1])

    def seconds(self, r0, r1) -> np.ndarray:
        """s, the cost of each move ``r0`` -> ``r1`` ((M, 3) m): ``overhead_s + factor *
        T*``, 0 where the two coincide (within 1 mm)."""
        r0 = np.atleast_2d(np.asarray(r0, float))
        r1 = np.atleast_2d(np.asarray(r1, float))
        moving = np.linalg.norm(r1 - r0, axis=1) > 1e-3
        out = np.zeros(len(r0))
        if moving.any():
            out[moving] = self.overhead_s + self.factor * self.flight_time(r0[moving],
                                                                           r1[moving])
        return out

    def table(self, xyz: np.ndarray) -> np.ndarray:
        """(N, N) s between every pair of the points ``xyz`` (N, 3) m, cached per point set
        (rows in chunks: (M, G, 3) temporaries stay ~10 MB)."""
        xyz = np.ascontiguousarray(xyz, dtype=float)
        key = xyz.tobytes()
        tab = self._tables.get(key)
        if tab is None:
            n = len(xyz)
            tab = np.zeros((n, n))
            rows = max(1, 4096 // max(1, n))
            for lo in range(0, n, rows):
                hi = min(n, lo + rows)
                a = np.repeat(xyz[lo:hi], n, axis=0)
                b = np.tile(xyz, (hi - lo, 1))
                tab[lo:hi] = self.seconds(a, b).reshape(hi - lo, n)
            self._tables = {key: tab}            # one problem at a time
        return tab

    def __call__(self, robots, from_sites, to_sites, sites):
        """:class:`~.costs.TransferCost`: the table of ``sites.xyz`` looked up."""
        tab = self.table(sites.xyz)
        return tab[np.asarray(from_sites, np.int64), np.asarray(to_sites, np.int64)]


@dataclass(frozen=True)
class ExecutionRules:
    """The coordinator's serial rules the prediction replays (SI units).

    turnaround_s: a robot departs no earlier than this after its installation end or
        arrival (``coordination.turnaround_s``).
    room_m: a robot holding closer than this to the next site is moved first
        (``CellScheduler.room_m``: ``min_separation_m + 2 keep_out_pad_m`` plus the
        uncertainty pads).
    standby_m: a standby point is ``room_m + standby_m`` from the site (the first of
        ``coordination`` 's ``standby_distances_m``).
    clear_s: the installing robot arrives no earlier than this after a robot that made
        room for it left (s).
    park_after_installs: a robot whose next installation is this many or more
        installations ahead (or that has none left) flies back to its start (depot) after
        installing (``coordination.park_after_installs``; 0: never).
    park_lead_s: a robot at its depot departs no earlier than this before the end of the
        installation before its own (``coordination.park_lead_s``; 0: as soon as free).
    concurrent_separation_m: None for the serial strategy (installations one at a time);
        a distance (m) for the concurrent one (``coordination.strategy: concurrent``): an
        installation starts no earlier than the previous one's start and after the end
        of every earlier one in progress whose site is closer than this or whose strut
        shares a node with its own (:func:`~truss_assembly.core.tasks.installs_conflict`,
        the coordinator's rule).
    """

    turnaround_s: float = 20.0
    room_m: float = 2.5
    standby_m: float = 0.5
    clear_s: float = 60.0
    park_after_installs: int = 0
    park_lead_s: float = 0.0
    concurrent_separation_m: float | None = None

    def __post_init__(self):
        sep = self.concurrent_separation_m
        if sep is not None and not (isinstance(sep, (int, float)) and math.isfinite(sep)
                                    and sep >= 0):
            raise ValueError("ExecutionRules.concurrent_separation_m must be None or finite "
                             f"and >= 0, got {sep!r}")
        for name in ("turnaround_s", "room_m", "standby_m", "clear_s", "park_lead_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"ExecutionRules.{name} must be finite and >= 0, got {v!r}")
        if not (isinstance(self.park_after_installs, int) and self.park_after_installs >= 0):
            raise ValueError("ExecutionRules.park_after_installs must be an integer >= 0, "
                             f"got {self.park_after_installs!r}")

    @classmethod
    def of_coordination(cls, options, clear_s: float = 60.0) -> ExecutionRules:
        """The rules of a :class:`~truss_assembly.core.coordination.CoordinationOptions`."""
        room = (options.min_separation_m + 2.0 * options.uncertainty_pad_m
                + 2.0 * options.keep_out_pad_m)
        standby = options.standby_distances_m[0] if options.standby_distances_m else 0.5
        concurrent = (float(options.concurrent_separation_m)
                      if options.strategy == "concurrent" else None)
        return cls(options.turnaround_s, room, standby, clear_s,
                   int(options.park_after_installs), float(options.park_lead_s), concurrent)


@dataclass(frozen=True)
class ExecutionPrediction:
    """What :func:`predict_execution` predicts (s from the sequence's start): the
    ``makespan_s`` (to the last installation's end), per task ``arrive_s``,
    ``install_start_s``, ``install_end_s`` (arrays in task order), and ``make_room_moves``
    (how many holding robots were moved out of the way)."""

    makespan_s: float
    arrive_s: np.ndarray
    install_start_s: np.ndarray
    install_end_s: np.ndarray
    make_room_moves: int


def predict_execution(robots: Sequence[int], sites, install_s, starts: dict,
                      cost: SurrogateTransferCost, rules: ExecutionRules | None = None,
                      free_at_s: dict | None = None, strut_ends=None) -> ExecutionPrediction:
    """Replay the installations of a sequence, in execution order -- ``robots`` (ids),
    ``sites`` ((N, 3) m), ``install_s`` ((N,) s) -- for robots starting at ``starts``
    (robot id -> (3,) m, the frame of the sites: LVLH, the surrogate's dynamics depend on
    where the robots are), free at ``free_at_s`` (robot id -> s; default 0), with
    ``cost.seconds`` as every move's time, under ``rules`` (module docstring).
    ``strut_ends`` ((N, 2, 3) m, same frame, or None): the struts' end points, for the
    concurrent strategy's shared-node test (None: sites' distance only)."""
    rules = rules or ExecutionRules()
    concurrent = rules.concurrent_separation_m is not None
    pos = {int(r): np.asarray(p, float) for r, p in starts.items()}
    homes = dict(pos)                              # where a parking robot goes back to
    busy = {r: float((free_at_s or {}).get(r, 0.0)) for r in pos}
    sites = np.asarray(sites, float).reshape(-1, 3)
    robots = [int(r) for r in robots]
    install = np.broadcast_to(np.asarray(install_s, float), (len(robots),))
    n = len(robots)
    if len(sites) != n:
        raise ValueError(f"predict_execution: {len(sites)} sites for {n} installations")
    if strut_ends is not None:
        strut_ends = np.asarray(strut_ends, float).reshape(n, 2, 3)
    unknown = sorted(set(robots) - set(pos))
    if unknown:
        raise ValueError(f"predict_execution: robots {unknown} have no start")
    nxt = [n] * n                                  # position of the same robot's next task
    later: dict[int, int] = {}
    for i in range(n - 1, -1, -1):
        nxt[i] = later.get(robots[i], n)
        later[robots[i]] = i
    upcoming = dict(later)                         # robot -> its next task not yet made
    prepositioned: dict[int, tuple[int, float]] = {}   # robot -> (task it is at, arrival)
    arrive, start, end = np.zeros(n), np.zeros(n), np.zeros(n)
    last_end = 0.0
    moves = 0

    def move(a, b) -> float:
        return float(cost.seconds(a[None], b[None])[0])

    for i in range(n):
        r, site = robots[i], sites[i]
        clear_after = -math.inf
        for q in sorted(pos):
            if q == r or np.linalg.norm(pos[q] - site) >= rules.room_m:
                continue
            j = upcoming.get(q, n)
            others = [pos[o] for o in pos if o not in (q, r)]
            if j < n and np.linalg.norm(sites[j] - site) >= rules.room_m and all(
                    np.linalg.norm(sites[j] - o) >= rules.room_m for o in others):
                target, at_task = sites[j], j     # the site of its next task
            else:                                 # a standby point, away from the site
                away = pos[q] - site
                norm = np.linalg.norm(away)
                away = away / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
                target, at_task = site + (rules.room_m + rules.standby_m) * away, -1
            depart = busy[q]
            arrival = depart + move(pos[q], target)
            pos[q] = target
            busy[q] = arrival + rules.turnaround_s
            if at_task >= 0:
                prepositioned[q] = (at_task, arrival)
            clear_after = max(clear_after, depart + rules.clear_s)
            moves += 1
        pre = prepositioned.pop(r, None)
        earliest = busy[r]
        if rules.park_lead_s > 0 and np.linalg.norm(pos[r] - homes[r]) <= 1e-3:
            # waits at home until park_lead_s before its installation can start at the
            # earliest (serial: the last one's end; concurrent: the rule's, arrival aside)
            can_start = last_end if not concurrent else _concurrent_start(
                i, start[i - 1] if i else 0.0, sites, strut_ends, end,
                rules.concurrent_separation_m)
            earliest = max(earliest, can_start - rules.park_lead_s)
        if pre is not None and pre[0] == i:
            arrive[i] = pre[1]
        elif np.linalg.norm(pos[r] - site) <= 1e-3:
            arrive[i] = earliest
        else:
            arrive[i] = earliest + move(pos[r], site)
        arrive[i] = max(arrive[i], clear_after)
        if concurrent:
            start[i] = _concurrent_start(i, max(arrive[i], start[i - 1] if i else 0.0),
                                         sites, strut_ends, end, rules.concurrent_separation_m)
        else:
            start[i] = max(arrive[i], last_end)
        end[i] = start[i] + float(install[i])
        last_end = max(last_end, end[i])          # (serial: end[i])
        pos[r] = site
        busy[r] = end[i] + rules.turnaround_s
        upcoming[r] = nxt[i]
        ahead = nxt[i] - (i + 1) if nxt[i] < n else None
        if rules.park_after_installs > 0 and not (
                ahead is not None and ahead + 1 < rules.park_after_installs) and \
                np.linalg.norm(homes[r] - site) > 1e-3:
            home_at = busy[r] + move(site, homes[r])              # back to its depot
            pos[r] = homes[r]
            busy[r] = home_at + rules.turnaround_s
    return ExecutionPrediction(float(last_end), arrive, start, end, moves)


def _concurrent_start(i: int, earliest: float, sites, strut_ends, end, separation_m) -> float:
    """s, the start of installation ``i`` under the concurrent rule: ``earliest`` (its
    arrival, and the previous start), then after the end of every earlier installation
    still in progress then that conflicts with it (:func:`installs_conflict`; as
    ``CellScheduler._install_start``: starts keep sequence order, so only ends matter)."""
    running = np.flatnonzero(end[:i] > earliest + 1e-9)
    if len(running) == 0:
        return earliest
    ends = None if strut_ends is None else strut_ends[running]
    conflict = installs_conflict(sites[running], sites[i], ends,
                                 None if strut_ends is None else strut_ends[i], separation_m)
    return max(earliest, float(end[running][conflict].max(initial=-math.inf)))


#: the surrogate's line fitted by ``bench/time_model.py`` to the 142 transfers the planners
#: committed in in-process paper-case runs (config/cell.yaml, seeds 11-15): flight time
#: = 61.2 s + 1.428 T* (residual rms 115 s: detours round struts and robots vary)
FITTED_OVERHEAD_S = 61.2
FITTED_FACTOR = 1.428


@dataclass(frozen=True)
class ExecutionModel:
    """The prediction of a cell: its planners' surrogate ``cost`` and its coordinator's
    ``rules`` (:meth:`of_cell`)."""

    cost: SurrogateTransferCost
    rules: ExecutionRules

    @classmethod
    def of_cell(cls, planner_options, coordination_options,
                factor: float = FITTED_FACTOR, overhead_s: float = FITTED_OVERHEAD_S,
                clear_s: float = 60.0) -> ExecutionModel:
        """From the planners' :class:`~truss_assembly.core.planning.PlannerOptions` and
        the coordinator's :class:`~truss_assembly.core.coordination.CoordinationOptions`
        (the fitted line by default)."""
        return cls(SurrogateTransferCost.of_planner(planner_options, factor, overhead_s),
                   ExecutionRules.of_coordination(coordination_options, clear_s))

    def predict(self, tasks: Sequence, starts: dict, origin_m=(0.0, 0.0, 0.0),
                free_at_s: dict | None = None, truss=None) -> ExecutionPrediction:
        """:func:`predict_execution` of ``tasks`` (objects with ``robot_id``, ``site``
        (3,) m and ``install_s`` s, in execution order: a sequence's
        :class:`~truss_assembly.core.tasks.Task` list) from ``starts`` (robot id -> (3,)
        m); sites and starts are moved by ``origin_m`` (m) into LVLH (structure frame +
        ``cell.truss_origin_m``). The struts' ends (concurrent strategy) come from the
        tasks' ``strut`` capsules (already LVLH) or, with ``truss``, from its nodes
        (structure frame, moved by ``origin_m``)."""
        origin = np.asarray(origin_m, float)
        ends = None
        if self.rules.concurrent_separation_m is not None and tasks:
            if truss is not None:
                ends = truss.strut_endpoints()[[truss.strut_index(t.strut_id)
                                                for t in tasks]] + origin
            elif all(getattr(t, "strut", None) is not None for t in tasks):
                ends = np.array([[t.strut.a, t.strut.b] for t in tasks])
        return predict_execution(
            [t.robot_id for t in tasks],
            np.array([np.asarray(t.site, float) for t in tasks]).reshape(-1, 3) + origin,
            [float(t.install_s) for t in tasks],
            {int(r): np.asarray(p, float) + origin for r, p in starts.items()},
            self.cost, self.rules, free_at_s, ends)

    def makespan_key(self, starts: dict, origin_m=(0.0, 0.0, 0.0), truss=None):
        """The sequencer's tie-break key (``Sequencer.solve(tie_break=...)``): a result
        -> its predicted makespan (s) by :meth:`predict` from ``starts`` (robot id -> (3,)
        m, structure frame) with ``origin_m`` (m) (``truss``: the struts' ends, for the
        concurrent strategy's node test)."""
        starts = {int(r): np.asarray(p, float) for r, p in starts.items()}

        def key(result) -> float:
            return self.predict(result.tasks, starts, origin_m, truss=truss).makespan_s
        return key
