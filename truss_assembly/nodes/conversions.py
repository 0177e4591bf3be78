"""Message <-> ndarray / core-object conversions, topic names and QoS of the cell graph.

Every node and tool of the project converts ROS messages here, nowhere else. Frames and
units: positions in m and velocities in m/s in the target's LVLH frame (x radial outward,
y along-track, z orbit angular momentum), states ``[x, y, z, vx, vy, vz]``; times in s of
simulation time = s since the target's periapsis passage (the value carried by ``/clock``
and by every header stamp of the cell).

API (stable; additions only)
----------------------------
Graph constants
    ``TOPIC_TRUSS`` ``/truss/model`` (Truss, latched), ``TOPIC_SEQUENCE``
    ``/assembly/sequence`` (MissionSequence, latched), ``TOPIC_STATUS`` ``/assembly/status``,
    ``TOPIC_INSTALLED`` ``/simulator/installed`` (AssemblyStatus, latched; the simulator's
    ground truth of installations), ``TOPIC_CLOCK`` ``/clock``, ``SERVICE_REPLAN``
    ``/assembly/replan``, ``SERVICE_COMMAND`` ``/simulator/command``, ``ACTION_EXECUTE``
    ``/assembly/execute``; ``robot_ns(i)`` ``/robot_<i>``, ``robot_topic(i, leaf)``
    e.g. ``robot_topic(2, "odom")`` = ``/robot_2/odom`` (leaves ``odom``, ``state``,
    ``trajectory``, ``path``, ``plan_trajectory``); ``robot_frame(i)`` ``robot_<i>``;
    ``FRAME_LVLH`` ``lvlh``.
QoS
    ``latched_qos()`` reliable, transient-local, keep-last 1 (truss, sequence, installed);
    ``reliable_qos(depth=10)`` reliable volatile (commands, status, states, trajectories);
    ``clock_qos()`` the ``/clock`` profile (best effort is not used: reliable, depth 1).
Time
    ``to_stamp(t_s) -> builtin_interfaces/Time`` (t_s >= 0), ``from_stamp(stamp) -> float``,
    ``make_header(t_s, frame_id="lvlh")``, ``clock_msg(t_s)``.
Geometry
    ``to_point(xyz)``, ``from_point(p) -> (3,)``, ``to_points(arr (N,3)) -> list[Point]``,
    ``from_points(pts) -> (N,3)``, ``to_vector3(xyz)``, ``from_vector3(v) -> (3,)``,
    ``state_array(x, name="state") -> (6,)`` (checks shape and finiteness).
Robots
    ``odometry_msg(robot_id, t_s, state) -> nav_msgs/Odometry`` (frame ``lvlh``, child
    ``robot_<i>``, identity orientation, so the twist is the LVLH velocity);
    ``odometry_state(msg) -> (t_s, state (6,))``;
    ``RobotStateData`` + ``robot_state_msg(data)`` / ``robot_state_from_msg(msg)``.
Keep-outs and struts
    the core's one keep-out family (:mod:`truss_assembly.core.geometry.keepouts`):
    ``keep_out_msg(SphereKeepOut)`` / ``keep_out_from_msg(msg)``, ``capsule_msg(
    CapsuleKeepOut)`` / ``capsule_from_msg(msg)``; ``capsules_to_arrays(capsules) ->
    (A (N,3), B (N,3), radius (N,))``.
Impulses and trajectories
    ``impulses_to_msgs(times (N,), dvs (N,3))`` / ``impulses_from_msgs(msgs) -> (times, dvs)``;
    the core's one plan type :class:`truss_assembly.core.trajectory.Trajectory`:
    ``trajectory_msg(trajectory, t_stamp_s=None)`` / ``trajectory_from_msg(msg)``;
    ``path_msg(data) -> nav_msgs/Path`` (one PoseStamped per sample).
Planning service
    ``PlanRequestData`` + ``plan_request(data) -> PlanTrajectory.Request`` /
    ``plan_request_from_msg(req) -> PlanRequestData``.
Simulator commands
    ``transfer_command(robot_id, trajectory_msg, task_index=-1)``,
    ``install_command(robot_id, strut_id, start_time_s, duration_s, task_index=-1)``,
    ``hold_command(robot_id)`` -> ``CommandRobot.Request``.
Truss and sequence
    ``TrussData`` (LVLH arrays: node ids/positions, strut ids/end nodes/sites, radius, SVEs,
    crew; ``strut_endpoints(ids)``, ``site_of(id)``, ``capsules(ids)``); ``SveData``;
    ``truss_msg(data)`` / ``truss_from_msg(msg)``;
    ``task_msg(Task)`` / ``task_from_msg(msg)`` (the core's one task type,
    :class:`truss_assembly.core.tasks.Task`), ``SequenceData``; ``sequence_msg(data)`` /
    ``sequence_from_msg(msg)``.
Status
    ``StatusData`` + ``status_msg(data)`` / ``status_from_msg(msg)`` (AssemblyStatus).
Core adapters (added as the core modules land; they import the core lazily, so this
module imports without them): ``truss_data_from_core``, ``sequence_data_from_core``,
``keep_outs_to_core`` -- see each docstring.

Arrays passed in are copied into messages; arrays returned are fresh ``float64`` /
``int64`` numpy arrays. Conversions raise ``ValueError`` (with the field name) on wrong
shapes or non-finite values where a message must carry finite numbers; they never clamp.
"""

