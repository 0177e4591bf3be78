"""The coordinator's reports of a mission: its state file, the action's feedback, the
status topic and the action's result (a mixin of :class:`~truss_assembly.nodes.
coordinator.Coordinator`, whose state it reads).

Frame and units: target LVLH, m, m/s; times in s of sim time.

* **State file** (``coordination.state_file``; ``truss-cell run`` sets
  ``OUT/coordinator_state.json``): written atomically (tmp + rename) when a mission
  starts, at every commit or re-plan and each time the simulator reports an installation
  -- sequence id, installed strut ids in order (the simulator's), the committed tasks,
  lost robots, replans, each robot's last position and mode; a coordinator started while
  it records an unfinished mission resumes it (docs/reliability.md).
* **Feedback**: struts done / total, the current task, its phase, sim time.
* **Status** (``/assembly/status``, every ``status_period_s`` of wall time when something
  changed): phase, installed struts, the active task, Delta-V so far, separation and
  clearance of the committed schedule up to now.
"""

from __future__ import annotations

import json
import math
import os
from typing import TYPE_CHECKING

import numpy as np
from truss_assembly_interfaces.action import ExecuteAssembly
from truss_assembly_interfaces.msg import AssemblyTask

from truss_assembly.core.coordination import TaskRecord
from truss_assembly.core.mission import MissionStopped
from truss_assembly.nodes import conversions as cv

if TYPE_CHECKING:  # the mixin reads the coordinator's mission; no import cycle at run time
    from truss_assembly.nodes.coordinator import _Mission


