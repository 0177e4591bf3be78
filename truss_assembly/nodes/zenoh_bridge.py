"""``zenoh_bridge`` node: the cell's state as JSON over Zenoh, for tools outside ROS.

Key expressions (``P`` = ``<key_prefix>/<cell>``, default ``truss/<cell.name>``):

=============================  ==========  ==================================================
key                            kind        payload (JSON, UTF-8)
=============================  ==========  ==================================================
``P/sequence``                 put + get   last ``/assembly/sequence`` (MissionSequence)
``P/status``                   put + get   last ``/assembly/status`` (AssemblyStatus)
``P/robot/<i>/state``          put + get   last ``/robot_<i>/state`` (RobotState)
``P/robot/<i>/trajectory``     put + get   last committed ``/robot_<i>/trajectory``
``P/robot/<i>/plan``           get         only with ``allow_plan_requests``: the query's
                                           payload is a PlanTrajectory request as JSON
                                           (fields by name; missing = default), forwarded
                                           to ``/robot_<i>/plan_trajectory``; the reply is
                                           the response as JSON
=============================  ==========  ==================================================

Messages become JSON objects field by field (``get_fields_and_field_types`` order); arrays
become lists; ``header.stamp`` stays ``{"sec", "nanosec"}``. Units and frames are the
messages' own: m, m/s, s of sim time, target LVLH frame (x radial out, y along-track, z
orbit normal).

Safety: the Zenoh session is a peer that listens on ``listen`` (default
``tcp/127.0.0.1:7447``, loopback only), connects to ``connect``, and does no multicast
scouting and no gossip unless configured. Nothing is writable from Zenoh unless configured:
the bridge declares no subscriber, and the plan queryable exists only when
``allow_plan_requests`` is true.

Parameters (``zenoh_bridge`` section of ``config/cell.yaml``): ``cell.name``,
``cell.num_robots``, ``zenoh.key_prefix``, ``zenoh.mode`` ("peer" or "client"),
``zenoh.listen`` (str[]), ``zenoh.connect`` (str[]), ``zenoh.multicast_scouting`` (bool),
``zenoh.gossip`` (bool), ``allow_plan_requests`` (bool), ``plan_timeout_s`` (s of wall
time a forwarded plan may take).
"""

from __future__ import annotations

import array
import importlib
import json
import math
import queue
import re
import threading
from typing import Any

import numpy as np
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

# --------------------------------------------------------------------------- JSON <-> msg