from __future__ import annotations

import array
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped, Vector3
from nav_msgs.msg import Odometry, Path
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
from truss_assembly_interfaces.msg import (
    AssemblyStatus,
    AssemblyTask,
    Capsule,
    Impulse,
    KeepOut,
    MissionSequence,
    RobotState,
    Sve,
    Trajectory,
    Truss,
)
from truss_assembly_interfaces.srv import CommandRobot, PlanTrajectory

from truss_assembly.core.geometry.keepouts import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.tasks import Task
from truss_assembly.core.trajectory import Trajectory as CoreTrajectory

# --------------------------------------------------------------------------- graph names
FRAME_LVLH = "lvlh"
TOPIC_TRUSS = "/truss/model"
TOPIC_SEQUENCE = "/assembly/sequence"
TOPIC_STATUS = "/assembly/status"
TOPIC_INSTALLED = "/simulator/installed"
TOPIC_CLOCK = "/clock"
TOPIC_CLOCK_LIMIT = "/coordinator/clock_limit"
SERVICE_REPLAN = "/assembly/replan"
SERVICE_COMMAND = "/simulator/command"
ACTION_EXECUTE = "/assembly/execute"


def robot_ns(robot_id: int) -> str:
    """Namespace of robot ``robot_id`` (numbered from 1): ``/robot_<i>``."""
    if int(robot_id) < 1:
        raise ValueError(f"robot_id: robots are numbered from 1, got {robot_id}")
    return f"/robot_{int(robot_id)}"


def robot_topic(robot_id: int, leaf: str) -> str:
    """``/robot_<i>/<leaf>``: odom, state, trajectory, path, plan_trajectory."""
    return f"{robot_ns(robot_id)}/{leaf}"


def robot_frame(robot_id: int) -> str:
    """Child frame id of robot ``robot_id`` in odometry: ``robot_<i>``."""
    return robot_ns(robot_id)[1:]


# --------------------------------------------------------------------------- QoS
def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local, keep-last ``depth`` (1: late joiners get the last message;
    more: a publisher of back-to-back messages keeps them for a slow reader too)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reliable_qos(depth: int = 10) -> QoSProfile:
    """Reliable, volatile, keep-last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def clock_qos() -> QoSProfile:
    """Subscription profile of ``/clock``: reliable, volatile, depth 1 (only the latest
    matters; rclpy's time source accepts it)."""
    return reliable_qos(1)


def clock_pub_qos() -> QoSProfile:
    """Publisher profile of ``/clock``: reliable, volatile, depth 100 -- a reliable writer
    drops what falls out of its history before a slow reader (a recorder) acknowledged
    it, so the simulator keeps 100 ticks for the readers that want every one."""
    return reliable_qos(100)


# --------------------------------------------------------------------------- time
def to_stamp(t_s: float) -> Time:
    """Sim time ``t_s`` (s since target periapsis, >= 0, finite) -> builtin_interfaces/Time."""
    t = float(t_s)
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"t_s: a stamp needs a finite time >= 0 s, got {t_s!r}")
    sec = math.floor(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nanosec)


