"""In-process tests of the simulator node (isolated DDS domain, localhost discovery)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from ros_helpers import require_ros  # noqa: E402

require_ros()
pytest_plugins = ["node_harness"]      # the `ros` fixture

from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from truss_assembly_interfaces.msg import AssemblyStatus, RobotState  # noqa: E402
from truss_assembly_interfaces.srv import CommandRobot  # noqa: E402

from truss_assembly.core.dynamics import Orbit  # noqa: E402
from truss_assembly.core.errors import UserError  # noqa: E402
from truss_assembly.core.simulation import Mode  # noqa: E402
from truss_assembly.core.trajectory import Trajectory  # noqa: E402
from truss_assembly.nodes import conversions as cv  # noqa: E402
from truss_assembly.nodes.simulator import SimulatorNode  # noqa: E402

pytestmark = pytest.mark.ros

ORBIT = Orbit(7200000.0, 0.1)           # = config/cell.yaml
DEPOT1 = np.array([-8.0, -8.0, 0.0])    # = config/cell.yaml robot 1
SITE = np.array([-2.0, -1.0, 0.5])


def _sim(ros, **params):
    params.setdefault("sim.paused", True)
    over = [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(SimulatorNode(context=ros.context, parameter_overrides=over))


def _transfer(t0=5.0, dt=100.0, r0=DEPOT1, r1=SITE, robot=1):
    arc = ORBIT.two_impulse(r0, np.zeros(3), r1, t0, dt)
    ts = np.linspace(t0, t0 + dt, 21)
    return cv.trajectory_msg(Trajectory(
        robot_id=robot, task_index=0, t_start_s=t0, t_end_s=t0 + dt,
        start_state=np.r_[r0, 0, 0, 0], goal_state=np.r_[r1, 0, 0, 0],
        impulse_times_s=[t0, t0 + dt], impulse_dv=[arc.dv_depart, arc.dv_arrive_to(np.zeros(3))],
        sample_times_s=ts, sample_states=np.zeros((21, 6)), feasible=True))


def _truss():
    # strut 7 from (-3,-1,-0.25) to (-1,-1,-0.25): SITE is 0.75 m above its middle; strut 8 far away
    return cv.truss_msg(cv.TrussData(
        name="t", node_ids=[1, 2, 3], node_positions=[[-3, -1, -0.25], [-1, -1, -0.25], [5, 5, 5]],
        strut_ids=[7, 8], strut_nodes=[[1, 2], [2, 3]], strut_sites=[SITE, [5, 6, 5]],
        strut_radius_m=0.05))


def test_clock_advances_and_odom_published(ros):
    sim = _sim(ros, **{"sim.paused": False, "sim.rate": 500.0, "sim.tick_s": 0.5})
    probe = ros.node("clock_probe")
    clocks, odoms = [], []
    probe.create_subscription(Clock, "/clock", lambda m: clocks.append(cv.from_stamp(m.clock)),
                              cv.reliable_qos(100))
    probe.create_subscription(Odometry, "/robot_2/odom", odoms.append, cv.reliable_qos(50))
    assert ros.spin_until(lambda: len(clocks) >= 10, 10.0)
    assert np.all(np.diff(clocks) > 0)
    assert_allclose(np.diff(clocks), 0.5, atol=1e-9)       # ticks of sim.tick_s
    assert not sim.get_parameter("use_sim_time").value      # the clock source itself
    assert ros.spin_until(lambda: len(odoms) >= 3, 5.0)
    assert odoms[-1].header.frame_id == "lvlh" and odoms[-1].child_frame_id == "robot_2"
    assert_allclose(cv.odometry_state(odoms[-1])[1], [8.0, -8.0, 0.0, 0, 0, 0])
    ros.remove(sim)
    ros.remove(probe)


def test_in_lockstep_time_stops_at_the_clock_limit_until_it_is_lifted_or_lapses(ros):
    """sim.lockstep: the clock stops at the latched /coordinator/clock_limit (and goes on
    publishing the held time), runs on once the limit is lifted (inf), and a limit not
    renewed within sim.lockstep_lease_s lapses; without lockstep a limit is ignored."""
    import time

    from std_msgs.msg import Float64

    sim = _sim(ros, **{"sim.paused": False, "sim.rate": 200.0, "sim.tick_s": 0.5,
                       "sim.lockstep": True, "sim.lockstep_lease_s": 1.5})
    probe = ros.node("limit_probe")
    limit = probe.create_publisher(Float64, cv.TOPIC_CLOCK_LIMIT, cv.latched_qos())
    clocks = []
    probe.create_subscription(Clock, "/clock", lambda m: clocks.append(cv.from_stamp(m.clock)),
                              cv.reliable_qos(100))
    assert ros.spin_until(lambda: limit.get_subscription_count() >= 1, 10.0)

    def set_limit(value: float) -> None:
        # At 200x a few sim seconds pass in milliseconds of wall time: a limit still in
        # flight would be overtaken (seen in a loaded CI). Time stands still while the
        # simulator hears it, as the coordinator's limit is ahead of time in a cell.
        sim.set_parameters([Parameter("sim.paused", value=True)])
        limit.publish(Float64(data=value))
        assert ros.spin_until(lambda: sim._clock_limit[0] == value, 10.0)
        sim.set_parameters([Parameter("sim.paused", value=False)])

    assert ros.spin_until(lambda: clocks and clocks[-1] >= 1.0, 10.0)
    stop_at = sim.sim.t + 5.0
    set_limit(stop_at)
    assert ros.spin_until(lambda: clocks[-1] >= stop_at - 0.5, 10.0)
    held_from = len(clocks)
    end = time.monotonic() + 0.8                  # renewed within the lease: it stays held
    while time.monotonic() < end:
        limit.publish(Float64(data=stop_at))
        ros.spin_until(lambda: False, 0.2)
    assert len(clocks) > held_from                # /clock goes on while held ...
    assert max(clocks) <= stop_at + 1e-9          # ... at the held time
    assert sim.held_by_clock_limit()
    set_limit(float("inf"))                       # lifted: time runs on
    assert ros.spin_until(lambda: clocks[-1] >= stop_at + 5.0, 10.0)
    # a limit not renewed lapses after the lease
    stop_again = sim.sim.t + 2.0
    set_limit(stop_again)
    assert ros.spin_until(lambda: clocks[-1] >= stop_again - 0.5, 10.0)
    t_lapse = time.monotonic()
    assert ros.spin_until(lambda: clocks[-1] > stop_again + 1.0, 10.0)
    assert time.monotonic() - t_lapse > 0.8      # (held for most of the 1.5 s lease first)
    # lockstep off: a limit is ignored
    sim.set_parameters([Parameter("sim.lockstep", value=False)])
    stop_off = clocks[-1] + 1.0
    limit.publish(Float64(data=stop_off))
    assert ros.spin_until(lambda: clocks[-1] > stop_off + 5.0, 10.0)
    ros.remove(sim)
    ros.remove(probe)


def test_transfer_reaches_goal_and_install_marks_strut(ros):
    sim = _sim(ros)
    probe = ros.node("sim_probe")
    pub = probe.create_publisher(type(_truss()), cv.TOPIC_TRUSS, cv.latched_qos())
    pub.publish(_truss())
    states, installed = [], []
    probe.create_subscription(RobotState, "/robot_1/state", states.append, cv.reliable_qos(100))
    probe.create_subscription(AssemblyStatus, cv.TOPIC_INSTALLED, installed.append,
                              cv.latched_qos())
    cli = probe.create_client(CommandRobot, cv.SERVICE_COMMAND)
    assert ros.spin_until(lambda: installed and installed[-1].struts_total == 2, 10.0)
    assert installed[-1].phase == "idle" and sim.truss.name == "t"

    res = ros.call(cli, cv.transfer_command(1, _transfer(), task_index=0))
    assert res.accepted, res.message
    # installing before the committed arrival is refused; at the site after it is accepted
    early = ros.call(cli, cv.install_command(1, 7, 50.0, 30.0, task_index=0))
    assert not early.accepted and "busy" in early.message
    res = ros.call(cli, cv.install_command(1, 7, 110.0, 30.0, task_index=0))
    assert res.accepted, res.message
    # wrong site: robot 2 is at its depot, far from strut 8's site
    res = ros.call(cli, cv.install_command(2, 8, 10.0, 5.0))
    assert not res.accepted and "site" in res.message
    res = ros.call(cli, cv.install_command(2, 7, 200.0, 5.0))
    assert not res.accepted and "already being installed" in res.message

    for k in range(1, 151):
        sim.step(float(k))
    assert ros.spin_until(lambda: installed and list(installed[-1].assembled_strut_ids) == [7],
                          10.0)
    assert ros.spin_until(lambda: states and cv.from_stamp(states[-1].header.stamp) >= 150.0)
    data = [cv.robot_state_from_msg(m) for m in states]
    t = np.array([d.t_s for d in data])
    assert np.all(np.diff(t) >= 0)
    modes = {d.mode for d in data}
    assert {RobotState.MODE_TRANSFERRING, RobotState.MODE_ASSEMBLING,
            RobotState.MODE_HOLDING} <= modes
    arrive = next(d for d in data if d.mode == RobotState.MODE_HOLDING)
    assert arrive.t_s == pytest.approx(105.0)                 # exact event time
    assert_allclose(arrive.state, np.r_[SITE, 0, 0, 0], atol=1e-6)
    asm = [d for d in data if d.mode == RobotState.MODE_ASSEMBLING]
    assert asm[0].t_s == pytest.approx(110.0) and asm[0].current_strut == 7
    assert all(d.t_s <= 140.0 + 1e-9 for d in asm)
    assert data[-1].impulses_applied == 2 and data[-1].delta_v_spent_mps > 0
    last = installed[-1]
    assert last.phase == "executing" and last.active_strut == 0
    assert last.total_delta_v_mps == pytest.approx(data[-1].delta_v_spent_mps)
    assert last.min_obstacle_clearance_m == pytest.approx(0.70)   # standoff - radius
    # a second install of the same strut is refused
    res = ros.call(cli, cv.install_command(1, 7, 200.0, 5.0))
    assert not res.accepted and "already installed" in res.message
    ros.remove(sim)
    ros.remove(probe)


def test_a_hold_during_an_installation_lets_it_finish(ros):
    """A hold reaching a robot that has begun installing (a coordinator stopping the
    robots on a state a few ms old) answers that the robot holds after the installation;
    the strut stays in progress (nobody may install it meanwhile) and is reported
    installed once, at its end."""
    sim = _sim(ros)
    probe = ros.node("hold_probe")
    pub = probe.create_publisher(type(_truss()), cv.TOPIC_TRUSS, cv.latched_qos())
    pub.publish(_truss())
    states = []
    probe.create_subscription(RobotState, "/robot_1/state", states.append, cv.reliable_qos(500))
    cli = probe.create_client(CommandRobot, cv.SERVICE_COMMAND)
    assert ros.spin_until(lambda: sim.truss is not None, 10.0)
    assert ros.call(cli, cv.transfer_command(1, _transfer(), task_index=0)).accepted
    assert ros.call(cli, cv.install_command(1, 7, 110.0, 30.0, task_index=0)).accepted
    # and a transfer after it, which the hold cancels ("aborted")
    away = _transfer(t0=145.0, dt=100.0, r0=SITE, r1=DEPOT1)
    assert ros.call(cli, cv.transfer_command(1, away, task_index=1)).accepted
    for k in range(1, 121):
        sim.step(float(k))
    assert sim.sim.status(1).mode == Mode.ASSEMBLING
    res = ros.call(cli, cv.hold_command(1))
    assert res.accepted and "after the installation of strut 7" in res.message
    res = ros.call(cli, cv.install_command(2, 7, 200.0, 5.0))
    assert not res.accepted and "already being installed" in res.message
    for k in range(121, 151):
        sim.step(float(k))
    assert sim.installed == [7] and sim.sim.status(1).mode == Mode.HOLDING
    # the states say one installation of strut 7: every assembling state names it (a
    # strut 0 there, published with the "aborted" event, read as two installations)
    assert ros.spin_until(lambda: any(m.header.stamp.sec >= 150 for m in states), 10.0)
    assembling = [m for m in states if m.mode == RobotState.MODE_ASSEMBLING]
    assert assembling and all(m.current_strut == 7 for m in assembling)
    assert any(m.header.stamp.sec == 120 for m in assembling)   # the hold's own state
    ros.remove(sim)
    ros.remove(probe)


def test_bad_commands_are_refused(ros):
    sim = _sim(ros)
    probe = ros.node("bad_probe")
    cli = probe.create_client(CommandRobot, cv.SERVICE_COMMAND)
    sim.step(10.0)
    res = ros.call(cli, cv.transfer_command(1, _transfer(t0=5.0)))      # departure in past
    assert not res.accepted and "before now" in res.message
    res = ros.call(cli, cv.transfer_command(9, _transfer(t0=20.0)))
    assert not res.accepted and "unknown" in res.message
    res = ros.call(cli, cv.transfer_command(2, _transfer(t0=20.0, robot=1)))
    assert not res.accepted and "robot 1's" in res.message
    bad = CommandRobot.Request(robot_id=1, command=9)
    assert not ros.call(cli, bad).accepted
    res = ros.call(cli, cv.transfer_command(1, _transfer(t0=20.0)))
    assert res.accepted
    sim.step(30.0)
    res = ros.call(cli, cv.hold_command(1))                   # emergency stop mid-transfer
    assert res.accepted
    assert sim.sim.status(1).mode == 3 and np.all(sim.sim.state(1)[3:] == 0)
    ros.remove(sim)
    ros.remove(probe)


def test_parameter_validation(ros):
    with pytest.raises(UserError, match="sim.propagator.*stm, nonlinear"):
        _sim(ros, **{"sim.propagator": "rk4"})
    with pytest.raises(UserError, match="sim.tick_s.*> 0"):
        _sim(ros, **{"sim.tick_s": -1.0})
    with pytest.raises(UserError, match="depot"):
        _sim(ros, **{"cell.num_robots": 5})
    sim = _sim(ros)
    bad = sim.set_parameters([Parameter("sim.rate", value=-2.0)])[0]
    assert not bad.successful and "sim.rate" in bad.reason
    assert not sim.set_parameters([Parameter("sim.tick_s", value=2.0)])[0].successful
    ok = sim.set_parameters([Parameter("sim.rate", value=100.0)])[0]
    assert ok.successful and sim.timer.timer_period_ns == int(sim.tick_s / 100.0 * 1e9)
    ros.remove(sim)


def test_main_bad_parameter_exits_2_with_one_line(ros_env):
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-m", "truss_assembly.nodes.simulator", "--ros-args",
                           "-p", "sim.propagator:=rk4"], env=ros_env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if "error" in ln]
    assert len(lines) == 1 and "sim.propagator" in lines[0] and "Traceback" not in proc.stderr


def test_basilisk_with_dispersions_publishes_estimates_and_burns(ros):
    """sim.propagator basilisk with J2, the issue's dispersions, guidance and station
    keeping: /robot_1/odom is the truth, /robot_1/odom_estimate differs from it by the
    navigation noise (its variances on the covariance diagonal), every executed burn
    comes on /robot_1/burns with its purpose -- the planned ones dispersed from what was
    commanded, corrections during the transfer, station keeping at the site -- and
    RobotState counts all of them."""
    pytest.importorskip("Basilisk")
    sim = _sim(ros, **{"sim.propagator": "basilisk", "sim.j2": True,
                       "dispersions.enabled": True, "dispersions.seed": 4,
                       "guidance.enabled": True})
    assert sim.sim.options.station_kept and sim.sim.options.j2
    probe = ros.node("estimate_probe")
    from truss_assembly_interfaces.msg import Burn
    odoms, estimates, burns, states = [], [], [], []
    probe.create_subscription(Odometry, "/robot_1/odom", odoms.append, cv.reliable_qos(500))
    probe.create_subscription(Odometry, "/robot_1/odom_estimate", estimates.append,
                              cv.reliable_qos(500))
    probe.create_subscription(Burn, "/robot_1/burns", burns.append, cv.reliable_qos(200))
    probe.create_subscription(RobotState, "/robot_1/state", states.append,
                              cv.reliable_qos(500))
    cli = probe.create_client(CommandRobot, cv.SERVICE_COMMAND)
    assert ros.call(cli, cv.transfer_command(1, _transfer(t0=20.0, dt=200.0),
                                             task_index=0)).accepted
    for k in range(1, 61):
        sim.step(10.0 * k)
    assert ros.spin_until(lambda: len(estimates) >= 60 and len(odoms) >= 60
                          and states and cv.from_stamp(states[-1].header.stamp) >= 600.0,
                          10.0)
    truth = {cv.from_stamp(m.header.stamp): cv.odometry_state(m)[1] for m in odoms}
    errors = np.array([cv.odometry_state(m)[1] - truth[cv.odometry_state(m)[0]]
                       for m in estimates])
    assert estimates[-1].header.frame_id == "lvlh"
    assert 0.01 < np.abs(errors[:, :3]).mean() < 0.1          # 5 cm sigma per axis
    assert 1e-4 < np.abs(errors[:, 3:]).mean() < 3e-3          # 1 mm/s sigma per axis
    assert estimates[-1].pose.covariance[0] == pytest.approx(0.05**2)
    assert estimates[-1].twist.covariance[14] == pytest.approx(0.001**2)
    assert ros.spin_until(lambda: len(burns) >= 3, 5.0)
    purposes = [b.purpose for b in burns]
    assert purposes.count("planned") == 2 and "correction" in purposes
    assert "station_keeping" in purposes
    planned = [b for b in burns if b.purpose == "planned"]
    executed = np.array([[b.delta_v.x, b.delta_v.y, b.delta_v.z] for b in planned])
    commanded = np.array([[b.delta_v_commanded.x, b.delta_v_commanded.y,
                           b.delta_v_commanded.z] for b in planned])
    assert not np.allclose(executed, commanded)                 # the burns were dispersed
    assert np.allclose(executed, commanded, rtol=0.2, atol=2e-3)
    assert all(b.robot_id == 1 and b.header.frame_id == "lvlh" for b in burns)
    total = sum(abs(b.delta_v.x) + abs(b.delta_v.y) + abs(b.delta_v.z) for b in burns)
    assert states[-1].delta_v_spent_mps == pytest.approx(total)
    assert states[-1].impulses_applied == len(burns)
    ros.remove(sim)
    ros.remove(probe)


def test_the_scene_and_a_refused_installation_on_off_plan(ros):
    """The simulator's scene: robots.* (body, cone), keep_outs.* (static spheres) and the
    struts of /truss/model, each a keep-out once installed; the burn limit of guidance and
    station keeping is the shared robots.delta_v_max_mps. A robot whose burns end 0.8 m
    from its site (the plan flown wrong) cannot install there: with sim.install_wait_s 0
    the installation is refused at once, /robot_1/off_plan says so (kind
    install_refused, the strut, the site error) and the strut is free again."""
    from truss_assembly_interfaces.msg import OffPlan

    sim = _sim(ros, **{"sim.propagator": "nonlinear", "sim.install_wait_s": 0.0,
                       "robots.delta_v_max_mps": 0.4, "robots.plume_length_m": 6.0,
                       "keep_outs.centers_m": [1.4, -5.5, 0.0], "keep_outs.radii_m": [1.5]})
    scene = sim.sim.scene
    assert scene.robot.plume_length_m == 6.0 and len(scene.spheres) == 1
    assert sim.sim.options.guidance.delta_v_max_mps == 0.4
    assert sim.sim.options.station_keeping.delta_v_max_mps == 0.4
    assert not sim.has_parameter("guidance.delta_v_max_mps")
    probe = ros.node("scene_probe")
    pub = probe.create_publisher(type(_truss()), cv.TOPIC_TRUSS, cv.latched_qos())
    pub.publish(_truss())
    assert ros.spin_until(lambda: len(scene.struts) == 2, 10.0)
    assert set(scene.struts) == {7, 8} and scene.installed == []
    assert_allclose(scene.struts[7][0], [-3, -1, -0.25])
    off = []
    probe.create_subscription(OffPlan, "/robot_1/off_plan", off.append, cv.reliable_qos(10))
    cli = probe.create_client(CommandRobot, cv.SERVICE_COMMAND)
    t0, dt = 5.0, 100.0
    wrong = SITE + [0.8, 0.0, 0.0]
    arc = ORBIT.two_impulse(DEPOT1, np.zeros(3), wrong, t0, dt)
    traj = cv.trajectory_msg(Trajectory(
        robot_id=1, task_index=0, t_start_s=t0, t_end_s=t0 + dt,
        start_state=np.r_[DEPOT1, 0, 0, 0], goal_state=np.r_[SITE, 0, 0, 0],
        impulse_times_s=[t0, t0 + dt], impulse_dv=[arc.dv_depart, arc.dv_arrive_to(np.zeros(3))],
        sample_times_s=[t0, t0 + dt], sample_states=np.zeros((2, 6)), feasible=True))
    assert ros.call(cli, cv.transfer_command(1, traj, task_index=0)).accepted
    assert ros.call(cli, cv.install_command(1, 7, t0 + dt, 30.0, task_index=0)).accepted
    for k in range(1, 12):
        sim.step(10.0 * k)
    assert ros.spin_until(lambda: off, 10.0)
    assert off[0].kind == "install_refused" and off[0].strut_id == 7
    assert off[0].deviation_m > 0.5 and "from its site" in off[0].reason
    assert 7 not in sim.in_progress and scene.installed == []
    ros.remove(sim)
    ros.remove(probe)
