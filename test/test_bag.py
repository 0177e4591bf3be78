"""Bags written by truss_assembly.bag are standard rosbag2/MCAP that real readers decode with
the definitions stored in the bag, and recording from the live graph loses nothing."""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")
pytest.importorskip("truss_assembly_interfaces.msg")

from viz_support import ros_env, write_run_bag  # noqa: E402

from truss_assembly import bag as tbag  # noqa: E402
from truss_assembly.core.errors import UserError  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("bag") / "run" / "bag"
    return path, write_run_bag(path)


def test_metadata_is_rosbag2_v9_mcap_with_qos_and_hashes(run_bag):
    path, written = run_bag
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == sum(len(v) for v in written.values())
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(topics) == set(written)
    for name, entry in topics.items():
        assert entry["message_count"] == len(written[name])
        qos = entry["topic_metadata"]["offered_qos_profiles"]
        durability = qos[0]["durability"]
        expected = "transient_local" if name in ("/truss/model", "/assembly/sequence") \
            else "volatile"
        assert durability == expected, name
        assert qos[0]["reliability"] == "reliable"
    # the hash of the project's types equals the one rosidl generated
    share = Path(sys.prefix) / "share" / "truss_assembly_interfaces" / "msg" / "Trajectory.json"
    if share.exists():
        rihs = json.loads(share.read_text())["type_hashes"][0]["hash_string"]
        hashes = {t["topic_metadata"]["type_description_hash"] for n, t in topics.items()
                  if n.endswith("/trajectory")}
        assert hashes == {rihs}


def test_anyreader_decodes_with_bag_definitions_only(run_bag):
    """A reader whose typestore lacks the project's types still decodes: definitions come
    from the bag."""
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from truss_assembly_interfaces.msg import Trajectory, Truss

    path, written = run_bag
    plain = get_typestore(Stores.ROS2_JAZZY)
    assert "truss_assembly_interfaces/msg/Truss" not in plain.types
    with AnyReader([path], default_typestore=plain) as reader:
        conns = {c.topic: c for c in reader.connections}
        truss_raw = next(raw for c, _t, raw in reader.messages([conns["/truss/model"]]))
        truss = reader.deserialize(truss_raw, conns["/truss/model"].msgtype)
        ref = deserialize_message(written["/truss/model"][0], Truss)
        assert truss.name == ref.name == "test_truss"
        assert list(truss.strut_ids) == list(ref.strut_ids)
        assert [p.z for p in truss.node_positions] == [p.z for p in ref.node_positions]
        trajs = [reader.deserialize(raw, c.msgtype)
                 for c, _t, raw in reader.messages([conns["/robot_2/trajectory"]])]
    refs = [deserialize_message(b, Trajectory) for b in written["/robot_2/trajectory"]]
    assert len(trajs) == len(refs) == 3
    for got, want in zip(trajs, refs):
        np.testing.assert_array_equal(got.sample_states, np.asarray(want.sample_states))
        assert got.impulses[1].delta_v.y == want.impulses[1].delta_v.y
        assert got.delta_v_mps == want.delta_v_mps