def from_stamp(stamp: Time) -> float:
    """builtin_interfaces/Time -> s (float)."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def make_header(t_s: float, frame_id: str = FRAME_LVLH) -> Header:
    """std_msgs/Header stamped at sim time ``t_s`` in ``frame_id`` (default ``lvlh``)."""
    return Header(stamp=to_stamp(t_s), frame_id=frame_id)


def clock_msg(t_s: float) -> Clock:
    """rosgraph_msgs/Clock carrying sim time ``t_s``."""
    return Clock(clock=to_stamp(t_s))


# --------------------------------------------------------------------------- geometry
def _finite(values: np.ndarray, name: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name}: values must be finite, got {values.tolist()!r}")
    return values


def _vec(x, n: int, name: str, finite: bool = True) -> np.ndarray:
    a = np.array(x, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name}: expected {n} numbers, got shape {np.shape(x)}")
    return _finite(a, name) if finite else a


def _rows(x, n: int, name: str, finite: bool = True) -> np.ndarray:
    a = np.array(x, dtype=np.float64)
    if a.size == 0:
        return np.zeros((0, n))
    if a.ndim == 1 and a.size % n == 0:
        a = a.reshape(-1, n)
    if a.ndim != 2 or a.shape[1] != n:
        raise ValueError(f"{name}: expected shape (N, {n}), got {np.shape(x)}")
    return _finite(a, name) if finite else a


def _farray(values) -> array.array:
    """float64 array.array for unbounded float64[] message fields (fast setter path)."""
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).reshape(-1).tobytes())


def _uarray(values) -> array.array:
    """uint32 array.array for uint32[] message fields."""
    a = np.asarray(list(values) if not isinstance(values, np.ndarray) else values)
    if a.size and (a.min() < 0 or a.max() > 0xFFFFFFFF):
        raise ValueError(f"uint32 field: values out of range: {a.tolist()!r}")
    return array.array("I", a.astype(np.uint32).tobytes())


def state_array(x, name: str = "state") -> np.ndarray:
    """``[x y z vx vy vz]`` (m, m/s, LVLH) as a finite (6,) float64 array, else ValueError."""
    return _vec(x, 6, name)


def to_point(xyz) -> Point:
    """(3,) m -> geometry_msgs/Point."""
    x, y, z = _vec(xyz, 3, "point", finite=False)
    return Point(x=float(x), y=float(y), z=float(z))


def from_point(p) -> np.ndarray:
    """geometry_msgs/Point (or Vector3) -> (3,) float64."""
    return np.array([p.x, p.y, p.z], dtype=np.float64)


def to_points(arr) -> list[Point]:
    """(N,3) m -> list of Point."""
    return [Point(x=float(r[0]), y=float(r[1]), z=float(r[2]))
            for r in _rows(arr, 3, "points", finite=False)]


def from_points(points: Iterable) -> np.ndarray:
    """Points (or Vector3s) -> (N,3) float64 (shape (0,3) when empty)."""
    out = np.array([(p.x, p.y, p.z) for p in points], dtype=np.float64)
    return out.reshape(-1, 3)


def to_vector3(xyz) -> Vector3:
    """(3,) -> geometry_msgs/Vector3."""
    x, y, z = _vec(xyz, 3, "vector3", finite=False)
    return Vector3(x=float(x), y=float(y), z=float(z))


def from_vector3(v) -> np.ndarray:
    """geometry_msgs/Vector3 -> (3,) float64."""
    return np.array([v.x, v.y, v.z], dtype=np.float64)


# --------------------------------------------------------------------------- robots
def odometry_msg(robot_id: int, t_s: float, state) -> Odometry:
    """nav_msgs/Odometry of robot ``robot_id`` at sim time ``t_s``.

    frame_id ``lvlh``, child_frame_id ``robot_<i>``; pose.position = r (m, LVLH),
    identity orientation (the robots' attitude is not modelled), twist.linear = v (m/s,
    LVLH; equal to the child-frame twist since the orientation is identity). Covariances
    are zero (simulated truth).
    """
    s = state_array(state)
    msg = Odometry()
    msg.header = make_header(t_s)
    msg.child_frame_id = robot_frame(robot_id)
    msg.pose.pose.position = to_point(s[:3])
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear = to_vector3(s[3:])
    return msg


def odometry_state(msg: Odometry) -> tuple[float, np.ndarray]:
    """nav_msgs/Odometry -> (t_s, state (6,)) in LVLH."""
    p, v = msg.pose.pose.position, msg.twist.twist.linear
    return from_stamp(msg.header.stamp), np.array([p.x, p.y, p.z, v.x, v.y, v.z])


@dataclass
class RobotStateData:
    """A robot's state (RobotState.msg as numpy). ``mode`` is a ``RobotState.MODE_*``."""

    robot_id: int
    t_s: float
    state: np.ndarray                       # (6,) m, m/s LVLH
    mode: int = RobotState.MODE_IDLE
    current_task: int = -1
    current_strut: int = 0
    delta_v_spent_mps: float = 0.0          # m/s, sum of ||dv||_1 applied so far
    impulses_applied: int = 0


def robot_state_msg(data: RobotStateData) -> RobotState:
    """RobotStateData -> RobotState (header frame ``lvlh``, stamp ``t_s``)."""
    return RobotState(header=make_header(data.t_s), robot_id=int(data.robot_id),
                      mode=int(data.mode), state=state_array(data.state),
                      current_task=int(data.current_task),
                      current_strut=int(data.current_strut),
                      delta_v_spent_mps=float(data.delta_v_spent_mps),
                      impulses_applied=int(data.impulses_applied))


def robot_state_from_msg(msg: RobotState) -> RobotStateData:
    """RobotState -> RobotStateData."""
    return RobotStateData(robot_id=int(msg.robot_id), t_s=from_stamp(msg.header.stamp),
                          state=np.array(msg.state, dtype=np.float64), mode=int(msg.mode),
                          current_task=int(msg.current_task),
                          current_strut=int(msg.current_strut),
                          delta_v_spent_mps=float(msg.delta_v_spent_mps),
                          impulses_applied=int(msg.impulses_applied))


# --------------------------------------------------------------------------- keep-outs
def keep_out_msg(keep_out: SphereKeepOut) -> KeepOut:
    """SphereKeepOut (static or moving) -> KeepOut."""
    return KeepOut(label=str(keep_out.label), radius_m=float(keep_out.radius_m),
                   times_s=_farray(keep_out.times), centers=to_points(keep_out.centers))


