"""In-process node test harness on top of the foundation's isolation fixtures.

``ros`` (fixture): a :class:`Harness` over ``rclpy_context`` (test/conftest.py: own
ROS_DOMAIN_ID, localhost discovery, temporary ROS_LOG_DIR) with a 4-thread
MultiThreadedExecutor; every node made or added with it is destroyed at teardown, also
when the test fails. Load it in a test module with ``pytest_plugins = ["node_harness"]``.
"""

from __future__ import annotations

import time

import pytest
from ros_helpers import require_ros

rclpy = require_ros()

from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402


@pytest.fixture
def ros(rclpy_context):
    harness = Harness(rclpy_context)
    try:
        yield harness
    finally:
        harness.close()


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
