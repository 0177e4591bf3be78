"""One way to make a service call with a timeout from a worker thread.

A node's worker thread (the coordinator's mission, a sequencer's costing) must never block
an executor callback, so it makes the asynchronous call (``client.call_async``) and waits
for the future that the node's executor completes in its own thread. The wait is sliced
(0.05 s) so that a node being destroyed can stop it: ``should_stop()`` true raises
:class:`CallInterrupted`. A call that times out is removed from the client
(``remove_pending_request``), so a late answer runs no callback and frees its slot.
Times are wall seconds.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rclpy.client import Client
from rclpy.task import Future

_SLICE_S = 0.05


class CallInterrupted(Exception):
    """The waiting thread's node is shutting down (``should_stop()`` became true)."""


def wait_for_future(future: Future, timeout_s: float,
                    should_stop: Callable[[], bool] | None = None) -> bool:
    """Wait up to ``timeout_s`` for ``future`` (completed by another thread's executor);
    True when it is done. Raises :class:`CallInterrupted` once ``should_stop()`` is true."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return wait_for_event(done, timeout_s, should_stop)


def wait_for_event(event: threading.Event, timeout_s: float,
                   should_stop: Callable[[], bool] | None = None) -> bool:
    """``event.wait(timeout_s)`` in slices of 0.05 s; raises :class:`CallInterrupted`
    once ``should_stop()`` is true."""
    end = time.monotonic() + timeout_s
    while True:
        left = end - time.monotonic()
        if event.wait(min(max(left, 0.0), _SLICE_S)):
            return True
        if should_stop is not None and should_stop():
            raise CallInterrupted()
        if left <= 0.0:
            return False


def call_with_timeout(client: Client, request, timeout_s: float,
                      should_stop: Callable[[], bool] | None = None):
    """``client``'s response to ``request`` within ``timeout_s``, else None (timed out:
    the request is removed from the client). A call that completed with no response also
    gives None. Raises :class:`CallInterrupted` (see :func:`wait_for_event`)."""
    future = client.call_async(request)
    try:
        answered = wait_for_future(future, timeout_s, should_stop)
    except CallInterrupted:
        client.remove_pending_request(future)
        raise
    if not answered:
        client.remove_pending_request(future)
        return None
    return future.result()
