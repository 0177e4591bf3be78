"""Station-kept holds and installations of :class:`~truss_assembly.core.simulation.Simulation`.

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s; times
in s since the target's periapsis.

:class:`HoldsMixin` is the part of the simulation that flies a robot's holds with the
station keeper (:mod:`~truss_assembly.core.station_keeping`) and gates its installations
on the site tolerance (docs/execution.md):

* a hold of a point starts with a station-keeping plan one check interval after it
  begins, then: a new arc at the end of each arc, and at every dead-band check whose
  estimate is outside the band (and off its arc); every arc's burn and path pass the
  scene's compliance check (eqs. 13, 14); when none does the robot coasts on, and once
  its estimate is out of the band an ``off_station`` event (one, until an arc is flown
  again);
* an installation due while the robot is farther than ``site_tolerance_m`` (true
  position) from its site -- or, with waiting on, while another robot is installing --
  **waits** up to ``install_wait_s`` (never past the robot's next committed action: the
  slack after the installation's scheduled end bounds it), re-checked every check
  interval; the station keeper is sent straight back to the point (a ``return`` arc) when
  the robot is off its site. ``install_waiting`` reports the wait (``miss_m`` = the site
  error then); ``install_started`` comes when it starts (its ``t_s``: the actual start; the
  installation then lasts its full duration, so it ends that much later). If it cannot
  start in time: ``install_refused`` (``strut_id``, ``miss_m``, why) -- the strut is not
  installed and the robot holds where it is, for the coordinator to act on. With
  ``install_wait_s = 0`` the installation is refused at once (as before);
* while installing, the largest true site error is tracked (``install_done.miss_m``); a
  robot that leaves the tolerance interrupts the installation (``install_interrupted``:
  not installed).
"""

from __future__ import annotations

import math

import numpy as np

from truss_assembly.core.simulation_types import (
    _HELD,
    _P_GNC,
    _P_INSTALL_END,
    _P_INSTALL_START,
    Mode,
)


