"""The Rerun view's conversion (bag -> entities), its live hand-off and ``truss-cell view``'s
file and option handling -- fast: a synthetic run bag (test/viz_support.py), no cell run.

Frame LVLH (x radial, y along-track, z normal), m, m/s; times in s of sim time.
"""

from __future__ import annotations

import math
import threading
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("rerun")
pytest.importorskip("rclpy")
pytest.importorskip("truss_assembly_interfaces.msg")

from viz_support import (  # noqa: E402
    DEPOTS,
    NODES,
    OBSTACLE,
    STRUTS,
    T0,
    plan_run,
    robot_position,
    write_run_bag,
)

from truss_assembly.core.config import cell_config_from_text  # noqa: E402
from truss_assembly.viewer import scene as sc  # noqa: E402
from truss_assembly.viewer.live import LiveFeed, is_frame  # noqa: E402
from truss_assembly.viewer.recording import read_rrd, replay_bag  # noqa: E402

pytestmark = pytest.mark.ros

SHOW_S = 5.0
CONFIG = f"""\
/**:
  ros__parameters:
    cell: {{name: test_cell, num_robots: 3}}
    robots: {{radius_m: 0.4, plume_half_angle_rad: 0.3, plume_length_m: 3.0}}
    keep_outs:
      centers_m: [{OBSTACLE[0][0]}, {OBSTACLE[0][1]}, {OBSTACLE[0][2]}]
      radii_m: [{OBSTACLE[1]}]
coordinator:
  ros__parameters:
    coordination: {{min_separation_m: 1.75}}
"""


class ListSink:
    """Keeps every logged entity: ``(path, archetype, time_s)``."""

    def __init__(self):
        self.entries: list[tuple[str, object, float | None]] = []

    def __call__(self, path, archetype, time_s):
        self.entries.append((path, archetype, time_s))

    def at(self, path: str, kind: str | None = None):
        return [(a, t) for p, a, t in self.entries
                if p == path and (kind is None or type(a).__name__ == kind)]


def values(archetype, name: str) -> list:
    """A field of a Rerun archetype as Python values (None when not set)."""
    batch = getattr(archetype, name)
    return None if batch is None else batch.as_arrow_array().to_pylist()


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    run = tmp_path_factory.mktemp("viewer_run")
    write_run_bag(run / "bag", cell_config_text=CONFIG)
    return run / "bag"


@pytest.fixture(scope="module")
def options():
    return sc.SceneOptions.from_config(cell_config_from_text(CONFIG, "cell.yaml"),
                                       burn_show_s=SHOW_S)


@pytest.fixture(scope="module")
def replay(bag, options):
    sink = ListSink()
    scene = replay_bag(bag, sink, options)
    return sink, scene


def test_options_come_from_the_cell_config(options):
    assert options.robot_radius_m == 0.4 and options.min_separation_m == 1.75
    assert options.plume_half_angle_rad == 0.3 and options.plume_length_m == 3.0
    (ko,) = options.keep_outs
    np.testing.assert_allclose(ko.centers[0], OBSTACLE[0])
    assert ko.radius_m == OBSTACLE[1]
    with pytest.raises(ValueError, match="burn_show_s"):
        sc.SceneOptions(burn_show_s=-1.0)
    with pytest.raises(ValueError, match="plume_half_angle_rad"):
        sc.SceneOptions(plume_half_angle_rad=math.pi / 2)


def test_static_entities_axes_keep_outs_and_truss_nodes(replay):
    sink, _ = replay
    (axes, t), = sink.at("world/lvlh_axes")
    assert t is None
    assert values(axes, "labels") == ["x radial (m)", "y along-track (m)", "z normal (m)"]
    np.testing.assert_allclose(values(axes, "vectors"), 8.0 * np.eye(3))
    (keep_outs, t), = sink.at("world/keep_outs")
    assert t is None
    np.testing.assert_allclose(values(keep_outs, "centers"), [OBSTACLE[0]])
    np.testing.assert_allclose(values(keep_outs, "half_sizes"), [[OBSTACLE[1]] * 3])
    (nodes, t), = sink.at("world/truss/nodes")
    assert t is None and len(values(nodes, "positions")) == 5


