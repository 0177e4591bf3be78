"""The cell's messages -> Rerun entities on the ``sim_time`` timeline (one converter for the
bag replay and the live view).

Frame and units: the target's LVLH frame (x radial outward, y along-track, z orbit normal),
positions in m, velocities and ΔV in m/s; times in s of simulation time since the target's
periapsis passage (the messages' header stamps, never the bag's log times, which are wall
times).

:class:`Scene` is fed the cell's messages in arrival order -- decoded from their CDR bytes by
``rosbags`` (attribute access like rclpy messages, arrays as numpy arrays) -- with
:meth:`Scene.feed` and hands every entity it logs to a *sink*
``sink(entity_path, rerun_archetype, time_s)`` (``time_s`` None = static). Entities:

==========================================  ============  ===================================
entity                                      archetype     from
==========================================  ============  ===================================
``world``                                   ViewCoords    LVLH axes: right-handed, z up
``world/lvlh_axes``                         Arrows3D      labelled x radial / y along-track /
                                                          z normal (m), static
``world/truss/nodes``                       Points3D      ``/truss/model``, static
``world/truss/struts/strut_<id>``           Capsules3D    faint until installed: pending
                                                          (translucent grey), installing
                                                          (orange, the robot's
                                                          ``/robot_<i>/state`` in mode
                                                          ASSEMBLING), installed (green,
                                                          ``/simulator/installed``)
``world/keep_outs``                         Ellipsoids3D  the cell config's static spheres
``world/robots/robot_<i>/body``             Ellipsoids3D  ``/robot_<i>/odom`` (label: mode
                                                          from ``/robot_<i>/state``)
``world/robots/robot_<i>/track``            LineStrips3D  ``/robot_<i>/odom``: one segment
                                                          per sample (the layout shows all
                                                          segments up to the time cursor)
``world/robots/robot_<i>/committed``        LineStrips3D  ``/robot_<i>/trajectory`` from its
                                                          commit until its arrival
``world/robots/robot_<i>/burn``             Arrows3D      a burn's ΔV (drawn ``arrow_m_per_
                                                          mps`` m per m/s) for
                                                          ``burn_show_s``
``world/robots/robot_<i>/plume``            Mesh3D        its exhaust cone (eq. 14: along
                                                          -ΔV, the plume's half-angle and
                                                          length), translucent
``plots/distance/robot_<a>-robot_<b>``      Scalars       distance between robot centres
                                                          (m) at every odometry tick
``plots/distance/separation_limit``         Scalars       the coordinator's limit (m)
``text/status``                             TextDocument  ``/assembly/status`` (markdown)
``text/tasks``                              TextDocument  ``/assembly/sequence`` with each
                                                          task's state (markdown table)
``text/events``                             TextLog       sequence, commits, burns, installs
==========================================  ============  ===================================

Burns. The simulator's ``/robot_<i>/burns`` (``Burn``: the executed ΔV, its purpose, the
state right after) gives the burns as flown, corrections and station keeping included. A
bag without that topic (older runs) falls back on the committed trajectories' impulses,
drawn once the robot's odometry reached their time (the simulator publishes odometry at
every impulse, so a burn cancelled by a hold or a newer commit is never drawn).

Clears (a burn's arrow after ``burn_show_s``, a committed trajectory at its arrival) are
logged when sim time passes them, not ahead: a newer burn or commit of the same robot
before then cancels the older clear.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from truss_assembly.core.coordination import CoordinationOptions
from truss_assembly.core.geometry import SphereKeepOut
from truss_assembly.core.spec import DEFAULT_ROBOT
from truss_assembly.nodes.markers import cone_triangles, robot_colour, trajectory_positions

TIMELINE = "sim_time"
MODE_ASSEMBLING = 2
MODE_NAMES = {0: "idle", 1: "transfer", 2: "install", 3: "hold"}
ROBOT_TOPIC = re.compile(r"^/robot_(\d+)/(odom|state|trajectory|burns)$")
TOPICS = ("/truss/model", "/assembly/sequence", "/assembly/status", "/simulator/installed",
          "/clock")
ROBOT_LEAVES = ("odom", "state", "trajectory", "burns")

# RGBA (0-255). Pending struts are faint: thin and pale (translucent capsules drew darker
# than opaque ones in Rerun 0.47's web viewer: their shading, not their colour, shows).
PENDING = (208, 212, 222, 255)
INSTALLING = (255, 140, 0, 255)
INSTALLED = (60, 190, 90, 255)
KEEP_OUT = (230, 40, 40, 70)
PLUME = (255, 200, 40, 90)
LIMIT = (230, 40, 40, 255)
AXES = ((230, 60, 60, 255), (60, 200, 60, 255), (70, 110, 240, 255))
AXIS_LABELS = ("x radial (m)", "y along-track (m)", "z normal (m)")

#: sink(entity_path, archetype, time_s): time_s None = static.
Sink = Callable[[str, object, "float | None"], None]


@dataclass(frozen=True)
class SceneOptions:
    """Sizes (m), limits and display times (s of sim time) of the view.

    ``robot_radius_m``: a robot body's radius. ``min_separation_m``: the coordinator's
    limit between robot centres, drawn with the distances. ``keep_outs``: static
    obstacle spheres (body radii, m LVLH). ``plume_half_angle_rad`` / ``plume_length_m``:
    the exhaust cone of eq. 14 (half-angle, slant length). ``burn_show_s``: how long a
    burn's arrow and cone stay. ``arrow_m_per_mps``: drawn arrow length per m/s of ΔV.
    ``min_strut_radius_m``: drawn radius floor of a strut (the truss' own strut radius
    when larger). ``axes_length_m``: length of the labelled LVLH axes at the origin.
    """

    robot_radius_m: float = DEFAULT_ROBOT.radius_m
    min_separation_m: float = CoordinationOptions.min_separation_m
    keep_outs: tuple[SphereKeepOut, ...] = ()
    plume_half_angle_rad: float = DEFAULT_ROBOT.plume_half_angle_rad
    plume_length_m: float = DEFAULT_ROBOT.plume_length_m
    burn_show_s: float = 30.0
    arrow_m_per_mps: float = 10.0
    min_strut_radius_m: float = 0.1
    axes_length_m: float = 8.0

    def __post_init__(self):
        for name in ("robot_radius_m", "min_separation_m", "plume_length_m", "burn_show_s",
                     "arrow_m_per_mps", "min_strut_radius_m", "axes_length_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not 0 < self.plume_half_angle_rad < math.pi / 2:
            raise ValueError(f"plume_half_angle_rad must be in (0, pi/2), got "
                             f"{self.plume_half_angle_rad!r}")

    @classmethod
    def from_config(cls, cfg, **overrides) -> SceneOptions:
        """From a :class:`~truss_assembly.core.config.CellConfig`: the separation limit,
        robot radius and keep-outs the run is checked against
        (:func:`~truss_assembly.core.cell_config.run_limits`) and the robots' exhaust cone
        (:func:`~truss_assembly.core.cell_config.robot_spec`: the values every node uses,
        completed from the same defaults); ``overrides`` (field -> value) win. Raises
        :class:`~truss_assembly.core.errors.UserError` for bad values."""
        from truss_assembly.core.cell_config import robot_spec, run_limits
        from truss_assembly.core.errors import UserError

        limits, robot = run_limits(cfg), robot_spec(cfg)
        values = {
            "robot_radius_m": limits.robot_radius_m,
            "min_separation_m": limits.min_separation_m,
            "keep_outs": tuple(limits.keep_outs),
            "plume_half_angle_rad": robot.plume_half_angle_rad,
            "plume_length_m": robot.plume_length_m,
        }
        values.update(overrides)
        try:
            return cls(**values)
        except ValueError as exc:
            raise UserError(cfg.path, "viewer options", str(exc)) from None


def stamp_s(stamp) -> float:
    """A ``builtin_interfaces/Time`` in s."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