def keep_out_from_msg(msg: KeepOut) -> SphereKeepOut:
    """KeepOut -> SphereKeepOut (ValueError on inconsistent sizes, NaN, negative radius)."""
    return SphereKeepOut(label=msg.label, radius_m=msg.radius_m,
                         centers=from_points(msg.centers),
                         times=np.array(msg.times_s, dtype=np.float64))


def capsule_msg(capsule: CapsuleKeepOut) -> Capsule:
    """CapsuleKeepOut -> Capsule."""
    return Capsule(a=to_point(capsule.a), b=to_point(capsule.b),
                   radius_m=float(capsule.radius_m))


def capsule_from_msg(msg: Capsule) -> CapsuleKeepOut:
    """Capsule -> CapsuleKeepOut (ValueError on non-finite ends or a bad radius)."""
    return CapsuleKeepOut(a=from_point(msg.a), b=from_point(msg.b),
                          radius_m=float(msg.radius_m))


def capsules_to_arrays(capsules: Sequence) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Capsule msgs or CapsuleKeepOuts -> (A (N,3), B (N,3), radius (N,))."""
    n = len(capsules)
    a, b, r = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
    for i, c in enumerate(capsules):
        a[i] = from_point(c.a) if hasattr(c.a, "x") else c.a
        b[i] = from_point(c.b) if hasattr(c.b, "x") else c.b
        r[i] = c.radius_m
    return a, b, r


# --------------------------------------------------------------------------- trajectories
def impulses_to_msgs(times_s, dvs) -> list[Impulse]:
    """times (N,) s sim time and dvs (N,3) m/s LVLH -> list of Impulse."""
    t = np.array(times_s, dtype=np.float64).reshape(-1)
    d = _rows(dvs, 3, "impulses delta_v")
    if len(t) != len(d):
        raise ValueError(f"impulses: {len(t)} times for {len(d)} delta_v")
    _finite(t, "impulses t_s")
    return [Impulse(t_s=float(ti), delta_v=to_vector3(di)) for ti, di in zip(t, d)]


def impulses_from_msgs(msgs: Sequence[Impulse]) -> tuple[np.ndarray, np.ndarray]:
    """list of Impulse -> (times (N,), dvs (N,3))."""
    t = np.array([m.t_s for m in msgs], dtype=np.float64)
    d = np.array([(m.delta_v.x, m.delta_v.y, m.delta_v.z) for m in msgs],
                 dtype=np.float64).reshape(-1, 3)
    return t, d


def trajectory_msg(data: CoreTrajectory, t_stamp_s: float | None = None) -> Trajectory:
    """The core's :class:`~truss_assembly.core.trajectory.Trajectory` -> Trajectory.msg.
    Header stamp = ``t_stamp_s`` (default t_start_s)."""
    stamp = data.t_start_s if t_stamp_s is None else t_stamp_s
    return Trajectory(
        header=make_header(max(float(stamp), 0.0)), robot_id=int(data.robot_id),
        task_index=int(data.task_index), t_start_s=float(data.t_start_s),
        t_end_s=float(data.t_end_s),
        start_state=np.array(data.start_state, dtype=np.float64),
        goal_state=np.array(data.goal_state, dtype=np.float64),
        impulses=impulses_to_msgs(data.impulse_times_s, data.impulse_dv),
        sample_times_s=_farray(data.sample_times_s),
        sample_states=_farray(data.sample_states),
        flight_time_s=float(data.flight_time_s), delta_v_mps=float(data.delta_v_mps),
        delta_v_max_used_mps=float(data.delta_v_max_used_mps), cost_j=float(data.cost_j),
        k_weight=float(data.k_weight), min_clearance_m=float(data.min_clearance_m),
        feasible=bool(data.feasible), delta_v_ok=bool(data.delta_v_ok),
        collision_free=bool(data.collision_free), plume_free=bool(data.plume_free))


def trajectory_from_msg(msg: Trajectory) -> CoreTrajectory:
    """Trajectory.msg -> the core's Trajectory (ValueError if sample_states is not 6 per
    sample)."""
    times, dvs = impulses_from_msgs(msg.impulses)
    st = np.array(msg.sample_states, dtype=np.float64)
    if st.size % 6:
        raise ValueError(f"trajectory: sample_states has {st.size} values, not 6 per sample")
    return CoreTrajectory(
        robot_id=int(msg.robot_id), task_index=int(msg.task_index),
        t_start_s=float(msg.t_start_s), t_end_s=float(msg.t_end_s),
        start_state=np.array(msg.start_state), goal_state=np.array(msg.goal_state),
        impulse_times_s=times, impulse_dv=dvs,
        sample_times_s=np.array(msg.sample_times_s, dtype=np.float64),
        sample_states=st.reshape(-1, 6), flight_time_s=float(msg.flight_time_s),
        delta_v_mps=float(msg.delta_v_mps),
        delta_v_max_used_mps=float(msg.delta_v_max_used_mps), cost_j=float(msg.cost_j),
        k_weight=float(msg.k_weight), min_clearance_m=float(msg.min_clearance_m),
        feasible=bool(msg.feasible), delta_v_ok=bool(msg.delta_v_ok),
        collision_free=bool(msg.collision_free), plume_free=bool(msg.plume_free))


def path_msg(data: CoreTrajectory) -> Path:
    """nav_msgs/Path (frame ``lvlh``) with one pose per sample, stamped at its sample time."""
    path = Path(header=make_header(max(data.t_start_s, 0.0)))
    for t, s in zip(data.sample_times_s, data.sample_states):
        pose = PoseStamped(header=make_header(max(float(t), 0.0)))
        pose.pose.position = to_point(s[:3])
        pose.pose.orientation.w = 1.0
        path.poses.append(pose)
    return path


# --------------------------------------------------------------------------- planning srv
@dataclass
class PlanRequestData:
    """PlanTrajectory.Request as numpy (0 in max_flight_time_s / delta_v_max_mps /
    time_budget_s means "planner's configured value")."""

    robot_id: int
    start_state: np.ndarray                  # (6,) m, m/s LVLH at start_time_s
    goal_state: np.ndarray                   # (6,)
    start_time_s: float                      # s since target periapsis
    max_flight_time_s: float = 0.0
    delta_v_max_mps: float = 0.0
    keep_outs: list[SphereKeepOut] = field(default_factory=list)
    struts: list[CapsuleKeepOut] = field(default_factory=list)
    time_budget_s: float = 0.0
    seed: int = 0


def plan_request(data: PlanRequestData) -> PlanTrajectory.Request:
    """PlanRequestData -> PlanTrajectory.Request."""
    return PlanTrajectory.Request(
        robot_id=int(data.robot_id),
        start_state=np.array(data.start_state, dtype=np.float64).reshape(6),
        goal_state=np.array(data.goal_state, dtype=np.float64).reshape(6),
        start_time_s=float(data.start_time_s), max_flight_time_s=float(data.max_flight_time_s),
        delta_v_max_mps=float(data.delta_v_max_mps),
        keep_outs=[keep_out_msg(k) if isinstance(k, SphereKeepOut) else k
                   for k in data.keep_outs],
        struts=[capsule_msg(c) if isinstance(c, CapsuleKeepOut) else c for c in data.struts],
        time_budget_s=float(data.time_budget_s), seed=int(data.seed))


def plan_request_from_msg(req: PlanTrajectory.Request) -> PlanRequestData:
    """PlanTrajectory.Request -> PlanRequestData. Raises ValueError on malformed keep-outs
    (the planner node turns it into ``success=false``); does not check finiteness of the
    scalars or states (the planner validates those with its own limits)."""
    return PlanRequestData(
        robot_id=int(req.robot_id), start_state=np.array(req.start_state, dtype=np.float64),
        goal_state=np.array(req.goal_state, dtype=np.float64),
        start_time_s=float(req.start_time_s), max_flight_time_s=float(req.max_flight_time_s),
        delta_v_max_mps=float(req.delta_v_max_mps),
        keep_outs=[keep_out_from_msg(k) for k in req.keep_outs],
        struts=[capsule_from_msg(c) for c in req.struts],
        time_budget_s=float(req.time_budget_s), seed=int(req.seed))


# --------------------------------------------------------------------------- simulator
def transfer_command(robot_id: int, trajectory: Trajectory,
                     task_index: int = -1) -> CommandRobot.Request:
    """COMMAND_TRANSFER: execute ``trajectory``'s impulses, then hold at its goal."""
    return CommandRobot.Request(robot_id=int(robot_id), command=CommandRobot.Request.
                                COMMAND_TRANSFER, trajectory=trajectory,
                                task_index=int(task_index))


