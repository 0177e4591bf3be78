"""The scheduler's interface to a planner: one transfer request in, one answer out.

Frame and units: LVLH (x radial outward, y along-track, z orbit normal); states
``[x y z vx vy vz]`` in m and m/s; times in s of sim time. The answer carries the plan as
the shared :class:`~truss_assembly.core.trajectory.Trajectory`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.trajectory import Trajectory


# ----------------------------------------------------------------------- plan interface
@dataclass(frozen=True)
class TransferRequest:
    """What the coordinator asks a robot's planner (``PlanTrajectory.srv`` in numpy form).

    States ``[x y z vx vy vz]`` (m, m/s, LVLH) at ``start_time_s`` (s sim time).
    ``keep_outs``: static obstacles and the other robots (moving spheres);
    ``struts``: struts installed or committed, as capsules. ``0`` for a limit = the
    planner's configured value. ``planner_id``: the robot whose planner is asked (0 =
    ``robot_id``'s own; another robot's when a lost robot is parked, see
    :meth:`CellScheduler.retire` -- the robots share the dynamics, a planner plans for
    any of them).
    """

    robot_id: int
    start_state: np.ndarray
    goal_state: np.ndarray
    start_time_s: float
    keep_outs: tuple[SphereKeepOut, ...]
    struts: tuple[CapsuleKeepOut, ...]
    seed: int
    task_index: int = -1
    max_flight_time_s: float = 0.0
    delta_v_max_mps: float = 0.0
    time_budget_s: float = 0.0
    planner_id: int = 0


@dataclass(frozen=True)
class TransferPlan:
    """A planner's answer: ``success`` and, if not, why (``reason``); the plan itself as
    the shared :class:`~truss_assembly.core.trajectory.Trajectory` (None on failure);
    ``planning_time_s`` of wall time."""

    success: bool
    reason: str = ""
    trajectory: Trajectory | None = None
    planning_time_s: float = 0.0


PlanFunction = Callable[[TransferRequest], TransferPlan]


def planner_plan_function(planner) -> PlanFunction:
    """A :data:`PlanFunction` calling a :class:`truss_assembly.core.planning.Planner`
    directly (no ROS): the request's static spheres, moving spheres (other robots) and
    struts become its :class:`~truss_assembly.core.geometry.KeepOuts`, the seed its
    ``np.random.default_rng(seed)``. Used for in-process runs."""
    from truss_assembly.core.geometry import KeepOuts

    def plan(req: TransferRequest) -> TransferPlan:
        keepouts = KeepOuts.build(spheres=req.keep_outs, capsules=req.struts)
        res = planner.plan(req.start_state, req.goal_state, t0=req.start_time_s,
                           keepouts=keepouts, rng=np.random.default_rng(req.seed),
                           time_budget_s=req.time_budget_s or None,
                           t_max_s=req.max_flight_time_s or None,
                           delta_v_max_mps=req.delta_v_max_mps or None)
        if not res.success:
            return TransferPlan(False, res.reason, planning_time_s=res.planning_time_s)
        return TransferPlan(True, "", Trajectory.from_plan(res, req.robot_id, req.task_index),
                            float(res.planning_time_s))

    return plan
