"""The one plan type: :class:`Trajectory`, a robot's impulsive transfer.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); states
``[x y z vx vy vz]`` in m and m/s; times in s of sim time (since the target's periapsis).

A planner's answer, a committed transfer on the schedule, what goes to the simulator and
into the bag (``Trajectory.msg`` carries exactly these fields), what the verifier
re-propagates: all are a :class:`Trajectory`. ``impulse_times_s`` / ``impulse_dv`` are
every burn in time order (the departure burn and the final velocity match included);
``sample_times_s`` / ``sample_states`` sample the arc (post-burn at burns). Costs follow
eq. 15: ``delta_v_mps`` = sum of ``|dv|_1``, ``cost_j`` = delta_v + k T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectory"]


def _rows(values, width: int, name: str) -> np.ndarray:
    arr = np.array(values, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, width))
    if arr.ndim == 1 and arr.size % width == 0:
        arr = arr.reshape(-1, width)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"trajectory: {name} must have {width} columns, got {arr.shape}")
    return arr


@dataclass(frozen=True)
class Trajectory:
    """A robot's impulsive transfer (module docstring; ``Trajectory.msg``)."""

    robot_id: int
    t_start_s: float
    t_end_s: float
    start_state: np.ndarray                  # (6,) at t_start_s
    goal_state: np.ndarray                   # (6,) required at t_end_s
    impulse_times_s: np.ndarray              # (N,) s
    impulse_dv: np.ndarray                   # (N, 3) m/s
    sample_times_s: np.ndarray               # (K,) s
    sample_states: np.ndarray                # (K, 6)
    task_index: int = -1                     # the task it serves (-1: none, e.g. making room)
    flight_time_s: float = math.nan          # s; NaN -> t_end_s - t_start_s
    delta_v_mps: float = math.nan            # m/s; NaN -> sum |dv|_1
    delta_v_max_used_mps: float = math.nan   # m/s; NaN -> max |dv|_2
    cost_j: float = math.nan                 # eq. 15; NaN -> delta_v + k T
    k_weight: float = 0.0                    # (m/s)/s, the k of eq. 15
    min_clearance_m: float = math.inf        # m, to the nearest keep-out surface
    feasible: bool = False
    delta_v_ok: bool = False
    collision_free: bool = False
    plume_free: bool = False
    label: str = ""

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)
        put("start_state", np.array(self.start_state, dtype=np.float64).reshape(6))
        put("goal_state", np.array(self.goal_state, dtype=np.float64).reshape(6))
        put("impulse_times_s", np.array(self.impulse_times_s, dtype=np.float64).reshape(-1))
        put("impulse_dv", _rows(self.impulse_dv, 3, "impulse_dv"))
        put("sample_times_s", np.array(self.sample_times_s, dtype=np.float64).reshape(-1))
        put("sample_states", _rows(self.sample_states, 6, "sample_states"))
        if len(self.impulse_times_s) != len(self.impulse_dv):
            raise ValueError("trajectory: impulse_times_s and impulse_dv differ in length")
        if len(self.sample_times_s) != len(self.sample_states):
            raise ValueError("trajectory: sample_times_s and sample_states differ in length")
        put("t_start_s", float(self.t_start_s))
        put("t_end_s", float(self.t_end_s))
        if math.isnan(self.flight_time_s):
            put("flight_time_s", self.t_end_s - self.t_start_s)
        if math.isnan(self.delta_v_mps):
            put("delta_v_mps", float(np.abs(self.impulse_dv).sum()))
        if math.isnan(self.delta_v_max_used_mps):
            put("delta_v_max_used_mps", float(np.linalg.norm(self.impulse_dv, axis=1).max()
                                              if len(self.impulse_dv) else 0.0))
        if math.isnan(self.cost_j):
            put("cost_j", float(self.delta_v_mps + self.k_weight * self.flight_time_s))

    @property
    def impulses(self) -> list[tuple[float, np.ndarray]]:
        """The burns as ``[(t_s, dv (3,))]``."""
        return [(float(t), dv.copy()) for t, dv in zip(self.impulse_times_s, self.impulse_dv)]

    def state_at(self, t) -> np.ndarray:
        """State(s) at sim time(s) ``t`` by linear interpolation of the samples (the KeepOut
        convention); before the first / after the last sample the end state holds.
        Shape ``np.shape(t) + (6,)``. Exact propagation is the simulator's job."""
        t = np.asarray(t, dtype=np.float64)
        if len(self.sample_times_s) == 0:
            return np.where((t >= self.t_end_s)[..., None], self.goal_state, self.start_state)
        return np.stack([np.interp(t, self.sample_times_s, self.sample_states[:, k])
                         for k in range(6)], axis=-1)

    def position_at(self, t) -> np.ndarray:
        """Position(s) (m, LVLH) at sim time(s) ``t``: ``state_at(t)[..., :3]``."""
        return self.state_at(t)[..., :3]

    def to_keep_out(self, radius_m: float, label: str | None = None):
        """The moving keep-out this trajectory is for other robots' planners."""
        from truss_assembly.core.geometry.keepouts import SphereKeepOut

        if len(self.sample_times_s) == 0:
            centers = np.stack([self.start_state[:3], self.goal_state[:3]])
            times = np.array([self.t_start_s, self.t_end_s])
        else:
            centers, times = self.sample_states[:, :3], self.sample_times_s
        return SphereKeepOut(label=label or f"robot_{self.robot_id}", radius_m=radius_m,
                             centers=centers, times=times)

    def for_robot(self, robot_id: int, task_index: int | None = None) -> Trajectory:
        """The same transfer flown by robot ``robot_id`` (another robot's planner planned
        it, e.g. a lost robot's parking) for task ``task_index`` (default unchanged)."""
        from dataclasses import replace

        return replace(self, robot_id=int(robot_id),
                       task_index=self.task_index if task_index is None else int(task_index))

    @classmethod
    def from_plan(cls, result, robot_id: int, task_index: int = -1,
                  label: str = "") -> Trajectory:
        """A :class:`truss_assembly.core.planning.PlanResult` as the shared plan type.

        ``t_start_s`` = the plan's t0, ``t_end_s`` = t0 + flight time (t0 when no plan was
        found, with empty impulse/sample arrays); flags and costs are the planner's. NaN
        costs of a failed plan become 0 (``min_clearance_m`` NaN: +inf, nothing checked)."""
        ok = bool(result.success)
        t0 = float(result.t0) if math.isfinite(result.t0) else 0.0
        flight = (float(result.flight_time_s) if ok and math.isfinite(result.flight_time_s)
                  else 0.0)

        def num(x, fallback=0.0):
            x = float(x)
            return x if math.isfinite(x) else fallback

        start = np.array(result.start, dtype=np.float64).reshape(-1)
        goal = np.array(result.goal, dtype=np.float64).reshape(-1)
        return cls(
            robot_id=int(robot_id), task_index=int(task_index), t_start_s=t0,
            t_end_s=t0 + flight,
            start_state=start if start.shape == (6,) else np.zeros(6),
            goal_state=goal if goal.shape == (6,) else np.zeros(6),
            impulse_times_s=np.asarray(result.impulse_times, dtype=np.float64),
            impulse_dv=np.asarray(result.impulse_dvs, dtype=np.float64).reshape(-1, 3),
            sample_times_s=np.asarray(result.sample_times, dtype=np.float64),
            sample_states=np.asarray(result.sample_states, dtype=np.float64).reshape(-1, 6),
            flight_time_s=flight, delta_v_mps=num(result.delta_v),
            delta_v_max_used_mps=num(result.delta_v_max_used), cost_j=num(result.cost_j),
            k_weight=num(result.k_weight),
            min_clearance_m=num(result.min_clearance_m, math.inf),
            feasible=bool(result.feasible), delta_v_ok=bool(result.delta_v_ok),
            collision_free=bool(result.collision_free), plume_free=bool(result.plume_free),
            label=label)