def _rgba(robot_id: int) -> tuple[int, int, int, int]:
    return tuple(int(round(255 * c)) for c in robot_colour(robot_id))


def robot_path(robot_id: int, leaf: str = "") -> str:
    """Entity path of robot ``robot_id`` (``leaf``: body, track, committed, burn, plume)."""
    base = f"world/robots/robot_{int(robot_id)}"
    return f"{base}/{leaf}" if leaf else base


def strut_path(strut_id: int) -> str:
    return f"world/truss/struts/strut_{int(strut_id)}"


def pair_path(a: int, b: int) -> str:
    return f"plots/distance/robot_{int(a)}-robot_{int(b)}"


def quaternion_z_to(direction) -> list[float]:
    """Unit quaternion (x, y, z, w) turning +z onto ``direction`` (a Capsules3D's axis)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    w = 1.0 + float(d @ z)
    if w < 1e-9:                                   # opposite: half a turn about x
        return [1.0, 0.0, 0.0, 0.0]
    q = np.concatenate([np.cross(z, d), [w]])
    return list(q / np.linalg.norm(q))


@dataclass
class _Robot:
    """What the converter keeps per robot (positions m, times s)."""

    last_t: float = -math.inf
    last_pos: np.ndarray | None = None
    mode: int = -1
    relabel: bool = True                                 # next body: size, colour, label
    pending_burns: list = field(default_factory=list)   # [(t_s, dv (3,), planned pos (3,))]
    applied_burns: bool = False                          # a /robot_<i>/burns topic exists


class Scene:
    """Streams the cell's messages into Rerun entities (module docstring).

    ``sink``: where the entities go. ``robots``: robot ids known in advance (their
    distance series and layout; more are added as they appear). ``applied_burns``: robot
    ids that have a ``/robot_<i>/burns`` topic (their trajectories' impulses are then not
    drawn). Call :meth:`start` once, :meth:`feed` per message, :meth:`finish` at the end.
    """

    def __init__(self, sink: Sink, options: SceneOptions = SceneOptions(),
                 robots: Iterable[int] = (), applied_burns: Iterable[int] = ()):
        import rerun as rr

        self.rr = rr
        self.sink = sink
        self.options = options
        self.robots: dict[int, _Robot] = {}
        self.now_s = -math.inf
        self.node_pos: dict[int, np.ndarray] = {}
        self.struts: dict[int, tuple[int, int]] = {}
        self.strut_state: dict[int, str] = {}          # pending / installing / installed
        self.strut_radius_m = options.min_strut_radius_m
        self.tasks: list[dict] = []
        self.installed: list[int] = []
        self.status = None
        self._tick: dict[int, tuple[float, np.ndarray]] = {}   # robot -> (t, pos) this tick
        self._due: dict[str, float] = {}               # entity -> sim time of its clear
        self.counts: dict[str, int] = {}               # messages converted per topic
        for r in robots:
            self._robot(int(r))
        for r in applied_burns:
            self._robot(int(r)).applied_burns = True

    # ----------------------------------------------------------------- plumbing
    def log(self, path: str, archetype, time_s: float | None) -> None:
        self.sink(path, archetype, time_s)

    def event(self, time_s: float, text: str, level: str = "INFO") -> None:
        self.log("text/events", self.rr.TextLog(text, level=level), time_s)

    def _robot(self, robot_id: int) -> _Robot:
        if robot_id not in self.robots:
            self.robots[robot_id] = _Robot()
            rr = self.rr
            for other in sorted(self.robots):
                if other == robot_id:
                    continue
                a, b = sorted((other, robot_id))
                self.log(pair_path(a, b), rr.SeriesLines(
                    names=f"robot {a} - robot {b} (m)", colors=[_rgba(a)], widths=2.0), None)
        return self.robots[robot_id]

    def start(self) -> None:
        """Static entities: the LVLH axes, keep-outs, the separation limit's style."""
        rr, opt = self.rr, self.options
        self.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, None)
        self.log("world/lvlh_axes", rr.Arrows3D(
            vectors=np.eye(3) * opt.axes_length_m, colors=AXES, labels=AXIS_LABELS,
            radii=0.03, show_labels=True), None)
        if opt.keep_outs:
            self.log("world/keep_outs", rr.Ellipsoids3D(
                centers=[k.centers[0] for k in opt.keep_outs],
                half_sizes=[[k.radius_m] * 3 for k in opt.keep_outs],
                colors=[KEEP_OUT] * len(opt.keep_outs),
                labels=[f"{k.label} (keep-out, r = {k.radius_m:g} m)" for k in opt.keep_outs],
                show_labels=False, fill_mode="solid"), None)
        self.log("plots/distance/separation_limit", rr.SeriesLines(
            names=f"separation limit {opt.min_separation_m:g} m", colors=[LIMIT], widths=2.0),
            None)

    def feed(self, topic: str, msg) -> None:
        """One message of ``topic`` (decoded); unknown topics are ignored."""
        match = ROBOT_TOPIC.match(topic)
        if match is None and topic not in TOPICS:
            return
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if match is not None:
            robot_id, leaf = int(match.group(1)), match.group(2)
            getattr(self, f"_on_{leaf}")(robot_id, msg)
        elif topic == "/truss/model":
            self._on_truss(msg)
        elif topic == "/assembly/sequence":
            self._on_sequence(msg)
        elif topic == "/assembly/status":
            self._on_status(msg)
        elif topic == "/simulator/installed":
            self._on_installed(msg)
        else:                                      # /clock
            self._advance(stamp_s(msg.clock))

    def finish(self) -> None:
        """Log the clears still due (the end of the run)."""
        for path, t in sorted(self._due.items(), key=lambda kv: kv[1]):
            self.log(path, self.rr.Clear(recursive=False), t)
        self._due.clear()

    def _advance(self, t: float) -> None:
        """Sim time reached ``t``: log the clears due by then."""
        if t <= self.now_s:
            return
        self.now_s = t
        due = [(when, path) for path, when in self._due.items() if when <= t]
        for when, path in sorted(due):
            del self._due[path]
            self.log(path, self.rr.Clear(recursive=False), when)

    # ----------------------------------------------------------------- truss
    def _on_truss(self, msg) -> None:
        rr = self.rr
        t = stamp_s(msg.header.stamp)
        self.node_pos = {int(i): _vec(p) for i, p in zip(msg.node_ids, msg.node_positions)}
        self.struts = {int(s): (int(a), int(b)) for s, a, b in
                       zip(msg.strut_ids, msg.strut_node_a, msg.strut_node_b)}
        self.strut_radius_m = max(float(msg.strut_radius_m), self.options.min_strut_radius_m)
        ids = sorted(self.node_pos)
        self.log("world/truss/nodes", rr.Points3D(
            [self.node_pos[i] for i in ids], radii=1.6 * self.strut_radius_m,
            colors=[(220, 220, 220, 255)], labels=[f"node {i}" for i in ids],
            show_labels=False), None)
        for sid in sorted(self.struts):
            if sid not in self.strut_state:
                self._set_strut(sid, "installed" if sid in self.installed else "pending", t)
        self.event(t, f"truss {msg.name}: {len(self.node_pos)} nodes, {len(self.struts)} "
                      f"struts (strut radius {float(msg.strut_radius_m):g} m)")

    def _set_strut(self, strut_id: int, state: str, t: float) -> None:
        """Log strut ``strut_id`` in ``state`` (pending / installing / installed) at ``t``."""
        if self.strut_state.get(strut_id) == state or strut_id not in self.struts:
            return
        self.strut_state[strut_id] = state
        a, b = (self.node_pos[n] for n in self.struts[strut_id])
        axis = b - a
        length = float(np.linalg.norm(axis))
        if length == 0:
            return
        colour = {"pending": PENDING, "installing": INSTALLING, "installed": INSTALLED}[state]
        radius = self.strut_radius_m * (0.5 if state == "pending" else 1.0)
        self.log(strut_path(strut_id), self.rr.Capsules3D(
            lengths=[length], radii=[radius], translations=[a],
            quaternions=[quaternion_z_to(axis)], colors=[colour],
            labels=[f"strut {strut_id} ({state})"], show_labels=False), t)

    # ----------------------------------------------------------------- sequence, status
    def _on_sequence(self, msg) -> None:
        t = stamp_s(msg.header.stamp)
        done = {int(s) for s in msg.assembled_strut_ids}
        new = [{"index": int(k.index), "strut": int(k.strut_id), "sve": str(k.sve_id),
                "robot": int(k.robot_id)} for k in msg.tasks]
        # a replan keeps the tasks done before it, then its own (as core.runlog reads it)
        self.tasks = [k for k in self.tasks if k["strut"] in done] + new
        for r in msg.robot_ids:
            self._robot(int(r))
        self.event(t, f"sequence {int(msg.sequence_id)} ({msg.solver}): {len(new)} tasks for "
                      f"robots {', '.join(str(int(r)) for r in msg.robot_ids)}, assembly time "
                      f"{float(msg.assembly_time_s):.0f} s")
        self._log_tasks(t)

    def _on_status(self, msg) -> None:
        t = stamp_s(msg.header.stamp)
        self._advance(t)
        previous = self.status
        self.status = msg
        self.log("text/status", self.rr.TextDocument(status_markdown(msg, t),
                                                     media_type="text/markdown"), t)
        changed = self._mark_installed(msg.assembled_strut_ids, t)
        if changed or previous is None or (previous.active_task, previous.phase) != (
                msg.active_task, msg.phase):
            self._log_tasks(t)

    def _on_installed(self, msg) -> None:
        t = stamp_s(msg.header.stamp)
        self._advance(t)
        if self._mark_installed(msg.assembled_strut_ids, t):
            self._log_tasks(t)

    def _mark_installed(self, strut_ids, t: float) -> bool:
        """Struts of ``strut_ids`` not installed yet are from ``t`` on (the simulator's
        ``/simulator/installed`` or the coordinator's status, whichever tells first)."""
        done = set(self.installed)
        new = [int(s) for s in strut_ids if int(s) not in done]
        self.installed += new
        for sid in new:
            self._set_strut(sid, "installed", t)
            self.event(t, f"strut {sid} installed")
        return bool(new)

    def _log_tasks(self, t: float) -> None:
        if self.tasks:
            self.log("text/tasks", self.rr.TextDocument(
                tasks_markdown(self.tasks, self.installed, self.status),
                media_type="text/markdown"), t)

    # ----------------------------------------------------------------- robots
    def _on_state(self, robot_id: int, msg) -> None:
        t = stamp_s(msg.header.stamp)
        self._advance(t)
        robot = self._robot(robot_id)
        mode = int(msg.mode)
        if mode == MODE_ASSEMBLING and int(msg.current_strut) and \
                self.strut_state.get(int(msg.current_strut)) == "pending":
            self._set_strut(int(msg.current_strut), "installing", t)
            self.event(t, f"robot {robot_id} installs strut {int(msg.current_strut)} "
                          f"(task {int(msg.current_task)})")
        if mode != robot.mode:          # relabelled with the next odometry sample
            robot.mode = mode
            robot.relabel = True

    def _log_body(self, robot_id: int, robot: _Robot, t: float, full: bool) -> None:
        """The body at its last position; ``full``: with size, colour and label (mode),
        else only the centre (a partial update: Rerun keeps the other fields)."""
        rr, path = self.rr, robot_path(robot_id, "body")
        if not full:
            self.log(path, rr.Ellipsoids3D.from_fields(centers=[robot.last_pos]), t)
            return
        r = self.options.robot_radius_m
        mode = MODE_NAMES.get(robot.mode, "?")
        self.log(path, rr.Ellipsoids3D(
            centers=[robot.last_pos], half_sizes=[[r, r, r]], colors=[_rgba(robot_id)],
            labels=[f"robot {robot_id} ({mode})"], fill_mode="solid"), t)

    def _on_odom(self, robot_id: int, msg) -> None:
        t = stamp_s(msg.header.stamp)
        self._advance(t)
        robot = self._robot(robot_id)
        pos = _vec(msg.pose.pose.position)
        if robot.last_pos is not None and t >= robot.last_t and \
                np.any(pos != robot.last_pos):
            # a whole row per segment: with a static style, Rerun 0.47's web viewer drew
            # every segment whatever the time cursor
            self.log(robot_path(robot_id, "track"), self.rr.LineStrips3D(
                [[robot.last_pos, pos]], colors=[_rgba(robot_id)], radii=0.04), t)
        if t >= robot.last_t:
            robot.last_t, robot.last_pos = t, pos
            self._log_body(robot_id, robot, t, full=robot.relabel)
            robot.relabel = False
        self._confirm_burns(robot_id, robot, t, pos)
        self._distances(robot_id, t, pos)

    def _distances(self, robot_id: int, t: float, pos: np.ndarray) -> None:
        """Distances to the robots whose odometry has the same stamp (one simulator tick
        publishes every robot's): exact at the samples, nothing interpolated."""
        self._tick = {r: v for r, v in self._tick.items() if v[0] == t}
        for other, (_t, p) in sorted(self._tick.items()):
            if other == robot_id:
                continue
            a, b = sorted((other, robot_id))
            self.log(pair_path(a, b), self.rr.Scalars(float(np.linalg.norm(pos - p))), t)
        if robot_id not in self._tick and len(self._tick) == 1:
            self.log("plots/distance/separation_limit",
                     self.rr.Scalars(self.options.min_separation_m), t)
        self._tick[robot_id] = (t, pos)

    def _on_trajectory(self, robot_id: int, msg) -> None:
        t_commit = stamp_s(msg.header.stamp)
        self._advance(t_commit)
        robot = self._robot(robot_id)
        times, pts = trajectory_positions(msg)
        path = robot_path(robot_id, "committed")
        self.log(path, self.rr.LineStrips3D(
            [pts], colors=[_rgba(robot_id)], radii=0.02,
            labels=[f"robot {robot_id} task {int(msg.task_index)}: "
                    f"{float(msg.t_start_s):.0f}-{float(msg.t_end_s):.0f} s"],
            show_labels=False), t_commit)
        self._due[path] = float(msg.t_end_s)
        self.event(t_commit, f"robot {robot_id} committed task {int(msg.task_index)}: depart "
                             f"{float(msg.t_start_s):.0f} s, arrive {float(msg.t_end_s):.0f} s,"
                             f" {len(msg.impulses)} burns, ΔV {float(msg.delta_v_mps):.3f} m/s")
        if robot.applied_burns:
            return
        start = float(msg.t_start_s)
        robot.pending_burns = [b for b in robot.pending_burns if b[0] < start]
        for imp in msg.impulses:
            ts = float(imp.t_s)
            planned = np.array([np.interp(ts, times, pts[:, k]) for k in range(3)])
            robot.pending_burns.append((ts, _vec(imp.delta_v), planned))
        robot.pending_burns.sort(key=lambda b: b[0])

    def _confirm_burns(self, robot_id: int, robot: _Robot, t: float, pos) -> None:
        while robot.pending_burns and robot.pending_burns[0][0] <= t + 1e-9:
            ts, dv, planned = robot.pending_burns.pop(0)
            self._burn(robot_id, ts, dv, pos if abs(t - ts) <= 1e-6 else planned)

    def _on_burns(self, robot_id: int, msg) -> None:
        """A ``Burn`` the simulator executed: its stamp, executed ΔV and the state right
        after (the position)."""
        t = stamp_s(msg.header.stamp)
        self._advance(t)
        robot = self._robot(robot_id)
        robot.applied_burns = True
        robot.pending_burns = []
        self._burn(robot_id, t, _vec(msg.delta_v), np.asarray(msg.state, dtype=float)[:3],
                   str(msg.purpose))

    def _burn(self, robot_id: int, t: float, dv: np.ndarray, pos, purpose: str = "") -> None:
        """A burn at ``t`` (s): its ΔV arrow and exhaust cone, cleared after burn_show_s."""
        opt = self.options
        size = float(np.linalg.norm(dv))
        if size == 0:
            return
        arrow, plume = robot_path(robot_id, "burn"), robot_path(robot_id, "plume")
        self.log(arrow, self.rr.Arrows3D(
            origins=[pos], vectors=[dv * opt.arrow_m_per_mps], colors=[_rgba(robot_id)],
            radii=0.05, labels=[f"ΔV {size:.3f} m/s"]), t)
        tris = cone_triangles(pos, -dv, opt.plume_length_m, opt.plume_half_angle_rad, 16)
        self.log(plume, self.rr.Mesh3D(
            vertex_positions=tris, triangle_indices=np.arange(len(tris)).reshape(-1, 3),
            albedo_factor=PLUME), t)
        self._due[arrow] = self._due[plume] = t + opt.burn_show_s
        kind = f" ({purpose})" if purpose else ""
        self.event(t, f"robot {robot_id} burn{kind} ΔV ({dv[0]:+.3f}, {dv[1]:+.3f}, "
                      f"{dv[2]:+.3f}) m/s, |ΔV| {size:.3f} m/s")


