"""nodes.action_goal.ReliableGoal: a lost, late or refused goal response, in process; and
call_idempotent: lost service responses.

The server mimics the coordinator: one goal at a time (a second is rejected while one
runs), executed until the test lets it finish. The "lost" responses are dropped in the
client (an ActionClient subclass discards the first goal/result responses it takes) --
what DDS does when the server has not yet matched the client's response reader.
"""

from __future__ import annotations

import threading
import time

import pytest
from ros_helpers import require_ros, spin_until

rclpy = require_ros()

from rclpy.action import ActionClient, ActionServer, GoalResponse  # noqa: E402
from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from truss_assembly_interfaces.action import ExecuteAssembly  # noqa: E402

from truss_assembly.nodes.action_goal import (  # noqa: E402
    GoalRejected,
    ReliableGoal,
    call_idempotent,
)

ACTION = "/test_action_goal/execute"


class OneAtATimeServer:
    """An ExecuteAssembly server in its own thread: rejects goals while one runs."""

    def __init__(self, ctx, accept_delay_s: float = 0.0, reject_all: bool = False,
                 result_delay_s: float = 0.0):
        self.node = rclpy.create_node("one_at_a_time_server", context=ctx)
        self.accept_delay_s = accept_delay_s
        self.result_delay_s = result_delay_s    # between the terminal status and the result
        self.reject_all = reject_all
        self.goal_callbacks = 0
        self.executions = 0
        self.running = False
        self.finish = threading.Event()
        self.lock = threading.Lock()
        self.server = ActionServer(self.node, ExecuteAssembly, ACTION, self._execute,
                                   goal_callback=self._on_goal,
                                   callback_group=ReentrantCallbackGroup())
        self.executor = MultiThreadedExecutor(num_threads=3, context=ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_goal(self, goal):
        time.sleep(self.accept_delay_s)
        with self.lock:
            self.goal_callbacks += 1
            if self.reject_all or self.running:
                return GoalResponse.REJECT
            self.running = True
        return GoalResponse.ACCEPT

    def _execute(self, handle):
        with self.lock:
            self.executions += 1
        self.finish.wait(30.0)
        handle.succeed()                       # publishes the terminal status
        time.sleep(self.result_delay_s)
        with self.lock:
            self.running = False
        return ExecuteAssembly.Result(success=True, message=f"goal {self.executions}")

    def close(self):
        self.finish.set()
        self.executor.shutdown()
        self.thread.join(5.0)
        self.node.destroy_node()


class LossyClient(ActionClient):
    """Drops the first ``drop_goal`` goal responses and ``drop_result`` result responses."""

    def __init__(self, *args, drop_goal: int = 0, drop_result: int = 0, **kwargs):
        super().__init__(*args, **kwargs)
        self.drop = {"goal": drop_goal, "result": drop_result}

    async def execute(self, taken_data):
        for kind in ("goal", "result"):
            if kind in taken_data and self.drop[kind] > 0:
                self.drop[kind] -= 1
                del taken_data[kind]
        await super().execute(taken_data)


def _spinner(ex):
    """``spin(predicate, what)`` on executor ``ex`` (the SpinUntil of nodes.action_goal):
    TimeoutError after 20 s."""
    def spin(pred, what, timeout_s=20.0):
        if not spin_until(ex, pred, timeout_s):
            raise TimeoutError(f"timed out waiting for {what}")
    return spin


@pytest.fixture
def cell(rclpy_context):
    made = {}

    def make(drop_goal=0, drop_result=0, **server_kwargs):
        made["server"] = OneAtATimeServer(rclpy_context, **server_kwargs)
        node = rclpy.create_node("goal_sender", context=rclpy_context)
        client = LossyClient(node, ExecuteAssembly, ACTION, drop_goal=drop_goal,
                             drop_result=drop_result)
        ex = SingleThreadedExecutor(context=rclpy_context)
        ex.add_node(node)
        made["node"], made["ex"] = node, ex
        assert spin_until(ex, client.server_is_ready, 10.0)
        goal = ReliableGoal(node, client, ACTION, resend_s=0.5, confirm_s=0.5)
        return made["server"], goal, _spinner(ex)

    yield make
    if "server" in made:
        made["server"].close()
        made["ex"].shutdown()
        made["node"].destroy_node()


def _finish(server, goal, spin):
    server.finish.set()
    spin(goal.result_done, "the result")
    return goal.result()


def test_answered_goal_is_sent_once(cell):
    server, goal, spin = cell()
    handle = goal.send(ExecuteAssembly.Goal(sequence_id=0), spin)
    assert handle.accepted and goal.sends == 1
    res = _finish(server, goal, spin)
    assert res.result.success and res.result.message == "goal 1"
    assert (server.goal_callbacks, server.executions, goal.result_requests) == (1, 1, 1)


def test_lost_goal_response_adopts_the_running_goal(cell):
    """The first acceptance never arrives: re-sends of the same UUID start nothing new."""
    server, goal, spin = cell(drop_goal=1)
    handle = goal.send(ExecuteAssembly.Goal(sequence_id=0), spin)
    assert handle.accepted
    # wait out several resend periods: the running goal must stay the only one
    t_end = time.monotonic() + 1.5
    spin(lambda: time.monotonic() > t_end, "time to pass")
    res = _finish(server, goal, spin)
    assert res.result.success and res.result.message == "goal 1"
    assert server.executions == 1
    assert server.goal_callbacks == 1          # duplicates of a known UUID skip it


def test_late_goal_response_is_not_doubled(cell):
    """Acceptance slower than the resend period: still one goal, and it is ours."""
    server, goal, spin = cell(accept_delay_s=1.2)
    handle = goal.send(ExecuteAssembly.Goal(sequence_id=0), spin)
    assert handle.accepted and goal.sends >= 2
    res = _finish(server, goal, spin)
    assert res.result.message == "goal 1" and server.executions == 1


def test_lost_result_response_is_requested_again(cell):
    server, goal, spin = cell(drop_result=1)
    goal.send(ExecuteAssembly.Goal(sequence_id=0), spin)
    res = _finish(server, goal, spin)
    assert res.result.success and goal.result_requests == 2


def test_result_after_its_status_is_not_requested_twice(cell):
    """The terminal status arrives 0.3 s before the result of a goal that ran longer than
    the resend period: the request made at the start still gets the one answer (a
    re-send then brought a second one -- rclpy's "more than one action server" warning)."""
    server, goal, spin = cell(result_delay_s=0.3)
    goal = ReliableGoal(goal.node, goal.client, ACTION, resend_s=1.0, confirm_s=0.5)
    goal.send(ExecuteAssembly.Goal(sequence_id=0), spin)
    assert not goal.result_done()                     # the result is requested now
    t_end = time.monotonic() + 1.5                    # the goal runs past resend_s
    spin(lambda: goal.result_done() or time.monotonic() > t_end, "time to pass")
    res = _finish(server, goal, spin)
    assert res.result.success and goal.result_requests == 1
    goal.destroy()


def test_real_rejection_is_reported(cell):
    server, goal, spin = cell(reject_all=True)
    t0 = time.monotonic()
    with pytest.raises(GoalRejected):
        goal.send(ExecuteAssembly.Goal(sequence_id=0), spin)
    assert time.monotonic() - t0 < 10.0
    assert server.executions == 0


def test_second_goal_while_one_runs_is_rejected(cell):
    """A goal of someone else's running blocks ours: that is a rejection, not adoption."""
    server, goal, spin = cell()
    goal.send(ExecuteAssembly.Goal(sequence_id=0), spin)
    other = ReliableGoal(goal.node, goal.client, ACTION, resend_s=0.5, confirm_s=0.5)
    with pytest.raises(GoalRejected):
        other.send(ExecuteAssembly.Goal(sequence_id=0), spin)
    other.destroy()
    res = _finish(server, goal, spin)
    assert res.result.success and server.executions == 1


# ------------------------------------------------------------------ call_idempotent
SERVICE = "/test_action_goal/trigger"


@pytest.fixture
def trigger(rclpy_context):
    """(counts {"requests": n}, client, spin, lose) -- a Trigger server in its own thread
    answering "request N"; ``lose(n)`` makes the client drop the next n responses (the
    executor finds no pending request for them, as when DDS loses them)."""
    made = {"requests": 0}
    server = rclpy.create_node("trigger_server", context=rclpy_context)

    def on_request(req, res):
        made["requests"] += 1
        res.success, res.message = True, f"request {made['requests']}"
        return res

    server.create_service(Trigger, SERVICE, on_request)
    server_ex = SingleThreadedExecutor(context=rclpy_context)
    server_ex.add_node(server)
    thread = threading.Thread(target=server_ex.spin, daemon=True)
    thread.start()
    node = rclpy.create_node("trigger_client", context=rclpy_context)
    client = node.create_client(Trigger, SERVICE)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    assert spin_until(ex, client.service_is_ready, 10.0)
    real = client.get_pending_request
    drops = {"n": 0}

    def lossy(sequence):
        if drops["n"] > 0:
            drops["n"] -= 1
            raise KeyError(sequence)
        return real(sequence)

    client.get_pending_request = lossy

    def lose(n):
        drops["n"] = n

    yield made, client, _spinner(ex), lose
    server_ex.shutdown()
    thread.join(5.0)
    ex.shutdown()
    node.destroy_node()
    server.destroy_node()


def _no_unanswered_copies(client) -> bool:
    # (rclpy drops an answered request from the client itself, through its executor)
    return all(f.done() for f in client._pending_requests.values())


def test_answered_request_is_sent_once(trigger):
    made, client, spin, _ = trigger
    res = call_idempotent(client, Trigger.Request(), spin, "the trigger", timeout_s=10.0,
                          resend_s=0.5)
    assert res.success and res.message == "request 1" and made["requests"] == 1
    assert _no_unanswered_copies(client)


def test_lost_responses_are_asked_again(trigger):
    made, client, spin, lose = trigger
    lose(2)
    t0 = time.monotonic()
    res = call_idempotent(client, Trigger.Request(), spin, "the trigger", timeout_s=10.0,
                          resend_s=0.3)
    assert res.message == "request 3" and made["requests"] == 3
    assert 0.5 <= time.monotonic() - t0 < 5.0
    assert _no_unanswered_copies(client)          # the lost copies are dropped


def test_no_answer_times_out(trigger):
    made, client, spin, lose = trigger
    lose(10**6)
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match="the trigger"):
        call_idempotent(client, Trigger.Request(), spin, "the trigger", timeout_s=1.0,
                        resend_s=0.3)
    assert 0.9 <= time.monotonic() - t0 < 3.0
    assert made["requests"] >= 3 and _no_unanswered_copies(client)
