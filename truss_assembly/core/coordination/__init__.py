"""Coordination of several robots under the paper's serial assembly strategy (pure numpy).

Frame and units: the target's LVLH/Hill frame (x radial outward, y along-track, z orbit
angular momentum), metres, m/s; times are seconds of simulation time since the target's
periapsis passage. A robot state is ``[x, y, z, vx, vy, vz]``.

**Serial assembly strategy** (paper section 1 and 4): the strut installations of a mission
sequence happen one at a time, in the sequence's order. Strut k's installation starts at
``max(install_end[k-1], arrive[k])``; the robot of task k leaves its previous hold point
(depot or the site of its previous strut) as soon as its own previous installation has
ended, so transfers overlap other robots' installations and transfers -- but only when the
inter-robot separation ``min_separation_m`` holds over the whole committed schedule.

**Committed schedule.** Each robot has a *track*: a piecewise-linear position history
(breakpoints = its transfers' sampled states), held constant before the first and after
the last breakpoint. Holding at a site or depot is modelled without drift (station
keeping, zero relative velocity), so the hold between two transfers is the constant piece
between them. Commits only append to a robot's track, and each commit is verified against
every other robot's *whole* track from the departure time on, including the open-ended
hold after the arrival. Invariant: every pair of tracks keeps ``min_separation_m`` at all
times; :func:`min_separation` computes the exact minimum between piecewise-linear tracks.

**Keep-out semantics** (the same in ``KeepOut.msg``, ``Capsule.msg``,
:mod:`truss_assembly.core.geometry` and here): a keep-out's radius is the radius of the
*body* to avoid; the planner keeps its own robot's centre at least ``radius +
robot_radius_m + safety_margin_m`` (plus its sampling pad) from the keep-out's centre or
axis. So obstacles are sent with their body radius and struts with the strut radius;
another robot is sent as a sphere of radius ``min_separation_m - robot_radius_m -
safety_margin_m + keep_out_pad_m`` -- a body grown so that the planner's own body radius
and margin complete the separation: the planner keeps robot centres ``min_separation_m +
keep_out_pad_m`` apart (plus its sampling pad; the exact check below is against
``min_separation_m``). ``robot_radius_m`` and ``safety_margin_m`` are the planners' values
(``robots.*`` of the cell config, one source). The scheduler's verification keeps the
robot *body* (``robot_radius_m``) out of every static keep-out and committed strut.

**Plumes between robots** (eq. 14). The planner checks its own burns against the other
robots it is given, but a robot committed *later* may come to hold inside the exhaust of
a burn committed *earlier*. So every commit is also checked both ways: the new plan's
burns against every other robot's position at the burn time, and every burn the other
robots have committed from the departure on against the new track (exhaust sector of
half-angle ``plume_half_angle_rad`` and length ``plume_length_m`` along ``-dv``, which
must stay ``robot_radius_m`` away from the other robot's centre).

**Decisions** when a candidate transfer fails verification (:class:`CellScheduler`):
1. replan with another seed (the request always carries the other robots' committed
   tracks as moving spherical keep-outs, holding robots as static spheres);
2. delay the departure by ``delay_step_s`` (up to ``max_delays`` times);
3. last resort: depart when every conflicting robot has reached its final hold;
4. a holding robot that blocks the goal site (closer than the separation to it) is first
   moved away by a verified transfer of its own ("evacuation"): to the site of its own
   next task when that site is clear of the goal site and of the other robots (the
   transfer it has to make anyway), else to a standby point near it (straight away from
   the goal site or from the structure, ``standby_distances_m`` beyond the separation
   from the goal site), and only as the last resort to its depot.
5. with ``clear_way_m`` > 0, when all of the above failed: the robots holding within that
   distance of the transfer's way (start-goal line) go to their depots, and the transfer
   is planned once more; failing that, the robot goes via its own depot (out of the
   structure, then in).
A plan that is not verified is never committed; when all options fail the task fails
with a reason.

**Lost robots.** A plan function raises :class:`RobotLost` when a robot can no longer
plan at all (its planner has stayed unreachable, not merely failed one request). The
scheduler is left as it was before the task (callers snapshot/restore around a commit);
:meth:`CellScheduler.retire` then takes the robot out of service: what it has committed
still happens (its commands are with the simulator); then it is *parked* -- sent back to
its depot, away from the structure, on a transfer planned by another robot's planner
(the robots share the dynamics) and verified like any other -- or, when no such plan is
found, it holds where its track ends, an obstacle the others keep away from. It is never
given a task or moved to make room again, and the remaining struts are sequenced again
for the robots left (the sequencer's replan, paper's allowed-set rule with the installed
and committed struts as the assembled part).
:mod:`truss_assembly.core.mission` (the one mission loop) does that, in-process with a
``replan`` function, in the ROS coordinator with the sequencer's ``/assembly/replan``.

**Struts are keep-outs from their installation start** (not from their commit): a
transfer departing at t is planned against the struts whose installation starts before
``t + keep_out_horizon_s`` (a flight is shorter), and verified against every committed
strut over the part of its track from that strut's installation start on, the open-ended
hold at the goal included.

**Parking** (``park_after_installs`` > 0; off in the paper case): a robot whose next
installation is that many tasks away or more flies back to its depot right after
installing (:attr:`TaskRecord.retreat`, sent after the installation), and leaves its depot
at most ``park_lead_s`` before its next installation can start -- idle robots wait
outside the structure instead of inside it, where later struts close them in.

:class:`truss_assembly.core.inprocess.CellExecutor` runs a whole mission in-process with a
plan function (the core planner directly, no ROS); the ROS coordinator drives the same
mission loop (:mod:`truss_assembly.core.mission`) on the same :class:`CellScheduler`.
"""

from truss_assembly.core.coordination.options import (
    COORDINATION_PARAMETERS,
    STRATEGIES,
    CoordinationOptions,
)
from truss_assembly.core.coordination.plans import (
    PlanFunction,
    TransferPlan,
    TransferRequest,
    planner_plan_function,
)
from truss_assembly.core.coordination.result import MissionResult, mission_result, task_log_entry
from truss_assembly.core.coordination.scheduler import (
    CellScheduler,
    CommittedTransfer,
    RobotLost,
    SchedulingError,
    TaskRecord,
)
from truss_assembly.core.coordination.tracks import (
    Track,
    clean_samples,
    min_separation,
    path_clearance,
)
from truss_assembly.core.geometry import (  # (the shared types, for this package's users)
    CapsuleKeepOut,
    SphereKeepOut,
    segment_point_distance,
    segment_segment_distance,
    sphere_keep_outs,
)

__all__ = ["COORDINATION_PARAMETERS", "STRATEGIES", "CoordinationOptions", "PlanFunction",
           "TransferPlan",
           "TransferRequest", "planner_plan_function", "MissionResult", "mission_result",
           "task_log_entry", "CellScheduler", "CommittedTransfer", "RobotLost",
           "SchedulingError", "TaskRecord", "Track", "clean_samples", "min_separation",
           "path_clearance", "CapsuleKeepOut", "SphereKeepOut", "segment_point_distance",
           "segment_segment_distance", "sphere_keep_outs"]
