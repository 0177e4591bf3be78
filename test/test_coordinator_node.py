"""In-process tests of the coordinator node: action goal -> feedback -> result, status
publication, committed trajectories/paths, commands to the simulator in the serial order.

The coordinator's neighbours here are small kinematic stand-ins written for this test (a
straight-line planner service, a simulator that moves robots along the committed samples
and publishes /clock, states and installations), so that the coordinator's own behaviour
is what is checked. The whole graph with the real nodes is test/test_e2e_cell.py.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

pytest_plugins = ["node_harness"]      # the `ros` fixture

from rclpy.action import ActionClient  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock as ClockMsg  # noqa: E402
from truss_assembly_interfaces.action import ExecuteAssembly  # noqa: E402
from truss_assembly_interfaces.msg import (  # noqa: E402
    AssemblyStatus,
    MissionSequence,
    RobotState,
    Trajectory,
    Truss,
)
from truss_assembly_interfaces.srv import CommandRobot, PlanTrajectory  # noqa: E402

from truss_assembly.core.tasks import Task  # noqa: E402
from truss_assembly.core.trajectory import Trajectory as CoreTrajectory  # noqa: E402
from truss_assembly.nodes import conversions as cv  # noqa: E402

pytestmark = pytest.mark.ros

DEPOTS = {1: [0.0, -30.0, 0.0], 2: [0.0, 30.0, 0.0]}
FLIGHT_S = 50.0
SIM_STEP_S = 2.0          # sim seconds per 5 ms wall tick: 400x real time


class StraightPlanner(Node):
    """PlanTrajectory: straight line in FLIGHT_S seconds, sampled every second."""

    def __init__(self, robot_id: int, **kw):
        super().__init__("planner", namespace=f"robot_{robot_id}", **kw)
        self.requests = []
        self.create_service(PlanTrajectory, "plan_trajectory", self.plan)

    def plan(self, req, resp):
        self.requests.append(req)
        t0 = req.start_time_s
        a, b = np.array(req.start_state[:3]), np.array(req.goal_state[:3])
        s = np.linspace(0, 1, int(FLIGHT_S) + 1)
        pos = a + s[:, None] * (b - a)
        v = (b - a) / FLIGHT_S
        states = np.hstack([pos, np.tile(v, (len(s), 1))])
        data = CoreTrajectory(robot_id=req.robot_id, t_start_s=t0, t_end_s=t0 + FLIGHT_S,
                                 start_state=req.start_state, goal_state=req.goal_state,
                                 impulse_times_s=[t0, t0 + FLIGHT_S], impulse_dv=[v, -v],
                                 sample_times_s=t0 + s * FLIGHT_S, sample_states=states,
                                 feasible=True)
        resp.success = True
        resp.trajectory = cv.trajectory_msg(data)
        return resp


class KinematicSim(Node):
    """/clock, /robot_<i>/state, /simulator/command and /simulator/installed."""

    def __init__(self, **kw):
        super().__init__("simulator", **kw)
        self.t = 10.0
        self.lock = threading.Lock()
        self.pos = {r: np.array(p) for r, p in DEPOTS.items()}
        self.transfers = {r: [] for r in DEPOTS}
        self.installs = []          # (start, end, strut, robot)
        self.installed = []
        self.commands = []
        self.clock_pub = self.create_publisher(ClockMsg, cv.TOPIC_CLOCK, cv.clock_qos())
        self.state_pubs = {r: self.create_publisher(RobotState, cv.robot_topic(r, "state"),
                                                    cv.reliable_qos(50)) for r in DEPOTS}
        self.inst_pub = self.create_publisher(AssemblyStatus, cv.TOPIC_INSTALLED,
                                              cv.latched_qos())
        self.create_service(CommandRobot, cv.SERVICE_COMMAND, self.command)
        self.create_timer(0.005, self.tick)

    def command(self, req, resp):
        with self.lock:
            self.commands.append((self.t, req))
            if req.command == CommandRobot.Request.COMMAND_TRANSFER:
                d = cv.trajectory_from_msg(req.trajectory)
                if d.t_start_s < self.t:
                    resp.accepted, resp.message = False, "departure before now"
                    return resp
                self.transfers[req.robot_id].append(d)
            elif req.command == CommandRobot.Request.COMMAND_INSTALL:
                if req.start_time_s < self.t:
                    resp.accepted, resp.message = False, "install start before now"
                    return resp
                self.installs.append((req.start_time_s, req.start_time_s + req.duration_s,
                                      req.strut_id, req.robot_id))
            resp.accepted = True
            return resp

    def tick(self):
        with self.lock:
            self.t += SIM_STEP_S
            t = self.t
            for r in DEPOTS:
                for d in self.transfers[r]:
                    if d.t_start_s <= t:
                        self.pos[r] = d.position_at(min(t, d.t_end_s))
            for _start, end, strut, _robot in self.installs:
                if end <= t and strut not in self.installed:
                    self.installed.append(strut)
                    self.inst_pub.publish(AssemblyStatus(assembled_strut_ids=self.installed))
            self.clock_pub.publish(cv.clock_msg(t))
            for r, p in self.pos.items():
                mode = RobotState.MODE_HOLDING
                self.state_pubs[r].publish(cv.robot_state_msg(cv.RobotStateData(
                    r, t, np.concatenate([p, np.zeros(3)]), mode=mode)))


@pytest.fixture
def cell(ros):  # noqa: F811
    """The module's harness; nodes added during a test are destroyed after it (the
    graph of one test must not answer another's calls)."""
    before = list(ros.nodes)
    yield ros
    for n in [n for n in ros.nodes if n not in before]:
        ros.remove(n)


