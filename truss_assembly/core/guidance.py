"""Closed-loop guidance during a transfer: closed-loop burns and correction burns.

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s, s
since the target's periapsis; burns in m/s (LVLH).

A committed transfer (:class:`GuidedTransfer`) is its start state and its impulses; its
*nominal* trajectory is that plan flown on the linear STM (the planners' model), exactly
what the planner checked for collisions and plumes. The robot flies it closed loop, from
its *estimated* state (navigation, with its errors):

* **at every planned burn** (:meth:`Guidance.at_impulse`) it re-targets the leg that the
  burn starts: a two-impulse solution (``Orbit.two_impulse``) from the estimate to the
  next waypoint (the next planned impulse point, at its time) -- or, for the last burn,
  the goal velocity from the estimated one. What the planned burn lacks is fired with it
  as a ``correction`` burn (two burns at the same instant: the plan's, and the
  correction), and the next planned burn is replaced so the plan continues unchanged
  from the waypoint. So the robot leaves a station-kept hold from wherever its dead band
  left it, moving, and still flies to the plan's first waypoint; a leg's burn errors are
  removed at the next burn. Not done when the predicted miss at the waypoint is below
  ``correction_deadband_m`` (for the last burn: a velocity error below
  ``velocity_deadband_mps``);
* **at checkpoints** ``first_check_s`` after each planned burn (a large burn's 2 %/1 deg
  errors act at once), then every ``correction_interval_s`` (:meth:`Guidance.check`):

  * the position deviation is larger than ``replan_threshold_m`` -> **off plan**: no
    burn, the simulator emits an ``off_plan`` event and the coordinator may ask for a new
    plan from the current state (correcting back to a far-away plan would fly arcs nobody
    has checked for clearance);
  * else the estimate is propagated freely (STM) to the next waypoint and if it misses
    the nominal position there by more than ``correction_deadband_m`` the rest of the leg
    is re-targeted as above (a ``correction`` burn now, the burn at the waypoint
    replaced);
  * no correction within ``min_time_to_go_s`` of the next waypoint (a short arc turns
    navigation noise into large burns) -- except on a leg too short for any regular
    checkpoint, which gets one at its middle when that leaves 10 s or more to go (a 0.2
    m/s burn's 2 % error alone carries the robot 0.4 m off in 100 s), correcting there
    only misses above the dead band scaled by ``min_time_to_go_s`` / time to go (the same
    correction speed);

* every added burn obeys ``delta_v_max_mps`` (eq. 12) -- a correction that would need more
  (now, or at the waypoint) or whose arc is singular is not flown: off plan -- and the
  scene (:mod:`~truss_assembly.core.scene`): a correction burn eq. 14 refuses is fired as
  two compliant burns of the same sum when it can be; one whose exhaust cone (eq. 14, now
  -- split or not -- or the replaced burn at the waypoint, checked as the planner checked
  the one it replaces) or whose arc (eq. 13) is still not compliant is ``blocked``: not
  flown; the simulator tries again ``retry_interval_s`` later (the
  robot has moved, the cone points elsewhere), and when no try is left before the
  waypoint reports the robot ``off_plan`` -- but keeps flying the plan closed loop (it is
  still near it; the next planned burn corrects what it can).

Why dead bands: with navigation errors every estimate differs from the nominal state; a
correction computed from it injects the estimate's velocity error (~1 mm/s) instead of
removing one. Correcting only predicted misses above ``correction_deadband_m`` and above
``nav_deadband_sigmas`` sigmas of what the navigation error alone predicts (it grows with
the time to go: 0.1 m per 100 s at 1 mm/s) keeps the correction delta-v near what the
execution errors actually need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.scene import Compliance

_ARC_SAMPLES = 24          # positions sampled along a correction arc for its clearance
_SHORT_LEG_MIN_GO_S = 10.0  # s, a short leg's middle checkpoint needs this much to go


def _legs(plan: GuidedTransfer) -> list[tuple[float, float]]:
    """The legs (start, end) (s) of a plan: departure or planned burn to the next burn."""
    starts = [plan.t_depart] + [t for t in plan.impulse_times if t > plan.t_depart]
    ends = [t for t in plan.impulse_times if t > plan.t_depart] + [plan.t_arrive]
    return [(a, b) for a, b in zip(starts, ends) if b > a]


@dataclass(frozen=True)
class GuidanceOptions:
    """Correction burns during transfers (module docstring); SI units.

    Attributes:
        enabled: make corrections at all.
        first_check_s: s from the departure to the first checkpoint (soon: the departure
            burn starts from wherever station keeping left the robot, moving).
        correction_interval_s: s between the later checkpoints.
        replan_threshold_m: position deviation (m) from the nominal trajectory above which
            the robot does not correct but reports itself off plan.
        correction_deadband_m: predicted miss (m) at the next waypoint below which no
            correction is made.
        nav_deadband_sigmas: nor below this many sigmas of the miss the navigation error
            alone predicts, per axis ``sqrt(sigma_r^2 + (sigma_v T)^2)`` for a time to go
            T (a correction of a miss the estimate's error makes up injects that error).
        velocity_deadband_mps: at the last burn, an estimated velocity error (m/s) below
            which no correction is added.
        min_time_to_go_s: no checkpoint correction within this many s of the next
            waypoint.
        retry_interval_s: after a correction blocked by the scene, the next try this many
            s later (until ``min_time_to_go_s`` before the waypoint).
        report_blocked_miss_m: a correction still blocked at its last try is reported off
            plan when the predicted miss at the waypoint exceeds this (m); a smaller one is
            left to the next planned burn's closed loop.
        delta_v_max_mps: largest burn (m/s, ||dv||_2, eq. 12; = the planners' limit).
    """

    enabled: bool = False
    first_check_s: float = 20.0
    correction_interval_s: float = 60.0
    replan_threshold_m: float = 2.0
    correction_deadband_m: float = 0.1
    nav_deadband_sigmas: float = 2.0
    velocity_deadband_mps: float = 0.002
    min_time_to_go_s: float = 30.0
    retry_interval_s: float = 10.0
    report_blocked_miss_m: float = 0.5
    delta_v_max_mps: float = 0.5

    def __post_init__(self):
        if not isinstance(self.enabled, (bool, np.bool_)):
            raise ValueError(f"GuidanceOptions.enabled: expected a bool, got {self.enabled!r}")
        for name in ("first_check_s", "correction_interval_s", "replan_threshold_m",
                     "retry_interval_s", "delta_v_max_mps"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"GuidanceOptions.{name}: must be > 0, got {value!r}")
        for name in ("correction_deadband_m", "nav_deadband_sigmas", "velocity_deadband_mps",
                     "min_time_to_go_s", "report_blocked_miss_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"GuidanceOptions.{name}: must be >= 0, got {value!r}")


@dataclass
class GuidedTransfer:
    """A transfer as its robot flies it under guidance: the committed impulses (corrected
    in place), their nominal (STM) trajectory and the checkpoints (LVLH, SI units).

    ``start_state`` (6,) at ``t_depart`` (s), impulses ``impulse_times`` (s, ascending)
    and ``impulse_dvs`` ((3,) m/s each; the guidance replaces entries as it corrects),
    ``t_arrive`` (s), flown by robot ``robot_id``. ``nominal_post[k]`` is the nominal
    state right after impulse k, ``nominal_pre[k]`` right before it (from the plan as
    committed). ``off_plan`` is set once the robot has reported itself off plan (no more
    corrections on this transfer); ``checkpoints`` are its checkpoint times (s).
    """

    t_depart: float
    start_state: np.ndarray
    impulse_times: list[float]
    impulse_dvs: list[np.ndarray]
    t_arrive: float
    task_index: int = -1
    robot_id: int = 0
    nominal_pre: list[np.ndarray] = field(default_factory=list)
    nominal_post: list[np.ndarray] = field(default_factory=list)
    off_plan: bool = False
    checkpoints: list[float] = field(default_factory=list)

    @classmethod
    def from_impulses(cls, t_depart: float, impulses, t_arrive: float,
                      task_index: int = -1) -> GuidedTransfer:
        """A plan of ``impulses`` ((t_s, dv) pairs, ascending) departing at ``t_depart``
        and arriving at ``t_arrive`` (s); its nominal trajectory is set by
        :meth:`fly_nominal` once its start state is known (at the departure)."""
        return cls(float(t_depart), np.full(6, np.nan), [float(t) for t, _ in impulses],
                   [np.array(dv, dtype=float) for _, dv in impulses], float(t_arrive),
                   int(task_index))

    def fly_nominal(self, orbit: Orbit, start_state) -> None:
        """Set the start state (6,) at ``t_depart`` and the nominal trajectory: the planned
        impulses flown on ``orbit``'s STM."""
        self.start_state = np.array(start_state, dtype=float)
        self.nominal_pre, self.nominal_post = [], []
        state, t_state = self.start_state, self.t_depart
        for t_k, dv in zip(self.impulse_times, self.impulse_dvs):
            pre = orbit.propagate(state, t_state, t_k) if t_k != t_state else state.copy()
            post = pre.copy()
            post[3:] += dv
            self.nominal_pre.append(pre)
            self.nominal_post.append(post)
            state, t_state = post, t_k

    def nominal_state(self, orbit: Orbit, t: float) -> np.ndarray:
        """Nominal state (6,) at ``t`` (s; right after a burn at an impulse time)."""
        k = int(np.searchsorted(self.impulse_times, t, side="right")) - 1
        if k < 0:
            return orbit.propagate(self.start_state, self.t_depart, t)
        return orbit.propagate(self.nominal_post[k], self.impulse_times[k], t)

    def next_impulse(self, t: float) -> int | None:
        """Index of the first impulse strictly after ``t`` (s), None when none is left."""
        k = int(np.searchsorted(self.impulse_times, t, side="right"))
        return k if k < len(self.impulse_times) else None


@dataclass(frozen=True)
class GuidanceDecision:
    """What a checkpoint or a planned burn decided (LVLH, SI units).

    ``kind``: ``"none"`` (on track, or too close to the waypoint), ``"correct"`` (fire
    ``dv_now`` now -- at a planned burn: in addition to it -- and, when ``k_next >= 0``,
    replace impulse ``k_next`` by ``dv_next``), ``"blocked"`` (a correction is needed but
    not compliant with the scene: ``reason``) or ``"off_plan"`` (``reason`` says why).
    ``deviation_m``: estimated position minus nominal, now; ``predicted_miss_m``: at the
    next waypoint without a correction, m (for the last burn: the velocity error, m/s;
    NaN if not computed).
    """

    kind: str
    deviation_m: float
    predicted_miss_m: float = float("nan")
    dv_now: np.ndarray | None = None
    k_next: int = -1
    dv_next: np.ndarray | None = None
    reason: str = ""
    burns: tuple = ()

    @property
    def burns_now(self) -> tuple:
        """How ``dv_now`` is fired: itself, or two burns of the same sum that eq. 14
        allows (:meth:`~truss_assembly.core.scene.SceneCheck.split`)."""
        return self.burns or ((self.dv_now,) if self.dv_now is not None else ())


class Guidance:
    """Closed-loop burns and checkpoints of :class:`GuidanceOptions` (module docstring)."""

    def __init__(self, orbit: Orbit, options: GuidanceOptions | None = None,
                 nav_sigmas: tuple[float, float] = (0.0, 0.0)):
        """``nav_sigmas``: the navigation error's per-axis 1 sigma (m, m/s), as the robot's
        filter reports it (the dispersions'; zero without them)."""
        self.orbit = orbit
        self.options = options or GuidanceOptions()
        self.nav_sigmas = (float(nav_sigmas[0]), float(nav_sigmas[1]))

    def _noise_miss(self, time_to_go: float) -> float:
        """m, the predicted miss the navigation error alone makes after ``time_to_go``
        (s): its per-axis 1 sigma sqrt(sigma_r^2 + (sigma_v T)^2) times
        ``nav_deadband_sigmas`` (0: no such dead band)."""
        sigma_r, sigma_v = self.nav_sigmas
        return self.options.nav_deadband_sigmas * math.hypot(sigma_r, sigma_v * time_to_go)

    def checkpoint_times(self, plan: GuidedTransfer) -> list[float]:
        """Checkpoints (s): on each leg -- from the departure or a planned burn to the next
        burn (the arrival's burn at the end) -- the leg's start + ``first_check_s`` + j
        ``correction_interval_s``, j >= 0, before the leg's end minus
        ``min_time_to_go_s``; a leg too short for any (but at least 20 s long) gets one at
        its middle (a large burn's errors grow fastest there). Ascending."""
        opts = self.options
        out: list[float] = []
        for leg_start, leg_end in _legs(plan):
            first = leg_start + opts.first_check_s
            last = leg_end - opts.min_time_to_go_s
            if first >= last:
                if leg_end - leg_start >= 2 * _SHORT_LEG_MIN_GO_S:
                    out.append(0.5 * (leg_start + leg_end))
                continue
            count = int(math.floor((last - first) / opts.correction_interval_s + 1e-9))
            out += [first + j * opts.correction_interval_s for j in range(count + 1)
                    if first + j * opts.correction_interval_s < last]
        return sorted(set(out))

    def check(self, t: float, estimate, plan: GuidedTransfer,
              compliance: Compliance | None = None) -> GuidanceDecision:
        """Decide at checkpoint ``t`` (s) from the estimated state ``estimate`` (6,);
        ``compliance`` checks a correction's arc and burns against the scene (None: not
        checked)."""
        est = np.asarray(estimate, dtype=float)
        opts = self.options
        nominal = plan.nominal_state(self.orbit, t)
        deviation = float(np.linalg.norm(est[:3] - nominal[:3]))
        if deviation > opts.replan_threshold_m:
            return GuidanceDecision("off_plan", deviation,
                                    reason=f"{deviation:.2f} m from the committed trajectory "
                                           f"(threshold {opts.replan_threshold_m} m)")
        k = plan.next_impulse(t)
        if k is None:
            return GuidanceDecision("none", deviation)
        leg_start = plan.impulse_times[k - 1] if k > 0 else plan.t_depart
        time_to_go = plan.impulse_times[k] - t
        if time_to_go < min(opts.min_time_to_go_s,
                            0.5 * (plan.impulse_times[k] - leg_start) - 1e-9):
            return GuidanceDecision("none", deviation)
        free = self.orbit.propagate(est, t, plan.impulse_times[k])
        miss = float(np.linalg.norm(free[:3] - plan.nominal_pre[k][:3]))
        # closer than min_time_to_go_s (a short leg's middle): the same correction speed
        # as the dead band at min_time_to_go_s, not the same miss
        deadband = max(opts.correction_deadband_m * max(1.0, opts.min_time_to_go_s / time_to_go),
                       self._noise_miss(time_to_go))
        if miss <= deadband:
            return GuidanceDecision("none", deviation, miss)
        return self._retarget(t, est, plan, k, np.zeros(3), deviation, miss, compliance)

    def at_impulse(self, t: float, estimate, plan: GuidedTransfer, k: int,
                   compliance: Compliance | None = None) -> GuidanceDecision:
        """The correction to add to planned impulse ``k`` (due at ``t``, s) from the
        estimated state ``estimate`` (6,) just before it (module docstring): ``"correct"``
        (``dv_now`` = the added burn), ``"none"``, ``"blocked"`` or ``"off_plan"``."""
        est = np.asarray(estimate, dtype=float)
        opts = self.options
        command = np.asarray(plan.impulse_dvs[k], dtype=float)
        deviation = float(np.linalg.norm(est[:3] - plan.nominal_pre[k][:3]))
        if k + 1 < len(plan.impulse_times):
            t_next = plan.impulse_times[k + 1]
            after = np.r_[est[:3], est[3:] + command]
            free = self.orbit.propagate(after, t, t_next)
            miss = float(np.linalg.norm(free[:3] - plan.nominal_pre[k + 1][:3]))
            if miss <= max(opts.correction_deadband_m, self._noise_miss(t_next - t)):
                return GuidanceDecision("none", deviation, miss)
            return self._retarget(t, est, plan, k + 1, command, deviation, miss, compliance)
        # the last burn: leave with the goal's velocity
        error = plan.nominal_post[k][3:] - (est[3:] + command)
        miss = float(np.linalg.norm(error))
        if miss <= opts.velocity_deadband_mps:
            return GuidanceDecision("none", deviation, miss)
        if np.linalg.norm(error) > opts.delta_v_max_mps:
            return GuidanceDecision("off_plan", deviation, miss,
                                    reason=f"velocity match needs a {miss:.3f} m/s "
                                           f"correction (limit {opts.delta_v_max_mps} m/s)")
        parts, why = ([error], "") if compliance is None else \
            compliance.split(t, est[:3], error)
        if parts is None:
            return GuidanceDecision("blocked", deviation, miss, reason=why)
        return GuidanceDecision("correct", deviation, miss, dv_now=error, burns=tuple(parts))

    def _retarget(self, t: float, est: np.ndarray, plan: GuidedTransfer, k: int,
                  command: np.ndarray, deviation: float, miss: float,
                  compliance: Compliance | None) -> GuidanceDecision:
        """Correction from ``est`` at ``t`` to waypoint ``k`` (the nominal position before
        impulse ``k``, at its time), ``command`` (3,) being fired now anyway."""
        opts = self.options
        t_k = plan.impulse_times[k]
        waypoint = plan.nominal_pre[k][:3]
        arc = self.orbit.two_impulse(est[:3], est[3:], waypoint, t, t_k - t)
        if bool(arc.singular):
            return GuidanceDecision("off_plan", deviation, miss,
                                    reason=f"correction arc singular: {arc.reason}")
        dv_now = np.asarray(arc.dv_depart, dtype=float) - command
        dv_next = plan.nominal_post[k][3:] - np.asarray(arc.v_arrive, dtype=float)
        worst = max(float(np.linalg.norm(dv_now)), float(np.linalg.norm(dv_next)))
        if worst > opts.delta_v_max_mps:
            return GuidanceDecision("off_plan", deviation, miss,
                                    reason=f"correction needs a {worst:.3f} m/s burn "
                                           f"(limit {opts.delta_v_max_mps} m/s)")
        parts = [dv_now]
        if compliance is not None:
            times = np.linspace(t, t_k, _ARC_SAMPLES)
            start = np.r_[est[:3], arc.v_depart]
            positions = self.orbit.propagate(start, t, times)[:, :3]
            # the burn replaced at the waypoint is checked as the planner checked the one
            # it replaces (no margins: that one is fired from the same errors)
            why = compliance.arc(times, positions) or \
                compliance.burn(t_k, waypoint, dv_next, margins=False)
            if why is None:
                parts, why = compliance.split(t, est[:3], dv_now)
            if parts is None or why:
                return GuidanceDecision("blocked", deviation, miss, reason=why)
        return GuidanceDecision("correct", deviation, miss, dv_now=dv_now, k_next=k,
                                dv_next=dv_next, burns=tuple(parts))


__all__ = ["GuidedTransfer", "Guidance", "GuidanceDecision", "GuidanceOptions"]