def test_mcap_ros2_decoder_reads_every_message(run_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message
    from truss_assembly_interfaces.msg import RobotState

    path, written = run_bag
    (mcap_file,) = path.glob("*.mcap")
    counts: dict[str, int] = {}
    states = []
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        truss_schema = next(s for s in summary.schemas.values()
                            if s.name == "truss_assembly_interfaces/msg/Truss")
        assert b"MSG: truss_assembly_interfaces/Sve" in truss_schema.data
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message.data == written[channel.topic][counts[channel.topic] - 1]
            if channel.topic == "/robot_3/state":
                states.append(decoded)
    assert counts == {k: len(v) for k, v in written.items()}
    ref = [deserialize_message(b, RobotState) for b in written["/robot_3/state"]]
    assert [s.mode for s in states] == [r.mode for r in ref]
    np.testing.assert_array_equal([s.state for s in states], [list(r.state) for r in ref])


def test_bag_info_and_reader_helpers(run_bag, tmp_path):
    path, written = run_bag
    info = tbag.bag_info(path.parent)  # a run folder resolves to its bag/
    assert info.path == path
    assert info.topics["/assembly/sequence"].latched
    assert not info.topics["/clock"].latched
    assert info.custom_data[tbag.CUSTOM_CELL_NAME] == "test_cell"
    msgs = list(tbag.read_messages(path, topics=["/clock"]))
    assert [m.data for m in msgs] == written["/clock"]
    assert all(a.t_ns < b.t_ns for a, b in zip(msgs, msgs[1:]))
    with pytest.raises(UserError):
        tbag.resolve_bag(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="not a rosbag2"):
        tbag.resolve_bag(tmp_path / "empty")


def test_qos_conversions_roundtrip():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    q = tbag.qos_to_bag(latched)
    assert tbag.is_latched([q])
    replay = tbag.replay_qos_profile([q])
    assert replay.durability == DurabilityPolicy.TRANSIENT_LOCAL and replay.depth == 1
    best_effort = tbag.qos_to_bag(QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    replay = tbag.replay_qos_profile([best_effort, tbag.bag_qos()])
    assert replay.reliability == ReliabilityPolicy.BEST_EFFORT
    assert replay.durability == DurabilityPolicy.VOLATILE and replay.depth == 10
    assert not tbag.is_latched([q, tbag.bag_qos()])


def test_recording_live_publishers_loses_nothing(tmp_path, monkeypatch):
    """Real publishers in one process, TopicRecorder in the same graph: per topic, the bag
    holds every published message, bytes equal to the wire form of the message."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from truss_assembly_interfaces.msg import RobotState, Truss

    env = ros_env(60 + (os.getpid() + 7) % 100, str(tmp_path / "log"))
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    pub_node = rclpy.create_node("bag_test_pub", context=ctx)
    latched_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
    truss_pub = pub_node.create_publisher(Truss, "/truss/model", latched_qos)
    state_pub = pub_node.create_publisher(RobotState, "/robot_1/state", 10)
    truss = Truss(name="live", strut_ids=[1, 2, 3], strut_radius_m=0.05)
    truss_pub.publish(truss)  # before the recorder exists: must arrive (latched)
    rec_node = rclpy.create_node("bag_test_rec", context=ctx)
    writer = tbag.BagWriter(tmp_path / "live").open()
    recorder = tbag.TopicRecorder(
        rec_node, writer, {"/truss/model": "truss_assembly_interfaces/msg/Truss",
                           "/robot_1/state": "truss_assembly_interfaces/msg/RobotState"},
        latched={"/truss/model"})
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(rec_node)
    stop = threading.Event()
    spinner = threading.Thread(
        target=lambda: [executor.spin_once(timeout_sec=0.02) for _ in iter(stop.is_set, True)],
        daemon=True)
    recorder.start()
    spinner.start()
    sent = []
    try:
        deadline = time.monotonic() + 10
        while state_pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        for k in range(200):
            msg = RobotState(robot_id=1, mode=k % 4, current_task=k,
                             delta_v_spent_mps=0.001 * k)
            msg.state = [float(k), 0.5 * k, -k, 0.0, 1e-3 * k, 0.0]
            state_pub.publish(msg)
            sent.append(tbag.wire_form(serialize_message(msg), tbag.msgtype_of(msg)))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (writer.counts["/robot_1/state"] < 200
                                               or writer.counts["/truss/model"] < 1):
            time.sleep(0.01)
    finally:
        stop.set()
        spinner.join()
        recorder.stop()
        writer.close()
        rec_node.destroy_node()
        pub_node.destroy_node()
        rclpy.shutdown(context=ctx)
    got = {}
    for m in tbag.read_messages(tmp_path / "live"):
        got.setdefault(m.topic, []).append(m.data)
    assert got["/robot_1/state"] == sent
    assert got["/truss/model"] == [tbag.wire_form(serialize_message(truss), tbag.msgtype_of(truss))]
    info = tbag.bag_info(tmp_path / "live")
    assert info.topics["/truss/model"].latched  # offered QoS taken from the graph