def _truss_and_sequence():
    sites = np.array([[0, -10, 5.0], [0, 10, 5.0], [-10, -10, 5.0]])
    truss = cv.TrussData(
        name="t3", node_ids=[1, 2, 3, 4],
        node_positions=[[5, -10, 0], [5, 10, 0], [-5, -10, 0], [-5, 10, 0]],
        strut_ids=[1, 2, 3], strut_nodes=[[1, 3], [2, 4], [3, 4]], strut_sites=sites,
        strut_radius_m=0.1)
    tasks = [Task(i, s, r, sites[s - 1], 30.0, sve_id="a", direction=1)
             for i, (s, r) in enumerate([(1, 1), (2, 2), (3, 1)])]
    seq = cv.SequenceData(sequence_id=1, truss_name="t3", solver="greedy", seed=1,
                          sve_order=["a"], tasks=tasks, robot_ids=[1, 2])
    return truss, seq


def test_coordinator_executes_sequence_with_feedback_and_status(cell, tmp_path):
    h = cell
    from truss_assembly.nodes.coordinator import Coordinator

    cfg = tmp_path / "cell.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                   "    cell: {num_robots: 2}\n"
                   # at 400x: 0.5 s wall of lead, 0.15 s for a command to reach the
                   # simulator (the cell's values; a loaded machine missed 20 s / 1 s)
                   "coordinator:\n  ros__parameters:\n    coordination:\n"
                   "      min_separation_m: 3.0\n      lead_time_s: 200.0\n"
                   "      dispatch_margin_s: 60.0\n")
    ctx = h.context
    sim = h.add(KinematicSim(context=ctx))
    planners = [h.add(StraightPlanner(r, context=ctx)) for r in DEPOTS]
    coord = h.add(Coordinator(context=ctx, parameter_overrides=[
        Parameter("config_file", value=str(cfg))]))
    assert coord.options.min_separation_m == 3.0
    client_node = h.node("test_client")
    truss, seq = _truss_and_sequence()
    pub_t = client_node.create_publisher(Truss, cv.TOPIC_TRUSS, cv.latched_qos())
    pub_s = client_node.create_publisher(MissionSequence, cv.TOPIC_SEQUENCE, cv.latched_qos())
    pub_t.publish(cv.truss_msg(truss))
    pub_s.publish(cv.sequence_msg(seq))
    statuses, trajs, feedback = [], [], []
    client_node.create_subscription(AssemblyStatus, cv.TOPIC_STATUS, statuses.append, 10)
    for r in DEPOTS:
        client_node.create_subscription(Trajectory, cv.robot_topic(r, "trajectory"),
                                        trajs.append, 10)
    action = ActionClient(client_node, ExecuteAssembly, cv.ACTION_EXECUTE)
    assert h.spin_until(lambda: action.server_is_ready(), 10.0)
    send = action.send_goal_async(ExecuteAssembly.Goal(sequence_id=0),
                                  feedback_callback=lambda f: feedback.append(f.feedback))
    assert h.spin_until(send.done, 10.0)
    handle = send.result()
    assert handle.accepted
    res_future = handle.get_result_async()
    assert h.spin_until(res_future.done, 60.0), "mission did not finish"
    result = res_future.result().result
    assert result.success, result.message
    assert result.struts_assembled == result.struts_total == 3
    assert result.min_separation_m >= 3.0
    assert result.makespan_s > 0

    # Simulator saw transfers and installs; installs in sequence order, never overlapping.
    assert sim.installed == [1, 2, 3]
    inst = sorted(sim.installs)
    assert [i[2] for i in inst] == [1, 2, 3]
    for (_s0, e0, _, _), (s1, _, _, _) in zip(inst, inst[1:]):
        assert s1 >= e0 - 1e-9
    # every install starts after its robot's transfer ends
    for start, _, strut, robot in inst:
        arr = [d.t_end_s for d in sim.transfers[robot]
               if np.linalg.norm(d.goal_state[:3] - truss.site_of(strut)) < 1e-6]
        assert arr and start >= arr[0] - 1e-9
    # each planner request carried the other robot as a keep-out
    for p in planners:
        assert all(any(k.label.startswith("robot_") for k in req.keep_outs)
                   for req in p.requests)
    # feedback and status
    assert feedback and feedback[-1].struts_total == 3
    assert max(f.struts_done for f in feedback) >= 2
    assert {f.phase for f in feedback} <= {"transfer", "install", "waiting", "done"}
    assert feedback[-1].phase == "done" and feedback[-1].struts_done == 3   # the last one
    assert h.spin_until(lambda: statuses and statuses[-1].phase == "done", 5.0)
    assert any(s.phase == "executing" for s in statuses)
    assert list(statuses[-1].assembled_strut_ids) == [1, 2, 3]
    assert len(trajs) == 3 and {t.task_index for t in trajs} == {0, 1, 2}
    assert all(math.isfinite(s.min_separation_m) for s in statuses if s.phase == "executing")


