"""Run report from a run's bag alone: PNG figures and a Markdown summary.

:func:`load_run` decodes a bag with the message definitions stored in it (``rosbags``'
``AnyReader``; neither rclpy nor the interface package is needed) into a :class:`RunRecord`;
:func:`write_report` draws the figures with matplotlib's Agg backend and writes
``report.md`` beside them:

* ``trajectories.png`` -- robots' 3-D paths around the truss and the keep-outs (paper
  Fig. 2): flown track from ``/robot_<i>/state``, committed trajectories dashed, burns as
  dots, struts (installed at the end: solid), keep-out spheres;
* ``distances.png`` -- distance between every pair of robots over time with the
  separation limit (paper Fig. 3);
* ``gantt.png`` -- per robot: transfers, holds and installs over time, plus one lane with
  every install, where the serial strategy shows as non-overlapping bars;
* ``delta_v.png`` -- ΔV (sum of ||Δv||_1 over the burns, eq. 15) of every committed
  manoeuvre;
* tables in the form of the paper's Table 5 (mission sequence: (strut, robot) per SVE)
  and Table 6 (flying time, ΔV, J of each trajectory).

Frame and units: positions in m in the target's LVLH frame (x radial outward, y
along-track, z orbit normal); times are sim time, s since the target's periapsis passage,
shown relative to the run start t0 (first stamp in the bag). The separation limit comes
from the cell configuration stored in the bag's ``custom_data`` (any ``*min_separation_m``
parameter), or from the caller; keep-outs from the recorded ``/visualization/markers``
(namespace ``keep_outs``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from truss_assembly.bag import CUSTOM_CELL_CONFIG, CUSTOM_CELL_NAME, BagDecoder, resolve_bag
from truss_assembly.core.config import flatten
from truss_assembly.core.errors import UserError

MODE_NAMES = {0: "idle", 1: "transfer", 2: "install", 3: "hold"}
MODE_COLOURS = {1: "#4c72b0", 2: "#dd8452", 3: "#c7c7c7"}
ROBOT_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]

_ROBOT_TOPIC = re.compile(r"^/robot_(\d+)/(state|odom|trajectory)$")


def _stamp_s(header) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


@dataclass
class Committed:
    """One committed transfer (a ``Trajectory`` message): times s, ΔV m/s, J."""

    robot_id: int
    task_index: int
    t_start_s: float
    t_end_s: float
    flight_time_s: float
    delta_v_mps: float
    cost_j: float
    k_weight: float
    feasible: bool
    min_clearance_m: float
    burn_times_s: np.ndarray
    burn_dv: np.ndarray  # (n, 3) m/s LVLH
    sample_times_s: np.ndarray
    sample_positions: np.ndarray  # (n, 3) m LVLH


@dataclass
class RobotTrack:
    """A robot's recorded states: times (n,) s, positions (n, 3) m, mode/task/strut (n,)."""

    robot_id: int
    times_s: np.ndarray
    positions: np.ndarray
    modes: np.ndarray
    tasks: np.ndarray
    struts: np.ndarray
    delta_v_spent: np.ndarray


@dataclass
class RunRecord:
    """Everything a report needs, decoded from one bag."""

    bag: Path
    cell_name: str = ""
    truss_name: str = ""
    nodes: dict = field(default_factory=dict)  # id -> (3,) m
    struts: dict = field(default_factory=dict)  # id -> (node a, node b)
    strut_radius_m: float = 0.0
    sequence: object | None = None  # last MissionSequence (decoded)
    sequences: int = 0
    sequence_msgs: list = field(default_factory=list)  # every one, in order (replans)
    status: object | None = None  # last AssemblyStatus
    tracks: dict = field(default_factory=dict)  # robot id -> RobotTrack
    committed: list = field(default_factory=list)  # [Committed] in commit order
    keep_outs: list = field(default_factory=list)  # [(centre (3,), radius m, label)]
    separation_limit_m: float | None = None
    t0_s: float = 0.0
    t_end_s: float = 0.0
    cell_config: dict = field(default_factory=dict)

    @property
    def robot_ids(self) -> list[int]:
        ids = set(self.tracks) | {c.robot_id for c in self.committed}
        if self.sequence is not None:
            ids |= {int(r) for r in self.sequence.robot_ids}
        return sorted(ids)


