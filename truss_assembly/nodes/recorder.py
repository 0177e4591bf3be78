"""``recorder`` node: records every topic of the cell into a rosbag2 bag (MCAP storage).

Subscriptions are raw (``raw=True``): the CDR bytes rclpy receives are written unchanged
with the ``rosbags`` writer (rosbag2 format version 9, ``metadata.yaml`` as rosbag2 writes
it). The project's own types (``truss_assembly_interfaces``) are registered from their
``.msg`` text, so the bag stores their definitions and is self-describing: ``rosbags``'
``AnyReader``, the ``mcap`` readers and ``ros2 bag`` decode it without this project.

Topics are discovered from the ROS graph (every ``wall_period_s``); each new topic whose
type the typestore knows is subscribed with the QoS its publishers offer: reliable when
all publishers are reliable (else best effort), transient-local when all are (latched
topics such as ``/truss/model`` and ``/assembly/sequence`` are then received in full by a
late recorder), keep-last ``depth``. The offered QoS is stored in the bag's metadata so a
replay can latch what was latched. Hidden topics (action internals) and ``exclude_topics``
are skipped. Bag timestamps are receive times in ns of the system (wall) clock, as
``ros2 bag record`` does by default.

Parameters: ``bag_path`` (str, folder to create; must not exist), ``storage`` ("mcap" or
"sqlite3"), ``exclude_topics`` (str[]), ``depth`` (int), ``discovery_period_s`` (float, s
of wall time). The recorder never blocks its executor: a callback writes one message.
"""

from __future__ import annotations

import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

INTERFACES_PACKAGE = "truss_assembly_interfaces"
DEFAULT_EXCLUDES = ["/rosout", "/parameter_events"]


def interface_msg_dir() -> Path:
    """Folder with the project's ``.msg`` files: the installed share folder of
    ``truss_assembly_interfaces``, else ``msg_defs/msg`` of the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(INTERFACES_PACKAGE)) / "msg"
        if share.is_dir():
            return share
    except Exception:  # noqa: BLE001 - not on an ament index: fall back to the source tree
        pass
    import truss_assembly_interfaces
    for base in [Path(truss_assembly_interfaces.__file__).resolve()] + \
            [Path(__file__).resolve()]:
        for parent in base.parents:
            for cand in (parent / "share" / INTERFACES_PACKAGE / "msg",
                         parent / "msg_defs" / "msg"):
                if cand.is_dir():
                    return cand
    raise FileNotFoundError(f"no .msg files of {INTERFACES_PACKAGE} found")


def project_typestore(msg_dir: Path | None = None):
    """A ``rosbags`` ROS 2 Jazzy typestore with the project's message types registered
    from their ``.msg`` text."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = msg_dir or interface_msg_dir()
    types = {}
    for f in sorted(Path(msg_dir).glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"{INTERFACES_PACKAGE}/msg/{f.stem}"))
    store.register(types)
    return store


def qos_for_publishers(infos, depth: int) -> QoSProfile:
    """The subscription QoS that matches every publisher in ``infos`` (TopicEndpointInfo)."""
    reliable = bool(infos) and all(
        i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def bag_qos(qos: QoSProfile):
    """A publisher's QoS as ``rosbags``' :class:`Qos` (stored as rosbag2 metadata)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def t(d) -> QosTime:
        ns = int(getattr(d, "nanoseconds", 0))
        return QosTime(ns // 10**9, ns % 10**9)

    def enum(cls, value):
        try:
            return cls(int(value))
        except ValueError:
            return cls.UNKNOWN

    return Qos(enum(QosHistory, qos.history), int(qos.depth),
               enum(QosReliability, qos.reliability), enum(QosDurability, qos.durability),
               t(qos.deadline), t(qos.lifespan), enum(QosLiveliness, qos.liveliness),
               t(qos.liveliness_lease_duration), bool(qos.avoid_ros_namespace_conventions))


class Recorder(Node):
    """Records the cell's topics (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        self.declare_parameter("bag_path", "bag")
        self.declare_parameter("storage", "mcap")
        self.declare_parameter("exclude_topics", DEFAULT_EXCLUDES)
        self.declare_parameter("depth", 1000)
        self.declare_parameter("discovery_period_s", 0.05)
        from rosbags.rosbag2 import StoragePlugin, Writer

        storage = self.get_parameter("storage").value.lower()
        if storage not in ("mcap", "sqlite3"):
            raise ValueError(f"recorder: storage must be 'mcap' or 'sqlite3', got {storage!r}")
        self.depth = int(self.get_parameter("depth").value)
        if self.depth < 1:
            raise ValueError("recorder: depth must be >= 1")
        self.excludes = set(self.get_parameter("exclude_topics").value)
        self.typestore = project_typestore()
        self.bag_path = Path(self.get_parameter("bag_path").value)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self.writer = Writer(self.bag_path, version=9, storage_plugin=plugin)
        self.writer.open()
        self.connections = {}
        self.subs = {}
        self.counts: dict[str, int] = {}
        self._closed = False
        period = float(self.get_parameter("discovery_period_s").value)
        self._discover()
        self.timer = self.create_timer(period, self._discover)
        self.get_logger().info(f"recording to {self.bag_path} ({storage})")

    def _known(self, msgtype: str) -> bool:
        return msgtype in self.typestore.fielddefs

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or topic in self.excludes or "/_" in topic:
                continue
            if len(types) != 1 or not self._known(types[0]):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            qos = qos_for_publishers(infos, self.depth)
            msgtype = types[0]
            conn = self.writer.add_connection(
                topic, msgtype, typestore=self.typestore,
                offered_qos_profiles=_offered(infos))
            self.connections[topic] = conn
            self.counts[topic] = 0
            self.subs[topic] = self.create_subscription(
                self._msg_class(msgtype), topic, self._make_cb(topic), qos, raw=True)

    @staticmethod
    def _msg_class(msgtype: str):
        pkg, kind, name = msgtype.split("/")
        import importlib
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)

    def _make_cb(self, topic: str):
        conn = self.connections[topic]

        def cb(raw: bytes) -> None:
            if self._closed:
                return
            self.writer.write(conn, time.time_ns(), raw)
            self.counts[topic] += 1
        return cb

    def close(self) -> None:
        """Finish the bag (metadata.yaml, MCAP summary); idempotent."""
        if not self._closed:
            self._closed = True
            self.writer.close()


def _offered(infos) -> list:
    return [bag_qos(i.qos_profile) for i in infos]


def main(args=None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = Recorder()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