def test_destroying_the_coordinator_under_a_running_mission_stops_it_quietly(cell, tmp_path,
                                                                          monkeypatch):
    """Shutdown (the node destroyed, as after Ctrl-C) while a mission runs: its thread
    stops within the second destroy_node gives it, without an exception (it used to die
    on the destroyed feedback publisher, then again publishing a failure status -- an
    unhandled thread exception), and the state file still records the mission as
    executing, so a coordinator started again resumes it instead of seeing it failed."""
    import json

    h = cell
    from truss_assembly.nodes.coordinator import Coordinator

    state = tmp_path / "coordinator_state.json"
    cfg = tmp_path / "cell.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                   "    cell: {num_robots: 2}\n"
                   "coordinator:\n  ros__parameters:\n    coordination:\n"
                   "      min_separation_m: 3.0\n      lead_time_s: 200.0\n"
                   f"      dispatch_margin_s: 60.0\n      state_file: {state}\n")
    errors = []
    monkeypatch.setattr(threading, "excepthook", errors.append)
    ctx = h.context
    h.add(KinematicSim(context=ctx))
    for r in DEPOTS:
        h.add(StraightPlanner(r, context=ctx))
    coord = h.add(Coordinator(context=ctx, parameter_overrides=[
        Parameter("config_file", value=str(cfg))]))
    client_node = h.node("test_client_shutdown")
    truss, seq = _truss_and_sequence()
    pub_t = client_node.create_publisher(Truss, cv.TOPIC_TRUSS, cv.latched_qos())
    pub_s = client_node.create_publisher(MissionSequence, cv.TOPIC_SEQUENCE, cv.latched_qos())
    pub_t.publish(cv.truss_msg(truss))
    pub_s.publish(cv.sequence_msg(seq))
    feedback = []
    action = ActionClient(client_node, ExecuteAssembly, cv.ACTION_EXECUTE)
    assert h.spin_until(lambda: action.server_is_ready(), 10.0)
    send = action.send_goal_async(ExecuteAssembly.Goal(sequence_id=0),
                                  feedback_callback=lambda f: feedback.append(f.feedback))
    assert h.spin_until(send.done, 10.0) and send.result().accepted
    assert h.spin_until(lambda: feedback, 20.0), "no feedback: the mission did not start"
    thread = coord._mission_thread
    assert thread is not None and thread.is_alive()
    h.remove(coord)                                   # destroy_node under the mission
    thread.join(timeout=2.0)
    assert not thread.is_alive(), "the mission thread went on after destroy_node"
    assert errors == [], [str(e.exc_value) for e in errors]
    saved = json.loads(state.read_text())
    assert saved["phase"] == "executing" and saved["sequence_id"] == 1