def separation_from_config(params: dict) -> float | None:
    """The inter-robot separation limit (m) from flattened cell parameters: the value of a
    parameter named ``min_separation_m`` (or ending in ``.min_separation_m``), node
    sections first."""
    for name, value in params.items():
        if (name == "min_separation_m" or name.endswith(".min_separation_m")) and \
                isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    return None


def _config_params(text: str) -> dict:
    try:
        raw = yaml.safe_load(text) or {}
    except yaml.YAMLError:
        return {}
    params: dict = {}
    if not isinstance(raw, dict):
        return params
    for node, section in raw.items():
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            prefix = "" if node == "/**" else f"{str(node).lstrip('/')}."
            params.update(flatten(section["ros__parameters"], prefix))
    # node sections first, so that a node's own value wins over a shared one
    return dict(sorted(params.items(), key=lambda kv: "." not in kv[0]))


def load_run(path: str | Path, separation_limit_m: float | None = None) -> RunRecord:
    """Decode the run in ``path`` (bag folder, ``.mcap`` in one, or run folder with bag/)."""
    bag = resolve_bag(path)
    from truss_assembly.bag import bag_info

    info = bag_info(bag)
    rec = RunRecord(bag=bag, cell_name=info.custom_data.get(CUSTOM_CELL_NAME, ""))
    if CUSTOM_CELL_CONFIG in info.custom_data:
        rec.cell_config = _config_params(info.custom_data[CUSTOM_CELL_CONFIG])
        rec.separation_limit_m = separation_from_config(rec.cell_config)
        rec.cell_name = rec.cell_name or str(rec.cell_config.get("cell.name", ""))
    if separation_limit_m is not None:
        rec.separation_limit_m = float(separation_limit_m)

    rows: dict[int, list] = {}
    odom_rows: dict[int, list] = {}
    stamps: list[float] = []
    with BagDecoder(bag) as dec:
        for topic, _t_ns, msg in dec.messages():
            m = _ROBOT_TOPIC.match(topic)
            if topic == "/truss/model":
                rec.truss_name = msg.name
                rec.nodes = {int(i): np.array([p.x, p.y, p.z])
                             for i, p in zip(msg.node_ids, msg.node_positions)}
                rec.struts = {int(s): (int(a), int(b)) for s, a, b in
                              zip(msg.strut_ids, msg.strut_node_a, msg.strut_node_b)}
                rec.strut_radius_m = float(msg.strut_radius_m)
            elif topic == "/assembly/sequence":
                rec.sequence = msg
                rec.sequences += 1
                rec.sequence_msgs.append(msg)
            elif topic == "/assembly/status":
                rec.status = msg
                stamps.append(_stamp_s(msg.header))
            elif topic == "/clock":
                stamps.append(float(msg.clock.sec) + 1e-9 * float(msg.clock.nanosec))
            elif topic == "/visualization/markers" and not rec.keep_outs:
                rec.keep_outs = [
                    (np.array([mk.pose.position.x, mk.pose.position.y, mk.pose.position.z]),
                     0.5 * float(mk.scale.x), mk.text)
                    for mk in msg.markers if mk.ns == "keep_outs" and mk.action == 0]
            elif m and m.group(2) == "state":
                s = np.asarray(msg.state, dtype=float)
                rows.setdefault(int(m.group(1)), []).append(
                    (_stamp_s(msg.header), *s[:3], msg.mode, msg.current_task,
                     msg.current_strut, msg.delta_v_spent_mps))
            elif m and m.group(2) == "odom":
                p = msg.pose.pose.position
                odom_rows.setdefault(int(m.group(1)), []).append(
                    (_stamp_s(msg.header), p.x, p.y, p.z, -1, -1, 0, math.nan))
            elif m and m.group(2) == "trajectory":
                rec.committed.append(_committed(msg))
    for robot, data in (rows or odom_rows).items():
        arr = np.array(sorted(data, key=lambda r: r[0]), dtype=float)
        rec.tracks[robot] = RobotTrack(robot, arr[:, 0], arr[:, 1:4], arr[:, 4].astype(int),
                                       arr[:, 5].astype(int), arr[:, 6].astype(int), arr[:, 7])
    for robot, data in odom_rows.items():  # odometry only where no RobotState was recorded
        if robot not in rec.tracks:
            arr = np.array(sorted(data, key=lambda r: r[0]), dtype=float)
            rec.tracks[robot] = RobotTrack(robot, arr[:, 0], arr[:, 1:4],
                                           arr[:, 4].astype(int), arr[:, 5].astype(int),
                                           arr[:, 6].astype(int), arr[:, 7])
    all_t = stamps + [t for tr in rec.tracks.values() for t in (tr.times_s[0], tr.times_s[-1])]
    if not all_t:
        raise UserError(bag, "bag", "no /clock, /assembly/status or /robot_<i>/state messages: "
                        "not a cell run")
    rec.t0_s, rec.t_end_s = float(min(all_t)), float(max(all_t))
    return rec