# --------------------------------------------------------------------------- text


def status_markdown(msg, t: float) -> str:
    """``/assembly/status`` as markdown (units in the text)."""
    active = (f"task {int(msg.active_task)}: strut {int(msg.active_strut)} by robot "
              f"{int(msg.active_robot)}" if int(msg.active_task) >= 0 else "none")

    def metres(x: float) -> str:
        return f"{x:.3f} m" if math.isfinite(x) else "-"
    return "\n".join([
        f"### Assembly: {msg.phase}",
        "",
        "| | |", "|---|---|",
        f"| sim time | {t:.0f} s |",
        f"| struts installed | {len(msg.assembled_strut_ids)} / {int(msg.struts_total)} |",
        f"| installing | {active} |",
        f"| min separation so far | {metres(float(msg.min_separation_m))} |",
        f"| min keep-out clearance | {metres(float(msg.min_obstacle_clearance_m))} |",
        f"| total ΔV | {float(msg.total_delta_v_mps):.3f} m/s |",
        f"| sequence | {int(msg.sequence_id)} |",
    ])


def tasks_markdown(tasks: Sequence[dict], installed: Sequence[int], status) -> str:
    """The mission's tasks in execution order with their state (markdown table)."""
    done = set(installed)
    active = int(status.active_strut) if status is not None and \
        int(status.active_task) >= 0 else 0
    rows = ["### Tasks", "", "| # | strut | SVE | robot | state |", "|---|---|---|---|---|"]
    for k in tasks:
        state = ("installed" if k["strut"] in done else
                 "**installing**" if k["strut"] == active else "pending")
        rows.append(f"| {k['index']} | {k['strut']} | {k['sve']} | {k['robot']} | {state} |")
    return "\n".join(rows)


def robot_ids_from_topics(topics: Iterable[str]) -> tuple[list[int], list[int]]:
    """``(robots, robots with a /robot_<i>/burns topic)`` from topic names."""
    robots, burns = set(), set()
    for topic in topics:
        match = ROBOT_TOPIC.match(topic)
        if match:
            robots.add(int(match.group(1)))
            if match.group(2) == "burns":
                burns.add(int(match.group(1)))
    return sorted(robots), sorted(burns)