def install_command(robot_id: int, strut_id: int, start_time_s: float, duration_s: float,
                    task_index: int = -1) -> CommandRobot.Request:
    """COMMAND_INSTALL: install ``strut_id`` at the current site from ``start_time_s`` (s sim
    time) for ``duration_s`` s."""
    return CommandRobot.Request(robot_id=int(robot_id),
                                command=CommandRobot.Request.COMMAND_INSTALL,
                                strut_id=int(strut_id), start_time_s=float(start_time_s),
                                duration_s=float(duration_s), task_index=int(task_index))


def hold_command(robot_id: int) -> CommandRobot.Request:
    """COMMAND_HOLD: station-keep where the robot is (drops any scheduled impulses)."""
    return CommandRobot.Request(robot_id=int(robot_id),
                                command=CommandRobot.Request.COMMAND_HOLD, task_index=-1)


# --------------------------------------------------------------------------- truss
@dataclass
class SveData:
    """One SVE: id, type ("tetrahedron", "pyramid", ...), strut ids, robots it needs."""

    id: str
    type: str
    strut_ids: tuple[int, ...]
    crew_size: int = 0


@dataclass
class TrussData:
    """A truss placed in LVLH (Truss.msg as numpy). Positions/sites in m, LVLH."""

    name: str
    node_ids: np.ndarray                     # (N,) int
    node_positions: np.ndarray               # (N,3) m LVLH
    strut_ids: np.ndarray                    # (M,) int
    strut_nodes: np.ndarray                  # (M,2) node ids (a, b)
    strut_sites: np.ndarray                  # (M,3) m LVLH, install holding point
    strut_radius_m: float
    sves: list[SveData] = field(default_factory=list)
    crew: dict[str, int] = field(default_factory=dict)
    stamp_s: float = 0.0

    def __post_init__(self):
        self.node_ids = np.asarray(self.node_ids, dtype=np.int64).reshape(-1)
        self.node_positions = _rows(self.node_positions, 3, "node_positions")
        self.strut_ids = np.asarray(self.strut_ids, dtype=np.int64).reshape(-1)
        self.strut_nodes = np.asarray(self.strut_nodes, dtype=np.int64).reshape(-1, 2)
        self.strut_sites = _rows(self.strut_sites, 3, "strut_sites")
        n, m = len(self.node_ids), len(self.strut_ids)
        if len(self.node_positions) != n:
            raise ValueError(f"truss: {n} node ids, {len(self.node_positions)} positions")
        if len(self.strut_nodes) != m or len(self.strut_sites) != m:
            raise ValueError(f"truss: {m} strut ids, {len(self.strut_nodes)} end pairs, "
                             f"{len(self.strut_sites)} sites")
        self._node_row = {int(k): i for i, k in enumerate(self.node_ids)}
        self._strut_row = {int(k): i for i, k in enumerate(self.strut_ids)}
        missing = set(self.strut_nodes.reshape(-1).tolist()) - set(self._node_row)
        if missing:
            raise ValueError(f"truss: struts reference unknown nodes {sorted(missing)}")

    def strut_row(self, strut_id: int) -> int:
        """Row of ``strut_id`` in the strut arrays (KeyError if unknown)."""
        return self._strut_row[int(strut_id)]

    def node_position(self, node_id: int) -> np.ndarray:
        return self.node_positions[self._node_row[int(node_id)]].copy()

    def strut_endpoints(self, strut_ids: Iterable[int]) -> tuple[np.ndarray, np.ndarray]:
        """(A (K,3), B (K,3)) LVLH end points of the given struts."""
        ids = list(strut_ids)
        rows = [self._strut_row[int(s)] for s in ids]
        ends = self.strut_nodes[rows].reshape(-1, 2)
        a = np.array([self.node_positions[self._node_row[int(e)]] for e in ends[:, 0]])
        b = np.array([self.node_positions[self._node_row[int(e)]] for e in ends[:, 1]])
        return a.reshape(-1, 3), b.reshape(-1, 3)

    def site_of(self, strut_id: int) -> np.ndarray:
        """(3,) m LVLH: where a robot holds to install ``strut_id``."""
        return self.strut_sites[self._strut_row[int(strut_id)]].copy()

    def capsules(self, strut_ids: Iterable[int],
                 radius_m: float | None = None) -> list[CapsuleKeepOut]:
        """Capsule keep-outs of the given (installed) struts."""
        r = self.strut_radius_m if radius_m is None else float(radius_m)
        a, b = self.strut_endpoints(strut_ids)
        return [CapsuleKeepOut(a=ai, b=bi, radius_m=r) for ai, bi in zip(a, b)]


