"""What a mission came to: :class:`MissionResult` and the ``summary.json`` task log.

Times in s of sim time; Delta V in m/s as the sum of ``|dv|_1`` (eq. 15).
"""

from __future__ import annotations

from dataclasses import dataclass

from truss_assembly.core.coordination.scheduler import CellScheduler, TaskRecord
from truss_assembly.core.coordination.tracks import Track


# ----------------------------------------------------------------------------- executor
@dataclass
class MissionResult:
    """Outcome of a mission (times s sim time, ΔV m/s as sum of ||dv||_1)."""

    success: bool
    message: str
    records: list[TaskRecord]
    struts_total: int
    min_separation_m: float
    min_obstacle_clearance_m: float
    total_delta_v_mps: float
    makespan_s: float
    tracks: dict[int, Track]

    @property
    def struts_assembled(self) -> int:
        return len(self.records)

    def task_log(self) -> list[dict]:
        """Per strut in execution order: the ``summary.json`` ``task_log`` entries."""
        return [task_log_entry(r) for r in self.records]


def task_log_entry(rec: TaskRecord) -> dict:
    """One ``summary.json`` ``task_log`` entry of a committed task."""
    return {"index": rec.task.index, "strut": rec.task.strut_id, "sve": rec.task.sve_id,
            "robot": rec.task.robot_id, "transfer_start_s": rec.transfer_start_s,
            "arrive_s": rec.arrive_s, "install_start_s": rec.install_start_s,
            "install_end_s": rec.install_end_s, "delta_v_mps": rec.delta_v_mps,
            "decisions": list(rec.decisions)}


def mission_result(s: CellScheduler, struts_total: int, ok: bool, message: str
                   ) -> MissionResult:
    """Summarise a scheduler's committed schedule."""
    sep = s.min_separation_all()[0]
    dv = float(sum(t.plan.trajectory.delta_v_mps for t in s.transfers))
    makespan = (s.last_install_end_s - s.t0_s) if s.records else 0.0
    return MissionResult(ok and len(s.records) == struts_total, message, list(s.records),
                         struts_total, sep, s.min_clearance_all(), dv, makespan,
                         dict(s.tracks))
