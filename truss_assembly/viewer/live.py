"""The live view's hand-off: ROS callbacks -> a bounded queue -> a worker thread that decodes
and converts (no rclpy here; :mod:`truss_assembly.nodes.viewer` is the ROS glue).

A live view must never slow the cell. The subscriptions' callbacks only call
:meth:`LiveFeed.put` with the message's raw CDR bytes: it appends to a queue and returns,
never waits. One worker thread takes the messages in arrival order, decodes them with the
project's typestore (:func:`truss_assembly.bag.project_typestore`: the same ``rosbags``
decoding as the bag replay) and feeds them to :class:`~truss_assembly.viewer.scene.Scene`.

Drop policy. Messages of *frame* topics (``/robot_<i>/odom``, ``/robot_<i>/state``,
``/assembly/status``: each superseded by the next) wait in a queue of at most
``max_frames``; when it is full the OLDEST waiting frame is dropped (counted in
:attr:`LiveFeed.dropped`), so the view stays current and the producer never waits. The
rare messages that cannot be recovered from later ones -- the truss, sequences,
committed trajectories, installations, burns -- are never dropped (a run publishes a few
hundred at most). Frames and those messages keep one arrival order.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable

FRAME_LEAVES = ("odom", "state")
FRAME_TOPICS = ("/assembly/status", "/clock")


def is_frame(topic: str) -> bool:
    """True for the topics whose messages may be dropped (module docstring)."""
    return topic in FRAME_TOPICS or topic.rsplit("/", 1)[-1] in FRAME_LEAVES


class LiveFeed:
    """Bounded, never-blocking hand-off from ROS callbacks to a converter thread.

    ``convert(topic, decoded_msg)``: called in the worker thread for every message kept
    (e.g. ``Scene.feed``). ``decode(raw, msgtype)``: CDR bytes -> message (default: the
    project typestore's ``deserialize_cdr``). ``max_frames``: frames waiting at most.
    """

    BATCH = 64                  # messages the worker takes from the queue at a time

    def __init__(self, convert: Callable[[str, object], None], *, max_frames: int = 500,
                 decode: Callable[[bytes, str], object] | None = None):
        if max_frames < 1:
            raise ValueError(f"max_frames must be >= 1, got {max_frames}")
        if decode is None:
            from truss_assembly.bag import project_typestore

            store = project_typestore()
            decode = store.deserialize_cdr
        self.convert = convert
        self.decode = decode
        self.max_frames = int(max_frames)
        self._queue: collections.deque = collections.deque()   # (topic, msgtype, raw, frame)
        self._frames = 0
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.received = 0
        self.dropped = 0
        self.converted = 0
        self.errors: list[str] = []
        self._thread: threading.Thread | None = None

    def start(self) -> LiveFeed:
        self._thread = threading.Thread(target=self._run, name="viewer-feed", daemon=True)
        self._thread.start()
        return self

    def put(self, topic: str, msgtype: str, raw: bytes) -> None:
        """Queue one message (from a subscription callback): O(1), never waits."""
        frame = is_frame(topic)
        with self._lock:
            self.received += 1
            if frame and self._frames >= self.max_frames:
                self._drop_oldest_frame()
            self._queue.append((topic, msgtype, bytes(raw), frame))
            self._frames += frame
        self._wake.set()

    def _drop_oldest_frame(self) -> None:
        for k, item in enumerate(self._queue):
            if item[3]:
                del self._queue[k]
                self._frames -= 1
                self.dropped += 1
                return

    @property
    def waiting(self) -> int:
        return len(self._queue)

    def _take(self) -> list:
        with self._lock:
            batch = []
            while self._queue and len(batch) < self.BATCH:
                item = self._queue.popleft()
                self._frames -= item[3]
                batch.append(item)
            if not self._queue:
                self._wake.clear()
            return batch

    def _run(self) -> None:
        while not self._stop.is_set():
            batch = self._take()
            if not batch:
                self._wake.wait(0.1)
                continue
            self._convert(batch)

    def _convert(self, batch) -> None:
        for topic, msgtype, raw, _frame in batch:
            try:
                self.convert(topic, self.decode(raw, msgtype))
                self.converted += 1
            except Exception as exc:  # one bad message must not end the view
                if len(self.errors) < 20:
                    self.errors.append(f"{topic}: {type(exc).__name__}: {exc}")

    def close(self, drain_s: float = 2.0) -> None:
        """Stop the worker; convert what is still queued for at most ``drain_s`` s of wall
        time (the rest is dropped and counted)."""
        self._stop.set()
        self._wake.set()
        deadline = time.monotonic() + drain_s
        if self._thread is not None:
            self._thread.join(timeout=drain_s)
            if self._thread.is_alive():     # still converting: never convert in two threads
                deadline = 0.0
        while time.monotonic() < deadline:
            batch = self._take()
            if not batch:
                break
            self._convert(batch)
        with self._lock:
            self.dropped += len(self._queue)
            self._queue.clear()
            self._frames = 0
