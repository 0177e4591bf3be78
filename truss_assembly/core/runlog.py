"""A run's record of truth, read back from its rosbag2 bag (no ROS needed: ``rosbags``).

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s; times
in s of simulation time (message header stamps = s since the target's periapsis).

:func:`read_run` decodes the cell's topics with the message definitions stored in the bag
(``/truss/model``, ``/assembly/sequence``, ``/robot_<i>/odom``, ``/robot_<i>/state``,
``/robot_<i>/trajectory``, ``/simulator/installed``) into numpy arrays;
:func:`check_run` verifies the run from that record alone -- not from any node's claims:
every strut installed once and in the sequence's order (after a replan -- a robot lost --
the first sequence's tasks the replan counts as assembled, then the new sequence's; every
sequence in the bag is in ``RunLog.sequences``), installations never overlapping,
each robot at its strut's site during its installation, inter-robot separation and
keep-out clearance over all recorded states. :class:`RunLimits` holds the limits those
checks use, read from the cell config (one source with the nodes). :func:`summary` builds
``summary.json``.

Installation intervals come from ``/robot_<i>/state``: the simulator publishes a state at
the exact time of every event, so an installation runs from the first state in mode
ASSEMBLING with ``current_strut = s`` to the next state of that robot in another mode.
Positions between recorded odometry samples are linearly interpolated (the samples are
one sim tick apart -- 10 s in config/cell.yaml -- and at every impulse and installation
event; a coasting arc departs from its chord by at most a T^2/8 with the relative
acceleration a <= 2 n v + 3 n^2 r, i.e. < 6 mm for v <= 0.2 m/s, r <= 15 m, T = 10 s on
the cell's orbit), and distances between such piecewise-linear tracks are exact
(:func:`truss_assembly.core.coordination.min_separation`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from truss_assembly.core.coordination import (
    Track,
    clean_samples,
    min_separation,
    path_clearance,
)
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut

MODE_ASSEMBLING = 2
_ROBOT_TOPIC = re.compile(r"^/robot_(\d+)/(odom|state|trajectory|burns)$")
#: burn purposes of ``Burn.msg`` (the simulator's), in report order
BURN_PURPOSES = ("planned", "correction", "station_keeping", "stop")


def _t(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _p(point) -> np.ndarray:
    return np.array([point.x, point.y, point.z], float)


@dataclass(frozen=True)
class RunLimits:
    """What a run is checked against (m): ``min_separation_m`` between robot centres,
    ``robot_radius_m`` (the body must stay out of every keep-out), ``keep_outs`` (static
    obstacle spheres, body radii), ``site_tolerance_m`` (a robot's largest distance from
    its strut's site while installing), ``concurrent_separation_m`` (the concurrent
    strategy's distance of overlapping installations; None: serial, none overlap)."""

    min_separation_m: float = 2.0
    robot_radius_m: float = 0.0
    keep_outs: tuple[SphereKeepOut, ...] = ()
    site_tolerance_m: float = 0.05
    concurrent_separation_m: float | None = None   # None: serial strategy


@dataclass
class Install:
    """One installation seen in the bag (s sim time)."""

    strut_id: int
    robot_id: int
    start_s: float
    end_s: float = math.nan
    task_index: int = -1


@dataclass
class Commit:
    """One committed transfer as published on ``/robot_<i>/trajectory``."""

    robot_id: int
    task_index: int
    t_start_s: float
    t_end_s: float
    delta_v_mps: float
    goal: np.ndarray


@dataclass
class RunLog:
    """Decoded topics of one run (see module docstring)."""

    truss_name: str = ""
    node_pos: dict[int, np.ndarray] = field(default_factory=dict)
    strut_nodes: dict[int, tuple[int, int]] = field(default_factory=dict)
    strut_sites: dict[int, np.ndarray] = field(default_factory=dict)
    strut_radius_m: float = 0.0
    tasks: list[dict] = field(default_factory=list)     # the mission's tasks in order
    pre_assembled: list[int] = field(default_factory=list)  # struts in place before it
    sequence_id: int = 0                                # the last sequence's id
    # every one: id, assembled, tasks, assembly_time_s (the model's makespan, s)
    sequences: list[dict] = field(default_factory=list)
    odom: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    installs: list[Install] = field(default_factory=list)
    commits: list[Commit] = field(default_factory=list)
    delta_v_spent: dict[int, float] = field(default_factory=dict)
    # every executed burn (dispersed truth): robot -> [(t_s, purpose, dv (3,) m/s)]
    burns: dict[int, list] = field(default_factory=dict)
    installed_order: list[int] = field(default_factory=list)   # /simulator/installed
    topics: dict[str, int] = field(default_factory=dict)       # message counts

    @property
    def robots(self) -> list[int]:
        return sorted(self.odom)

    def track(self, robot_id: int) -> Track:
        t, p = self.odom[robot_id]
        return Track(*clean_samples(t, p))

    def capsule(self, strut_id: int) -> CapsuleKeepOut:
        a, b = self.strut_nodes[strut_id]
        return CapsuleKeepOut(self.node_pos[a], self.node_pos[b], self.strut_radius_m,
                              f"strut_{strut_id}")


def read_run(bag: str | Path) -> RunLog:
    """Decode a run's bag (MCAP or SQLite rosbag2) with the definitions it stores."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    log = RunLog()
    odom: dict[int, list] = {}
    states: dict[int, list] = {}
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        for conn, _ts, raw in rd.messages():
            topic = conn.topic
            log.topics[topic] = log.topics.get(topic, 0) + 1
            m = _ROBOT_TOPIC.match(topic)
            if m is None and topic not in ("/truss/model", "/assembly/sequence",
                                           "/simulator/installed"):
                continue
            msg = rd.deserialize(raw, conn.msgtype)
            if topic == "/truss/model":
                log.truss_name = msg.name
                log.node_pos = {int(i): _p(p) for i, p in zip(msg.node_ids,
                                                                msg.node_positions)}
                log.strut_nodes = {int(s): (int(a), int(b)) for s, a, b in
                                   zip(msg.strut_ids, msg.strut_node_a, msg.strut_node_b)}
                log.strut_sites = {int(s): _p(p) for s, p in zip(msg.strut_ids,
                                                                   msg.strut_sites)}
                log.strut_radius_m = float(msg.strut_radius_m)
            elif topic == "/assembly/sequence":
                tasks = [{"index": int(t.index), "strut": int(t.strut_id),
                          "sve": str(t.sve_id), "robot": int(t.robot_id),
                          "site": _p(t.site), "duration_s": float(t.planned_duration_s)}
                         for t in msg.tasks]
                assembled = [int(s) for s in msg.assembled_strut_ids]
                log.sequences.append({"sequence_id": int(msg.sequence_id),
                                      "assembled_strut_ids": assembled, "tasks": tasks,
                                      "assembly_time_s": float(msg.assembly_time_s)})
                log.sequence_id = int(msg.sequence_id)
                if len(log.sequences) == 1:
                    log.pre_assembled = assembled
                    log.tasks = tasks
                else:
                    # a replan (a robot lost): the tasks done or committed before it --
                    # its assembled struts -- then its own
                    done = set(assembled)
                    log.tasks = [t for t in log.tasks if t["strut"] in done] + tasks
            elif topic == "/simulator/installed":
                ids = [int(s) for s in msg.assembled_strut_ids]
                if len(ids) >= len(log.installed_order):
                    log.installed_order = ids
            else:
                r, leaf = int(m.group(1)), m.group(2)
                if leaf == "odom":
                    p, v = msg.pose.pose.position, msg.twist.twist.linear
                    odom.setdefault(r, []).append((_t(msg.header.stamp), p.x, p.y, p.z,
                                                   v.x, v.y, v.z))
                elif leaf == "burns":
                    v = msg.delta_v
                    log.burns.setdefault(r, []).append(
                        (_t(msg.header.stamp), str(msg.purpose), np.array([v.x, v.y, v.z])))
                elif leaf == "state":
                    states.setdefault(r, []).append(
                        (_t(msg.header.stamp), int(msg.mode), int(msg.current_strut),
                         int(msg.current_task), float(msg.delta_v_spent_mps)))
                else:
                    log.commits.append(Commit(r, int(msg.task_index), float(msg.t_start_s),
                                              float(msg.t_end_s), float(msg.delta_v_mps),
                                              np.array(msg.goal_state[:3], float)))
    for r, rows in odom.items():
        a = np.array(sorted(rows, key=lambda x: x[0]))
        log.odom[r] = (a[:, 0], a[:, 1:4])
    for r, rows in states.items():
        rows.sort(key=lambda x: x[0])
        log.delta_v_spent[r] = max(x[4] for x in rows)
        cur: Install | None = None
        for t, mode, strut, task, _dv in rows:
            if mode == MODE_ASSEMBLING and strut:
                if cur is None or cur.strut_id != strut:
                    if cur is not None:
                        cur.end_s = t
                    cur = Install(strut, r, t, task_index=task)
                    log.installs.append(cur)
            elif cur is not None:
                cur.end_s = t
                cur = None
    log.installs.sort(key=lambda i: i.start_s)
    return log


@dataclass
class RunCheck:
    """Outcome of :func:`check_run`: ``problems`` empty when the run is correct."""

    problems: list[str]
    min_separation_m: float
    min_obstacle_clearance_m: float
    struts_installed: int

    @property
    def ok(self) -> bool:
        return not self.problems


def check_run(log: RunLog, min_separation_m: float, static_keep_outs=(),
              site_tolerance_m: float = 0.05, robot_radius_m: float = 0.0,
              concurrent_separation_m: float | None = None) -> RunCheck:
    """Verify a run from its bag (module docstring). ``static_keep_outs``: spheres as
    :class:`SphereKeepOut` or ``(centre(3), radius)``; clearance is from the robot centre
    to the keep-out surface minus ``robot_radius_m`` (m). ``concurrent_separation_m``
    None: the serial strategy (no two installations overlap); a distance: the concurrent
    one (overlapping installations only at sites that far apart, struts sharing no
    node)."""
    problems: list[str] = []
    spheres = [k if isinstance(k, SphereKeepOut)
               else SphereKeepOut("obstacle", float(k[1]), np.asarray(k[0], float)[None])
               for k in static_keep_outs]
    expected = [t["strut"] for t in log.tasks]
    done = [i for i in log.installs if math.isfinite(i.end_s)]
    order = [i.strut_id for i in done]
    if sorted(set(order)) != sorted(order):
        dup = sorted({s for s in order if order.count(s) > 1})
        problems.append(f"struts installed more than once: {dup}")
    if order != expected:
        problems.append(f"installation order {order} differs from the sequence {expected}")
    if not log.strut_nodes:
        problems.append("no /truss/model in the bag")
    missing = sorted(set(log.strut_nodes) - set(order) - set(log.pre_assembled))
    if log.strut_nodes and missing:
        problems.append(f"struts of the truss never installed: {missing}")
    if log.installed_order and log.installed_order != order:
        problems.append(f"/simulator/installed order {log.installed_order} differs from the "
                        f"robots' states {order}")
    sites = {t["strut"]: t["site"] for t in log.tasks}
    for i, a in enumerate(done):
        for b in done[i + 1:]:
            if b.start_s >= a.end_s - 1e-6:
                continue
            overlap = (f"installations of struts {a.strut_id} and {b.strut_id} overlap "
                       f"({a.start_s:.2f}-{a.end_s:.2f} s and {b.start_s:.2f} s)")
            if concurrent_separation_m is None:
                problems.append(overlap)
                continue
            shared = set(log.strut_nodes.get(a.strut_id, ())) & \
                set(log.strut_nodes.get(b.strut_id, ()))
            apart = (float(np.linalg.norm(sites[a.strut_id] - sites[b.strut_id]))
                     if a.strut_id in sites and b.strut_id in sites else math.nan)
            if shared:
                problems.append(f"{overlap}, their struts share node(s) {sorted(shared)}")
            elif not apart >= concurrent_separation_m - 1e-9:
                problems.append(f"{overlap} {apart:.3f} m apart (concurrent separation "
                                f"{concurrent_separation_m} m)")
    by_strut = {t["strut"]: t for t in log.tasks}
    for ins in done:
        task = by_strut.get(ins.strut_id)
        if task is None:
            problems.append(f"strut {ins.strut_id} installed but not in the sequence")
            continue
        if ins.robot_id != task["robot"]:
            problems.append(f"strut {ins.strut_id} installed by robot {ins.robot_id}, "
                            f"assigned to robot {task['robot']}")
        if ins.robot_id not in log.odom:
            problems.append(f"no odometry of robot {ins.robot_id}")
            continue
        off = site_error(log, ins, task["site"])
        if math.isnan(off):
            problems.append(f"no odometry of robot {ins.robot_id} during strut "
                            f"{ins.strut_id}'s installation")
            continue
        if off > site_tolerance_m:
            problems.append(f"robot {ins.robot_id} was up to {off:.3f} m from strut "
                            f"{ins.strut_id}'s site during its installation")
    robots = log.robots
    sep = math.inf
    tracks = {r: log.track(r) for r in robots}
    for i, a in enumerate(robots):
        for b in robots[i + 1:]:
            d, when = min_separation(tracks[a], tracks[b])
            sep = min(sep, d)
            if d < min_separation_m - 1e-9:
                problems.append(f"robots {a} and {b} came {d:.3f} m close at t = {when:.1f} s "
                                f"(separation {min_separation_m} m)")
    clear = math.inf
    for r in robots:
        c = path_clearance(tracks[r], spheres, []) - robot_radius_m
        clear = min(clear, c)
        for ins in done:
            if ins.strut_id in log.strut_nodes:
                c = path_clearance(tracks[r], [], [log.capsule(ins.strut_id)], ins.end_s)
                clear = min(clear, c - robot_radius_m)
    if clear < 0:
        problems.append(f"a robot entered a keep-out (clearance {clear:.3f} m)")
    return RunCheck(problems, sep, clear, len(set(order)))


def site_error(log: RunLog, ins: Install, site) -> float:
    """m, the robot's largest distance (truth: its odometry) from ``site`` during
    installation ``ins``; NaN without odometry then."""
    if ins.robot_id not in log.odom:
        return math.nan
    t, p = log.odom[ins.robot_id]
    inside = (t >= ins.start_s - 1e-9) & (t <= ins.end_s + 1e-9)
    if not inside.any():
        return math.nan
    return float(np.linalg.norm(p[inside] - site, axis=1).max())


def arrival_miss(log: RunLog, commit: Commit) -> float:
    """m, how far from its committed goal the robot truly was at the transfer's arrival
    (its odometry there -- the simulator publishes a sample at every arrival -- before
    station keeping moves it on); NaN without odometry."""
    if commit.robot_id not in log.odom:
        return math.nan
    t, p = log.odom[commit.robot_id]
    if len(t) == 0:
        return math.nan
    at = np.array([np.interp(commit.t_end_s, t, p[:, k]) for k in range(3)])
    return float(np.linalg.norm(at - commit.goal))


def delta_v_by_purpose(log: RunLog) -> dict[str, float]:
    """m/s, the sum of ``|dv|_1`` of every executed burn by purpose (``BURN_PURPOSES``)."""
    out = dict.fromkeys(BURN_PURPOSES, 0.0)
    for rows in log.burns.values():
        for _t_s, purpose, dv in rows:
            out[purpose] = out.get(purpose, 0.0) + float(np.abs(dv).sum())
    return out


def task_log(log: RunLog) -> list[dict]:
    """Per strut in execution order: ``strut, sve, robot, transfer_start_s, arrive_s,
    install_start_s, install_end_s, delta_v_mps`` (the transfer is the robot's committed
    trajectory for that task; no transfer = already at the site), ``arrival_miss_m`` (truth
    at the arrival, m; None without a transfer) and ``site_error_m`` (the robot's largest
    distance from the site during the installation, m)."""
    commits = {(c.robot_id, c.task_index): c for c in log.commits}
    by_strut = {t["strut"]: t for t in log.tasks}
    out = []
    for ins in log.installs:
        task = by_strut.get(ins.strut_id, {})
        c = commits.get((ins.robot_id, task.get("index", ins.task_index)))
        out.append({"strut": ins.strut_id, "sve": task.get("sve", ""),
                    "robot": ins.robot_id, "task_index": task.get("index", ins.task_index),
                    "transfer_start_s": c.t_start_s if c else None,
                    "arrive_s": c.t_end_s if c else None,
                    "install_start_s": ins.start_s,
                    "install_end_s": ins.end_s if math.isfinite(ins.end_s) else None,
                    "delta_v_mps": c.delta_v_mps if c else 0.0,
                    "arrival_miss_m": _num(arrival_miss(log, c)) if c else None,
                    "site_error_m": _num(site_error(log, ins, task["site"]))
                    if task else None})
    return out


def model_makespan(log: RunLog) -> float:
    """s, the sequencer's time model (what it optimised) for the mission: the
    ``assembly_time_s`` of the first sequence in the bag (the one the mission was started
    with; a replan's is in its ``sequences`` entry); nan without a sequence."""
    return float(log.sequences[0].get("assembly_time_s", math.nan)) if log.sequences \
        else math.nan


def predicted_makespan(log: RunLog, model, starts: dict) -> float:
    """s, the execution model's prediction of the mission: ``model.predict`` (an
    :class:`~truss_assembly.core.sequencing.execution.ExecutionModel`) on the first
    sequence's tasks (LVLH sites, robots, durations) with the robots starting at
    ``starts`` (robot id -> (3,) m, LVLH: their depots); nan without a sequence."""
    if not log.sequences or not log.sequences[0]["tasks"]:
        return math.nan
    tasks = log.sequences[0]["tasks"]
    from truss_assembly.core.sequencing.execution import predict_execution

    used = {int(t["robot"]) for t in tasks}
    return predict_execution([t["robot"] for t in tasks], [t["site"] for t in tasks],
                             [t["duration_s"] for t in tasks],
                             {r: p for r, p in starts.items() if int(r) in used},
                             model.cost, model.rules).makespan_s


def summary(log: RunLog, check: RunCheck, wall_time_s: float,
            predicted_makespan_s: float = math.nan, **extra) -> dict:
    """``summary.json`` content (fields of issue 6 plus ``problems`` and ``topics``):
    ``makespan_s`` is the executed one (s, first transfer start to the last installation
    end, from the bag), ``predicted_makespan_s`` the execution model's prediction
    (:func:`predicted_makespan`, s from the sequence's start; null when not given),
    ``model_makespan_s`` the sequencer's time model (:func:`model_makespan`)."""
    tl = task_log(log)
    ends = [e["install_end_s"] for e in tl if e["install_end_s"] is not None]
    starts = [e["transfer_start_s"] for e in tl if e["transfer_start_s"] is not None]
    starts += [e["install_start_s"] for e in tl]
    makespan = (max(ends) - min(starts)) if ends and starts else 0.0
    by_purpose = delta_v_by_purpose(log)
    errors = [e["site_error_m"] for e in tl if e["site_error_m"] is not None]
    return {"truss": log.truss_name, "robots": log.robots, "struts_total": len(log.tasks),
            "struts_assembled": check.struts_installed, "task_log": tl,
            "min_separation_m": _num(check.min_separation_m),
            "min_obstacle_clearance_m": _num(check.min_obstacle_clearance_m),
            "total_delta_v_mps": float(sum(log.delta_v_spent.values())),
            "makespan_s": float(makespan),
            "predicted_makespan_s": _num(predicted_makespan_s),
            "model_makespan_s": _num(model_makespan(log)),
            "wall_time_s": float(wall_time_s),
            "nominal_delta_v_mps": by_purpose["planned"],
            "correction_delta_v_mps": by_purpose["correction"],
            "station_keeping_delta_v_mps": by_purpose["station_keeping"],
            "delta_v_by_purpose_mps": by_purpose,
            "max_site_error_m": max(errors, default=None),
            "checks_passed": check.ok, "problems": check.problems,
            "topics": dict(sorted(log.topics.items())), **extra}


def _num(x: float):
    return float(x) if math.isfinite(x) else None