def test_struts_are_faint_until_installed_then_solid(replay):
    """Each strut: pending (translucent) at the truss's stamp, installing when its robot's
    state says ASSEMBLING it, installed when the status lists it -- the plan's times."""
    sink, _ = replay
    plan = plan_run()
    assert len({p for p, _a, _t in sink.entries if p.startswith("world/truss/struts/")}) \
        == len(STRUTS)
    for _robot, _task, strut, s0, s1 in plan.installs:
        logged = sink.at(sc.strut_path(strut), "Capsules3D")
        states = [values(a, "labels")[0].split("(")[1].rstrip(")") for a, _t in logged]
        assert states == ["pending", "installing", "installed"], strut
        assert [t for _a, t in logged] == [T0, s0, s1]
        colours = [values(a, "colors")[0] for a, _t in logged]
        assert colours == [_rgba32(sc.PENDING), _rgba32(sc.INSTALLING), _rgba32(sc.INSTALLED)]
        radii = [values(a, "radii")[0] for a, _t in logged]
        assert radii[0] < radii[2]                          # faint: pale and thin
        pending = logged[0][0]
        node_a, node_b = STRUTS[strut]
        a, b = np.array(NODES[node_a]), np.array(NODES[node_b])
        np.testing.assert_allclose(values(pending, "translations"), [a])
        np.testing.assert_allclose(values(pending, "lengths"), [np.linalg.norm(b - a)],
                                   rtol=1e-6)
        # the capsule's axis (+z turned by its quaternion) runs from node a to node b
        q = np.array(values(pending, "quaternions")[0])
        np.testing.assert_allclose(_rotate(q, [0, 0, 1]), (b - a) / np.linalg.norm(b - a),
                                   atol=1e-6)


def _rgba32(rgba) -> int:
    r, g, b, a = rgba
    return (r << 24) | (g << 16) | (b << 8) | a


def _rotate(q, v):
    """Vector ``v`` turned by unit quaternion ``q`` = (x, y, z, w)."""
    u, w = np.asarray(q[:3], float), float(q[3])
    v = np.asarray(v, float)
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


@pytest.mark.parametrize("direction", [(1, 0, 0), (0, 0, 1), (0, 0, -1), (1, -2, 0.5),
                                       (-0.3, 0.2, -4)])