def test_coordinator_rejects_bad_parameter(ros, tmp_path):  # noqa: F811
    from truss_assembly.core.errors import UserError
    from truss_assembly.nodes.coordinator import Coordinator

    cfg = tmp_path / "bad.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    cell: {num_robots: 2}\n"
                   "coordinator:\n  ros__parameters:\n    coordination:\n"
                   "      min_separation_m: -1.0\n")
    with pytest.raises(UserError, match="min_separation_m"):
        Coordinator(context=ros.context,
                    parameter_overrides=[Parameter("config_file", value=str(cfg))])


class RefusingSim(Node):
    """A /simulator/command that refuses every command with a message."""

    def __init__(self, **kw):
        super().__init__("simulator", **kw)
        self.create_service(CommandRobot, cv.SERVICE_COMMAND, self.command)

    def command(self, req, resp):
        resp.accepted, resp.message = False, f"robot {req.robot_id} is docked for service"
        return resp


def test_a_failed_hold_says_whether_the_simulator_refused_it_or_never_answered(cell, tmp_path):
    """The coordinator's blocking simulator command (mission resume and late re-plans hold
    every robot with it) tells a refusal, with the simulator's message, from no answer."""
    h = cell
    from truss_assembly.nodes.coordinator import Coordinator
    from truss_assembly.nodes.coordinator_ports import RosCell

    cfg = tmp_path / "cell.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    cell: {num_robots: 2}\n"
                   "coordinator:\n  ros__parameters:\n    coordination:\n"
                   "      command_timeout_s: 0.2\n")
    coord = h.add(Coordinator(context=h.context, parameter_overrides=[
        Parameter("config_file", value=str(cfg))]))

    def call_from_worker(tries):
        out = []
        th = threading.Thread(target=lambda: out.append(
            RosCell(coord, goal_handle=None).call_command(cv.hold_command(1), tries=tries)))
        th.start()
        assert h.spin_until(lambda: bool(out), 10.0)
        th.join()
        return out[0]

    # nobody serves /simulator/command: every try times out
    t = time.monotonic()
    why = call_from_worker(2)
    assert why == "not answered by /simulator/command (2 tries, 0.2 s each)"
    assert time.monotonic() - t >= 0.4
    sim = h.add(RefusingSim(context=h.context))
    assert h.spin_until(coord.command_client.service_is_ready, 10.0)
    assert call_from_worker(5) == "refused by the simulator: robot 1 is docked for service"
    h.remove(sim)


