"""``recorder`` node: records every topic of the cell into a rosbag2 bag (MCAP storage).

The bag is written with :class:`truss_assembly.bag.BagWriter` -- the project's one bag
writer (rosbag2 format version 9, ``metadata.yaml`` as rosbag2 writes it, the project's own
types registered from their ``.msg`` text by :func:`truss_assembly.bag.project_typestore`,
so the bag is self-describing: ``rosbags``' ``AnyReader``, the ``mcap`` readers and
``ros2 bag`` decode it without this project). Subscriptions are raw (``raw=True``): the
CDR bytes rclpy receives are written unchanged. ``custom_data`` holds the cell config text
(:data:`truss_assembly.bag.CUSTOM_CELL_CONFIG`, the file of parameter ``config_file``) and
the cell's name (:data:`truss_assembly.bag.CUSTOM_CELL_NAME`), so a report needs nothing
but the bag.

Topics are discovered from the ROS graph (every ``discovery_period_s``); each new topic
whose type the typestore knows is subscribed with the QoS its publishers offer: reliable
when all publishers are reliable (else best effort), transient-local when all are (latched
topics such as ``/truss/model`` and ``/assembly/sequence`` are then received in full by a
late recorder), keep-last ``depth``. The offered QoS is stored in the bag's metadata
(:func:`truss_assembly.bag.qos_to_bag`) so a replay can latch what was latched. Hidden
topics (action internals) and ``exclude_topics`` are skipped. Bag timestamps are receive
times in ns of the system (wall) clock, as ``ros2 bag record`` does by default.

Parameters: ``bag_path`` (str, folder to create; must not exist), ``storage`` ("mcap" or
"sqlite3"), ``exclude_topics`` (str[]), ``depth`` (int), ``discovery_period_s`` (float, s
of wall time); ``cell.name`` and ``config_file`` (shared). The recorder never blocks its
executor: a callback writes one message. ``counts`` holds the messages written per topic.
"""

from __future__ import annotations

import time
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from truss_assembly import bag as bagmod
from truss_assembly.core.errors import UserError
from truss_assembly.nodes.base import CellNode, at_least, one_of, positive, run_node

DEFAULT_EXCLUDES = ["/rosout", "/parameter_events"]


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


class Recorder(CellNode):
    """Records the cell's topics (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        bag_path = Path(self.param("bag_path", "bag", "folder of the bag (must not exist)",
                                   read_only=True))
        storage = self.param("storage", "mcap", "mcap or sqlite3", one_of("mcap", "sqlite3"),
                             read_only=True)
        self.depth = self.param("depth", 1000, "keep-last depth of each subscription",
                                at_least(1), read_only=True)
        self.excludes = set(self.param("exclude_topics", DEFAULT_EXCLUDES,
                                       "topics never recorded", read_only=True))
        period = self.param("discovery_period_s", 0.05, "s of wall time between graph scans",
                            positive, read_only=True)
        name = self.param("cell.name", "cell", "the cell's name (bag custom data)",
                          read_only=True)
        if bag_path.exists():
            raise UserError("ros parameter", "bag_path", f"{bag_path} exists already")
        self.typestore = bagmod.project_typestore()
        self.bag_path = bag_path
        self.writer = bagmod.BagWriter(
            bag_path, storage=storage, typestore=self.typestore,
            custom_data={bagmod.CUSTOM_CELL_NAME: str(name),
                         bagmod.CUSTOM_CELL_CONFIG: self.config_path.read_text()})
        self.writer.open()
        self.subs: dict[str, object] = {}
        self._closed = False
        self._discover()
        # wall clock: sim time stands still while the cell is paused
        self.timer = self.create_timer(period, self._discover,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording to {self.bag_path} ({storage})")

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return self.writer.counts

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
            msgtype = types[0]
            self.writer.add_topic(topic, msgtype, [i.qos_profile for i in infos])
            self.subs[topic] = self.create_subscription(
                bagmod.message_class(msgtype), topic, self._make_cb(topic),
                qos_for_publishers(infos, self.depth), raw=True)

    def _make_cb(self, topic: str):
        write = self.writer.write

        def cb(raw: bytes) -> None:
            if not self._closed:
                write(topic, time.time_ns(), raw)
        return cb

    def close(self) -> None:
        """Finish the bag (metadata.yaml, MCAP summary); idempotent."""
        if not self._closed:
            self._closed = True
            self.writer.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(Recorder, args)


if __name__ == "__main__":
    raise SystemExit(main())
