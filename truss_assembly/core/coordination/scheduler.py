"""The committed schedule and the serial-strategy decisions (:class:`CellScheduler`).

Frame and units: LVLH (x radial outward, y along-track, z orbit normal), m, m/s; times in
s of sim time. See the package docstring (:mod:`truss_assembly.core.coordination`) for the
strategy, the keep-out semantics and the fallbacks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from truss_assembly.core.coordination.options import CoordinationOptions
from truss_assembly.core.coordination.plans import PlanFunction, TransferPlan, TransferRequest
from truss_assembly.core.coordination.tracks import (
    Track,
    clean_samples,
    min_separation,
    path_clearance,
)
from truss_assembly.core.geometry import (
    CapsuleKeepOut,
    SphereKeepOut,
    pairwise_segment_distance,
    plume_distance,
    segment_point_distance,
)
from truss_assembly.core.geometry.keepouts import PLUME_SAMPLE_SPACING_M, strut_samples
from truss_assembly.core.tasks import Task, installs_conflict


@dataclass
class CommittedTransfer:
    """A verified transfer on the schedule (``plan.trajectory`` is what the robot flies)."""

    robot_id: int
    task_index: int                   # the task it serves; -1: only making room
    t_start_s: float
    t_end_s: float
    plan: TransferPlan
    min_separation_m: float           # over [t_start, inf) against the other robots
    min_clearance_m: float            # robot body to static keep-outs and committed struts


@dataclass
class TaskRecord:
    """A committed task (times in s of sim time; ``transfer`` None when already at site)."""

    task: Task
    transfer_start_s: float
    arrive_s: float
    install_start_s: float
    install_end_s: float
    delta_v_mps: float
    transfer: CommittedTransfer | None
    evacuations: list[CommittedTransfer] = field(default_factory=list)
    attempts: int = 0
    decisions: list[str] = field(default_factory=list)
    retreat: CommittedTransfer | None = None   # back to the depot after the installation


class SchedulingError(RuntimeError):
    """A task could not be committed: every option failed (``reasons`` lists why)."""

    def __init__(self, task: Task, reasons: list[str]):
        self.task = task
        self.reasons = reasons
        last = "; ".join(reasons[-3:])
        super().__init__(f"task {task.index} (strut {task.strut_id}, robot {task.robot_id}) "
                         f"could not be scheduled after {len(reasons)} attempts: {last}")


class RobotLost(RuntimeError):
    """Raised by a plan function: robot ``robot_id`` cannot plan any more (e.g. its
    planner process has stayed unreachable longer than the coordinator's deadline).
    Unlike a failed plan, trying other seeds or departures cannot help: the robot is
    retired and its remaining tasks go to the others (module docstring)."""

    def __init__(self, robot_id: int, why: str = ""):
        self.robot_id = int(robot_id)
        self.why = why
        super().__init__(f"robot {robot_id} lost" + (f": {why}" if why else ""))


class CellScheduler:
    """The committed schedule plus the serial-strategy decisions (see module docstring).

    ``depots``: robot id -> hold position (m, LVLH) at ``t0_s``; ``static_keep_outs``:
    fixed obstacles; ``struts_installed``: capsules of struts already in place;
    ``homes``: robot id -> depot (m, LVLH) a robot may be sent back to and whose
    neighbourhood stays free (default: ``depots``; differs when a mission resumes with the
    robots held elsewhere, e.g. after a coordinator crash).
    :meth:`commit_task` plans, verifies and commits one task, in sequence order.
    """

    def __init__(self, options: CoordinationOptions, depots: dict[int, Sequence[float]],
                 plan_fn: PlanFunction, t0_s: float = 0.0,
                 static_keep_outs: Sequence[SphereKeepOut] = (),
                 struts_installed: Sequence[CapsuleKeepOut] = (),
                 homes: dict[int, Sequence[float]] | None = None):
        self.options = options
        self.plan_fn = plan_fn
        self.t0_s = float(t0_s)
        starts = {int(r): np.asarray(p, float) for r, p in depots.items()}
        self.depots = dict(starts) if homes is None else \
            {int(r): np.asarray(homes.get(r, starts[r]), float) for r in starts}
        self.tracks: dict[int, Track] = {r: Track.hold(p, t0_s) for r, p in starts.items()}
        self.busy_until: dict[int, float] = {r: self.t0_s for r in self.depots}
        self.static_keep_outs = tuple(static_keep_outs)
        self.struts = list(struts_installed)
        # s sim time from which each strut is in place (its installation start; -inf for
        # struts installed before): transfers ending before it do not meet it
        self.strut_from_s: list[float] = [-math.inf] * len(self.struts)
        self.records: list[TaskRecord] = []
        self.transfers: list[CommittedTransfer] = []
        self.last_install_end_s = self.t0_s
        self._prepositioned: dict[int, CommittedTransfer] = {}  # robot -> move to next site
        self.rejected: list[str] = []       # why planner answers failed verification
        self.lost: set[int] = set()          # retired robots (hold where their tracks end)
        self._proxy: dict[int, int] = {}     # lost robot -> robot whose planner plans it
        self._seed = int(options.base_seed)
        for r, p in starts.items():          # the start must satisfy the invariant
            for q, pq in starts.items():
                if q > r and np.linalg.norm(p - pq) < options.min_separation_m:
                    raise ValueError(f"depots of robots {r} and {q} are "
                                     f"{np.linalg.norm(p - pq):.3f} m apart, less than the "
                                     f"separation {options.min_separation_m} m")

    # -- keep-outs ---------------------------------------------------------------------
    def struts_by(self, t_s: float) -> tuple[CapsuleKeepOut, ...]:
        """The committed struts whose installation starts before ``t_s`` (s sim time):
        what a transfer departing at ``t`` can meet when ``t_s = t + keep_out_horizon_s``
        covers its flight (a strut installed later is not there yet; the verification
        checks every strut from its installation start, the hold included)."""
        return tuple(c for c, t in zip(self.struts, self.strut_from_s) if t < t_s)

    @property
    def robot_keep_out_radius_m(self) -> float:
        """m, radius of the sphere another robot is sent as: ``min_separation_m -
        robot_radius_m - safety_margin_m + keep_out_pad_m`` (the planner adds its own body
        radius and safety margin, see the module docstring), at least 0."""
        o = self.options
        # (with an uncertainty pad p the planner keeps its body margin + p from the
        # sphere, and nominal centres must be separation + 2 p apart: the sphere grows by p)
        return max(0.0, o.min_separation_m - o.robot_radius_m - o.safety_margin_m
                   + o.uncertainty_pad_m
                   + o.keep_out_pad_m)

    @property
    def room_m(self) -> float:
        """m, a holding robot closer than this to a goal site is moved away first, and a
        standby point keeps this distance: ``min_separation_m + 2 keep_out_pad_m`` (the
        planner needs ``min_separation_m + keep_out_pad_m`` at the goal)."""
        return self.padded_separation_m + 2.0 * self.options.keep_out_pad_m

    @property
    def padded_separation_m(self) -> float:
        """m, how far apart the *nominal* tracks are kept: ``min_separation_m`` plus both
        robots' uncertainty pad (``uncertainty_pad_m``, :mod:`truss_assembly.core.
        uncertainty`: each may fly that far off its plan)."""
        return self.options.min_separation_m + 2.0 * self.options.uncertainty_pad_m

    def robot_keep_outs(self, robot_id: int, t_from: float) -> list[SphereKeepOut]:
        """Other robots' committed tracks over ``[t_from, t_from + horizon]`` as spheres of
        radius :attr:`robot_keep_out_radius_m`: static when the robot holds from
        ``t_from`` on, moving otherwise -- sampled up to the end of its track or of the
        horizon, whichever comes first (a keep-out's end centre holds after its last time,
        ``KeepOut.msg``; the horizon should cover a transfer's longest flight time)."""
        radius = self.robot_keep_out_radius_m
        out = []
        t1 = t_from + self.options.keep_out_horizon_s
        for r, tr in sorted(self.tracks.items()):
            if r == robot_id:
                continue
            if tr.t_end <= t_from:
                out.append(SphereKeepOut(f"robot_{r}", radius, tr.final_position[None].copy()))
            else:
                times, pos = tr.window(t_from, min(t1, tr.t_end))   # end centre holds
                out.append(SphereKeepOut(f"robot_{r}", radius, pos, times))
        return out

    def _next_seed(self) -> int:
        self._seed += 1
        return self._seed - 1

    def retire(self, robot_id: int, now_s: float = -math.inf, park: bool = True
               ) -> CommittedTransfer | None:
        """Take robot ``robot_id`` out of service (it can no longer plan): its committed
        track stays, it gets no task and is never moved to make room again
        (:meth:`commit_task` fails a task whose site it blocks). With ``park``, it is
        sent to its depot once its committed work is done (departure no earlier than
        ``now_s + lead_time_s``), on a transfer planned by the lowest-numbered active
        robot's planner (``TransferRequest.planner_id``) and verified and committed like
        any other; returns that transfer (to be sent to the simulator), or None when it
        is already there, no robot is left to plan, or no verified plan was found -- it
        then holds where its track ends, for good. ``KeyError`` for an unknown robot."""
        r = int(robot_id)
        if r not in self.tracks:
            raise KeyError(f"unknown robot {robot_id}")
        self.lost.add(r)
        # robots moved ahead to "their next task's site" were moved for the old sequence;
        # the replan that follows may give them other tasks
        self._prepositioned.clear()
        home = self.depots[r]
        active = self.active_robots
        if not park or not active or \
                np.linalg.norm(self.tracks[r].final_position - home) <= \
                self.options.arrival_tolerance_m:
            return None
        self._proxy[r] = active[0]
        snap = self.snapshot()
        try:
            t_dep = max(self.busy_until[r], now_s + self.options.lead_time_s)
            ct = self._transfer_with_fallbacks(r, home, t_dep, -1, [], [])
        except RobotLost:                    # the proxy's planner is gone as well
            self.restore(snap)
            ct = None
        finally:
            self._proxy.pop(r, None)
        return ct

    @property
    def active_robots(self) -> list[int]:
        """Robot ids still in service, ascending."""
        return sorted(r for r in self.tracks if r not in self.lost)

    # -- verification ------------------------------------------------------------------
    def verify(self, robot_id: int, plan: TransferPlan, start: np.ndarray, goal: np.ndarray,
               t_dep: float) -> tuple[bool, str, float, float, list[int], Track | None,
                                      bool]:
        """Check a plan against the schedule: shape, endpoints, separation from every other
        robot over ``[t_dep, inf)``, clearance of the robot body (``robot_radius_m``) to
        static keep-outs and committed struts.
        Returns ``(ok, reason, min_sep, clearance, conflicting_robots, new_track,
        hold_conflict)``; ``hold_conflict``: every separation conflict happens after the
        arrival, while the robot holds at the goal (another robot's committed track passes
        by later) -- no other plan from the same departure can avoid it."""
        opt = self.options
        traj = plan.trajectory
        if traj is None or len(traj.sample_times_s) < 2:
            return False, "plan has no sampled states", math.nan, math.nan, [], None, False
        times, pos = clean_samples(traj.sample_times_s, traj.sample_states)
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(pos))):
            return False, "plan has non-finite samples", math.nan, math.nan, [], None, False
        if abs(times[0] - t_dep) > 1e-6:
            return (False, f"plan starts at {times[0]:.3f} s, not at {t_dep:.3f} s",
                    math.nan, math.nan, [], None, False)
        if np.linalg.norm(pos[0] - start[:3]) > opt.arrival_tolerance_m:
            return (False, "plan does not start at the robot", math.nan, math.nan, [], None,
                    False)
        miss = float(np.linalg.norm(pos[-1] - goal[:3]))
        if miss > opt.arrival_tolerance_m:
            return (False, f"plan ends {miss:.4f} m from the site", math.nan, math.nan, [],
                    None, False)
        track = self.tracks[robot_id].appended(times, pos)
        closest = {r: min_separation(track, tr, t_dep)
                   for r, tr in self.tracks.items() if r != robot_id}
        seps = {r: d for r, (d, _t) in closest.items()}
        sep = min(seps.values(), default=math.inf)
        need = self.padded_separation_m
        conflicts = [r for r, d in seps.items() if d < need]
        # the closest approach is the first time the separation is broken, or after it
        hold = bool(conflicts) and all(
            min_separation(track, self.tracks[r], t_dep, track.t_end)[0]
            >= need for r in conflicts)
        clear = path_clearance(track, self.static_keep_outs, self.struts, t_dep,
                               self.strut_from_s) - opt.robot_radius_m
        if conflicts:
            return (False, f"separation {sep:.3f} m < {need:.3f} m from robot(s) "
                    f"{conflicts}{' after the arrival' if hold else ''}", sep, clear,
                    conflicts, track, hold)
        plume_gaps = self._plume_gaps(robot_id, plan, track, t_dep)
        # (the other robot may be up to its uncertainty pad off its plan)
        hit = sorted(r for r, g in plume_gaps.items() if g < opt.uncertainty_pad_m)
        if hit:
            return (False, f"plume impingement with robot(s) {hit} (gap "
                    f"{min(plume_gaps[r] for r in hit):.3f} m)", sep, clear, hit, track,
                    False)
        if clear < -opt.clearance_tolerance_m:
            return (False, f"enters a keep-out (clearance {clear:.3f} m)", sep, clear, [],
                    track, False)
        return True, "", sep, clear, [], track, False

    def strut_clear_from(self, strut: CapsuleKeepOut, robot_id: int, after_s: float) -> float:
        """s, the latest time after ``after_s`` at which a committed flight of a robot
        other than ``robot_id`` still needs the space of ``strut`` (-inf: none): its body
        passes within ``robot_radius_m`` (+ the strut's radius and ``uncertainty_pad_m``)
        of the strut's axis, or a burn's exhaust sector reaches the strut (its plume
        samples, as the planners test them, + ``uncertainty_pad_m``). Its installation
        must not start before then: those flights were planned before the strut was
        committed, so without it (its struts_by keep-outs came after) they meet a strut
        that was not in their keep-outs (seen in the concurrent 240-strut block: a robot
        0.16 m into a strut installed across its committed path; in serial, the exhaust
        of a depot trip delayed into the next installation)."""
        opt = self.options
        a = np.asarray(strut.a, float).reshape(1, 3)
        b = np.asarray(strut.b, float).reshape(1, 3)
        need = opt.robot_radius_m + float(strut.radius_m) + opt.uncertainty_pad_m
        latest = -math.inf
        for q, tr in self.tracks.items():
            if q == robot_id or tr.t_end <= after_s:
                continue
            window = tr.clipped(after_s, math.inf)
            if len(window.times) < 2:
                continue
            d = pairwise_segment_distance(window.positions[:-1], window.positions[1:], a, b)
            close = d[:, 0] < need
            if close.any():
                latest = max(latest, float(window.times[1:][close][-1]))
        if opt.plume_length_m <= 0:
            return latest
        _key, points, radii, _owner = strut_samples(a, b, np.array([float(strut.radius_m)]),
                                                    PLUME_SAMPLE_SPACING_M)
        for ct in self.transfers:
            if ct.robot_id == robot_id or ct.t_end_s < after_s:
                continue
            times = np.asarray(ct.plan.trajectory.impulse_times_s, float).reshape(-1)
            dvs = np.asarray(ct.plan.trajectory.impulse_dv, float).reshape(-1, 3)
            keep = (times > after_s) & np.any(dvs != 0.0, axis=1)
            if not keep.any():
                continue
            t = times[keep]
            # (positions there only: the track clipped to its burns, as _plume_gaps does)
            apexes = self.tracks[ct.robot_id].clipped(float(t.min()), float(t.max())).at(t)
            for t_burn, apex, dv in zip(t.tolist(), apexes, dvs[keep]):
                gap = plume_distance(apex, -dv, opt.plume_half_angle_rad, opt.plume_length_m,
                                     points) - radii
                if float(np.min(gap)) < opt.uncertainty_pad_m:
                    latest = max(latest, t_burn)
        return latest

    def site_clear_from(self, site: np.ndarray, robot_id: int) -> float:
        """s, time from which every other robot's committed track stays at least
        :attr:`room_m` from ``site`` (``-inf``: always; ``inf``: a robot holds there for
        good): the end of the last breakpoint interval that comes closer."""
        need = self.room_m
        site = np.asarray(site, float)
        t_clear = -math.inf
        for q, tr in self.tracks.items():
            if q == robot_id:
                continue
            if np.linalg.norm(tr.final_position - site) < need:
                return math.inf
            if len(tr.times) < 2:
                continue
            close = segment_point_distance(tr.positions[:-1], tr.positions[1:], site) < need
            if close.any():
                t_clear = max(t_clear, float(tr.times[1:][close][-1]))
        return t_clear

    def _plume_gaps(self, robot_id: int, plan: TransferPlan, track: Track,
                    t_dep: float) -> dict[int, float]:
        """Least gap (m; < 0: impingement) per other robot between a burn's exhaust sector
        and a robot body, for the new plan's burns and the others' burns from ``t_dep``."""
        opt = self.options
        gaps: dict[int, float] = {}
        if opt.plume_length_m <= 0:
            return gaps

        def gap(apex_track: Track, times, dvs, body_track: Track) -> float:
            times = np.asarray(times, float).reshape(-1)
            dvs = np.asarray(dvs, float).reshape(-1, 3)
            keep = (times >= t_dep - 1e-9) & np.any(dvs != 0.0, axis=1)
            if not keep.any():
                return math.inf
            t = times[keep]
            lo, hi = float(t.min()), float(t.max())    # (positions there only: clipped)
            d = plume_distance(apex_track.clipped(lo, hi).at(t), -dvs[keep],
                               opt.plume_half_angle_rad, opt.plume_length_m,
                               body_track.clipped(lo, hi).at(t))
            return float(np.min(d)) - opt.robot_radius_m

        for r, tr in self.tracks.items():
            if r != robot_id:
                gaps[r] = gap(track, plan.trajectory.impulse_times_s,
                              plan.trajectory.impulse_dv, tr)
        for ct in self.transfers:
            # a transfer's burns lie within its flight: one ended before t_dep has none
            # left to check (skipped: every commit would otherwise walk the whole mission)
            if ct.robot_id != robot_id and ct.t_end_s >= t_dep - 1e-9:
                g = gap(self.tracks[ct.robot_id], ct.plan.trajectory.impulse_times_s,
                        ct.plan.trajectory.impulse_dv,
                        track)
                gaps[ct.robot_id] = min(gaps.get(ct.robot_id, math.inf), g)
        return gaps

    # -- decisions ---------------------------------------------------------------------
    def _try_transfer(self, robot_id: int, goal_pos: np.ndarray, t_dep: float,
                      task_index: int, reasons: list[str]) -> tuple[
                          CommittedTransfer | None, list[int], bool]:
        """Up to ``replan_seeds`` plans departing at ``t_dep``; commit the first verified.
        A planner that ran out of its time budget gets twice the budget on the next seed
        (up to ``time_budget_max_s``). Returns ``(transfer or None, conflicting robots,
        wait)``: on a conflict after the arrival (see :meth:`verify`) or a goal the
        planner finds blocked all along (``goal_in_keepout``: another robot holds near it)
        no other seed is tried -- ``wait`` is then True."""
        start = np.concatenate([self.tracks[robot_id].final_position, np.zeros(3)])
        goal = np.concatenate([goal_pos, np.zeros(3)])
        conflicts: list[int] = []
        budget = self.options.time_budget_s
        for _ in range(self.options.replan_seeds):
            req = TransferRequest(
                robot_id=robot_id, start_state=start, goal_state=goal, start_time_s=t_dep,
                keep_outs=tuple(self.static_keep_outs) + tuple(
                    self.robot_keep_outs(robot_id, t_dep)),
                struts=self.struts_by(t_dep + self.options.keep_out_horizon_s),
                seed=self._next_seed(), task_index=task_index,
                max_flight_time_s=self.options.max_flight_time_s,
                delta_v_max_mps=self.options.delta_v_max_mps,
                time_budget_s=budget, planner_id=self._proxy.get(robot_id, 0))
            plan = self.plan_fn(req)
            if not plan.success:
                reasons.append(f"t={t_dep:.1f}s seed={req.seed}: planner: {plan.reason}")
                if plan.reason.startswith("budget_exhausted") and budget > 0:
                    budget = max(budget, min(2.0 * budget, self.options.time_budget_max_s))
                if plan.reason.startswith("goal_in_keepout"):
                    return None, conflicts, True
                continue
            ok, why, sep, clear, conf, track, hold = self.verify(robot_id, plan, start, goal,
                                                                 t_dep)
            if not ok:
                reasons.append(f"t={t_dep:.1f}s seed={req.seed}: {why}")
                self.rejected.append(f"robot {robot_id} task {task_index} t={t_dep:.1f}s: {why}")
                conflicts = sorted(set(conflicts) | set(conf))
                if hold:
                    return None, conflicts, True
                continue
            self.tracks[robot_id] = track
            ct = CommittedTransfer(robot_id, task_index, t_dep, float(track.t_end), plan,
                                   sep, clear)
            self.transfers.append(ct)
            self.busy_until[robot_id] = ct.t_end_s + self.options.turnaround_s
            return ct, conflicts, False
        return None, conflicts, False

    def _transfer_with_fallbacks(self, robot_id: int, goal_pos: np.ndarray, t_ready: float,
                                 task_index: int, reasons: list[str],
                                 decisions: list[str]) -> CommittedTransfer | None:
        opt = self.options
        conflicts: set[int] = set()
        tried: list[float] = []
        for k in range(opt.max_delays + 1):
            t_dep = t_ready + k * opt.delay_step_s
            tried.append(t_dep)
            ct, conf, hold = self._try_transfer(robot_id, goal_pos, t_dep, task_index,
                                                reasons)
            if ct is not None:
                if k:
                    decisions.append(f"delayed departure by {k * opt.delay_step_s:.1f} s")
                return ct
            conflicts |= set(conf)
            if hold:       # another robot is at or passes the goal later: wait for it
                t_clear = self.site_clear_from(goal_pos, robot_id)
                if conf or not math.isfinite(t_clear) or t_clear <= t_dep:
                    break
                t_dep = t_clear                    # the goal was blocked: leave when clear
                tried.append(t_dep)
                ct, conf, _ = self._try_transfer(robot_id, goal_pos, t_dep, task_index,
                                                 reasons)
                if ct is not None:
                    decisions.append(f"waited for the site to clear (departure {t_dep:.1f} s)")
                    return ct
                conflicts |= set(conf)
                break
        if conflicts:  # last resort: depart once every conflicting robot holds for good
            t_dep = max([t_ready] + [self.tracks[r].t_end for r in conflicts])
            if np.min(np.abs(np.asarray(tried) - t_dep)) > 1e-6:
                ct, _, _ = self._try_transfer(robot_id, goal_pos, t_dep, task_index, reasons)
                if ct is not None:
                    decisions.append(f"waited for robot(s) {sorted(conflicts)} to hold "
                                     f"(departure {t_dep:.1f} s)")
                    return ct
        return None

    def _standby_targets(self, q: int, r: int, site: np.ndarray,
                         upcoming: Sequence[Task]) -> list[tuple[str, np.ndarray, int]]:
        """Where holding robot ``q`` may go to make room at ``site`` for robot ``r``:
        ``(label, position, task_index)`` candidates in order of preference (module
        docstring; ``task_index`` is the next task's when the target is its site, else -1).
        Each is at least :attr:`room_m` from ``site`` and from the other robots' final
        positions, its body clear of the static keep-outs and struts
        by ``keep_out_pad_m``; the depot is always the last candidate."""
        opt = self.options
        need = self.room_m
        p_q = self.tracks[q].final_position
        others = [tr.final_position for k, tr in self.tracks.items() if k not in (q, r)]

        def free(p: np.ndarray) -> bool:
            if np.linalg.norm(p - site) < need or any(
                    np.linalg.norm(p - o) < need for o in others):
                return False
            clear = path_clearance(Track.hold(p), self.static_keep_outs, self.struts)
            return clear - opt.robot_radius_m >= opt.keep_out_pad_m

        out: list[tuple[str, np.ndarray, int]] = []
        nxt = next((t for t in upcoming if int(t.robot_id) == q), None)
        if nxt is not None and free(np.asarray(nxt.site, float)):
            out.append((f"the site of its next task {nxt.index}", np.asarray(nxt.site, float),
                        int(nxt.index)))
        mids = [0.5 * (c.a + c.b) for c in self.struts]
        centre = np.mean(mids, axis=0) if mids else site
        dirs = []
        for v in (p_q - site, p_q - centre):
            n = np.linalg.norm(v)
            if n > 1e-9:
                dirs.append(v / n)
        if len(dirs) == 2 and np.linalg.norm(dirs[0] + dirs[1]) > 1e-9:
            dirs.insert(1, (dirs[0] + dirs[1]) / np.linalg.norm(dirs[0] + dirs[1]))
        for extra in opt.standby_distances_m:
            for u in dirs:
                p = site + (need + extra) * u
                if free(p):
                    out.append(("a standby point", p, -1))
                    break
            if len(out) >= 3:
                break
        out.append(("its depot", self.depots[q], -1))
        return out

    def free_from(self, robot_id: int, task: Task | None = None) -> float:
        """s, the earliest sim time robot ``robot_id`` can depart for ``task`` (None: for
        any next task): the end of its schedule -- for a robot parked at its depot (with
        ``park_lead_s``), not before ``park_lead_s`` ahead of the earliest start the
        strategy allows the installation (serial: the last installation's end; concurrent,
        for any task: the last start, as starts keep sequence order)."""
        opt = self.options
        t = self.busy_until[robot_id]
        if opt.park_lead_s > 0 and np.linalg.norm(
                self.tracks[robot_id].final_position - self.depots[robot_id]) \
                <= opt.arrival_tolerance_m:
            if task is not None:
                start = self._install_start(task, np.asarray(task.site, float), -math.inf)
            elif opt.strategy == "serial":
                start = self.last_install_end_s
            else:
                start = self.records[-1].install_start_s if self.records else self.t0_s
            t = max(t, start - opt.park_lead_s)
        return t

    def commit_task(self, task: Task, now_s: float = -math.inf,
                    upcoming: Sequence[Task] = ()) -> TaskRecord:
        """Plan, verify and commit ``task`` (the next one in sequence order).

        ``now_s``: current sim time (s); departures are never earlier than
        ``now_s + lead_time_s``. ``upcoming``: the tasks after this one, in order (a robot
        that has to make room goes to its next task's site when it can). Raises
        :class:`SchedulingError` when every option fails.
        """
        opt = self.options
        r = int(task.robot_id)
        if r not in self.tracks:
            raise SchedulingError(task, [f"unknown robot {r}"])
        if r in self.lost:
            raise SchedulingError(task, [f"robot {r} is lost (retired)"])
        site = np.asarray(task.site, float)
        reasons: list[str] = []
        decisions: list[str] = []
        evacuations: list[CommittedTransfer] = []
        earliest = max(self.free_from(r, task), now_s + opt.lead_time_s)
        # Make room: move holding robots that sit within the separation of the goal site.
        for q, tr in sorted(self.tracks.items()):
            if q == r or np.linalg.norm(tr.final_position - site) >= self.room_m:
                continue
            if q in self.lost:
                raise SchedulingError(task, [f"site of strut {task.strut_id} is within "
                                             f"{self.room_m:.2f} m of lost robot {q}, which "
                                             f"holds there for good"])
            if np.linalg.norm(self.depots[q] - site) < opt.min_separation_m:
                raise SchedulingError(task, [f"site of strut {task.strut_id} is within the "
                                             f"separation of robot {q}'s depot"])
            t_q = max(self.busy_until[q], now_s + opt.lead_time_s)
            ev = None
            for label, target, index in self._standby_targets(q, r, site, upcoming):
                ev = self._transfer_with_fallbacks(q, target, t_q, index, reasons, decisions)
                if ev is not None:
                    if index >= 0:
                        self._prepositioned[q] = ev
                    decisions.append(f"moved robot {q} to {label} ({ev.t_start_s:.1f} s)")
                    break
            if ev is None:
                raise SchedulingError(task, reasons + [f"could not move robot {q} away"])
            evacuations.append(ev)
        pre = self._prepositioned.pop(r, None)
        if np.linalg.norm(self.tracks[r].final_position - site) <= opt.arrival_tolerance_m:
            ct = None
            t_dep = arrive = max(earliest, self.tracks[r].t_end)
            if pre is not None and pre.task_index == task.index:   # moved here earlier
                t_dep, arrive = pre.t_start_s, pre.t_end_s
        else:
            ct = self._transfer_with_fallbacks(r, site, earliest, task.index, reasons,
                                               decisions)
            if ct is None and opt.clear_way_m > 0:
                moved = self._clear_the_way(r, site, now_s, reasons, decisions)
                evacuations.extend(moved)
                if moved:
                    ct = self._transfer_with_fallbacks(r, site, earliest, task.index,
                                                       reasons, decisions)
                home = self.depots[r]
                if ct is None and np.linalg.norm(
                        self.tracks[r].final_position - home) > opt.arrival_tolerance_m:
                    # the way through the structure is shut: out to the depot, then in
                    leg = self._transfer_with_fallbacks(r, home, earliest, -1, reasons,
                                                        decisions)
                    if leg is not None:
                        evacuations.append(leg)
                        decisions.append(f"robot {r} goes via its depot "
                                         f"({leg.t_start_s:.1f} s)")
                        ct = self._transfer_with_fallbacks(r, site, self.busy_until[r],
                                                           task.index, reasons, decisions)
            if ct is None:
                raise SchedulingError(task, reasons)
            t_dep, arrive = ct.t_start_s, ct.t_end_s
        ready = arrive
        if task.strut is not None:         # flights committed before need its space
            ready = max(arrive, self.strut_clear_from(task.strut, r, arrive))
            if ready > arrive:
                decisions.append(f"strut {task.strut_id} waits until {ready:.1f} s: an "
                                 "earlier flight passes or burns there")
        start = self._install_start(task, site, ready)
        end = start + float(task.install_s)
        self.last_install_end_s = max(self.last_install_end_s, end)
        self.busy_until[r] = end + opt.turnaround_s
        if task.strut is not None:
            self.struts.append(task.strut)
            self.strut_from_s.append(start)
        dv = ct.plan.trajectory.delta_v_mps if ct else (
            pre.plan.trajectory.delta_v_mps if pre is not None and pre.task_index == task.index
            else 0.0)
        retreat = self._park(r, site, end, task.index, upcoming, decisions)
        rec = TaskRecord(task, t_dep, arrive, start, end, float(dv), ct, evacuations,
                         attempts=len(reasons) + 1, decisions=decisions, retreat=retreat)
        self.records.append(rec)
        return rec

    def _clear_the_way(self, r: int, site: np.ndarray, now_s: float, reasons: list[str],
                       decisions: list[str]) -> list[CommittedTransfer]:
        """Send the robots holding within ``clear_way_m`` of robot ``r``'s way (the line
        from its final position to ``site``) to their depots; the transfers made."""
        opt = self.options
        start = self.tracks[r].final_position
        moved = []
        for q, tr in sorted(self.tracks.items()):
            home = self.depots[q]
            if q == r or np.linalg.norm(tr.final_position - home) <= opt.arrival_tolerance_m:
                continue
            if float(segment_point_distance(start, site, tr.final_position)) > opt.clear_way_m:
                continue
            t_q = max(self.busy_until[q], now_s + opt.lead_time_s)
            ev = self._transfer_with_fallbacks(q, home, t_q, -1, reasons, decisions)
            if ev is not None:
                self._prepositioned.pop(q, None)
                decisions.append(f"sent robot {q} to its depot to clear the way "
                                 f"({ev.t_start_s:.1f} s)")
                moved.append(ev)
        return moved

    def _park(self, r: int, site: np.ndarray, end: float, index: int,
              upcoming: Sequence[Task], decisions: list[str]) -> CommittedTransfer | None:
        """Robot ``r`` just installed at ``site`` (ending at ``end`` s): back to its depot
        when its next installation is ``park_after_installs`` or more tasks away
        (:class:`CoordinationOptions`); None when it stays."""
        opt = self.options
        if opt.park_after_installs <= 0:
            return None
        ahead = next((j for j, t in enumerate(upcoming) if int(t.robot_id) == r), None)
        if ahead is not None and ahead + 1 < opt.park_after_installs:
            return None
        home = self.depots[r]
        if np.linalg.norm(home - site) <= opt.arrival_tolerance_m:
            return None
        why: list[str] = []
        ct = self._transfer_with_fallbacks(r, home, self.busy_until[r], -1, why, decisions)
        if ct is None:
            decisions.append(f"robot {r} holds at the site of task {index}: no plan to its "
                             f"depot ({why[-1] if why else 'no attempt'})")
            return None
        decisions.append(f"robot {r} back to its depot after task {index} "
                         f"({ct.t_start_s:.1f} s)")
        return ct

    def _install_start(self, task: Task, site: np.ndarray, arrive: float) -> float:
        """s, when ``task``'s installation can start once its robot is there (``arrive``).

        Serial (the paper's strategy): after the previous installation's end. Concurrent
        (``strategy``): in sequence order of starts (never before the previous one), and
        overlapping another installation only when the two sites are at least
        ``concurrent_separation_m`` apart and the struts share no node -- otherwise after
        the end of every installation it conflicts with. (The exhausts of the burns made
        meanwhile are checked against every robot's body, installing ones included, by
        the plume checks of each commit.)"""
        opt = self.options
        if opt.strategy == "serial":
            return max(arrive, self.last_install_end_s)
        start = max(arrive, self.records[-1].install_start_s if self.records else self.t0_s)
        duration = float(task.install_s)
        while True:
            blocking = [rec.install_end_s for rec in self.records
                        if rec.install_end_s > start + 1e-9
                        and rec.install_start_s < start + duration - 1e-9
                        and not self._may_overlap(rec.task, task, site)]
            if not blocking:
                return start
            start = max(blocking)

    def _may_overlap(self, other: Task, task: Task, site: np.ndarray) -> bool:
        """Whether ``other``'s installation may go on while ``task``'s does (concurrent
        strategy): sites far enough apart, no node in common."""
        a, b = other.strut, task.strut
        known = a is not None and b is not None
        return not bool(installs_conflict(
            np.asarray(other.site, float), site, np.array([a.a, a.b]) if known else None,
            np.array([b.a, b.b]) if known else None, self.options.concurrent_separation_m))

    # -- rollback ------------------------------------------------------------------------
    def snapshot(self) -> tuple:
        """The schedule's state, for :meth:`restore` (e.g. when a commit turned out stale
        because planning took longer than the lead time)."""
        return (dict(self.tracks), dict(self.busy_until), list(self.struts),
                len(self.records), len(self.transfers), self.last_install_end_s,
                dict(self._prepositioned), list(self.strut_from_s))

    def restore(self, snap: tuple) -> None:
        """Undo every commit made since ``snap`` was taken (seeds keep counting up)."""
        tracks, busy, struts, n_rec, n_tr, last, pre, from_s = snap
        self.tracks, self.busy_until, self.struts = dict(tracks), dict(busy), list(struts)
        self.strut_from_s = list(from_s)
        self._prepositioned = dict(pre)
        del self.records[n_rec:]
        del self.transfers[n_tr:]
        self.last_install_end_s = last

    # -- whole-schedule measures ---------------------------------------------------------
    def min_separation_all(self, t_to: float = math.inf, t_from: float | None = None
                           ) -> tuple[float, tuple[int, int], float]:
        """Smallest inter-robot distance over the committed schedule from ``t_from``
        (default its start) up to ``t_to`` (s): ``(distance_m, (robot_a, robot_b),
        time_s)``; inf with fewer than two robots."""
        best = (math.inf, (0, 0), math.nan)
        t_from = self.t0_s if t_from is None else t_from
        ids = sorted(self.tracks)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                d, t = min_separation(self.tracks[a], self.tracks[b], t_from, t_to)
                if d < best[0]:
                    best = (d, (a, b), t)
        return best

    def min_clearance_all(self, t_to: float = math.inf) -> float:
        """Smallest distance (m) of the robot body on the committed transfers departing by
        ``t_to`` (s) to the static keep-outs and the struts committed before them (the
        planner's constraint set)."""
        return min((t.min_clearance_m for t in self.transfers if t.t_start_s <= t_to),
                   default=math.inf)