def truss_msg(data: TrussData) -> Truss:
    """TrussData -> Truss (header frame ``lvlh``, stamp ``stamp_s``)."""
    crew = sorted(data.crew.items())
    return Truss(
        header=make_header(data.stamp_s), name=str(data.name),
        node_ids=_uarray(data.node_ids), node_positions=to_points(data.node_positions),
        strut_ids=_uarray(data.strut_ids), strut_node_a=_uarray(data.strut_nodes[:, 0]),
        strut_node_b=_uarray(data.strut_nodes[:, 1]),
        strut_sites=to_points(data.strut_sites), strut_radius_m=float(data.strut_radius_m),
        sves=[Sve(id=str(s.id), type=str(s.type), strut_ids=_uarray(s.strut_ids),
                  crew_size=int(s.crew_size)) for s in data.sves],
        crew_sve_types=[k for k, _ in crew], crew_sizes=_uarray([v for _, v in crew]))


def truss_from_msg(msg: Truss) -> TrussData:
    """Truss -> TrussData (ValueError on inconsistent array sizes)."""
    if len(msg.crew_sve_types) != len(msg.crew_sizes):
        raise ValueError("truss: crew_sve_types and crew_sizes differ in length")
    if not (len(msg.strut_ids) == len(msg.strut_node_a) == len(msg.strut_node_b)):
        raise ValueError("truss: strut_ids, strut_node_a, strut_node_b differ in length")
    return TrussData(
        name=msg.name, node_ids=np.array(msg.node_ids, dtype=np.int64),
        node_positions=from_points(msg.node_positions),
        strut_ids=np.array(msg.strut_ids, dtype=np.int64),
        strut_nodes=np.stack([np.array(msg.strut_node_a, dtype=np.int64),
                              np.array(msg.strut_node_b, dtype=np.int64)], axis=-1),
        strut_sites=from_points(msg.strut_sites), strut_radius_m=float(msg.strut_radius_m),
        sves=[SveData(id=s.id, type=s.type, strut_ids=tuple(int(i) for i in s.strut_ids),
                      crew_size=int(s.crew_size)) for s in msg.sves],
        crew={t: int(n) for t, n in zip(msg.crew_sve_types, msg.crew_sizes)},
        stamp_s=from_stamp(msg.header.stamp))