class CorePlannerService(Node):
    """PlanTrajectory backed by the core Planner (stands in for the planner node)."""

    def __init__(self, robot_id: int, **kw):
        from truss_assembly.core.coordination import planner_plan_function
        from truss_assembly.core.planning import Planner, PlannerOptions

        super().__init__("planner", namespace=f"robot_{robot_id}", **kw)
        self.plan_fn = planner_plan_function(Planner(PlannerOptions(
            orbit_a_m=7.2e6, orbit_e=0.1, time_budget_s=1.0, t_max_s=300.0, refine=False)))
        self.create_service(PlanTrajectory, "plan_trajectory", self.plan)

    def plan(self, req, resp):
        from truss_assembly.core.coordination import TransferRequest

        d = cv.plan_request_from_msg(req)
        tr = TransferRequest(d.robot_id, d.start_state, d.goal_state, d.start_time_s,
                             tuple(d.keep_outs), tuple(d.struts), d.seed)
        p = self.plan_fn(tr)
        resp.success, resp.reason = p.success, p.reason
        if p.success:
            resp.trajectory = cv.trajectory_msg(p.trajectory)
        return resp


def _real_sim_config(tmp_path, coordination_extra: str = ""):
    """cell.yaml of the tests with the real simulator node (3 robots, 100x).

    The core planner services run in this process: a plan for the next task (up to its
    1 s budget = 100 s sim at 100x) can hold up the coordinator's dispatch, which fails a
    transfer later than margin / 2 before its departure -- so margin / 2 > 100 s, and the
    lead covers the margin plus planning (lead 100 / margin 30 and 300 / 100 both failed
    on a slow 2-core machine). The tests check the dispatch, not how fast a loaded
    machine plans."""
    cfg = tmp_path / "cell.yaml"
    cfg.write_text(
        "/**:\n  ros__parameters:\n    use_sim_time: true\n    cell: {num_robots: 3}\n"
        "    orbit: {semi_major_axis_m: 7200000.0, eccentricity: 0.1}\n"
        "    robots: {depot_positions_m: [-8.0, -8.0, 0.0, 8.0, -8.0, 0.0, 0.0, -10.0, 6.0]}\n"
        "simulator:\n  ros__parameters:\n    sim: {rate: 100.0, tick_s: 1.0}\n"
        "coordinator:\n  ros__parameters:\n    coordination:\n"
        "      min_separation_m: 2.0\n      lead_time_s: 600.0\n"
        "      dispatch_margin_s: 300.0\n" + coordination_extra)
    return cfg


def _four_strut_mission(h, client: str, timeout_s: float):
    """Publish a four-strut truss and a sequence for robots 1, 2, 3, 1 from a client node
    named ``client``, send the ExecuteAssembly goal and return its result (within
    ``timeout_s`` of wall time)."""
    client_node = h.node(client)
    sites = np.array([[-3.0, 2.0, 1.0], [3.0, 2.0, 1.0], [0.0, 6.0, 3.0], [-4.0, 8.0, -1.0]])
    truss = cv.TrussData(
        name="t4", node_ids=[1, 2, 3, 4, 5],
        node_positions=[[-3, 2, -1.5], [3, 2, -1.5], [0, 6, 0.5], [-4, 8, -3.5], [4, 8, -3.5]],
        strut_ids=[1, 2, 3, 4], strut_nodes=[[1, 2], [2, 3], [3, 4], [4, 5]],
        strut_sites=sites, strut_radius_m=0.05)
    tasks = [Task(i, i + 1, r, sites[i], 40.0, sve_id="a", direction=1)
             for i, r in enumerate([1, 2, 3, 1])]
    seq = cv.SequenceData(1, "t4", "greedy", 1, ["a"], tasks, [1, 2, 3])
    pub_t = client_node.create_publisher(Truss, cv.TOPIC_TRUSS, cv.latched_qos())
    pub_s = client_node.create_publisher(MissionSequence, cv.TOPIC_SEQUENCE, cv.latched_qos())
    pub_t.publish(cv.truss_msg(truss))
    pub_s.publish(cv.sequence_msg(seq))
    action = ActionClient(client_node, ExecuteAssembly, cv.ACTION_EXECUTE)
    assert h.spin_until(lambda: action.server_is_ready(), 10.0)
    send = action.send_goal_async(ExecuteAssembly.Goal(sequence_id=1))
    assert h.spin_until(send.done, 10.0) and send.result().accepted
    res = send.result().get_result_async()
    assert h.spin_until(res.done, timeout_s), "mission did not finish"
    return res.result().result