class HoldsMixin:
    """Station keeping and installation gating (module docstring); mixed into
    :class:`~truss_assembly.core.simulation.Simulation`, whose state it uses."""

    # ------------------------------------------------------------ station keeping
    def _start_hold(self, r, t: float, point) -> None:
        """A station-kept hold of ``point`` (3,) begins at ``t``: its first arc one check
        interval later, dead-band checks from then on (ideal holds: nothing to do)."""
        if self._keeper is None:
            return
        r.hold_point = np.array(point, dtype=float)
        r.hold_epoch += 1
        r.hop_until = -math.inf
        r.coast_id += 1
        r.coast = None
        check = self._keeper.options.check_interval_s
        self._push(t + check, _P_GNC, r, "sk_check", r.hold_epoch)
        self._push(t + check, _P_GNC, r, "sk_end", (r.hold_epoch, r.coast_id))

    def _station_keeping_check(self, r, t: float, hold_epoch: int, out: list) -> None:
        """Dead-band check of a station-kept hold (core/station_keeping.py)."""
        if hold_epoch != r.hold_epoch or r.mode not in _HELD:
            return                          # the hold this check belonged to has ended
        x = self._state_at(r, t)
        if r.mode == Mode.ASSEMBLING:
            error = float(np.linalg.norm(x[:3] - r.hold_point))
            r.install_max_error = max(error, r.install_max_error) \
                if math.isfinite(r.install_max_error) else error
            tolerance = self.options.site_tolerance_m
            if tolerance > 0 and error > tolerance:
                strut, r.mode, r.strut = r.strut, Mode.HOLDING, 0
                self.scene.unmark_installed(strut)  # marked at its start: it left with the robot
                out.append(self._event(r, "install_interrupted", x, t=t, strut_id=strut,
                                       miss_m=error,
                                       message=f"installation of strut {strut} interrupted: "
                                               f"robot {error:.3f} m from its site "
                                               f"(tolerance {tolerance} m)"))
        if t >= r.hop_until:
            est = self._dispersions.estimate(r.robot_id, x, t)
            if self._keeper_of(r).outside(est, r.hold_point, t, r.coast):
                self._station_keeping_plan(r, t, x, est, out, report=True)
        self._push(t + self._keeper.options.check_interval_s, _P_GNC, r, "sk_check",
                   r.hold_epoch)

    def _station_keeping_end(self, r, t: float, data, out: list) -> None:
        """A station-keeping arc ends (or a hold's first one is due): fly the next."""
        epoch, coast = data if isinstance(data, tuple) else (data, r.coast_id)
        if epoch == r.hold_epoch and coast == r.coast_id and r.mode in _HELD:
            x = self._state_at(r, t)
            self._station_keeping_plan(r, t, x, self._dispersions.estimate(r.robot_id, x, t),
                                       out)

    def _station_keeping_plan(self, r, t: float, x, est, out: list,
                              force_return: bool = False, report: bool = False) -> None:
        """Fly the next station-keeping arc from the estimate ``est`` (true state ``x``);
        ``force_return``: straight back to the hold point. When no arc is compliant the
        robot coasts on; ``report`` (the estimate is out of its dead band): an
        ``off_station`` event, once until an arc is flown again."""
        keeper = self._keeper_of(r)
        horizon = max(4.0 * keeper.options.hop_time_s, keeper.options.max_coast_s)
        coast, why = keeper.plan(t, est, r.hold_point, self._compliance(r, t, t + horizon),
                                 force_return=force_return)
        r.coast_id += 1
        r.coast = coast
        if coast is None:
            if report and not r.off_station:
                out.append(self._event(r, "off_station", x, t=t, estimate=est, message=why))
                r.off_station = True
            r.hop_until = -math.inf
            return
        r.off_station = False
        for part in coast.burns or (coast.dv,):
            self._fire(r, t, part, "station_keeping", out, estimate=est)
        r.hop_until = coast.t_end_s if coast.kind == "return" else -math.inf
        self._push(coast.t_end_s, _P_GNC, r, "sk_end", (r.hold_epoch, r.coast_id))

    def _keeper_of(self, r):
        """The station keeper of robot ``r``'s hold: at its depot (idle, away from the
        structure) the depot's wider dead band, else the site's."""
        if r.mode == Mode.IDLE and self._depot_keeper is not None:
            return self._depot_keeper
        return self._keeper

    # ------------------------------------------------------------ installations
    def _install_blocker(self, r, x) -> tuple[str, float]:
        """Why robot ``r`` (true state ``x``) cannot start installing now ("" = it can)
        and its true site error (m; NaN without station keeping)."""
        if self._keeper is None:
            return "", float("nan")
        error = float(np.linalg.norm(x[:3] - r.hold_point))
        tolerance = self.options.site_tolerance_m
        if tolerance > 0 and error > tolerance:
            return f"robot {error:.3f} m from its site (tolerance {tolerance} m)", error
        if self.options.install_wait_s > 0:
            busy = [q.robot_id for q in self._robots.values()
                    if q is not r and q.mode == Mode.ASSEMBLING]
            if busy:
                return f"robot {busy[0]} is installing", error
        return "", error

    def _install_start(self, r, t: float, data, out: list) -> None:
        # data: (strut, task, scheduled end, install id); a snapshot of an older version
        # has no end (unknown: a hold then cancels the installation as that version did,
        # never waits forever) and no id
        strut, task, *rest = data
        end = rest[0] if rest else -math.inf
        r.install_end = end
        x = self._state_at(r, t)
        if r.mode not in _HELD:
            out.append(self._event(r, "aborted", x, t=t, strut_id=strut,
                                   message="install not started: robot not holding"))
            return
        why, error = self._install_blocker(r, x)
        if why:
            wait = self._install_wait_bound(r, end)
            if wait <= 0:
                out.append(self._event(r, "install_refused", x, t=t, strut_id=strut,
                                       miss_m=error, message=f"install not started: {why}"))
                return
            duration = end - t if math.isfinite(end) else 0.0
            r.install_wait = (strut, task, duration, t + wait, t)
            out.append(self._event(r, "install_waiting", x, t=t, strut_id=strut,
                                   miss_m=error, message=f"install waits (up to {wait:.0f} "
                                                         f"s): {why}"))
            if "from its site" in why:      # back to the point now, not at the dead band
                est = self._dispersions.estimate(r.robot_id, x, t)
                self._station_keeping_plan(r, t, x, est, out, force_return=True)
            self._push(t + self._keeper.options.check_interval_s, _P_INSTALL_START, r,
                       "install_retry", strut)
            return
        self._begin_install(r, t, x, strut, task, error, out)

    def _install_wait_bound(self, r, end: float) -> float:
        """How long (s) an installation of ``r`` ending at ``end`` may start late: up to
        ``install_wait_s``, and never past the robot's next committed action."""
        wait = self.options.install_wait_s
        if wait <= 0 or not math.isfinite(end):
            return 0.0
        later = [item[0] for item in self._queue
                 if item[3] == r.robot_id and item[4] == r.generation
                 and item[5] in ("depart", "impulse", "install_start") and item[0] >= end]
        return min(wait, min(later) - end) if later else wait

    def _install_retry(self, r, t: float, strut: int, out: list) -> None:
        """A waiting installation re-checks whether it can start."""
        pending = r.install_wait
        if pending is None or pending[0] != strut:
            return
        strut, task, duration, deadline, t_due = pending
        x = self._state_at(r, t)
        if r.mode not in _HELD:
            r.install_wait = None
            return
        why, error = self._install_blocker(r, x)
        if not why:
            r.install_wait = None
            r.install_end = t + duration
            r.busy_until = max(r.busy_until, r.install_end)
            self._push(r.install_end, _P_INSTALL_END, r, "install_end", ("delayed", strut))
            self._begin_install(r, t, x, strut, task, error, out,
                                message=f"started {t - t_due:.0f} s late")
        elif t + self._keeper.options.check_interval_s > deadline + 1e-9:
            r.install_wait = None
            r.busy_until = max(self._t, t)
            out.append(self._event(r, "install_refused", x, t=t, strut_id=strut,
                                   miss_m=error, message=f"install not started after "
                                                         f"waiting {t - t_due:.0f} s: {why}"))
        else:
            self._push(t + self._keeper.options.check_interval_s, _P_INSTALL_START, r,
                       "install_retry", strut)

    def _begin_install(self, r, t: float, x, strut: int, task: int, error: float,
                       out: list, message: str = "") -> None:
        r.install_max_error = error
        r.mode = Mode.ASSEMBLING
        r.strut = strut
        if task >= 0:
            r.task = task
        # the strut is there from its installation's start (the verifier's convention):
        # the robots' own burns -- the installer's station keeping first -- keep their
        # exhaust off it from then on
        self.scene.mark_installed(strut)
        out.append(self._event(r, "install_started", x, t=t, miss_m=error, message=message))

    def _install_end(self, r, t: float, data, out: list) -> None:
        """An installation's end is due (``data``: ``("delayed", strut)`` for the end of a
        late start; otherwise the scheduled end, skipped when the start was late)."""
        delayed = isinstance(data, tuple) and data[0] == "delayed"
        if r.mode != Mode.ASSEMBLING or (not delayed and t < r.install_end - 1e-9):
            return
        if delayed and data[1] != r.strut:
            return
        out.append(self._event(r, "install_done", self._state_at(r, t), t=t,
                               miss_m=r.install_max_error))
        self.scene.mark_installed(r.strut)
        r.mode = Mode.HOLDING
        r.strut = 0


__all__ = ["HoldsMixin"]
