"""``viewer`` node: the live Rerun view of a running cell (``truss-cell run --view``).

Subscribes, with raw CDR subscriptions like the recorder, to ``/truss/model``,
``/assembly/sequence`` and ``/simulator/installed`` (latched: reliable, transient-local),
``/assembly/status`` and, per robot ``1..cell.num_robots``, ``/robot_<i>/odom``,
``/robot_<i>/state`` (best effort: frames, superseded by the next) and
``/robot_<i>/trajectory`` and ``/robot_<i>/burns`` (reliable; the burns as executed are
drawn, not the plans' impulses). Every callback hands the bytes to
:class:`truss_assembly.viewer.live.LiveFeed` and returns: a worker thread decodes them with
the project's typestore and converts them with the same
:class:`~truss_assembly.viewer.scene.Scene` as ``truss-cell view`` (frame LVLH: x radial, y
along-track, z normal; m; timeline ``sim_time``, s). Drop policy: docs/viewer.md and
:mod:`truss_assembly.viewer.live` (frames dropped oldest first when ``viewer.max_frames``
wait; nothing else dropped). The process runs at a lower CPU priority (``viewer.nice``) so
that on a busy machine the cell's nodes come first.

Parameters: ``viewer.mode`` (``save`` | ``web`` | ``spawn``), ``viewer.save_path`` (str,
mode save), ``viewer.web_port`` / ``viewer.grpc_port`` (int, mode web: 127.0.0.1 only;
0 = a free port), ``viewer.max_frames`` (int >= 1), ``viewer.burn_show_s`` (s of sim time
a burn stays drawn), ``viewer.nice`` (int, added to the process's niceness);
``cell.num_robots`` and the cell's sizes and limits (``robots.*``, ``keep_outs.*``,
``coordination.min_separation_m``) from the cell config. The node uses no sim time (it
reads the messages' stamps). On shutdown it converts what is still queued (at most 2 s),
logs the pending clears, flushes and closes the stream (an ``.rrd`` gets its footer) and
prints ``viewer: received R, converted C, dropped D messages`` and the messages converted
per topic (:data:`CONVERTED_PREFIX` + JSON).
"""

from __future__ import annotations

import json
import os

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from truss_assembly import bag as bagmod
from truss_assembly.core.errors import UserError
from truss_assembly.nodes import conversions as cv
from truss_assembly.nodes.base import CellNode, at_least, non_negative, one_of, run_node

CONVERTED_PREFIX = "viewer: converted per topic: "    # + JSON {topic: messages}
LATCHED = (cv.TOPIC_TRUSS, cv.TOPIC_SEQUENCE, cv.TOPIC_INSTALLED)
MSGTYPES = {
    cv.TOPIC_TRUSS: "truss_assembly_interfaces/msg/Truss",
    cv.TOPIC_SEQUENCE: "truss_assembly_interfaces/msg/MissionSequence",
    cv.TOPIC_INSTALLED: "truss_assembly_interfaces/msg/AssemblyStatus",
    cv.TOPIC_STATUS: "truss_assembly_interfaces/msg/AssemblyStatus",
}
ROBOT_MSGTYPES = {"odom": "nav_msgs/msg/Odometry",
                  "state": "truss_assembly_interfaces/msg/RobotState",
                  "trajectory": "truss_assembly_interfaces/msg/Trajectory",
                  "burns": "truss_assembly_interfaces/msg/Burn"}


def viewer_topics(num_robots: int) -> dict[str, str]:
    """topic -> type of every topic the viewer subscribes from the start."""
    topics = dict(MSGTYPES)
    for r in range(1, int(num_robots) + 1):
        for leaf, msgtype in ROBOT_MSGTYPES.items():
            topics[cv.robot_topic(r, leaf)] = msgtype
    return topics


class ViewerNode(CellNode):
    """Streams the cell into Rerun (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("viewer", sim_time=False, **kwargs)
        from truss_assembly.viewer.live import LiveFeed, is_frame
        from truss_assembly.viewer.recording import (
            LIVE_BATCH_S,
            RerunSink,
            Target,
            open_stream,
        )
        from truss_assembly.viewer.scene import Scene, SceneOptions

        mode = self.param("viewer.mode", "save", "save, web or spawn",
                          one_of("save", "web", "spawn"), read_only=True)
        save_path = self.param("viewer.save_path", "view.rrd", "mode save: the .rrd file",
                               read_only=True)
        web_port = self.param("viewer.web_port", 9090, "mode web: web viewer port "
                              "(127.0.0.1)", at_least(0), read_only=True)
        grpc_port = self.param("viewer.grpc_port", 0, "mode web: data port (127.0.0.1), "
                               "0 = free", at_least(0), read_only=True)
        max_frames = self.param("viewer.max_frames", 500, "frames waiting at most (the "
                                "oldest is dropped beyond)", at_least(1), read_only=True)
        show_s = self.param("viewer.burn_show_s", 30.0, "s of sim time a burn stays drawn",
                            non_negative, read_only=True)
        niceness = self.param("viewer.nice", 10, "added to the process's niceness",
                              at_least(0), read_only=True)
        n = self.param("cell.num_robots", 3, "robots in the cell", at_least(1),
                       read_only=True)
        if niceness:
            os.nice(int(niceness))
        options = SceneOptions.from_config(self.cell_config, burn_show_s=float(show_s))
        try:
            target = Target(mode, path=save_path, web_port=web_port, grpc_port=grpc_port)
        except ValueError as exc:
            raise UserError("ros parameter", "viewer.*", str(exc)) from None
        robots = list(range(1, int(n) + 1))
        self.stream, url = open_stream(target, robots, batch_s=LIVE_BATCH_S)
        # the simulator publishes every executed burn: those, not the plans, are drawn
        self.scene = Scene(RerunSink(self.stream), options, robots=robots,
                           applied_burns=robots)
        self.scene.start()
        self.feed = LiveFeed(self.scene.feed, max_frames=int(max_frames)).start()
        self._is_frame = is_frame
        self.subs: dict[str, object] = {}
        for topic, msgtype in viewer_topics(n).items():
            self._subscribe(topic, msgtype)
        self._closed = False
        where = {"save": f"writing {save_path}", "web": f"web viewer {url}",
                 "spawn": "native viewer spawned"}[mode]
        self.get_logger().info(f"live view: {where}")

    def _subscribe(self, topic: str, msgtype: str) -> None:
        if topic in LATCHED:
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        elif self._is_frame(topic):
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        else:
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        put = self.feed.put

        def on_raw(raw: bytes) -> None:
            put(topic, msgtype, raw)
        self.subs[topic] = self.create_subscription(bagmod.message_class(msgtype), topic,
                                                    on_raw, qos, raw=True)

    def close(self) -> None:
        """Convert what is queued (bounded), finish the scene, close the stream."""
        if self._closed:
            return
        self._closed = True
        self.feed.close(drain_s=2.0)
        try:
            self.scene.finish()
        finally:
            self.stream.flush(timeout_sec=5.0)
            self.stream.disconnect()
        print(f"viewer: received {self.feed.received}, converted {self.feed.converted}, "
              f"dropped {self.feed.dropped} messages", flush=True)
        print(CONVERTED_PREFIX + json.dumps(dict(sorted(self.scene.counts.items()))),
              flush=True)
        for err in self.feed.errors:
            print(f"viewer: conversion error: {err}", flush=True)

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(ViewerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