def test_coordinator_drives_the_real_simulator(cell, tmp_path):
    h = cell
    """Coordinator + the simulator node + core-planner services: the simulator accepts
    every command (timing of the dispatch) and reports every installation."""
    from truss_assembly.nodes.coordinator import Coordinator
    from truss_assembly.nodes.simulator import SimulatorNode

    cfg = _real_sim_config(tmp_path)
    ctx = h.context
    over = [Parameter("config_file", value=str(cfg))]
    sim = h.add(SimulatorNode(context=ctx, parameter_overrides=over))
    for r in (1, 2, 3):
        h.add(CorePlannerService(r, context=ctx))
    h.add(Coordinator(context=ctx, parameter_overrides=over))
    result = _four_strut_mission(h, "test_client2", 90.0)
    assert result.success, result.message
    assert result.struts_assembled == 4
    assert sim.installed == [1, 2, 3, 4]
    assert result.total_delta_v_mps > 0
    assert result.min_separation_m >= 2.0


class LateDeliveryProxy(Node):
    """``/simulator/command`` in front of the real simulator (whose service is remapped to
    ``/simulator/command_real``): forwards every command at once, except robot
    ``robot_id``'s first transfer (and the coordinator's resends of it), which it holds
    until the simulator's clock has passed that transfer's first impulse -- a command
    reaching the simulator too late, as from a coordinator or a transport slower than
    the lead time. Records the simulator's refusals of late commands.

    Spun by its own single-threaded executor (:meth:`start`), never the test harness's;
    the service callback is a coroutine, so a held request (the coordinator resends it
    every ``command_timeout_s``: dozens of them) waits on a future completed by the clock
    callback and occupies no thread. (It used to block one thread of a 32-thread
    executor each; that executor's threads then took the GIL so often that the in-process
    simulator's clock ran at ~5-20x instead of 100x and the mission timed out -- on the
    quicker host of 2026-12-24 in every run.)"""

    def __init__(self, robot_id: int, **kw):
        from rclpy.callback_groups import ReentrantCallbackGroup

        super().__init__("late_delivery_proxy", **kw)
        # (reentrant: a mutually exclusive group stays taken while a coroutine callback
        # awaits, so the clock and the simulator's answers could not come in)
        group = ReentrantCallbackGroup()
        self.robot_id = robot_id
        self.now = -math.inf
        self.held_impulse_s: float | None = None
        self.waiting = []                        # (release time, future) of held requests
        self.refused = []                        # the simulator's answers to late commands
        self.client = self.create_client(CommandRobot, cv.SERVICE_COMMAND + "_real",
                                         callback_group=group)
        self.create_service(CommandRobot, cv.SERVICE_COMMAND, self.forward,
                            callback_group=group)
        self.create_subscription(ClockMsg, cv.TOPIC_CLOCK, self.on_clock, cv.clock_qos(),
                                 callback_group=group)
        self.executor_ = None

    def start(self):
        from rclpy.executors import SingleThreadedExecutor

        self.executor_ = SingleThreadedExecutor(context=self.context)
        self.executor_.add_node(self)
        threading.Thread(target=self.executor_.spin, daemon=True).start()
        return self

    def stop(self):
        self.executor_.shutdown(timeout_sec=2.0)
        self.destroy_node()

    def on_clock(self, msg):
        self.now = msg.clock.sec + 1e-9 * msg.clock.nanosec
        due = [f for t, f in self.waiting if self.now > t]
        self.waiting = [(t, f) for t, f in self.waiting if self.now <= t]
        for f in due:
            f.set_result(True)

    async def forward(self, req, resp):
        from rclpy.task import Future

        held = False
        if req.command == CommandRobot.Request.COMMAND_TRANSFER and \
                req.robot_id == self.robot_id:
            first = float(cv.trajectory_from_msg(req.trajectory).impulse_times_s[0])
            if self.held_impulse_s is None:
                self.held_impulse_s = first
            if first == self.held_impulse_s:         # that transfer: too late on purpose
                held = True
                if self.now <= first + 2.0:
                    release = Future(executor=self.executor_)
                    self.waiting.append((first + 2.0, release))
                    await release
        answer = await self.client.call_async(req)
        resp.accepted, resp.message = answer.accepted, answer.message
        if held and not answer.accepted:
            self.refused.append(answer.message)
        return resp