def _committed(msg) -> Committed:
    times = np.asarray(msg.sample_times_s, dtype=float)
    states = np.asarray(msg.sample_states, dtype=float)
    if len(times) and states.size == 6 * len(times):
        pos = states.reshape(-1, 6)[:, :3]
    else:
        times = np.array([msg.t_start_s, msg.t_end_s], dtype=float)
        pos = np.vstack([np.asarray(msg.start_state)[:3], np.asarray(msg.goal_state)[:3]])
    burns_t = np.array([imp.t_s for imp in msg.impulses], dtype=float)
    burns = np.array([[imp.delta_v.x, imp.delta_v.y, imp.delta_v.z] for imp in msg.impulses],
                     dtype=float).reshape(-1, 3)
    return Committed(int(msg.robot_id), int(msg.task_index), float(msg.t_start_s),
                     float(msg.t_end_s), float(msg.flight_time_s), float(msg.delta_v_mps),
                     float(msg.cost_j), float(msg.k_weight), bool(msg.feasible),
                     float(msg.min_clearance_m), burns_t, burns, times, pos)


# --------------------------------------------------------------------------- analysis


def pairwise_distances(rec: RunRecord) -> tuple[np.ndarray, dict]:
    """Common time grid (s, sim time) and ``{(i, j): distance (m) on it}`` for robot pairs.

    Each track is linearly interpolated onto the union of the tracks' sample times inside
    their common span.
    """
    tracks = [rec.tracks[r] for r in sorted(rec.tracks)]
    if len(tracks) < 2:
        return np.empty(0), {}
    lo = max(t.times_s[0] for t in tracks)
    hi = min(t.times_s[-1] for t in tracks)
    grid = np.unique(np.concatenate([t.times_s for t in tracks]))
    grid = grid[(grid >= lo) & (grid <= hi)]
    pos = {t.robot_id: np.stack([np.interp(grid, t.times_s, t.positions[:, k])
                                 for k in range(3)], axis=1) for t in tracks}
    out = {}
    ids = sorted(pos)
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            out[(ids[a], ids[b])] = np.linalg.norm(pos[ids[a]] - pos[ids[b]], axis=1)
    return grid, out


def activity_intervals(track: RobotTrack) -> list[tuple[int, int, int, float, float]]:
    """Maximal runs of constant (mode, task) of a track: ``(mode, task, strut, t0, t1)``
    (s); the last sample's run ends at the last sample time. Idle runs are dropped."""
    if len(track.times_s) == 0:
        return []
    key = track.modes * 100000 + track.tasks
    cuts = np.flatnonzero(np.diff(key)) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [len(key) - 1]])
    out = []
    for s, e in zip(starts, ends):
        if track.modes[s] in MODE_COLOURS:
            out.append((int(track.modes[s]), int(track.tasks[s]), int(track.struts[s]),
                        float(track.times_s[s]), float(track.times_s[e])))
    return out


def install_overlaps(rec: RunRecord) -> float:
    """Total time (s) during which two or more robots were installing at once (0 under the
    serial strategy)."""
    ivs = sorted((t0, t1) for tr in rec.tracks.values()
                 for mode, _k, _s, t0, t1 in activity_intervals(tr) if mode == 2)
    overlap, reach = 0.0, -math.inf
    for t0, t1 in ivs:
        if t0 < reach:
            overlap += min(reach, t1) - t0
        reach = max(reach, t1)
    return overlap


# --------------------------------------------------------------------------- figures


@dataclass
class Figure:
    """A written figure: file, title, and the axis labels drawn on it."""

    path: Path
    title: str
    axes: tuple[str, ...]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _rel(rec: RunRecord, t):
    return np.asarray(t, dtype=float) - rec.t0_s


def _time_label(rec: RunRecord) -> str:
    return f"t - t0 [s]  (sim time; t0 = {rec.t0_s:.1f} s after periapsis)"