# --------------------------------------------------------------------------- sequence
@dataclass
class SequenceData:
    """MissionSequence.msg as Python data; ``tasks`` in execution order."""

    sequence_id: int
    truss_name: str
    solver: str
    seed: int
    sve_order: list[str]
    tasks: list[Task]
    robot_ids: list[int]
    assembled_strut_ids: list[int] = field(default_factory=list)
    assembly_time_s: float = 0.0
    iterations: int = 0
    best_iteration: int = 0
    best_cost_s: float = 0.0
    evaluations: int = 0
    runtime_s: float = 0.0
    stamp_s: float = 0.0


def task_msg(t: Task) -> AssemblyTask:
    """The core's :class:`~truss_assembly.core.tasks.Task` -> AssemblyTask (its planned
    transfer start and strut capsule stay out: the message has no field for them)."""
    if int(t.direction) not in (AssemblyTask.DIRECTION_CLOCKWISE,
                                AssemblyTask.DIRECTION_COUNTER_CLOCKWISE):
        raise ValueError(f"task {t.index}: direction must be +1 or -1, got {t.direction}")
    return AssemblyTask(index=int(t.index), strut_id=int(t.strut_id), sve_id=str(t.sve_id),
                        robot_id=int(t.robot_id), direction=int(t.direction),
                        site=to_point(t.site), planned_start_s=float(t.planned_start_s),
                        planned_transfer_s=float(t.planned_transfer_s),
                        planned_duration_s=float(t.install_s))


def task_from_msg(m: AssemblyTask) -> Task:
    """AssemblyTask -> the core's Task (site in LVLH, as the sequencer sent it)."""
    return Task(index=int(m.index), strut_id=int(m.strut_id), robot_id=int(m.robot_id),
                site=from_point(m.site), install_s=float(m.planned_duration_s),
                sve_id=m.sve_id, direction=int(m.direction),
                planned_start_s=float(m.planned_start_s),
                planned_transfer_s=float(m.planned_transfer_s))


def sequence_msg(data: SequenceData) -> MissionSequence:
    """SequenceData -> MissionSequence (header stamp ``stamp_s``)."""
    return MissionSequence(
        header=make_header(data.stamp_s), sequence_id=int(data.sequence_id),
        truss_name=str(data.truss_name), solver=str(data.solver), seed=int(data.seed),
        sve_order=[str(s) for s in data.sve_order], tasks=[task_msg(t) for t in data.tasks],
        robot_ids=_uarray(data.robot_ids), assembled_strut_ids=_uarray(data.assembled_strut_ids),
        assembly_time_s=float(data.assembly_time_s), iterations=int(data.iterations),
        best_iteration=int(data.best_iteration), best_cost_s=float(data.best_cost_s),
        evaluations=int(data.evaluations), runtime_s=float(data.runtime_s))


def sequence_from_msg(msg: MissionSequence) -> SequenceData:
    """MissionSequence -> SequenceData."""
    return SequenceData(
        sequence_id=int(msg.sequence_id), truss_name=msg.truss_name, solver=msg.solver,
        seed=int(msg.seed), sve_order=list(msg.sve_order),
        tasks=[task_from_msg(t) for t in msg.tasks],
        robot_ids=[int(r) for r in msg.robot_ids],
        assembled_strut_ids=[int(s) for s in msg.assembled_strut_ids],
        assembly_time_s=float(msg.assembly_time_s), iterations=int(msg.iterations),
        best_iteration=int(msg.best_iteration), best_cost_s=float(msg.best_cost_s),
        evaluations=int(msg.evaluations), runtime_s=float(msg.runtime_s),
        stamp_s=from_stamp(msg.header.stamp))


# --------------------------------------------------------------------------- status
@dataclass
class StatusData:
    """AssemblyStatus.msg as Python data (``t_s`` = header stamp, sim time)."""

    t_s: float
    phase: str                               # "idle", "executing", "done", "failed"
    struts_total: int
    assembled_strut_ids: list[int] = field(default_factory=list)
    sequence_id: int = 0
    active_task: int = -1
    active_strut: int = 0
    active_robot: int = 0
    min_separation_m: float = float("inf")
    min_obstacle_clearance_m: float = float("inf")
    total_delta_v_mps: float = 0.0


def status_msg(data: StatusData) -> AssemblyStatus:
    """StatusData -> AssemblyStatus."""
    return AssemblyStatus(
        header=make_header(data.t_s), sequence_id=int(data.sequence_id),
        phase=str(data.phase), struts_total=int(data.struts_total),
        assembled_strut_ids=_uarray(data.assembled_strut_ids),
        active_task=int(data.active_task), active_strut=int(data.active_strut),
        active_robot=int(data.active_robot), min_separation_m=float(data.min_separation_m),
        min_obstacle_clearance_m=float(data.min_obstacle_clearance_m),
        total_delta_v_mps=float(data.total_delta_v_mps))


