"""Sending one action goal over a freshly discovered link: never lost, never doubled.

Why. ``ActionClient.server_is_ready()`` says the *client* has matched the server's request
readers; it does not say the *server* has matched the client's response reader. In that
window (right after start-up, seconds on a loaded machine) DDS drops the server's goal
response: the goal is accepted and executes, but ``send_goal_async``'s future never
completes. Sending a second goal then is wrong too -- a server that runs one goal at a
time (the coordinator) rejects it, and one that does not would run the mission twice. (A
fresh-clone CI run saw exactly this: strut 10 installed by the first goal, "the
coordinator rejected the goal" for the re-send.)

How. :class:`ReliableGoal` gives the goal a UUID of its own and re-sends *the same UUID*
every ``resend_s`` until it knows the outcome. rclpy's action server answers a known UUID
``accepted = False`` without calling the goal callback, so a re-send can never start a
second mission. The goal counts as accepted when either a goal response says so or the
action's status topic (``<action>/_action/status``, transient-local, published by the
server on acceptance) lists the UUID; in the second case the client goal handle is built
from the status. A rejection is final only if the status topic still does not list the
UUID ``confirm_s`` after it (a duplicate's rejection can overtake the status sample of
the original). The result request is re-sent likewise while the status says the goal has
ended and no result has arrived.

The same loss hits a service response. For an *idempotent* request (setting a parameter,
a query) a second copy is harmless: :func:`call_idempotent` sends it again every
``resend_s`` until any copy is answered.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable

from action_msgs.msg import GoalStatus, GoalStatusArray
from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from rclpy.client import Client
from rclpy.node import Node
from rclpy.qos import qos_profile_action_status_default
from rclpy.task import Future
from unique_identifier_msgs.msg import UUID

TERMINAL_STATUSES = frozenset({GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED,
                               GoalStatus.STATUS_ABORTED})

#: ``spin_until(predicate, what)``: spins the caller's executor until ``predicate()``
#: is true; raises ``TimeoutError`` at the caller's deadline.
SpinUntil = Callable[[Callable[[], bool], str], object]


class GoalRejected(RuntimeError):
    """The action server rejected the goal (and it is not running under our UUID)."""


class ReliableGoal:
    """One goal at a time on ``client``: :meth:`send`, then :meth:`result_done`/:meth:`result`.

    ``node`` is the client's node (a status subscription is created on it and removed by
    :meth:`destroy`); ``action_name`` is the client's action name. Times are wall seconds.
    """

    def __init__(self, node: Node, client: ActionClient, action_name: str, *,
                 resend_s: float = 5.0, confirm_s: float = 2.0,
                 clock: Callable[[], float] = time.monotonic):
        self.node = node
        self.client = client
        self.resend_s = float(resend_s)
        self.confirm_s = float(confirm_s)
        self.clock = clock
        self.handle: ClientGoalHandle | None = None
        self.sends = 0                   # goal requests sent for the current goal
        self.result_requests = 0         # result requests sent for the current goal
        self._status: dict[bytes, GoalStatus] = {}
        self._result: Future | None = None
        self._result_sent_at = 0.0
        self._ended_at: float | None = None     # when the status first said the goal ended
        self._sub = node.create_subscription(
            GoalStatusArray, action_name.rstrip("/") + "/_action/status", self._on_status,
            qos_profile_action_status_default)

    def _on_status(self, msg: GoalStatusArray) -> None:
        for s in msg.status_list:
            self._status[bytes(s.goal_info.goal_id.uuid)] = s

    def status_of(self, goal_uuid: bytes) -> int | None:
        """The latest ``GoalStatus.STATUS_*`` the server published for ``goal_uuid``."""
        s = self._status.get(goal_uuid)
        return None if s is None else int(s.status)

    def send(self, goal, spin_until: SpinUntil, feedback_callback=None) -> ClientGoalHandle:
        """Send ``goal`` until it is known accepted (returns its handle) or rejected.

        Raises :class:`GoalRejected` on a real rejection; ``spin_until``'s ``TimeoutError``
        at the caller's deadline. Any earlier goal of this object is forgotten (e.g. it died
        with a restarted server).
        """
        goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        key = bytes(goal_id.uuid)
        self.handle, self._result, self.sends, self.result_requests = None, None, 0, 0
        self._ended_at = None
        pending: list[Future] = []
        rejected_at: float | None = None
        try:
            while True:
                pending.append(self.client.send_goal_async(
                    goal, feedback_callback=feedback_callback, goal_uuid=goal_id))
                self.sends += 1
                resend_at = self.clock() + self.resend_s

                def settled(resend_at: float = resend_at) -> bool:
                    nonlocal rejected_at
                    for f in pending:
                        if f.done() and f.result() is not None:
                            if f.result().accepted:
                                return True
                            if rejected_at is None:
                                rejected_at = self.clock()
                    if key in self._status:
                        return True
                    if rejected_at is not None:
                        return self.clock() - rejected_at >= self.confirm_s
                    return self.clock() >= resend_at

                spin_until(settled, "the goal to be accepted")
                accepted = [f.result() for f in pending
                            if f.done() and f.result() is not None and f.result().accepted]
                if accepted:
                    self.handle = accepted[0]
                elif key in self._status:
                    # Accepted, but its response was lost: the status is the receipt.
                    # (rclpy has no public accessor for the client's action type)
                    response = self.client._action_type.Impl.SendGoalService.Response(
                        accepted=True, stamp=self._status[key].goal_info.stamp)
                    self.handle = ClientGoalHandle(self.client, goal_id, response)
                elif rejected_at is not None:
                    raise GoalRejected("the action server rejected the goal")
                else:
                    continue                       # nothing heard: send the same UUID again
                return self.handle
        finally:
            for f in pending:                      # drop the unanswered duplicates
                if not f.done():
                    f.cancel()

    def result_done(self) -> bool:
        """True once the goal's result has arrived (spin between calls).

        Requests the result on the first call and again when the status has said for
        ``resend_s`` that the goal ended but no result came (a lost result response), then
        every ``resend_s``. (Counting from the end, not from the first request: the status
        usually arrives a little before the result, and a re-send then would bring a second
        answer that rclpy reports as from "more than one action server".)
        """
        if self.handle is None:
            raise RuntimeError("ReliableGoal.result_done() before an accepted send()")
        now = self.clock()
        if self._result is None:
            self._request_result(now)
        elif self._result.done():
            return self._result.result() is not None
        elif self.status_of(bytes(self.handle.goal_id.uuid)) in TERMINAL_STATUSES:
            if self._ended_at is None:
                self._ended_at = now
            if now - max(self._result_sent_at, self._ended_at) >= self.resend_s:
                self._result.cancel()
                self._request_result(now)
        return False

    def _request_result(self, now: float) -> None:
        self._result = self.handle.get_result_async()
        self._result_sent_at = now
        self.result_requests += 1

    def result(self):
        """The ``GetResult`` response (``.status``, ``.result``) once :meth:`result_done`."""
        if self._result is None or not self._result.done():
            raise RuntimeError("ReliableGoal.result() before result_done()")
        return self._result.result()

    def destroy(self) -> None:
        """Remove the status subscription."""
        if self._sub is not None:
            self.node.destroy_subscription(self._sub)
            self._sub = None


def call_idempotent(client: Client, request, spin_until: SpinUntil, what: str, *,
                    timeout_s: float, resend_s: float = 3.0,
                    clock: Callable[[], float] = time.monotonic):
    """The response to the idempotent service ``request`` on ``client``, sent again every
    ``resend_s`` (wall seconds) until a copy is answered -- whichever copy answers first
    (module doc). ``spin_until(predicate, what)`` spins the caller's executor (and raises
    ``TimeoutError`` at the caller's own deadline); ``TimeoutError`` also after
    ``timeout_s`` without an answer. Copies still pending at the end are removed from the
    client, so a late answer runs no callback."""
    give_up = clock() + float(timeout_s)
    sent: list[Future] = []
    try:
        while True:
            sent.append(client.call_async(request))
            resend_at = min(give_up, clock() + float(resend_s))

            def answered_or_due(resend_at: float = resend_at) -> bool:
                return any(f.done() for f in sent) or clock() >= resend_at

            spin_until(answered_or_due, what)
            for f in sent:
                if f.done():
                    return f.result()
            if clock() >= give_up:
                raise TimeoutError(f"timed out waiting for {what}")
    finally:
        for f in sent:
            if not f.done():
                client.remove_pending_request(f)