def _colour(robot: int) -> str:
    return ROBOT_COLOURS[(robot - 1) % len(ROBOT_COLOURS)]


def plot_trajectories(rec: RunRecord, path: Path) -> Figure:
    plt = _plt()
    labels = ("x (radial) [m]", "y (along-track) [m]", "z (orbit normal) [m]")
    fig = plt.figure(figsize=(8, 7), dpi=110)
    ax = fig.add_subplot(projection="3d")
    installed = set(int(s) for s in rec.status.assembled_strut_ids) if rec.status else set()
    for sid, (a, b) in rec.struts.items():
        if a in rec.nodes and b in rec.nodes:
            pa, pb = rec.nodes[a], rec.nodes[b]
            done = sid in installed
            ax.plot(*zip(pa, pb), color="#2e7d32" if done else "#9e9e9e",
                    lw=2.2 if done else 1.0, ls="-" if done else ":")
    if rec.nodes:
        pts = np.array(list(rec.nodes.values()))
        ax.scatter(*pts.T, color="k", s=12, label="truss nodes")
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    for centre, radius, label in rec.keep_outs:
        ax.plot_surface(centre[0] + radius * np.cos(u) * np.sin(v),
                        centre[1] + radius * np.sin(u) * np.sin(v),
                        centre[2] + radius * np.cos(v), color="#e53935", alpha=0.25,
                        linewidth=0)
        ax.text(*(centre + [0, 0, radius]), label or "keep-out", color="#b71c1c", fontsize=8)
    for robot in rec.robot_ids:
        colour = _colour(robot)
        tr = rec.tracks.get(robot)
        if tr is not None:
            ax.plot(*tr.positions.T, color=colour, lw=1.8, label=f"robot {robot} (flown)")
            ax.scatter(*tr.positions[0], color=colour, marker="s", s=30)
        for c in (c for c in rec.committed if c.robot_id == robot):
            ax.plot(*c.sample_positions.T, color=colour, lw=0.9, ls="--", alpha=0.8)
            if len(c.burn_times_s):
                bp = np.stack([np.interp(c.burn_times_s, c.sample_times_s,
                                         c.sample_positions[:, k]) for k in range(3)], axis=1)
                ax.scatter(*bp.T, color=colour, marker="o", s=14, edgecolor="k",
                           linewidths=0.4)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_zlabel(labels[2])
    title = "Robot trajectories around the truss (LVLH)"
    ax.set_title(title + "\nsolid: flown, dashed: committed, dots: burns, red: keep-outs",
                 fontsize=9)
    ax.legend(loc="upper left", fontsize=7)
    _equal_3d(ax, rec)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Figure(path, title, labels)


def _equal_3d(ax, rec: RunRecord) -> None:
    pts = [p for p in rec.nodes.values()]
    pts += [p for tr in rec.tracks.values() for p in tr.positions]
    pts += [c + s * r for c, r, _ in rec.keep_outs for s in (-1, 1)]
    if not pts:
        return
    pts = np.asarray(pts)
    mid = (pts.max(0) + pts.min(0)) / 2
    half = max(float((pts.max(0) - pts.min(0)).max()) / 2, 1.0)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)


def plot_distances(rec: RunRecord, path: Path) -> Figure:
    plt = _plt()
    labels = (_time_label(rec), "inter-robot distance [m]")
    grid, dists = pairwise_distances(rec)
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    for (i, j), d in dists.items():
        ax.plot(_rel(rec, grid), d, lw=1.5, label=f"robots {i}-{j}")
    if rec.separation_limit_m is not None:
        ax.axhline(rec.separation_limit_m, color="r", ls="--", lw=1.2,
                   label=f"separation limit {rec.separation_limit_m:g} m")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    title = "Relative distance between robots"
    ax.set_title(title)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Figure(path, title, labels)


