"""rosbag2 bags of a cell run: the one place that knows how a run's bag is written and read.

A run's bag is a standard rosbag2 bag (``metadata.yaml`` version 9, MCAP storage) that real
tools read without this project installed:

* every topic's message definition is stored in the bag (MCAP ``Schema`` records, encoding
  ``ros2msg``, with the project's own types from ``msg_defs/msg/*.msg``) with the RIHS01
  type hash rosidl computes, so ``rosbags``' ``AnyReader``, ``mcap-ros2-support`` and
  ``ros2 bag info/play`` decode it;
* every topic carries its publishers' ``offered_qos_profiles`` (as rosbag2 Jazzy writes
  them: ``history: keep_last``, ``durability: transient_local``, ...), so a replay re-latches
  the latched topics (``/truss/model``, ``/assembly/sequence``);
* ``custom_data`` in ``metadata.yaml`` may hold the cell configuration text
  (:data:`CUSTOM_CELL_CONFIG`), so a report needs nothing but the bag.

Payloads are CDR bytes exactly as they travelled (raw subscriptions write them unchanged).
Timestamps are log times in ns (the recorder's receive time; with ``use_sim_time`` that is
sim time, in ns since the target's periapsis passage).

Nothing here imports rclpy at import time: the reading side (reports) works in a plain
Python with ``rosbags``; the helpers that need rclpy import it when called.
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from truss_assembly.core.errors import UserError

INTERFACES_PACKAGE = "truss_assembly_interfaces"
CUSTOM_CELL_CONFIG = "truss_assembly.cell_config_yaml"  # custom_data key: cell.yaml text
CUSTOM_CELL_NAME = "truss_assembly.cell_name"  # custom_data key: cell name

# rmw's "infinite" duration as rosbag2 writes it (RMW_DURATION_INFINITE in sec + nsec).
_INFINITE = (9223372036, 854775807)

_SOURCE_MSG_DIR = Path(__file__).resolve().parents[1] / "msg_defs" / "msg"


# --------------------------------------------------------------------------- typestore


def msg_definition_dir() -> Path:
    """Folder holding the project's ``*.msg`` files.

    The source tree's ``msg_defs/msg`` when present, else the installed interface package's
    ``share/truss_assembly_interfaces/msg`` (on ``AMENT_PREFIX_PATH`` or the Python prefix).
    Raises :class:`UserError` when neither exists.
    """
    if _SOURCE_MSG_DIR.is_dir():
        return _SOURCE_MSG_DIR
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        candidate = Path(prefix) / "share" / INTERFACES_PACKAGE / "msg"
        if candidate.is_dir():
            return candidate
    raise UserError(INTERFACES_PACKAGE, "msg", "message definitions (*.msg) not found")


@functools.lru_cache(maxsize=4)
def project_typestore(msg_dir: str | None = None):
    """A rosbags ``Stores.ROS2_JAZZY`` typestore with the project's messages registered.

    The project's types are parsed from their ``.msg`` text (``msg_dir`` or
    :func:`msg_definition_dir`) with ``get_types_from_msg``; the RIHS01 hashes the store
    computes for them equal rosidl's. Standard types (std_msgs, geometry_msgs, nav_msgs,
    visualization_msgs, rosgraph_msgs, ...) come with the store.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    folder = Path(msg_dir) if msg_dir else msg_definition_dir()
    types: dict = {}
    for path in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{INTERFACES_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Name`` (imports ``pkg.msg``)."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise UserError(msgtype, "type", f"message type not importable ({exc})") from None


def msgtype_of(msg_or_class: Any) -> str:
    """``pkg/msg/Name`` of an rclpy message instance or class."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    pkg = cls.__module__.split(".")[0]
    return f"{pkg}/msg/{cls.__name__}"


# --------------------------------------------------------------------------- QoS


def bag_qos(*, reliable: bool = True, transient_local: bool = False, depth: int = 10,
            keep_all: bool = False):
    """A rosbags ``Qos`` (what ``offered_qos_profiles`` holds) from the usual knobs.

    Deadline, lifespan and liveliness lease are rmw's defaults written as rosbag2 writes
    them ("infinite" = 9223372036 s + 854775807 ns).
    """
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    inf = QosTime(*_INFINITE)
    return Qos(
        history=QosHistory.KEEP_ALL if keep_all else QosHistory.KEEP_LAST,
        depth=int(depth),
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=inf,
        lifespan=inf,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=inf,
        avoid_ros_namespace_conventions=False,
    )


def latched_bag_qos(depth: int = 1):
    """Reliable, transient-local, keep-last ``depth``: the project's latched topics."""
    return bag_qos(reliable=True, transient_local=True, depth=depth)


def _duration_to_qostime(duration) -> Any:
    from rosbags.interfaces import QosTime

    ns = int(duration.nanoseconds)
    if ns <= 0 or ns >= 2**63 - 1:
        return QosTime(*_INFINITE)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def qos_to_bag(profile) -> Any:
    """rclpy ``QoSProfile`` -> rosbags ``Qos`` (enum values are rmw's in both)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
    )

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_duration_to_qostime(profile.deadline),
        lifespan=_duration_to_qostime(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_duration_to_qostime(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def is_latched(qos_list: Sequence[Any]) -> bool:
    """True when every offered profile is transient-local (rosbag2 play's rule)."""
    from rosbags.interfaces import QosDurability

    return bool(qos_list) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in qos_list)


def replay_qos_profile(qos_list: Sequence[Any]):
    """The rclpy ``QoSProfile`` a replay publishes a topic with, from its offered profiles.

    Like ``ros2 bag play``: reliable unless some recorded publisher was best-effort,
    transient-local when all were (latched topics stay latched), keep-last with the
    largest recorded depth (at least 10 for volatile topics, so bursts are not dropped).
    No profiles recorded -> reliable volatile depth 10.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.interfaces import QosReliability

    latched = is_latched(qos_list)
    reliable = all(q.reliability != QosReliability.BEST_EFFORT for q in qos_list)
    depth = max([int(q.depth) for q in qos_list] + [1])
    if not latched:
        depth = max(depth, 10)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def offered_qos_from_graph(node, topic: str) -> list:
    """The offered QoS of every current publisher of ``topic`` (as rosbags ``Qos``).

    What a recorder stores as the topic's ``offered_qos_profiles``; call it after discovery
    found the publishers.
    """
    return [qos_to_bag(info.qos_profile) for info in node.get_publishers_info_by_topic(topic)]


# --------------------------------------------------------------------------- writing


def wire_form(data: bytes | memoryview, msgtype: str | None = None) -> bytes:
    """CDR bytes of a message as a DDS subscriber receives them.

    Two differences from what ``rclpy.serialization.serialize_message`` returns: the
    alignment padding inside the message is zero on the wire (rclpy leaves whatever was in
    memory there), and RTPS pads the whole payload with zeros to a multiple of 4 bytes. With
    ``msgtype`` the bytes are re-serialized through :func:`project_typestore` (zero padding);
    then zeros are appended up to a multiple of 4. A raw subscription (so any recorder) gets
    this form, and decoders read it back unchanged, so a bag built from messages with it is
    byte-identical to one recorded from the graph.
    """
    data = bytes(data)
    if msgtype is not None:
        store = project_typestore()
        data = bytes(store.serialize_cdr(store.deserialize_cdr(data, msgtype), msgtype))
    return data + b"\0" * (-len(data) % 4)


class BagWriter:
    """Writes a rosbag2 bag (version 9, MCAP) with definitions and QoS of every topic.

    ``path`` must not exist (rosbag2 never overwrites). Use as a context manager::

        with BagWriter(out / "bag", custom_data={CUSTOM_CELL_NAME: "paper_case"}) as bag:
            bag.add_topic("/truss/model", "truss_assembly_interfaces/msg/Truss",
                          latched_bag_qos())
            bag.write("/truss/model", t_ns, cdr_bytes)          # raw CDR, e.g. raw=True
            bag.write_message("/clock", t_ns, clock_msg)         # an rclpy message

    Timestamps are log times in ns (int). Types are looked up in :func:`project_typestore`
    unless ``msgdef``/``rihs01`` are given.
    """

    def __init__(self, path: str | Path, *, custom_data: dict[str, str] | None = None,
                 storage: str = "mcap", typestore=None):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        self._typestore = typestore or project_typestore()
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(str(key), str(value))
        self._open = False

    def open(self) -> BagWriter:
        self._writer.open()
        self._open = True
        return self

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def set_custom_data(self, key: str, value: str) -> None:
        """Add ``key: value`` to ``metadata.yaml`` ``custom_data`` (before :meth:`close`)."""
        self._writer.set_custom_data(str(key), str(value))

    @property
    def topics(self) -> list[str]:
        return list(self._connections)

    def add_topic(self, topic: str, msgtype: str, qos: Any = None, *,
                  msgdef: str | None = None, rihs01: str | None = None) -> None:
        """Register ``topic`` of ``msgtype`` with its offered QoS.

        ``qos``: a rosbags ``Qos``, an rclpy ``QoSProfile``, or a sequence of either (one per
        recorded publisher); ``None`` -> reliable volatile depth 10.
        """
        if topic in self._connections:
            raise ValueError(f"topic {topic} already added")
        from rosbags.interfaces import Qos

        if qos is None:
            qos_list = [bag_qos()]
        elif isinstance(qos, Qos) or not isinstance(qos, (list, tuple)):
            qos_list = [qos]
        else:
            qos_list = list(qos)
        qos_list = [q if isinstance(q, Qos) else qos_to_bag(q) for q in qos_list]
        kwargs: dict[str, Any] = {"offered_qos_profiles": qos_list}
        if msgdef is not None and rihs01 is not None:
            kwargs.update(msgdef=msgdef, rihs01=rihs01)
        else:
            kwargs["typestore"] = self._typestore
        self._connections[topic] = self._writer.add_connection(topic, msgtype, **kwargs)
        self.counts[topic] = 0

    def write(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Append CDR ``data`` on ``topic`` at log time ``t_ns`` (ns)."""
        self._writer.write(self._connections[topic], int(t_ns), bytes(data))
        self.counts[topic] += 1

    def write_message(self, topic: str, t_ns: int, msg: Any) -> bytes:
        """Serialize an rclpy message (``rclpy.serialization``, :func:`wire_form`) and append
        it; returns the bytes written."""
        from rclpy.serialization import serialize_message

        if topic not in self._connections:
            self.add_topic(topic, msgtype_of(msg))
        data = wire_form(serialize_message(msg), msgtype_of(msg))
        self.write(topic, t_ns, data)
        return data

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml``."""
        if self._open:
            self._writer.close()
            self._open = False


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: name, type, message count, offered QoS (rosbags ``Qos`` list)."""

    name: str
    msgtype: str
    count: int
    qos: tuple = ()
    msgdef: str = ""

    @property
    def latched(self) -> bool:
        return is_latched(self.qos)


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, type, log time (ns) and CDR payload."""

    topic: str
    msgtype: str
    t_ns: int
    data: bytes


@dataclass
class BagInfo:
    """What a bag holds: topics, time span (ns) and ``custom_data``."""

    path: Path
    topics: dict[str, BagTopic] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    message_count: int = 0
    custom_data: dict[str, str] = field(default_factory=dict)


def resolve_bag(path: str | Path) -> Path:
    """The rosbag2 folder for ``path``: a bag folder, a run folder holding ``bag/``, or an
    ``.mcap`` file inside a bag folder. Raises :class:`UserError` otherwise."""
    p = Path(path)
    if not p.exists():
        raise UserError(p, "path", "not found")
    if p.is_file():
        if p.suffix == ".mcap" and (p.parent / "metadata.yaml").exists():
            return p.parent
        raise UserError(p, "path", "expected a rosbag2 folder (with metadata.yaml) or a run "
                        "folder holding bag/")
    if (p / "metadata.yaml").exists():
        return p
    if (p / "bag" / "metadata.yaml").exists():
        return p / "bag"
    raise UserError(p, "path", "no metadata.yaml here nor in bag/: not a rosbag2 bag or run "
                    "folder")


def _custom_data(bag: Path) -> dict[str, str]:
    try:
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return {}
    info = (meta or {}).get("rosbag2_bagfile_information") or {}
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}


def _open_reader(bag: Path):
    from rosbags.rosbag2 import Reader

    try:
        reader = Reader(bag)
        reader.open()
    except Exception as exc:  # rosbags raises several error types for unreadable bags
        raise UserError(bag, "bag", f"cannot read ({exc})") from None
    return reader


def bag_info(path: str | Path) -> BagInfo:
    """Topics (with offered QoS and stored definitions), time span and custom data."""
    bag = resolve_bag(path)
    reader = _open_reader(bag)
    try:
        info = BagInfo(path=bag, start_ns=reader.start_time, end_ns=reader.end_time,
                       message_count=reader.message_count, custom_data=_custom_data(bag))
        for conn in reader.connections:
            qos = tuple(getattr(conn.ext, "offered_qos_profiles", ()) or ())
            prev = info.topics.get(conn.topic)
            count = conn.msgcount + (prev.count if prev else 0)
            qos = (prev.qos if prev else ()) + qos
            info.topics[conn.topic] = BagTopic(conn.topic, conn.msgtype, count, qos,
                                               conn.msgdef.data if conn.msgdef else "")
    finally:
        reader.close()
    return info


def read_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Every message of the bag (optionally only ``topics``) in log-time order, raw CDR."""
    bag = resolve_bag(path)
    reader = _open_reader(bag)
    try:
        wanted = set(topics) if topics is not None else None
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn, t_ns, data in reader.messages(connections=conns):
            yield BagMessage(conn.topic, conn.msgtype, int(t_ns), bytes(data))
    finally:
        reader.close()


class BagDecoder:
    """Decodes a bag's messages with the definitions stored in the bag itself.

    Uses ``rosbags.highlevel.AnyReader`` (it registers the types from the bag's schemas), so
    decoding needs neither rclpy nor the interface package. Decoded messages are rosbags
    dataclasses: attribute access like rclpy messages, primitive arrays as numpy arrays.
    """

    def __init__(self, path: str | Path):
        from rosbags.highlevel import AnyReader

        self.path = resolve_bag(path)
        self._reader = AnyReader([self.path])
        try:
            self._reader.open()
        except Exception as exc:
            raise UserError(self.path, "bag", f"cannot read ({exc})") from None

    def __enter__(self) -> BagDecoder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()

    @property
    def topics(self) -> dict[str, str]:
        """topic -> message type."""
        return {c.topic: c.msgtype for c in self._reader.connections}

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """``(topic, log_time_ns, decoded message)`` in log-time order."""
        wanted = set(topics) if topics is not None else None
        conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        for conn, t_ns, data in self._reader.messages(connections=conns):
            yield conn.topic, int(t_ns), self._reader.deserialize(data, conn.msgtype)


# --------------------------------------------------------------------------- recording


class TopicRecorder:
    """Records topics of a live graph into a :class:`BagWriter` with raw subscriptions.

    ``topics`` maps topic -> ``pkg/msg/Name``. The subscription QoS is reliable; latched
    topics (``latched`` set) are subscribed transient-local so their retained sample
    arrives; volatile ones with keep-last ``depth`` (large, so bursts are kept). The offered
    QoS stored for each topic is taken from the graph at :meth:`start` (fallback: the
    subscription's own profile). Log time = the node clock's ``now`` in ns (sim time when
    the node uses ``use_sim_time``).
    """

    def __init__(self, node, writer: BagWriter, topics: dict[str, str], *,
                 latched: Iterable[str] = (), depth: int = 1000):
        self.node = node
        self.writer = writer
        self.topics = dict(topics)
        self.latched = set(latched)
        self.depth = int(depth)
        self._subs: list = []

    def start(self) -> None:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        for topic, msgtype in self.topics.items():
            latched = topic in self.latched
            profile = QoSProfile(
                depth=1 if latched else self.depth,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                            else DurabilityPolicy.VOLATILE))
            offered = offered_qos_from_graph(self.node, topic) or [
                latched_bag_qos() if latched else bag_qos()]
            self.writer.add_topic(topic, msgtype, offered)
            cls = message_class(msgtype)
            self._subs.append(self.node.create_subscription(
                cls, topic, functools.partial(self._on_message, topic), profile, raw=True))

    def _on_message(self, topic: str, data: bytes) -> None:
        self.writer.write(topic, self.node.get_clock().now().nanoseconds, data)

    def stop(self) -> None:
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs.clear()