def status_from_msg(msg: AssemblyStatus) -> StatusData:
    """AssemblyStatus -> StatusData."""
    return StatusData(
        t_s=from_stamp(msg.header.stamp), phase=msg.phase, struts_total=int(msg.struts_total),
        assembled_strut_ids=[int(s) for s in msg.assembled_strut_ids],
        sequence_id=int(msg.sequence_id), active_task=int(msg.active_task),
        active_strut=int(msg.active_strut), active_robot=int(msg.active_robot),
        min_separation_m=float(msg.min_separation_m),
        min_obstacle_clearance_m=float(msg.min_obstacle_clearance_m),
        total_delta_v_mps=float(msg.total_delta_v_mps))


# --------------------------------------------------------------------------- core adapters
def truss_data_from_core(truss, origin_m=(0.0, 0.0, 0.0), crew: dict | None = None,
                         stamp_s: float = 0.0) -> TrussData:
    """A :class:`truss_assembly.core.truss.Truss` placed in LVLH -> :class:`TrussData`.

    ``origin_m`` (3,) m: LVLH position of the structure frame's origin (structure frame +
    offset = LVLH; the axes are parallel). Sites are the core's ``Truss.strut_sites()``
    moved by the same offset. ``crew``: SVE type -> robots it needs (``crew.*`` of the cell
    config); each SveData gets its type's crew size (0 if the type is not listed).
    """
    off = _vec(origin_m, 3, "cell.truss_origin_m")
    crew = {str(k): int(v) for k, v in (crew or {}).items()}
    node_ids = np.asarray(truss.node_ids, dtype=np.int64)
    strut_ids = np.asarray(truss.strut_ids, dtype=np.int64)
    ends = np.asarray(truss.strut_nodes, dtype=np.int64)          # node *indices*
    sves = [SveData(id=str(sid), type=str(typ),
                    strut_ids=tuple(int(s) for s in strut_ids[np.asarray(rows, dtype=int)]),
                    crew_size=crew.get(str(typ), 0))
            for sid, typ, rows in zip(truss.sve_ids, truss.sve_types, truss.sve_struts)]
    return TrussData(name=str(truss.name), node_ids=node_ids,
                     node_positions=np.asarray(truss.nodes, dtype=np.float64) + off,
                     strut_ids=strut_ids, strut_nodes=node_ids[ends],
                     strut_sites=np.asarray(truss.strut_sites(), dtype=np.float64) + off,
                     strut_radius_m=float(truss.strut_radius_m), sves=sves, crew=crew,
                     stamp_s=stamp_s)


def keep_outs_to_core(keep_outs: Sequence = (), struts: Sequence = (),
                      plume_sample_spacing: float = 0.25):
    """KeepOut msgs (or SphereKeepOuts) and Capsule msgs (or CapsuleKeepOuts) ->
    :class:`truss_assembly.core.geometry.KeepOuts` (static spheres, moving spheres with
    linear interpolation, capsules), all in m, LVLH, s sim time."""
    from truss_assembly.core.geometry import KeepOuts

    spheres = [k if isinstance(k, SphereKeepOut) else keep_out_from_msg(k) for k in keep_outs]
    capsules = [c if isinstance(c, CapsuleKeepOut) else capsule_from_msg(c) for c in struts]
    return KeepOuts.build(spheres=spheres, capsules=capsules,
                          plume_sample_spacing=plume_sample_spacing)


def sequence_data_from_core(result, sequence_id: int, truss_name: str, robot_ids,
                            assembled_strut_ids=(), origin_m=(0.0, 0.0, 0.0),
                            stamp_s: float = 0.0) -> SequenceData:
    """A :class:`truss_assembly.core.sequencing.SequenceResult` -> :class:`SequenceData`.

    Task sites move from the structure frame to LVLH by ``origin_m`` (m); task times stay
    in s from the sequence start (the core's time model: ``planned_start_s`` = install
    start, ``planned_transfer_s`` = transfer duration, ``planned_duration_s`` = install
    time). ``seed`` None is sent as 0. Task indices are the sequencer's (a sequence
    planned with assembled struts starts at their count).
    """
    off = _vec(origin_m, 3, "cell.truss_origin_m")
    tasks = [t.placed(off) for t in result.tasks]
    return SequenceData(
        sequence_id=int(sequence_id), truss_name=str(truss_name), solver=str(result.solver),
        seed=int(result.seed or 0), sve_order=[str(s) for s in result.sve_order], tasks=tasks,
        robot_ids=[int(r) for r in robot_ids],
        assembled_strut_ids=[int(s) for s in assembled_strut_ids],
        assembly_time_s=float(result.assembly_time_s), iterations=int(result.iterations),
        best_iteration=int(result.best_iteration), best_cost_s=float(result.assembly_time_s),
        evaluations=int(result.evaluations), runtime_s=float(result.runtime_s),
        stamp_s=float(stamp_s))