def test_coordinator_replans_after_a_command_reached_the_simulator_too_late(cell, tmp_path):
    """A transfer that reaches the simulator after its departure (held back by a proxy
    until the sim clock has passed it) is refused by the simulator; the coordinator stops
    the robots and plans the struts left again from where they hold, and the mission
    completes -- every strut once, in sequence order, the separation kept (it failed
    with 'simulator rejected transfer ...' before)."""
    h = cell
    from truss_assembly.nodes.coordinator import Coordinator
    from truss_assembly.nodes.simulator import SimulatorNode

    # (more late re-plans allowed than the one forced here, in case in-process planning
    # adds one)
    cfg = _real_sim_config(tmp_path, "      late_replans: 5\n")
    ctx = h.context
    over = [Parameter("config_file", value=str(cfg))]
    sim = h.add(SimulatorNode(context=ctx, parameter_overrides=over, cli_args=[
        "--ros-args", "-r", f"{cv.SERVICE_COMMAND}:={cv.SERVICE_COMMAND}_real"]))
    proxy = LateDeliveryProxy(2, context=ctx).start()   # (its own executor)
    for r in (1, 2, 3):
        h.add(CorePlannerService(r, context=ctx))
    h.add(Coordinator(context=ctx, parameter_overrides=over))
    try:
        result = _four_strut_mission(h, "test_client3", 120.0)
    finally:
        proxy.stop()
    assert result.success, result.message
    assert proxy.refused and "before now" in proxy.refused[0], proxy.refused
    assert "re-plan(s) after a command reached the simulator too late" in result.message
    assert result.struts_assembled == result.struts_total == 4
    assert sim.installed == [1, 2, 3, 4]                  # each once, in sequence order
    assert result.min_separation_m >= 2.0


def test_status_separation_is_the_holding_robots_distance_before_the_schedule_starts():
    """A status published at or before the mission's start time reports the distance of
    the robots where the schedule starts them (it was inf then: an 'executing' status with
    no separation, seen in a CI run), and later ones the minimum so far."""
    from truss_assembly.core.coordination import CellScheduler, CoordinationOptions
    from truss_assembly.core.mission import MissionState
    from truss_assembly.nodes.coordinator import Coordinator, _Mission

    def mission(scheduler):
        return _Mission(goal_handle=None, state=MissionState(0, [], scheduler), cell=None,
                        truss=None, task_data={})

    sched = CellScheduler(CoordinationOptions(), DEPOTS, plan_fn=None, t0_s=16.0)
    m = mission(sched)
    gap = float(np.linalg.norm(np.subtract(DEPOTS[1], DEPOTS[2])))
    for now in (10.0, 16.0, 16.0, 40.0):
        assert Coordinator._separation_so_far(None, m, now) == pytest.approx(gap)
    one = CellScheduler(CoordinationOptions(), {1: DEPOTS[1]}, plan_fn=None, t0_s=16.0)
    m1 = mission(one)
    assert Coordinator._separation_so_far(None, m1, 20.0) == math.inf     # no pair
