"""In-process node test harness: an isolated rclpy context and spin helpers.

Isolation: a ROS_DOMAIN_ID derived from the pid (100..199), localhost-only discovery and a
temporary ROS_LOG_DIR, set before the context is created; every node a test makes is
destroyed and the context shut down at the end of the test (also when it fails).
"""

from __future__ import annotations

import os
import time

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("truss_assembly_interfaces.msg")

from rclpy.context import Context  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402


@pytest.fixture
def ros(tmp_path_factory):
    """An initialised rclpy Context and a MultiThreadedExecutor bound to it; yields a
    :class:`Harness` that also destroys the nodes made with it."""
    saved = {k: os.environ.get(k) for k in
             ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR",
              "ROS_LOCALHOST_ONLY")}
    os.environ["ROS_DOMAIN_ID"] = str(100 + os.getpid() % 100)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["ROS_LOG_DIR"] = str(tmp_path_factory.mktemp("roslog"))
    context = Context()
    rclpy.init(context=context)
    harness = Harness(context)
    try:
        yield harness
    finally:
        harness.close()
        rclpy.try_shutdown(context=context)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class Harness:
    def __init__(self, context):
        self.context = context
        self.executor = MultiThreadedExecutor(num_threads=4, context=context)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str, **kw):
        """A plain helper node (client / subscriber side)."""
        return self.add(Node(name, context=self.context, **kw))

    def remove(self, node):
        self.executor.remove_node(node)
        self.nodes.remove(node)
        node.destroy_node()

    def spin_until(self, predicate, timeout_s: float = 10.0) -> bool:
        """Spin until ``predicate()`` is true (True) or ``timeout_s`` passes (False)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return bool(predicate())

    def call(self, client, request, timeout_s: float = 30.0):
        """Service call spun with spin_once (not spin_until_future_complete)."""
        assert client.wait_for_service(timeout_sec=10.0), f"{client.srv_name} not available"
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout_s), f"{client.srv_name}: no answer"
        return future.result()

    def close(self):
        for n in list(self.nodes):
            self.remove(n)
        self.executor.shutdown(timeout_sec=2.0)