def test_quaternion_turns_z_onto_the_strut_axis(direction):
    d = np.asarray(direction, float)
    q = sc.quaternion_z_to(d)
    assert math.isclose(float(np.linalg.norm(q)), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(_rotate(q, [0, 0, 1]), d / np.linalg.norm(d), atol=1e-12)


def test_bodies_and_flown_tracks_follow_the_odometry(replay):
    sink, _ = replay
    plan = plan_run()
    for r in DEPOTS:
        bodies = sink.at(sc.robot_path(r, "body"), "Ellipsoids3D")
        assert len(bodies) > 100
        for body, t in bodies:
            np.testing.assert_allclose(values(body, "centers")[0],   # float32 in Rerun
                                       robot_position(plan, r, t), atol=1e-5)
        full = [(b, t) for b, t in bodies if values(b, "labels") is not None]
        assert full[0][1] == T0
        np.testing.assert_allclose(values(full[0][0], "half_sizes"), [[0.4] * 3], rtol=1e-6)
        assert any("(transfer)" in values(b, "labels")[0] for b, _t in full)
        segments = [(values(a, "strips")[0], t) for a, t in sink.at(sc.robot_path(r, "track"))]
        assert segments and all(t > T0 for _s, t in segments)
        for (_p0, p1), t in segments:
            np.testing.assert_allclose(p1, robot_position(plan, r, t), atol=1e-5)
        # consecutive segments join: a continuous track
        for (_a, b), (c, _d) in zip((s for s, _t in segments), (s for s, _t in segments[1:])):
            np.testing.assert_allclose(b, c)


def _trajectories(bag):
    from truss_assembly.bag import BagDecoder

    with BagDecoder(bag) as dec:
        return [msg for topic, _t, msg in dec.messages() if topic.endswith("/trajectory")]


def test_committed_trajectory_shown_from_commit_to_arrival(bag, replay):
    sink, _ = replay
    trajs = _trajectories(bag)
    for r in DEPOTS:
        mine = [m for m in trajs if m.robot_id == r]
        logged = sink.at(sc.robot_path(r, "committed"))
        lines = [(a, t) for a, t in logged if type(a).__name__ == "LineStrips3D"]
        clears = [t for a, t in logged if type(a).__name__ == "Clear"]
        assert len(lines) == len(mine)
        for (line, t), msg in zip(lines, mine):
            assert t == sc.stamp_s(msg.header.stamp)
            np.testing.assert_allclose(values(line, "strips")[0],
                                       np.asarray(msg.sample_states).reshape(-1, 6)[:, :3])
        assert clears == [float(m.t_end_s) for m in mine]


def test_burns_are_arrows_with_exhaust_cones_at_the_impulses(bag, replay, options):
    """Every impulse of the committed trajectories is drawn at its time, from the robot's
    odometry position: ΔV arrow (arrow_m_per_mps m per m/s) and a cone opening along -ΔV
    with the plume's half-angle and length; both cleared burn_show_s later."""
    sink, _ = replay
    plan = plan_run()
    for r in DEPOTS:
        impulses = sorted((float(i.t_s), sc._vec(i.delta_v)) for m in _trajectories(bag)
                          if m.robot_id == r for i in m.impulses)
        arrows = sink.at(sc.robot_path(r, "burn"), "Arrows3D")
        cones = sink.at(sc.robot_path(r, "plume"), "Mesh3D")
        assert [t for _a, t in arrows] == [t for t, _dv in impulses] == [t for _c, t in cones]
        for (arrow, t), (_t, dv), (cone, _tc) in zip(arrows, impulses, cones):
            pos = robot_position(plan, r, t)
            np.testing.assert_allclose(values(arrow, "origins")[0], pos, atol=1e-5)
            np.testing.assert_allclose(values(arrow, "vectors")[0],
                                       dv * options.arrow_m_per_mps, rtol=1e-6, atol=1e-7)
            tris = np.array(values(cone, "vertex_positions"))
            apex_dist = np.linalg.norm(tris - pos, axis=1)
            assert apex_dist.max() == pytest.approx(options.plume_length_m, rel=1e-5)
            base = tris[apex_dist > 0.99 * options.plume_length_m]
            axis = (base.mean(axis=0) - pos) / np.linalg.norm(base.mean(axis=0) - pos)
            np.testing.assert_allclose(axis, -dv / np.linalg.norm(dv), atol=1e-5)
            cos = (base - pos) @ axis / np.linalg.norm(base - pos, axis=1)
            np.testing.assert_allclose(np.arccos(np.clip(cos, -1, 1)),
                                       options.plume_half_angle_rad, atol=1e-5)
        clears = [t for a, t in sink.at(sc.robot_path(r, "burn")) if type(a).__name__ == "Clear"]
        times = [t for t, _dv in impulses]
        expected = [t + SHOW_S for t, nxt in zip(times, times[1:] + [math.inf])
                    if nxt > t + SHOW_S]
        assert clears == expected


def test_distances_between_robots_and_the_separation_limit(replay):
    sink, _ = replay
    plan = plan_run()
    pairs = [(1, 2), (1, 3), (2, 3)]
    for a, b in pairs:
        style = [x for x, t in sink.at(sc.pair_path(a, b), "SeriesLines")]
        assert values(style[0], "names") == [f"robot {a} - robot {b} (m)"]
        series = sink.at(sc.pair_path(a, b), "Scalars")
        assert len(series) > 100
        for s, t in series:
            expected = np.linalg.norm(robot_position(plan, a, t) - robot_position(plan, b, t))
            assert values(s, "scalars")[0] == pytest.approx(expected, abs=1e-12)
    limit = sink.at("plots/distance/separation_limit", "Scalars")
    assert {values(s, "scalars")[0] for s, _t in limit} == {1.75}
    assert len(limit) == len(sink.at(sc.pair_path(1, 2), "Scalars"))
    (style, _t), = sink.at("plots/distance/separation_limit", "SeriesLines")
    assert values(style, "names") == ["separation limit 1.75 m"]


def test_status_tasks_and_events_as_text(replay):
    sink, scene = replay
    status, t_last = sink.at("text/status")[-1]
    text = values(status, "text")[0]
    assert "Assembly: done" in text and "| 9 / 9 |" in text and f"| {t_last:.0f} s |" in text
    assert values(status, "media_type") == ["text/markdown"]
    tasks = values(sink.at("text/tasks")[-1][0], "text")[0]
    rows = [line for line in tasks.splitlines() if line.startswith("| ") and "strut" not in line]
    assert len(rows) == 9 and all(row.endswith("| installed |") for row in rows)
    middle = values(sink.at("text/tasks")[len(sink.at("text/tasks")) // 2][0], "text")[0]
    assert "pending" in middle
    events = [values(a, "text")[0] for a, _t in sink.at("text/events")]
    assert any(e.startswith("sequence 1 (aco): 9 tasks") for e in events)
    assert sum(" committed task " in e for e in events) == 9
    assert sum(e.endswith(" installed") for e in events) == 9
    assert scene.counts["/truss/model"] == 1 and scene.counts["/robot_1/odom"] > 100


def _message(**fields):
    return SimpleNamespace(**fields)


def _stamp(t):
    return SimpleNamespace(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


def _traj(robot, start, end, impulse_times):
    times = np.linspace(start, end, 5)
    states = np.zeros((5, 6))
    states[:, 0] = np.linspace(0.0, 4.0, 5)
    return _message(header=_message(stamp=_stamp(start - 50)), robot_id=robot, task_index=0,
                    t_start_s=start, t_end_s=end, sample_times_s=times,
                    sample_states=states.ravel(), start_state=states[0], goal_state=states[-1],
                    delta_v_mps=0.1,
                    impulses=[_message(t_s=t, delta_v=_message(x=0.01, y=0.0, z=0.0))
                              for t in impulse_times])


def _odom(t, x):
    return _message(header=_message(stamp=_stamp(t)),
                    pose=_message(pose=_message(position=_message(x=x, y=0.0, z=0.0))))


def test_a_newer_commit_cancels_burns_not_flown_and_a_burns_topic_wins():
    sink = ListSink()
    scene = sc.Scene(sink, sc.SceneOptions(burn_show_s=1.0), robots=[1])
    scene.start()
    scene.feed("/robot_1/trajectory", _traj(1, 100.0, 200.0, [100.0, 150.0, 200.0]))
    scene.feed("/robot_1/odom", _odom(100.0, 0.0))
    scene.feed("/robot_1/trajectory", _traj(1, 120.0, 220.0, [120.0, 220.0]))  # replan
    for t in (110.0, 120.0, 150.0, 200.0, 220.0):
        scene.feed("/robot_1/odom", _odom(t, t / 100))
    scene.finish()
    drawn = [t for _a, t in sink.at("world/robots/robot_1/burn", "Arrows3D")]
    assert drawn == [100.0, 120.0, 220.0]            # 150 and 200 superseded, never drawn

    # the simulator's /robot_<i>/burns (Burn: executed dv, purpose, state right after)
    sink = ListSink()
    scene = sc.Scene(sink, sc.SceneOptions(), robots=[1], applied_burns=[1])
    scene.start()
    scene.feed("/robot_1/odom", _odom(90.0, 1.0))
    scene.feed("/robot_1/trajectory", _traj(1, 100.0, 200.0, [100.0, 200.0]))
    scene.feed("/robot_1/odom", _odom(100.0, 2.0))
    for t, dv, x, purpose in ((100.0, (0.0, 0.02, 0.0), 2.0, "planned"),
                              (130.0, (0.0, 0.0, 0.03), 2.5, "correction")):
        scene.feed("/robot_1/burns", _message(
            header=_message(stamp=_stamp(t)), robot_id=1, purpose=purpose,
            delta_v=_message(x=dv[0], y=dv[1], z=dv[2]), state=[x, 0.0, 0.0, 0.0, 0.0, 0.0]))
    scene.feed("/robot_1/odom", _odom(200.0, 3.0))
    arrows = sink.at("world/robots/robot_1/burn", "Arrows3D")
    assert [t for _a, t in arrows] == [100.0, 130.0]           # the topic's, not the plan's
    np.testing.assert_allclose(values(arrows[0][0], "origins")[0], [2.0, 0.0, 0.0])
    np.testing.assert_allclose(values(arrows[1][0], "origins")[0], [2.5, 0.0, 0.0])
    np.testing.assert_allclose(values(arrows[1][0], "vectors")[0], [0.0, 0.0, 0.3])
    events = [values(a, "text")[0] for a, _t in sink.at("text/events")]
    assert any(e.startswith("robot 1 burn (correction) ΔV") for e in events)


def test_robot_ids_from_topics():
    robots, burns = sc.robot_ids_from_topics(
        ["/clock", "/robot_2/odom", "/robot_10/state", "/robot_2/burns", "/robot_3/path"])
    assert robots == [2, 10] and burns == [2]


def _live_entries(bag, options, max_frames, convert_wrapper=None):
    """The bag's raw CDR bytes through a LiveFeed (as the viewer node hands them over)."""
    from truss_assembly.bag import bag_info, read_messages

    info = bag_info(bag)
    sink = ListSink()
    robots, burns = sc.robot_ids_from_topics(info.topics)
    scene = sc.Scene(sink, options, robots=robots, applied_burns=burns)
    scene.start()
    feed = LiveFeed(convert_wrapper(scene.feed) if convert_wrapper else scene.feed,
                    max_frames=max_frames).start()
    for msg in read_messages(bag):
        feed.put(msg.topic, msg.msgtype, msg.data)
    return sink, scene, feed


def test_live_feed_converts_exactly_what_the_replay_does(bag, options, replay):
    """Raw CDR -> LiveFeed -> decode with the project typestore -> the same Scene: the same
    entities at the same times as the bag replay (nothing dropped with room enough)."""
    sink, scene, feed = _live_entries(bag, options, max_frames=100_000)
    feed.close(drain_s=30.0)
    scene.finish()
    assert feed.dropped == 0 and not feed.errors and feed.converted == feed.received
    replay_sink, _ = replay

    def key(entries):
        return [(p, type(a).__name__, t) for p, a, t in entries]
    assert key(sink.entries) == key(replay_sink.entries)
    for (p, a, _t), (_p, b, _u) in zip(sink.entries, replay_sink.entries):
        if type(a).__name__ in ("Ellipsoids3D", "Scalars", "Arrows3D"):
            field = {"Ellipsoids3D": "centers", "Scalars": "scalars",
                     "Arrows3D": "vectors"}[type(a).__name__]
            assert values(a, field) == values(b, field), p


def test_live_feed_drops_the_oldest_frames_and_never_waits(bag, options):
    """A converter that is stuck: put() still returns at once; beyond max_frames waiting the
    oldest frames go, the truss, sequence and trajectories never."""
    from truss_assembly.bag import read_messages

    release = threading.Event()
    seen: list[str] = []

    def stuck(convert):
        def wrapped(topic, msg):
            release.wait()
            seen.append(topic)
            convert(topic, msg)
        return wrapped

    done = threading.Event()
    result = {}

    def produce():
        result["feed"] = _live_entries(bag, options, max_frames=50, convert_wrapper=stuck)
        done.set()
    producer = threading.Thread(target=produce, daemon=True)
    producer.start()
    finished = done.wait(120.0)
    release.set()
    assert finished, "LiveFeed.put waited for a stuck converter"
    _sink, scene, feed = result["feed"]
    feed.close(drain_s=30.0)
    messages = list(read_messages(bag))
    essential = [m.topic for m in messages if not is_frame(m.topic)]
    frames = [m.topic for m in messages if is_frame(m.topic)]
    assert feed.received == len(messages)
    # waiting: at most max_frames frames, plus one batch the stuck worker had taken
    held = 50 + LiveFeed.BATCH
    assert feed.dropped >= len(frames) - held > 0
    assert feed.converted + feed.dropped == feed.received
    kept = [t for t in seen if not is_frame(t)]
    assert kept == essential                              # every one, in order
    assert sum(is_frame(t) for t in seen) <= held
    assert scene.counts["/robot_1/trajectory"] == essential.count("/robot_1/trajectory")


def test_view_cli_saves_an_rrd_the_sdk_reads_back(bag, tmp_path, capsys):
    from truss_assembly.cli import main

    rrd = tmp_path / "run.rrd"
    assert main(["view", str(bag.parent), "--save", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert f"saved {rrd}" in out and "the cell config stored in the bag" in out
    held = read_rrd(rrd)
    struts = sorted(p for p in held if p.startswith("/world/truss/struts/"))
    assert len(struts) == len(STRUTS)
    assert all(held[p]["rows"] == 3 for p in struts)       # pending, installing, installed
    for r in DEPOTS:
        for leaf, kind in (("body", "Ellipsoids3D"), ("track", "LineStrips3D"),
                           ("committed", "LineStrips3D"), ("burn", "Arrows3D"),
                           ("plume", "Mesh3D")):
            assert f"rerun.archetypes.{kind}" in held[f"/{sc.robot_path(r, leaf)}"]["archetypes"]
    for path in ("/plots/distance/robot_1-robot_2", "/plots/distance/separation_limit",
                 "/text/status", "/text/tasks", "/text/events", "/world/keep_outs",
                 "/world/lvlh_axes"):
        assert path in held, path


def test_view_cli_option_errors(bag, tmp_path, capsys, monkeypatch):
    from truss_assembly.cli import main

    assert main(["view", str(bag.parent), "--web", "--save", str(tmp_path / "x.rrd")]) == 2
    assert "choose one" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "nothing_here")]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["view", str(bag.parent), "--save", str(tmp_path / "no" / "x.rrd")]) == 2
    assert "folder does not exist" in capsys.readouterr().err
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert main(["view", str(bag.parent)]) == 2
    err = capsys.readouterr().err
    assert "no display" in err and "--web" in err and "--save" in err
    assert main(["run", "--web"]) == 2
    assert "only with --view" in capsys.readouterr().err
    assert main(["run", "--view"]) == 2
    assert "no display" in capsys.readouterr().err
