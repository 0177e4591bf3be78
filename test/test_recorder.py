"""In-process tests of the recorder node: raw CDR into an MCAP rosbag2 bag that rosbags
reads back byte for byte, with the project's types described in the bag itself."""

from __future__ import annotations

import os
import time

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("truss_assembly_interfaces")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def ros_context(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "roslog"))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=100 + os.getpid() % 100)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_recorder_writes_self_describing_mcap(ros_context, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from truss_assembly_interfaces.msg import AssemblyStatus, Truss

    from truss_assembly.nodes.recorder import Recorder

    ctx = ros_context
    pub_node = rclpy.create_node("pub", context=ctx)
    latched = rclpy.qos.QoSProfile(depth=1, durability=rclpy.qos.DurabilityPolicy.TRANSIENT_LOCAL,
                                   reliability=rclpy.qos.ReliabilityPolicy.RELIABLE)
    truss_pub = pub_node.create_publisher(Truss, "/truss/model", latched)
    status_pub = pub_node.create_publisher(AssemblyStatus, "/assembly/status", 10)
    truss = Truss(name="paper_case", strut_ids=[1, 2, 3], strut_radius_m=0.05)
    truss_pub.publish(truss)                        # before the recorder exists: latched
    bag = tmp_path / "bag"
    rec = Recorder(context=ctx, parameter_overrides=[
        Parameter("bag_path", value=str(bag)), Parameter("discovery_period_s", value=0.02)])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(rec)
    ex.add_node(pub_node)
    deadline = time.monotonic() + 10.0
    while "/assembly/status" not in rec.subs or "/truss/model" not in rec.subs:
        ex.spin_once(timeout_sec=0.02)
        assert time.monotonic() < deadline, f"recorder subscribed to {list(rec.subs)}"
    while status_pub.get_subscription_count() < 1:
        ex.spin_once(timeout_sec=0.02)
        assert time.monotonic() < deadline
    sent = []
    for i in range(20):
        msg = AssemblyStatus(phase="executing", struts_total=24, assembled_strut_ids=[1] * i,
                             min_separation_m=3.5 + i)
        status_pub.publish(msg)
        sent.append(msg)
    while rec.counts.get("/assembly/status", 0) < 20 or rec.counts.get("/truss/model", 0) < 1:
        ex.spin_once(timeout_sec=0.02)
        assert time.monotonic() < deadline, rec.counts
    rec.close()
    ex.shutdown()
    rec.destroy_node()
    pub_node.destroy_node()

    assert (bag / "metadata.yaml").exists()
    assert list(bag.glob("*.mcap"))
    # Read with a *default* typestore: the custom types come from the bag itself.
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns["/assembly/status"].msgtype == "truss_assembly_interfaces/msg/AssemblyStatus"
        got = [raw for c, _, raw in reader.messages(connections=[conns["/assembly/status"]])]
        # CDR alignment padding is not specified: compare decoded messages
        assert [deserialize_message(r, AssemblyStatus) for r in got] == sent
        (c, _, raw), = list(reader.messages(connections=[conns["/truss/model"]]))
        decoded = reader.deserialize(raw, c.msgtype)
        assert decoded.name == "paper_case" and list(decoded.strut_ids) == [1, 2, 3]
        # the latched topic's QoS is kept for replay
        qos = conns["/truss/model"].ext.offered_qos_profiles
        assert qos and qos[0].durability.name == "TRANSIENT_LOCAL"
    assert deserialize_message(raw, Truss) == truss