def plot_gantt(rec: RunRecord, path: Path) -> Figure:
    plt = _plt()
    from matplotlib.patches import Patch

    labels = (_time_label(rec), "robot")
    robots = rec.robot_ids
    fig, ax = plt.subplots(figsize=(9, 1.2 + 0.8 * (len(robots) + 1)), dpi=110)
    installs = []
    for row, robot in enumerate(robots):
        tr = rec.tracks.get(robot)
        if tr is None:
            continue
        for mode, _task, strut, t0, t1 in activity_intervals(tr):
            x0, width = t0 - rec.t0_s, max(t1 - t0, 1e-6)
            ax.broken_barh([(x0, width)], (row - 0.35, 0.7), color=MODE_COLOURS[mode],
                           edgecolor="k", linewidth=0.3)
            if mode == 2:
                installs.append((x0, width, robot, strut))
                ax.text(x0 + width / 2, row, str(strut), ha="center", va="center", fontsize=7)
    lane = len(robots)
    for x0, width, robot, strut in installs:
        ax.broken_barh([(x0, width)], (lane - 0.35, 0.7), color=_colour(robot),
                       edgecolor="k", linewidth=0.3)
        ax.text(x0 + width / 2, lane, str(strut), ha="center", va="center", fontsize=7,
                color="w")
    ax.set_yticks(range(len(robots) + 1),
                  [f"robot {r}" for r in robots] + ["installs (serial)"])
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    title = "Tasks per robot (numbers: strut ids)"
    ax.set_title(title)
    ax.legend(handles=[Patch(color=MODE_COLOURS[m], label=MODE_NAMES[m]) for m in (1, 3, 2)],
              fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Figure(path, title, labels)


def plot_delta_v(rec: RunRecord, path: Path) -> Figure:
    plt = _plt()
    labels = ("manoeuvre (robot r, task k) in commit order", "ΔV = Σ‖Δv‖₁ [m/s]")
    fig, ax = plt.subplots(figsize=(max(6, 0.45 * len(rec.committed) + 2), 4), dpi=110)
    x = np.arange(len(rec.committed))
    dv = [c.delta_v_mps for c in rec.committed]
    ax.bar(x, dv, color=[_colour(c.robot_id) for c in rec.committed], edgecolor="k", lw=0.4)
    ax.set_xticks(x, [f"r{c.robot_id} k{c.task_index}" for c in rec.committed], rotation=60,
                  fontsize=7)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    title = "ΔV per manoeuvre"
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Figure(path, title, labels)


# --------------------------------------------------------------------------- markdown


def table5(rec: RunRecord) -> str:
    """Paper Table 5 form: per SVE (in assembly order), its struts as (strut, robot) in
    execution order -- one table per sequence when the mission was replanned (a robot
    lost), each after a line saying for which robots and after how many struts."""
    seqs = rec.sequence_msgs or ([rec.sequence] if rec.sequence is not None else [])
    if not seqs:
        return "_No mission sequence in the bag._\n"
    if len(seqs) == 1:
        return _table5(seqs[0])
    parts = []
    for k, seq in enumerate(seqs):
        robots = ", ".join(str(int(r)) for r in seq.robot_ids)
        head = (f"Sequence {seq.sequence_id} ({seq.solver}, robots {robots})" if k == 0 else
                f"Sequence {seq.sequence_id}, replanned for robots {robots} after "
                f"{len(seq.assembled_strut_ids)} struts installed or committed")
        parts.append(f"{head}:\n\n{_table5(seq)}")
    return "\n".join(parts)


def _table5(seq) -> str:
    by_sve: dict[str, list] = {}
    for task in sorted(seq.tasks, key=lambda t: t.index):
        by_sve.setdefault(task.sve_id, []).append(f"({task.strut_id},{task.robot_id})")
    order = list(seq.sve_order) + [s for s in by_sve if s not in seq.sve_order]
    lines = ["| Level | SVE | Mission sequence (strut, robot) |", "|---|---|---|"]
    for n, sve in enumerate(order):
        lines.append(f"| {'Beam level' if n == 0 else ''} | {sve} | "
                     f"{', '.join(by_sve.get(sve, []))} |")
    return "\n".join(lines) + "\n"


def table6(rec: RunRecord) -> str:
    """Paper Table 6 form: flying time (s), ΔV (m/s) and J (eq. 15) per trajectory."""
    if not rec.committed:
        return "_No committed trajectories in the bag._\n"
    lines = ["| Robot | Task | Flying Time (s) | ΔV (m/s) | J | feasible | min clearance (m) |",
             "|---|---|---|---|---|---|---|"]
    for c in rec.committed:
        lines.append(f"| {c.robot_id} | {c.task_index} | {c.flight_time_s:.1f} | "
                     f"{c.delta_v_mps:.5g} | {c.cost_j:.5g} | {'yes' if c.feasible else 'no'}"
                     f" | {c.min_clearance_m:.3g} |")
    return "\n".join(lines) + "\n"


@dataclass
class Report:
    """A written report: folder, Markdown file, figures, headline numbers."""

    out_dir: Path
    markdown: Path
    figures: list[Figure]
    summary: dict


def summary_of(rec: RunRecord) -> dict:
    grid, dists = pairwise_distances(rec)
    min_dist = min((float(d.min()) for d in dists.values() if len(d)), default=math.nan)
    st = rec.status
    installs = [iv for tr in rec.tracks.values() for iv in activity_intervals(tr)
                if iv[0] == 2]
    return {
        "cell": rec.cell_name,
        "truss": rec.truss_name,
        "robots": len(rec.robot_ids),
        "phase": st.phase if st else "",
        "struts_assembled": len(st.assembled_strut_ids) if st else 0,
        "struts_total": int(st.struts_total) if st else len(rec.struts),
        "duration_s": rec.t_end_s - rec.t0_s,
        "last_install_end_s": (max(iv[4] for iv in installs) - rec.t0_s) if installs
        else math.nan,
        "total_delta_v_mps": float(sum(c.delta_v_mps for c in rec.committed)),
        "manoeuvres": len(rec.committed),
        "min_distance_m": min_dist,
        "separation_limit_m": rec.separation_limit_m,
        "install_overlap_s": install_overlaps(rec),
        "min_obstacle_clearance_m": float(st.min_obstacle_clearance_m) if st else math.nan,
        "sequences": rec.sequences,
    }


def write_report(path: str | Path, out_dir: str | Path | None = None,
                 separation_limit_m: float | None = None) -> Report:
    """Write ``report.md`` and the PNGs for the run at ``path``.

    ``out_dir`` defaults to ``<run>/report`` (the bag folder's parent when the bag folder is
    ``<run>/bag``, else ``<bag>_report`` beside the bag).
    """
    rec = load_run(path, separation_limit_m)
    if out_dir is None:
        out_dir = (rec.bag.parent / "report" if rec.bag.name == "bag"
                   else rec.bag.parent / f"{rec.bag.name}_report")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = [plot_trajectories(rec, out / "trajectories.png"),
               plot_distances(rec, out / "distances.png"),
               plot_gantt(rec, out / "gantt.png"),
               plot_delta_v(rec, out / "delta_v.png")]
    summary = summary_of(rec)
    md = [f"# Run report: {rec.cell_name or rec.bag.name}", "",
          f"Built from the bag `{rec.bag}` alone. Positions in m, target LVLH frame (x radial "
          "outward, y along-track, z orbit normal); times in s of sim time relative to "
          f"t0 = {rec.t0_s:.3f} s after the target's periapsis passage.", "",
          "| quantity | value |", "|---|---|"]
    pretty = {"cell": "cell", "truss": "truss", "robots": "robots", "phase": "final phase",
              "struts_assembled": "struts assembled", "struts_total": "struts in truss",
              "duration_s": "recorded span (s)", "last_install_end_s": "last install ends (s)",
              "total_delta_v_mps": "total ΔV of committed manoeuvres (m/s)",
              "manoeuvres": "committed manoeuvres",
              "min_distance_m": "smallest inter-robot distance (m)",
              "separation_limit_m": "separation limit (m)",
              "install_overlap_s": "time with simultaneous installs (s)",
              "min_obstacle_clearance_m": "smallest keep-out clearance (m)",
              "sequences": "mission sequences published"}
    for key, label in pretty.items():
        value = summary[key]
        if isinstance(value, float):
            value = "n/a" if math.isnan(value) else f"{value:.4g}"
        md.append(f"| {label} | {'n/a' if value is None else value} |")
    md.append("")
    for fig in figures:
        md += [f"## {fig.title}", "", f"![{fig.title}]({fig.path.name})", "",
               "Axes: " + "; ".join(f"`{a}`" for a in fig.axes), ""]
    md += ["## Mission sequence (form of the paper's Table 5)", "", table5(rec),
           "## Trajectory costs (form of the paper's Table 6)", "",
           "J = ΔV + k T (eq. 15), ΔV = Σ‖Δv‖₁ over the burns.", "", table6(rec)]
    markdown = out / "report.md"
    markdown.write_text("\n".join(md))
    return Report(out, markdown, figures, summary)
