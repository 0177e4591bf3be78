"""RViz markers of the cell on ``/visualization/markers`` (``visualization_msgs/MarkerArray``).

:func:`build_markers` turns the cell's own messages (``Truss``, ``AssemblyStatus``,
``RobotState``, ``Trajectory``, ``KeepOut``) into one ``MarkerArray`` in frame ``lvlh``
(target LVLH/Hill frame: x radial outward, y along-track, z orbit normal; metres):

=====================  ===========  ====================================================
namespace              type         what
=====================  ===========  ====================================================
``struts_installed``   LINE_LIST    installed struts (green), width = 2 x strut radius
``struts_pending``     LINE_LIST    struts not installed yet (translucent grey)
``strut_active``       LINE_LIST    the strut being installed (orange)
``truss_nodes``        SPHERE_LIST  truss nodes
``robots``             SPHERE       one per robot (id = robot id), robot keep-out size
``robot_labels``       TEXT         ``robot_<i>`` above each robot
``keep_outs``          SPHERE       static or moving spherical keep-outs at ``now_s``
``trajectories``       LINE_STRIP   each robot's committed trajectory (id = robot id)
``plumes``             TRIANGLE     a cone at every burn within ``plume_show_s`` of now,
                       _LIST        apex at the robot, opening along -dV (the exhaust)
=====================  ===========  ====================================================

The array starts with a ``DELETEALL`` marker, so markers that are gone (a plume after its
burn) disappear in RViz. It is a pure function of its inputs: the coordinator may call it
and publish the result, or the small :class:`MarkersNode` here (executable ``markers``)
subscribes to the cell's topics and publishes it at ``rate_hz`` of sim time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from truss_assembly.core.spec import DEFAULT_ROBOT, RobotSpec

FRAME_ID = "lvlh"
TOPIC = "/visualization/markers"

# Colours (r, g, b, a) per robot, cycling.
ROBOT_COLOURS = [(0.12, 0.47, 0.71, 1.0), (0.84, 0.15, 0.16, 1.0), (0.17, 0.63, 0.17, 1.0),
                 (0.58, 0.40, 0.74, 1.0), (0.55, 0.34, 0.29, 1.0), (0.89, 0.47, 0.76, 1.0)]


@dataclass(frozen=True)
class MarkerOptions:
    """Sizes (m), times (s) and looks of the markers.

    ``robot_radius_m``: radius of a robot's sphere (m). ``plume_half_angle_rad`` and
    ``plume_length_m``: the plume cone of a burn (eq. 14's impingement cone; show the
    planner's values). ``plume_show_s``: a burn's cone shows while |t_burn - now| <= this
    (s of sim time). ``min_strut_width_m``: line width floor when the truss' strut radius
    is 0 (m). ``cone_segments``: facets of a cone.
    """

    robot_radius_m: float = DEFAULT_ROBOT.radius_m
    plume_half_angle_rad: float = DEFAULT_ROBOT.plume_half_angle_rad
    plume_length_m: float = DEFAULT_ROBOT.plume_length_m
    plume_show_s: float = 5.0
    min_strut_width_m: float = 0.05
    cone_segments: int = 16
    trajectory_width_m: float = 0.08
    keep_out_alpha: float = 0.35


def _colour(rgba):
    from std_msgs.msg import ColorRGBA

    r, g, b, a = rgba
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _point(p):
    from geometry_msgs.msg import Point

    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _stamp(t_s: float):
    from builtin_interfaces.msg import Time

    ns = max(0, int(round(t_s * 1e9)))
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def robot_colour(robot_id: int):
    return ROBOT_COLOURS[(int(robot_id) - 1) % len(ROBOT_COLOURS)]


def keep_out_center(keep_out, t_s: float) -> np.ndarray:
    """Centre (m, LVLH) of a ``KeepOut`` at sim time ``t_s``: static -> its centre; moving ->
    linear interpolation of its samples, end centres held outside (the core's
    :class:`~truss_assembly.core.geometry.SphereKeepOut`; a malformed message shows at its
    first centre)."""
    from truss_assembly.nodes.conversions import keep_out_from_msg

    try:
        return keep_out_from_msg(keep_out).centers_at(float(t_s))
    except ValueError:
        centers = [[c.x, c.y, c.z] for c in keep_out.centers]
        return np.array(centers[0] if centers else [0.0, 0.0, 0.0], dtype=float)


def trajectory_positions(traj) -> tuple[np.ndarray, np.ndarray]:
    """``(times (n,), positions (n, 3))`` of a ``Trajectory``'s samples (s, m LVLH)."""
    times = np.asarray(traj.sample_times_s, dtype=float)
    states = np.asarray(traj.sample_states, dtype=float)
    if len(times) == 0 or states.size != 6 * len(times):
        start = np.asarray(traj.start_state, dtype=float)[:3]
        goal = np.asarray(traj.goal_state, dtype=float)[:3]
        return np.array([traj.t_start_s, traj.t_end_s], dtype=float), np.vstack([start, goal])
    return times, states.reshape(-1, 6)[:, :3]


def cone_triangles(apex, axis, length: float, half_angle: float, segments: int) -> np.ndarray:
    """Triangles (3k, 3) of a cone: apex, unit ``axis`` direction, side ``length`` (m) and
    ``half_angle`` (rad); sides and base cap."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    height = length * math.cos(half_angle)
    radius = length * math.sin(half_angle)
    angles = np.linspace(0.0, 2 * math.pi, segments + 1)
    ring = (np.asarray(apex) + height * axis
            + radius * (np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v))
    base = np.asarray(apex) + height * axis
    tris = []
    for k in range(segments):
        tris += [apex, ring[k], ring[k + 1], base, ring[k + 1], ring[k]]
    return np.asarray(tris, dtype=float)


def build_markers(truss, *, status=None, robot_states: Sequence = (),
                  trajectories: Iterable = (), keep_outs: Iterable = (), now_s: float = 0.0,
                  options: MarkerOptions = MarkerOptions()):
    """The cell's ``MarkerArray`` at sim time ``now_s`` (s since periapsis), frame ``lvlh``.

    ``truss``: ``Truss`` message (or None). ``status``: latest ``AssemblyStatus`` (installed
    and active strut; None = nothing installed). ``robot_states``: latest ``RobotState`` per
    robot. ``trajectories``: each robot's committed ``Trajectory``. ``keep_outs``:
    ``KeepOut`` messages (static obstacles; moving ones are drawn where they are at now).
    """
    from visualization_msgs.msg import Marker, MarkerArray

    stamp = _stamp(now_s)
    out = MarkerArray()

    def marker(ns: str, mid: int, mtype: int):
        m = Marker(ns=ns, id=int(mid), type=mtype, action=Marker.ADD)
        m.header.frame_id = FRAME_ID
        m.header.stamp = stamp
        m.pose.orientation.w = 1.0
        return m

    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = FRAME_ID
    clear.header.stamp = stamp
    out.markers.append(clear)

    if truss is not None and len(truss.strut_ids):
        nodes = {int(i): (p.x, p.y, p.z) for i, p in zip(truss.node_ids, truss.node_positions)}
        installed = set(int(s) for s in (status.assembled_strut_ids if status else []))
        active = int(status.active_strut) if status is not None else 0
        width = max(2.0 * float(truss.strut_radius_m), options.min_strut_width_m)
        groups = {"struts_installed": ([], (0.20, 0.75, 0.30, 1.0)),
                  "struts_pending": ([], (0.6, 0.6, 0.6, 0.35)),
                  "strut_active": ([], (1.0, 0.55, 0.0, 1.0))}
        for sid, a, b in zip(truss.strut_ids, truss.strut_node_a, truss.strut_node_b):
            if int(a) not in nodes or int(b) not in nodes:
                continue
            key = ("strut_active" if int(sid) == active and int(sid) not in installed
                   else "struts_installed" if int(sid) in installed else "struts_pending")
            groups[key][0].extend([nodes[int(a)], nodes[int(b)]])
        for ns, (points, rgba) in groups.items():
            m = marker(ns, 0, Marker.LINE_LIST)
            m.scale.x = width
            m.color = _colour(rgba)
            m.points = [_point(p) for p in points]
            if not points:
                m.action = Marker.DELETE
            out.markers.append(m)
        m = marker("truss_nodes", 0, Marker.SPHERE_LIST)
        m.scale.x = m.scale.y = m.scale.z = 2.5 * width
        m.color = _colour((0.9, 0.9, 0.9, 1.0))
        m.points = [_point(p) for p in nodes.values()]
        out.markers.append(m)

    positions: dict[int, np.ndarray] = {}
    for st in robot_states:
        rid = int(st.robot_id)
        p = np.asarray(st.state, dtype=float)[:3]
        positions[rid] = p
        m = marker("robots", rid, Marker.SPHERE)
        m.pose.position = _point(p)
        m.scale.x = m.scale.y = m.scale.z = 2.0 * options.robot_radius_m
        m.color = _colour(robot_colour(rid))
        out.markers.append(m)
        label = marker("robot_labels", rid, Marker.TEXT_VIEW_FACING)
        label.pose.position = _point(p + np.array([0.0, 0.0, 1.5 * options.robot_radius_m]))
        label.scale.z = options.robot_radius_m
        label.color = _colour((1.0, 1.0, 1.0, 1.0))
        label.text = f"robot_{rid}"
        out.markers.append(label)

    for k, ko in enumerate(keep_outs):
        m = marker("keep_outs", k, Marker.SPHERE)
        m.pose.position = _point(keep_out_center(ko, now_s))
        m.scale.x = m.scale.y = m.scale.z = 2.0 * float(ko.radius_m)
        m.color = _colour((0.9, 0.1, 0.1, options.keep_out_alpha))
        m.text = ko.label
        out.markers.append(m)

    for traj in trajectories:
        rid = int(traj.robot_id)
        times, pts = trajectory_positions(traj)
        m = marker("trajectories", rid, Marker.LINE_STRIP)
        m.scale.x = options.trajectory_width_m
        m.color = _colour(robot_colour(rid))
        m.points = [_point(p) for p in pts]
        out.markers.append(m)
        for j, imp in enumerate(traj.impulses):
            dv = np.array([imp.delta_v.x, imp.delta_v.y, imp.delta_v.z], dtype=float)
            if abs(float(imp.t_s) - now_s) > options.plume_show_s or np.linalg.norm(dv) == 0:
                continue
            apex = np.array([np.interp(imp.t_s, times, pts[:, c]) for c in range(3)])
            cone = marker("plumes", rid * 1000 + j, Marker.TRIANGLE_LIST)
            cone.scale.x = cone.scale.y = cone.scale.z = 1.0
            cone.color = _colour((1.0, 0.85, 0.2, 0.5))
            tris = cone_triangles(apex, -dv, options.plume_length_m,
                                  options.plume_half_angle_rad, options.cone_segments)
            cone.points = [_point(p) for p in tris]
            out.markers.append(cone)
    return out


# --------------------------------------------------------------------------- node


class MarkersNode:
    """Placeholder replaced below when rclpy is importable (keeps this module importable)."""


try:  # the node needs rclpy; build_markers only needs the message packages
    from truss_assembly.nodes.base import CellNode as _CellNode
except ImportError:  # pragma: no cover - rclpy missing
    _CellNode = None

if _CellNode is not None:

    class MarkersNode(_CellNode):  # noqa: F811
        """Publishes :func:`build_markers` of the cell's latest messages on
        ``/visualization/markers`` every ``1/rate_hz`` s of sim time.

        Subscribes ``/truss/model`` (latched), ``/assembly/status`` and, for robots
        ``1..cell.num_robots``, ``/robot_<i>/state`` and ``/robot_<i>/trajectory``.
        Parameters (typed defaults here, values from the cell config like every node):
        ``cell.num_robots``; ``markers.rate_hz`` (Hz of wall time: RViz wants a steady
        refresh whatever the sim rate; nothing is published while sim time stands
        still), ``markers.plume_show_s``
        (s); shared with the planners and the coordinator (one source, ``/**`` of the
        config): ``robots.radius_m`` (m), ``robots.plume_half_angle_rad`` (rad),
        ``robots.plume_length_m`` (m) and the static obstacles ``keep_outs.centers_m``
        (x y z per sphere, m LVLH) / ``keep_outs.radii_m`` (m; ``[0.0]`` = none).
        """

        def __init__(self, **kwargs):
            from rclpy.clock import Clock, ClockType
            from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
            from truss_assembly_interfaces.msg import (
                AssemblyStatus,
                KeepOut,
                RobotState,
                Trajectory,
                Truss,
            )
            from visualization_msgs.msg import MarkerArray

            from truss_assembly.core.errors import UserError
            from truss_assembly.core.geometry import sphere_keep_outs
            from truss_assembly.nodes.base import (
                LatestMessage,
                at_least,
                non_negative,
                positive,
            )

            super().__init__("markers", **kwargs)
            n = self.param("cell.num_robots", 3, "robots in the cell", at_least(1),
                           read_only=True)
            rate = self.param("markers.rate_hz", 5.0, "Hz of wall time", positive,
                              read_only=True)
            robot = self.declare_spec(RobotSpec)
            self.options = MarkerOptions(
                robot_radius_m=robot.radius_m,
                plume_half_angle_rad=robot.plume_half_angle_rad,
                plume_length_m=robot.plume_length_m,
                plume_show_s=self.param("markers.plume_show_s", MarkerOptions.plume_show_s,
                                        "s a burn's cone stays visible", non_negative,
                                        read_only=True))
            centers = self.param("keep_outs.centers_m", [0.0], "m LVLH, static spheres, "
                                 "x y z per sphere ([0.0] = none)", read_only=True)
            radii = self.param("keep_outs.radii_m", [0.0], "m, body radius of each sphere",
                               read_only=True)
            try:
                spheres = sphere_keep_outs(centers, radii)
            except ValueError as exc:
                raise UserError(str(self.config_path), "keep_outs.centers_m/radii_m",
                                str(exc)) from None
            self.keep_outs = [KeepOut(label=k.label, radius_m=float(k.radius_m),
                                      centers=[_point(k.centers[0])]) for k in spheres]
            self.truss = None
            self.status = None
            self.states: dict[int, object] = {}
            self.trajectories: dict[int, object] = {}
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(Truss, "/truss/model",
                                     lambda m: setattr(self, "truss", m), latched)
            self.create_subscription(AssemblyStatus, "/assembly/status",
                                     lambda m: setattr(self, "status", m), 10)
            for i in range(1, int(n) + 1):   # states: decoded only when drawn
                self.states[i] = LatestMessage(self, RobotState, f"/robot_{i}/state", 10)
                self.create_subscription(Trajectory, f"/robot_{i}/trajectory",
                                         lambda m: self.trajectories.__setitem__(m.robot_id, m),
                                         10)
            self.pub = self.create_publisher(MarkerArray, TOPIC, 10)
            self._last_now_s: float | None = None
            self.timer = self.create_timer(1.0 / float(rate), self.publish_markers,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

        def publish_markers(self) -> None:
            """One array per wall period, stamped with sim time -- only when sim time moved
            (a paused cell, or one without ``/clock`` yet -- sim time 0 --, publishes
            nothing)."""
            now_s = self.get_clock().now().nanoseconds * 1e-9
            if now_s == self._last_now_s or (now_s == 0.0 and self.get_parameter(
                    "use_sim_time").value):            # no /clock yet
                return
            self._last_now_s = now_s
            self.pub.publish(build_markers(
                self.truss, status=self.status,
                robot_states=[m for m in (self.states[k].get() for k in sorted(self.states))
                              if m is not None],
                trajectories=[self.trajectories[k] for k in sorted(self.trajectories)],
                keep_outs=self.keep_outs, now_s=now_s, options=self.options))


def main(args=None) -> int:
    from truss_assembly.nodes.base import run_node

    return run_node(MarkersNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