class MissionReports:
    """State file, feedback, status and result of the coordinator's mission (module
    docstring)."""

    def _save_state(self, m: _Mission | None, phase: str = "executing") -> None:
        """Write the mission state file atomically (tmp + rename); no-op without
        ``coordination.state_file``: sequence id, installed strut ids in order (the
        simulator's), the committed tasks and each robot's last position and mode."""
        if self.state_path is None:
            return
        with self.lock:
            st = m.state if m is not None else None
            data = {
                "phase": phase,
                "sequence_id": st.sequence_id if st else 0,
                "pre_assembled_strut_ids": list(st.pre_assembled) if st else [],
                "lost_robots": list(st.lost) if st else [],
                "replans": list(st.replans) if st else [],
                "late_replans": list(st.late_replans) if st else [],
                "depots": ({str(r): np.asarray(p).tolist()
                            for r, p in st.scheduler.depots.items()} if st else {}),
                "sim_time_s": None if math.isnan(self.now()) else self.now(),
                "installed_strut_ids": list(self.installed),
                "committed": [{"task": r.task.index, "strut": r.task.strut_id,
                               "robot": r.task.robot_id,
                               "install_start_s": r.install_start_s,
                               "install_end_s": r.install_end_s}
                              for r in (st.scheduler.records if st else [])],
                "robots": {str(r): {"position_m": s.state[:3].tolist(), "mode": s.mode}
                           for r, s in self.states.items()},
            }
            tmp = self.state_path + ".tmp"       # under the lock: one writer at a time
            with open(tmp, "w") as f:
                json.dump(data, f, indent=1)
            os.replace(tmp, self.state_path)

    def _load_state(self) -> dict | None:
        """The state file of an unfinished mission, else None."""
        if self.state_path is None or not os.path.exists(self.state_path):
            return None
        try:
            with open(self.state_path) as f:
                data = json.load(f)
        except (OSError, ValueError) as exc:
            self.get_logger().error(f"ignoring unreadable state file {self.state_path}: {exc}")
            return None
        return data if data.get("phase") == "executing" else None

    # ------------------------------------------------------------------ action

    def _active(self, m, now: float) -> tuple[TaskRecord | None, str]:
        """The task being installed at ``now`` (or the next one) and the phase."""
        recs = m.scheduler.records
        for rec in recs:
            if rec.install_end_s > now:
                if rec.install_start_s <= now:
                    return rec, "install"
                if rec.transfer_start_s <= now < rec.arrive_s:
                    return rec, "transfer"
                return rec, "waiting"
        return (recs[-1] if recs else None), "waiting"

    def feedback(self, m, phase: str | None = None) -> None:
        if self._closing:
            raise MissionStopped()
        now = self.now()
        rec, active = self._active(m, now)
        fb = ExecuteAssembly.Feedback()
        target = m.state.target_struts()
        with self.lock:
            fb.struts_done = len([s for s in self.installed if s in target])
        fb.struts_total = len(m.state.tasks)
        if rec is not None:
            fb.current_task = self._task_msg(m, rec)
        fb.phase = phase or active
        fb.sim_time_s = float(now)
        m.goal_handle.publish_feedback(fb)

    def _publish_status(self) -> None:
        """Status every ``status_period_s`` of wall time -- when something changed (sim
        time, phase, installed struts): a paused cell publishes nothing."""
        m = self.mission
        now = self.now()
        if math.isnan(now):
            return
        with self.lock:
            now = self.now()                      # read under the lock: in time order
            key = (now, self.phase, len(self.installed), id(m))
            if key == self._last_status_key:
                return
            self._last_status_key = key
            st = cv.StatusData(t_s=max(now, 0.0), phase=self.phase,
                               # (the mission read under the lock, with the phase: one
                               # starting just now is not reported with the last total)
                               struts_total=(len(self.mission.state.tasks) if self.mission
                                             else self._last_total),
                               assembled_strut_ids=list(self.installed))
            st.total_delta_v_mps = float(sum(s.delta_v_spent_mps for s in self.states.values()))
            if m is not None:
                st.sequence_id = m.state.sequence_id
                rec, phase = self._active(m, now)
                if rec is not None and phase == "install":
                    st.active_task, st.active_strut = rec.task.index, rec.task.strut_id
                    st.active_robot = rec.task.robot_id
                st.min_separation_m = self._separation_so_far(m, now)
                st.min_obstacle_clearance_m = m.scheduler.min_clearance_all(t_to=now)
            elif self.last_result is not None:
                st.min_separation_m = self.last_result.min_separation_m
                st.min_obstacle_clearance_m = self.last_result.min_obstacle_clearance_m
            # published under the lock: two overlapping timer callbacks (reentrant group,
            # a loaded machine) must not publish out of time order
            self.status_pub.publish(cv.status_msg(st))

    def _separation_so_far(self, m, now: float) -> float:
        """m, smallest robot distance of the committed schedule up to ``now``: computed
        over the time since the last call only (the past of a schedule never changes).
        Until the schedule's start time the robots hold where it starts them, so a status
        published at or before it reports their distance there (with one robot it stays
        inf, there is no pair)."""
        s = m.scheduler
        t_from = max(m.sep_t_s, s.t0_s)
        best = m.sep_min_m
        t_to = max(now, s.t0_s)
        if t_to > t_from or not math.isfinite(best):
            best = min(best, s.min_separation_all(t_to, t_from)[0])
            m.sep_t_s, m.sep_min_m = t_to, best
        return best

    def _task_msg(self, m, rec: TaskRecord) -> AssemblyTask:
        src = m.task_data.get(rec.task.index)
        if src is not None:
            return cv.task_msg(src)
        return AssemblyTask(index=rec.task.index, strut_id=rec.task.strut_id,
                            robot_id=rec.task.robot_id, direction=1,
                            site=cv.to_point(rec.task.site))

    def _result(self, ok: bool, message: str, m: _Mission | None) -> ExecuteAssembly.Result:
        res = ExecuteAssembly.Result(success=bool(ok), message=message)
        if m is not None:
            s = m.scheduler
            with self.lock:
                res.struts_assembled = len(m.state.target_struts() & self._installed_set)
                res.total_delta_v_mps = float(sum(st.delta_v_spent_mps
                                                  for st in self.states.values()))
            res.struts_total = len(m.state.tasks)
            res.makespan_s = (float(s.last_install_end_s - m.state.t_start_s)
                              if s.records else 0.0)
            sep = s.min_separation_all()[0]
            res.min_separation_m = float(sep) if math.isfinite(sep) else 0.0
            clear = s.min_clearance_all()
            res.min_obstacle_clearance_m = float(clear) if math.isfinite(clear) else 0.0
        return res