def message_to_jsonable(msg: Any) -> Any:
    """A ROS message (or field value) as plain JSON types; non-finite floats -> None."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: message_to_jsonable(getattr(msg, name))
                for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple, array.array, np.ndarray)):
        return [message_to_jsonable(v) for v in list(msg)]
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if isinstance(msg, (np.floating, float)):
        value = float(msg)
        return value if math.isfinite(value) else None
    if isinstance(msg, np.integer):
        return int(msg)
    return msg


_SEQUENCE = re.compile(r"^sequence<(.+?)(?:, ?\d+)?>$")
_ARRAY = re.compile(r"^(.+)\[\d+\]$")


def _class_of(type_name: str):
    pkg, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def fill_message(msg: Any, data: dict, where: str = "") -> Any:
    """Set fields of ``msg`` from a JSON object; raises ValueError naming a bad field."""
    if not isinstance(data, dict):
        raise ValueError(f"{where or 'request'}: expected a JSON object")
    types = msg.get_fields_and_field_types()
    for key, value in data.items():
        field = f"{where}.{key}" if where else key
        if key not in types:
            raise ValueError(f"{field}: no such field")
        ftype = types[key]
        inner = _SEQUENCE.match(ftype) or _ARRAY.match(ftype)
        element = inner.group(1) if inner else None
        try:
            if element is not None and "/" in element:
                cls = _class_of(element)
                setattr(msg, key, [fill_message(cls(), v, f"{field}[{i}]")
                                   for i, v in enumerate(value)])
            elif "/" in ftype:
                fill_message(getattr(msg, key), value, field)
            else:
                setattr(msg, key, value)
        except ValueError:
            raise
        except (TypeError, AssertionError, AttributeError) as exc:
            raise ValueError(f"{field}: {exc}") from None
    return msg


# --------------------------------------------------------------------------- zenoh config


def zenoh_config(mode: str, listen: list[str], connect: list[str], multicast: bool,
                 gossip: bool):
    """A ``zenoh.Config``: ``mode`` peer/client, endpoints, scouting switched as asked."""
    import zenoh

    if mode not in ("peer", "client"):
        raise ValueError(f"zenoh.mode: expected 'peer' or 'client', got {mode!r}")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if mode == "peer":
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast)))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(bool(gossip)))
    return conf


# --------------------------------------------------------------------------- node


class ZenohBridge(Node):
    """Bridges the cell's topics to Zenoh (see module docstring)."""

    def __init__(self, **kwargs):
        import zenoh
        from truss_assembly_interfaces.msg import (
            AssemblyStatus,
            MissionSequence,
            RobotState,
            Trajectory,
        )
        from truss_assembly_interfaces.srv import PlanTrajectory

        super().__init__("zenoh_bridge", **kwargs)
        cell = self.declare_parameter("cell.name", "cell").value
        n = int(self.declare_parameter("cell.num_robots", 3).value)
        prefix = self.declare_parameter("zenoh.key_prefix", "truss").value
        mode = self.declare_parameter("zenoh.mode", "peer").value
        listen = [e for e in self.declare_parameter(
            "zenoh.listen", ["tcp/127.0.0.1:7447"]).value if e]
        connect = [e for e in self.declare_parameter("zenoh.connect", [""]).value if e]
        multicast = bool(self.declare_parameter("zenoh.multicast_scouting", False).value)
        gossip = bool(self.declare_parameter("zenoh.gossip", False).value)
        self.allow_plan = bool(self.declare_parameter("allow_plan_requests", False).value)
        self.plan_timeout_s = float(self.declare_parameter("plan_timeout_s", 30.0).value)
        self.prefix = f"{prefix}/{cell}"
        self.session = zenoh.open(zenoh_config(mode, listen, connect, multicast, gossip))
        self._lock = threading.Lock()
        self.latest: dict[str, bytes] = {}
        self._zpublishers: dict[str, Any] = {}
        self._group = ReentrantCallbackGroup()
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._bridge(MissionSequence, "/assembly/sequence", "sequence", latched)
        self._bridge(AssemblyStatus, "/assembly/status", "status", 10)
        self.plan_clients = {}
        for i in range(1, n + 1):
            self._bridge(RobotState, f"/robot_{i}/state", f"robot/{i}/state", 10)
            self._bridge(Trajectory, f"/robot_{i}/trajectory", f"robot/{i}/trajectory", 10)
            if self.allow_plan:
                self.plan_clients[i] = self.create_client(
                    PlanTrajectory, f"/robot_{i}/plan_trajectory", callback_group=self._group)
        self._plan_type = PlanTrajectory
        self.queryable = self.session.declare_queryable(f"{self.prefix}/**", self._on_query)
        self._plan_queryable = None
        self._stop = threading.Event()
        if self.allow_plan:
            # queries go to a queue served by one worker thread: a plan may take seconds,
            # and neither zenoh's callback threads nor the ROS executor may block on it
            self._plan_queue: queue.Queue = queue.Queue()
            self._plan_queryable = self.session.declare_queryable(
                f"{self.prefix}/robot/*/plan", self._plan_queue.put)
            self._plan_thread = threading.Thread(target=self._serve_plans, daemon=True)
            self._plan_thread.start()
        self.get_logger().info(
            f"zenoh bridge on {self.prefix}/** ({mode}, listen {listen}, connect {connect}, "
            f"plan requests {'ON' if self.allow_plan else 'off'})")

    # ROS -> zenoh ------------------------------------------------------------------------
    def _bridge(self, msg_type, topic: str, leaf: str, qos) -> None:
        import zenoh

        key = f"{self.prefix}/{leaf}"
        self._zpublishers[key] = self.session.declare_publisher(key)

        def forward(msg, key=key):
            payload = json.dumps(message_to_jsonable(msg)).encode()
            with self._lock:
                self.latest[key] = payload
            try:
                self._zpublishers[key].put(payload)
            except zenoh.ZError:
                # close() may close the session while an executor thread still forwards
                # a sample (Ctrl-C, test teardown): drop it then; otherwise a real error
                if not self._stop.is_set():
                    raise

        # one mutually exclusive group per bridged topic: its messages are forwarded one
        # at a time, in arrival order (with the shared reentrant group two executor
        # threads could put a topic's samples out of order, e.g. a status going back
        # from 16 installed struts to 15); different topics still run in parallel
        self.create_subscription(msg_type, topic, forward, qos,
                                 callback_group=MutuallyExclusiveCallbackGroup())

    def _on_query(self, query) -> None:
        """Answers gets on the bridged keys (wildcards allowed) with the latest JSON."""
        import zenoh

        selector = zenoh.KeyExpr(str(query.key_expr))
        with self._lock:
            items = [(k, v) for k, v in self.latest.items()
                     if selector.intersects(zenoh.KeyExpr(k))]
        for key, payload in items:
            query.reply(key, payload)

    # zenoh -> ROS (only when enabled) --------------------------------------------------
    def _serve_plans(self) -> None:
        while not self._stop.is_set():
            try:
                query = self._plan_queue.get(timeout=0.1)
            except queue.Empty:
                continue
            try:
                self._answer_plan(query)
            except Exception as exc:  # noqa: BLE001 - answer, never kill the worker
                query.reply_err(json.dumps({"error": f"bridge error: {exc}"}))
            finally:
                query.drop()

    def _answer_plan(self, query) -> None:
        key = str(query.key_expr)
        match = re.search(r"/robot/(\d+)/plan$", key)
        robot = int(match.group(1)) if match else 0
        client = self.plan_clients.get(robot)
        if client is None:
            query.reply_err(json.dumps({"error": f"no robot {robot} in this cell"}))
            return
        try:
            text = query.payload.to_string() if query.payload is not None else "{}"
            request = fill_message(self._plan_type.Request(), json.loads(text or "{}"))
        except (ValueError, json.JSONDecodeError) as exc:
            query.reply_err(json.dumps({"error": f"bad plan request: {exc}"}))
            return
        if request.robot_id == 0:
            request.robot_id = robot
        if not client.wait_for_service(timeout_sec=min(5.0, self.plan_timeout_s)):
            query.reply_err(json.dumps({"error": f"/robot_{robot}/plan_trajectory not "
                                                 "available"}))
            return
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(self.plan_timeout_s) or future.result() is None:
            future.cancel()
            query.reply_err(json.dumps({"error": "planner did not answer in "
                                                 f"{self.plan_timeout_s} s"}))
            return
        query.reply(key, json.dumps(message_to_jsonable(future.result())).encode())

    def close(self) -> None:
        self._stop.set()
        if self._plan_queryable is not None:
            self._plan_thread.join(timeout=self.plan_timeout_s + 1.0)
            self._plan_queryable.undeclare()
        self.queryable.undeclare()
        self.session.close()


def main(args=None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = ZenohBridge()
        executor = MultiThreadedExecutor(num_threads=2)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
