"""Pure-core tests of truss_assembly.core.coordination (no ROS).

The plan functions here are kinematic (straight line at constant speed, sampled every
second): the scheduler under test treats the planner as a black box, so these make the
conflicts it must resolve easy to construct by hand. Frame LVLH, m, s.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from truss_assembly.core.coordination import (
    CellScheduler,
    CoordinationOptions,
    SchedulingError,
    Track,
    TransferPlan,
    TransferRequest,
    min_separation,
    path_clearance,
    segment_point_distance,
    segment_segment_distance,
)
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.inprocess import CellExecutor
from truss_assembly.core.tasks import Task
from truss_assembly.core.trajectory import Trajectory


def ideal_options(**changes) -> CoordinationOptions:
    """CoordinationOptions of an idealised in-process cell: no command latency to cover
    (lead time and turnaround 0) and the other robots' whole tracks sent as keep-outs
    (horizon 1e4 s) -- the times these tests compute by hand assume them."""
    return CoordinationOptions(**{"lead_time_s": 0.0, "turnaround_s": 0.0,
                                  "keep_out_horizon_s": 1.0e4, **changes})


def straight_plan(flight_s: float = 100.0, dt: float = 1.0):
    """Kinematic plan function: straight line start -> goal in ``flight_s`` seconds."""
    calls: list[TransferRequest] = []

    def plan(req: TransferRequest) -> TransferPlan:
        calls.append(req)
        n = int(round(flight_s / dt))
        s = np.linspace(0.0, 1.0, n + 1)
        p = req.start_state[:3] + s[:, None] * (req.goal_state[:3] - req.start_state[:3])
        v = np.tile((req.goal_state[:3] - req.start_state[:3]) / flight_s, (n + 1, 1))
        t0 = req.start_time_s
        return TransferPlan(True, "", Trajectory(
            req.robot_id, t0, t0 + flight_s, req.start_state, req.goal_state,
            impulse_times_s=[t0, t0 + flight_s], impulse_dv=[v[0], -v[0]],
            sample_times_s=t0 + s * flight_s, sample_states=np.hstack([p, v]),
            task_index=req.task_index))

    plan.calls = calls
    return plan


def tasks_for(sites: dict[int, tuple[int, list[float]]], install_s: float = 50.0):
    return [Task(i, strut, robot, np.array(site, float), install_s, sve_id="a",
                 strut=None)
            for i, (strut, (robot, site)) in enumerate(sites.items())]


# ------------------------------------------------------------------------------ geometry
def _brute_seg_seg(p0, p1, q0, q1, n=400):
    s = np.linspace(0, 1, n)
    a = p0 + s[:, None] * (p1 - p0)
    b = q0 + s[:, None] * (q1 - q0)
    return np.linalg.norm(a[:, None] - b[None], axis=-1).min()


coord = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord, coord).map(np.array)


@settings(max_examples=150, deadline=None)
@given(point, point, point, point)
def test_segment_segment_distance_matches_dense_sampling(p0, p1, q0, q1):
    d = float(segment_segment_distance(p0, p1, q0, q1))
    brute = _brute_seg_seg(p0, p1, q0, q1)
    assert d <= brute + 1e-9
    assert brute - d < 0.05  # sampling resolution of the brute force


def test_segment_distances_degenerate_and_known():
    z = np.zeros(3)
    x = np.array([1.0, 0, 0])
    assert_allclose(segment_segment_distance(z, x, np.array([0.5, 1, 0]),
                                             np.array([0.5, 1, 0])), 1.0)
    assert_allclose(segment_segment_distance(z, z, x, x), 1.0)
    # parallel segments offset by 2 in y, overlapping in x
    assert_allclose(segment_segment_distance(z, x, np.array([0.5, 2, 0]),
                                             np.array([3, 2, 0])), 2.0)
    assert_allclose(segment_point_distance(z, x, np.array([2.0, 1, 0])), math.sqrt(2))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.5, 10), point), min_size=1, max_size=5),
       st.lists(st.tuples(st.floats(0.5, 10), point), min_size=1, max_size=5))
def test_min_separation_is_exact_for_piecewise_linear_tracks(a_steps, b_steps):
    def track(steps, t0):
        t = t0 + np.cumsum([0.0] + [dt for dt, _ in steps])
        p = np.vstack([np.zeros(3)] + [p for _, p in steps])
        return Track(t, p)

    a, b = track(a_steps, 0.0), track(b_steps, 1.3)
    d, t_min = min_separation(a, b)
    grid = np.linspace(-5, 60, 30001)
    dense = np.linalg.norm(a.at(grid) - b.at(grid), axis=1)
    assert d <= dense.min() + 1e-9
    assert dense.min() - d < 0.02
    assert_allclose(np.linalg.norm(a.at(t_min) - b.at(t_min)), d, atol=1e-9)


def test_min_separation_from_time_ignores_the_past():
    a = Track(np.array([0.0, 10.0]), np.array([[0, 0, 0], [10.0, 0, 0]]))
    b = Track.hold([0.0, 1.0, 0.0])
    assert_allclose(min_separation(a, b)[0], 1.0)
    assert_allclose(min_separation(a, b, t_from=5.0)[0], math.hypot(5, 1))


def test_path_clearance_spheres_and_capsules():
    tr = Track(np.array([0.0, 10.0]), np.array([[-5, 0, 0], [5.0, 0, 0]]))
    s = SphereKeepOut("obs", 1.0, np.array([[0.0, 3.0, 0.0]]))
    c = CapsuleKeepOut(np.array([0, 0, 2.0]), np.array([0, 0, 8.0]), 0.5)
    assert_allclose(path_clearance(tr, [s], []), 2.0)
    assert_allclose(path_clearance(tr, [], [c]), 1.5)
    assert_allclose(path_clearance(tr, [s], [c]), 1.5)
    assert path_clearance(tr, [], []) == math.inf


# ---------------------------------------------------------------------------- scheduling
DEPOTS = {1: [0.0, -30.0, 0.0], 2: [0.0, 30.0, 0.0], 3: [30.0, 0.0, 0.0]}


def test_serial_strategy_times():
    plan = straight_plan(100.0)
    tasks = tasks_for({11: (1, [0, -10, 5]), 5: (2, [0, 10, 5]), 7: (1, [-10, -10, 5]),
                       6: (3, [10, 0, -5])}, install_s=50.0)
    res = CellExecutor(ideal_options(min_separation_m=2.0), DEPOTS, plan).run(tasks)
    assert res.success and res.struts_assembled == 4
    r = res.records
    # first task: robot 1 leaves at t0, arrives after 100 s, installs 50 s
    assert_allclose([r[0].transfer_start_s, r[0].arrive_s, r[0].install_start_s,
                     r[0].install_end_s], [0, 100, 100, 150])
    # robot 2 transfers in parallel with robot 1, installs after strut 11 is done
    assert_allclose([r[1].transfer_start_s, r[1].arrive_s, r[1].install_start_s],
                    [0, 100, 150])
    # robot 1 leaves for its second strut as soon as its install ends (overlapping 2's)
    assert_allclose(r[2].transfer_start_s, 150.0)
    assert_allclose(r[2].install_start_s, max(250.0, r[1].install_end_s))
    for prev, cur in zip(r, r[1:]):
        assert cur.install_start_s >= prev.install_end_s - 1e-9
        assert cur.install_start_s >= cur.arrive_s - 1e-9
    assert res.min_separation_m >= 2.0
    assert_allclose(res.makespan_s, r[-1].install_end_s)
    assert_allclose(res.total_delta_v_mps, sum(x.delta_v_mps for x in r))
    log = res.task_log()
    assert [e["strut"] for e in log] == [11, 5, 7, 6]
    assert set(log[0]) >= {"strut", "sve", "robot", "transfer_start_s", "arrive_s",
                           "install_end_s", "delta_v_mps"}


def test_request_carries_other_robots_as_keep_outs():
    plan = straight_plan(100.0)
    opts = ideal_options(min_separation_m=2.0, keep_out_pad_m=0.5)
    s = CellScheduler(opts, DEPOTS, plan)
    s.commit_task(Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0))
    s.commit_task(Task(1, 2, 2, np.array([0, 10, 5.0]), 50.0))
    req = plan.calls[-1]
    kos = {k.label: k for k in req.keep_outs}
    assert set(kos) == {"robot_1", "robot_3"}
    assert kos["robot_3"].moving is False           # holding at its depot
    assert_allclose(kos["robot_3"].centers[0], DEPOTS[3])
    assert kos["robot_1"].moving                    # robot 1 is transferring at t = 0
    assert_allclose(kos["robot_1"].times[[0, -1]], [0.0, 100.0])   # to its arrival
    assert_allclose(kos["robot_1"].centers[-1], [0, -10, 5.0])
    # body-radius semantics: min_separation - robot radius - safety margin + pad, so the
    # planner (adding its own 0.5 m body and 0.2 m margin) keeps centres 2.5 m apart
    assert all(k.radius_m == pytest.approx(2.0 - 0.5 - 0.2 + 0.5) for k in kos.values())
    # a strut given to the task is a keep-out for later requests
    s.commit_task(Task(2, 3, 3, np.array([10, 0, 5.0]), 50.0,
                       strut=CapsuleKeepOut(np.array([20, 5, 0.0]), np.array([20, -5, 0.0]),
                                            0.2)))
    s.commit_task(Task(3, 4, 1, np.array([-10, 0, 5.0]), 50.0))
    assert len(plan.calls[-1].struts) == 1


def test_robot_keep_outs_stop_at_the_horizon():
    plan = straight_plan(100.0)
    s = CellScheduler(ideal_options(keep_out_horizon_s=30.0), DEPOTS, plan)
    s.commit_task(Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0))
    (ko,) = [k for k in s.robot_keep_outs(2, 10.0) if k.label == "robot_1"]
    assert_allclose(ko.times[[0, -1]], [10.0, 40.0])
    assert_allclose(ko.centers[-1], s.tracks[1].at(40.0))
    assert len(ko.times) == 31                     # the 1 s samples inside the window


def test_conflicting_transfer_is_delayed_not_committed():
    """Robot 2 flies straight through robot 1's path at the same time: the first plan is
    rejected, a delayed departure is committed."""
    plan = straight_plan(100.0)
    depots = {1: [-50.0, 0, 0], 2: [0, -50.0, 0]}
    opts = ideal_options(min_separation_m=3.0, replan_seeds=2, delay_step_s=20.0)
    tasks = [Task(0, 1, 1, np.array([50.0, 0, 0]), 10.0),
             Task(1, 2, 2, np.array([0, 50.0, 0]), 10.0)]
    res = CellExecutor(opts, depots, plan).run(tasks)
    assert res.success
    rec = res.records[1]
    assert rec.transfer_start_s > 0.0
    assert any("delayed" in d for d in rec.decisions)
    assert rec.attempts > 1
    assert res.min_separation_m >= 3.0
    # the rejected attempts used distinct seeds
    seeds = [c.seed for c in plan.calls]
    assert len(set(seeds)) == len(seeds)


def test_waits_for_conflicting_robot_as_last_resort():
    plan = straight_plan(100.0)
    depots = {1: [-50.0, 0, 0], 2: [0, -50.0, 0]}
    opts = ideal_options(min_separation_m=3.0, replan_seeds=1, max_delays=0)
    tasks = [Task(0, 1, 1, np.array([50.0, 0, 0]), 10.0),
             Task(1, 2, 2, np.array([0, 50.0, 0]), 10.0)]
    res = CellExecutor(opts, depots, plan).run(tasks)
    assert res.success
    assert_allclose(res.records[1].transfer_start_s, 100.0)  # robot 1 holds from 100 s
    assert any("waited" in d for d in res.records[1].decisions)


def test_a_robot_passing_the_goal_after_the_arrival_is_waited_for_at_once():
    """The conflict is in the hold after the arrival: no other seed or small delay can
    avoid it, so the scheduler waits for the passing robot right away."""
    plan = straight_plan(100.0)
    opts = ideal_options(min_separation_m=2.0, replan_seeds=3, max_delays=6)
    s = CellScheduler(opts, {1: [0.0, -30.0, 0.0], 2: [10.0, 0.0, 0.0]}, plan)
    s.tracks[2] = Track(np.array([200.0, 300.0]), np.array([[10.0, 0, 0], [-10.0, 0, 0]]))
    rec = s.commit_task(Task(0, 1, 1, np.array([0.0, 0.0, 0.0]), 50.0))
    assert len(plan.calls) == 2                   # rejected once, then after the wait
    assert "after the arrival" in s.rejected[0]
    assert rec.transfer_start_s == 300.0 and "waited for robot(s) [2]" in rec.decisions[0]
    assert s.min_separation_all()[0] >= 2.0


def test_a_goal_blocked_by_a_holding_robot_is_planned_when_it_clears():
    ok = straight_plan(100.0)
    calls = []

    def plan(req):                      # a planner that finds the goal blocked until 300 s
        calls.append(req.start_time_s)
        if req.start_time_s < 300.0:
            return TransferPlan(False, "goal_in_keepout: the goal position is inside ...")
        return ok(req)

    s = CellScheduler(ideal_options(), {1: [0.0, -30.0, 0.0], 2: [1.0, 0.0, 0.0]}, plan)
    s.tracks[2] = Track(np.array([0.0, 250.0, 300.0]),
                        np.array([[1.0, 0, 0], [1.0, 0, 0], [20.0, 0, 0]]))
    assert s.site_clear_from(np.zeros(3), 1) == 300.0
    rec = s.commit_task(Task(0, 1, 1, np.array([0.0, 0.0, 0.0]), 50.0))
    assert calls == [0.0, 300.0]                  # no seeds or delays wasted on it
    assert rec.transfer_start_s == 300.0 and "site to clear" in rec.decisions[0]


def test_never_commits_an_unverified_plan():
    """A planner whose plans always end off-site is never committed; the error says why."""
    good = straight_plan(100.0)

    def bad(req):
        p = good(req)
        states = p.trajectory.sample_states.copy()
        states[-1, :3] += 1.0
        return replace(p, trajectory=replace(p.trajectory, sample_states=states))

    s = CellScheduler(ideal_options(max_delays=1), DEPOTS, bad)
    with pytest.raises(SchedulingError, match="from the site"):
        s.commit_task(Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0))
    assert s.transfers == [] and s.records == []
    assert_allclose(s.tracks[1].final_position, DEPOTS[1])


def test_planner_failure_reason_is_reported():
    def failing(req):
        return TransferPlan(False, "budget exhausted")

    res = CellExecutor(ideal_options(max_delays=0, replan_seeds=2), DEPOTS,
                       failing).run([Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0)])
    assert not res.success and res.struts_assembled == 0
    assert "budget exhausted" in res.message


def test_a_plan_out_of_time_is_retried_with_a_doubled_budget():
    budgets = []
    ok = straight_plan(100.0)

    def slow(req):
        budgets.append(req.time_budget_s)
        if req.time_budget_s < 1.0:
            return TransferPlan(False, "budget_exhausted: the wall-time budget ended")
        return ok(req)

    opts = ideal_options(replan_seeds=4, time_budget_s=0.3, time_budget_max_s=1.0)
    res = CellExecutor(opts, DEPOTS, slow).run([Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0)])
    assert res.success
    assert budgets == [0.3, 0.6, 1.0]              # doubled, capped at the maximum
    no_growth = ideal_options(replan_seeds=2, max_delays=0, time_budget_s=0.3)
    budgets.clear()
    CellExecutor(no_growth, DEPOTS, slow).run([Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0)])
    assert budgets == [0.3, 0.3]


def test_plan_into_a_keep_out_is_rejected():
    plan = straight_plan(100.0)
    obstacle = SphereKeepOut("obstacle_1", 3.0, np.array([[0.0, -20.0, 2.5]]))
    res = CellExecutor(ideal_options(max_delays=0), DEPOTS, plan,
                       static_keep_outs=[obstacle]).run(
        [Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0)])
    assert not res.success
    assert "keep-out" in res.message


def test_holding_robot_at_the_goal_site_makes_room_nearby():
    plan = straight_plan(50.0)
    depots = {1: [0.0, -30.0, 0.0], 2: [0.0, 30.0, 0.0]}
    # plume check off: the kinematic plan's arrival burn fires straight down the y axis,
    # at the standby point robot 1 makes room at (plumes: the two tests further below)
    opts = ideal_options(min_separation_m=4.0, keep_out_pad_m=0.25, plume_length_m=0.0)
    tasks = [Task(0, 1, 1, np.array([0.0, 0.0, 0.0]), 20.0),
             Task(1, 2, 2, np.array([0.0, 2.0, 0.0]), 20.0)]  # 2 m from robot 1's hold
    res = CellExecutor(opts, depots, plan).run(tasks)
    assert res.success
    rec = res.records[1]
    assert len(rec.evacuations) == 1 and rec.evacuations[0].robot_id == 1
    assert rec.evacuations[0].t_start_s >= res.records[0].install_end_s
    assert "standby point" in rec.decisions[0]
    # straight away from the goal site, the separation + 2 pads + 0.5 m from it
    assert_allclose(res.tracks[1].final_position, [0.0, 2.0 - 4.5 - 0.5, 0.0])
    assert res.min_separation_m >= 4.0


def test_room_is_made_at_the_next_task_site_when_it_is_free():
    plan = straight_plan(50.0)
    depots = {1: [0.0, -30.0, 0.0], 2: [0.0, 30.0, 0.0]}
    opts = ideal_options(min_separation_m=4.0)
    tasks = [Task(0, 1, 1, np.array([0.0, 0.0, 0.0]), 20.0),
             Task(1, 2, 2, np.array([0.0, 2.0, 0.0]), 20.0),
             Task(2, 3, 1, np.array([8.0, 0.0, 0.0]), 20.0)]  # robot 1's next site: free
    res = CellExecutor(opts, depots, plan).run(tasks)
    assert res.success, res.message
    ev = res.records[1].evacuations[0]
    assert ev.robot_id == 1 and ev.task_index == 2
    assert "next task 2" in res.records[1].decisions[0]
    last = res.records[2]
    assert last.transfer is None                       # already there
    assert (last.transfer_start_s, last.arrive_s) == (ev.t_start_s, ev.t_end_s)
    assert last.delta_v_mps == ev.plan.trajectory.delta_v_mps
    assert_allclose(res.tracks[1].final_position, [8.0, 0.0, 0.0])
    assert res.min_separation_m >= 4.0


def test_room_is_made_at_the_depot_when_no_standby_point_is_free():
    plan = straight_plan(50.0)
    depots = {1: [0.0, -30.0, 0.0], 2: [0.0, 30.0, 0.0]}
    opts = ideal_options(min_separation_m=4.0)
    # a big obstacle around the site (its body reaches 2 m from it) blocks every point
    # the standby search tries, up to separation + 2 pads + 3 m from the site
    wall = [SphereKeepOut(f"o{k}", 6.0, np.array([c])) for k, c in
            enumerate([[0.0, 2.0 + 8.5, 0.0], [0.0, 2.0 - 8.5, 0.0], [8.5, 2.0, 0.0],
                       [-8.5, 2.0, 0.0], [0.0, 2.0, 8.5], [0.0, 2.0, -8.5]])]
    s = CellScheduler(opts, depots, plan, static_keep_outs=wall)
    s.tracks[1] = Track.hold([0.0, 0.0, 0.0])
    targets = s._standby_targets(1, 2, np.array([0.0, 2.0, 0.0]), [])
    assert [t[0] for t in targets] == ["its depot"]


def test_lead_time_and_now_delay_departures():
    plan = straight_plan(10.0)
    s = CellScheduler(ideal_options(lead_time_s=5.0), DEPOTS, plan)
    rec = s.commit_task(Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0), now_s=100.0)
    assert_allclose(rec.transfer_start_s, 105.0)


def test_depots_too_close_rejected_and_options_validated():
    with pytest.raises(ValueError, match="apart"):
        CellScheduler(ideal_options(min_separation_m=5.0),
                      {1: [0, 0, 0], 2: [1, 0, 0]}, straight_plan())
    with pytest.raises(ValueError):
        ideal_options(min_separation_m=-1.0)
    with pytest.raises(ValueError):
        ideal_options(delay_step_s=math.nan)


def test_snapshot_restore_undoes_commits():
    plan = straight_plan(100.0)
    s = CellScheduler(ideal_options(), DEPOTS, plan)
    s.commit_task(Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0))
    snap = s.snapshot()
    s.commit_task(Task(1, 2, 2, np.array([0, 10, 5.0]), 50.0))
    s.restore(snap)
    assert len(s.records) == 1 and len(s.transfers) == 1
    assert_allclose(s.tracks[2].final_position, DEPOTS[2])
    assert_allclose(s.last_install_end_s, 150.0)
    rec = s.commit_task(Task(1, 2, 2, np.array([0, 10, 5.0]), 50.0))
    assert_allclose(rec.install_start_s, 150.0)
    # measures bounded in time: before any motion the depots' distance
    d0 = s.min_separation_all(t_to=0.0)[0]
    assert_allclose(d0, min(np.linalg.norm(np.subtract(DEPOTS[a], DEPOTS[b]))
                            for a, b in [(1, 2), (1, 3), (2, 3)]))


def test_cell_executor_with_the_core_planner():
    """A small mission with the real impulsive planner (no ROS): every commit verified,
    separation held, robots end at their last sites; same seeds, same schedule."""
    from truss_assembly.core.coordination import planner_plan_function
    from truss_assembly.core.planning import Planner, PlannerOptions

    planner = Planner(PlannerOptions(time_budget_s=2.0, t_max_s=300.0, refine=False))
    depots = {1: [-8.0, -8.0, 0.0], 2: [8.0, -8.0, 0.0], 3: [0.0, -10.0, 6.0]}
    sites = [(1, [-3.0, 2.0, 1.0]), (2, [3.0, 2.0, 1.0]), (3, [0.0, 6.0, 3.0]),
             (1, [-4.0, 8.0, -1.0])]
    tasks = [Task(i, 10 + i, r, np.array(p), 40.0) for i, (r, p) in enumerate(sites)]
    obstacle = SphereKeepOut("obstacle_1", 1.5, np.array([[0.0, 0.0, 8.0]]))
    opts = ideal_options(min_separation_m=2.0, base_seed=7)

    def run():
        ex = CellExecutor(opts, depots, planner_plan_function(planner),
                          static_keep_outs=[obstacle])
        return ex.run(tasks)

    res = run()
    assert res.success, res.message
    assert res.min_separation_m >= 2.0
    assert res.min_obstacle_clearance_m >= 0.0
    for rec in res.records:
        assert rec.transfer is not None and rec.transfer.plan.success
        assert_allclose(res.tracks[rec.task.robot_id].at(rec.install_start_s),
                        rec.task.site, atol=1e-6)
    again = run()
    assert [r.install_end_s for r in again.records] == [r.install_end_s for r in res.records]


def test_turnaround_separates_install_end_and_departure():
    plan = straight_plan(10.0)
    s = CellScheduler(ideal_options(turnaround_s=1.5), DEPOTS, plan)
    a = s.commit_task(Task(0, 1, 1, np.array([0, -10, 5.0]), 50.0))
    b = s.commit_task(Task(1, 2, 1, np.array([0, -15, 5.0]), 50.0))
    assert_allclose(b.transfer_start_s, a.install_end_s + 1.5)


def test_holding_in_an_earlier_committed_burns_plume_is_rejected_then_delayed():
    """Robot 2 would hold at its site 4 m down the exhaust of robot 1's arrival burn (the
    burn was committed first, so robot 1's planner never saw robot 2 there): the scheduler
    must reject that plan and commit a delayed one; without the plume check it is
    committed as is (separation alone holds)."""
    depots = {1: [-20.0, 0, 0], 2: [24.0, -30.0, 0]}
    tasks = [Task(0, 1, 1, np.array([20.0, 0, 0]), 10.0),
             Task(1, 2, 2, np.array([24.0, 0, 0]), 10.0)]
    opts = ideal_options(min_separation_m=2.0, replan_seeds=1, delay_step_s=20.0,
                               plume_half_angle_rad=math.radians(15), plume_length_m=8.0,
                               robot_radius_m=0.5)
    res = CellExecutor(opts, depots, straight_plan(100.0)).run(tasks)
    assert res.success
    rec = res.records[1]
    assert rec.transfer_start_s > 0.0 and any("delayed" in d for d in rec.decisions)
    unchecked = CellExecutor(ideal_options(min_separation_m=2.0, replan_seeds=1,
                                                 plume_length_m=0.0),
                             depots, straight_plan(100.0)).run(tasks)
    assert unchecked.success and unchecked.records[1].transfer_start_s == 0.0


def test_own_burn_into_a_holding_robot_is_never_committed():
    """Robot 1's departure burn would fire its exhaust straight at robot 2 holding 4 m
    behind it: no plan of that shape can be committed (robot 2 never moves)."""
    depots = {1: [-20.0, 0, 0], 2: [-24.0, 0, 0]}
    s = CellScheduler(ideal_options(min_separation_m=2.0, max_delays=1,
                                          replan_seeds=1), depots, straight_plan(100.0))
    with pytest.raises(SchedulingError, match="plume impingement with robot"):
        s.commit_task(Task(0, 1, 1, np.array([20.0, 0, 0]), 10.0))
    assert s.transfers == []


# ------------------------------------------------------------------------ lost robots
def _losing(plan_fn, robot_id: int, after_calls: int):
    """``plan_fn`` whose robot ``robot_id`` is lost after it answered ``after_calls``
    requests (its planner gone: every later request raises RobotLost)."""
    from truss_assembly.core.coordination import RobotLost

    served = {"n": 0}

    def plan(req: TransferRequest) -> TransferPlan:
        if (req.planner_id or req.robot_id) == robot_id:      # its own planner asked
            if served["n"] >= after_calls:
                raise RobotLost(robot_id, "planner gone")
            served["n"] += 1
        return plan_fn(req)
    return plan


def test_lost_robot_is_retired_and_its_tasks_replanned_for_the_others():
    """Robot 2 is lost at its second transfer: that task's partial commit is undone, the
    robot is parked at its depot (planned by robot 1's planner), the rest is asked of
    ``replan`` with the committed struts as assembled, and every strut is installed
    exactly once, robot 2 doing nothing after its loss. Sites on a circle (straight
    chords between them stay clear of the others), depots above its centre."""
    opts = ideal_options(min_separation_m=2.0)
    depots = {1: [0.0, 0.0, 25.0], 2: [0.0, 6.0, 30.0], 3: [0.0, -6.0, 30.0]}
    ang = np.linspace(0.0, 2.0 * np.pi, 9, endpoint=False)
    sites = {s: [15.0 * np.cos(a), 15.0 * np.sin(a), 0.0] for s, a in zip(range(1, 10), ang)}
    tasks = [Task(i, s, 1 + i % 3, np.array(sites[s]), 30.0) for i, s in enumerate(sites)]
    asked = []

    def replan(robots, assembled):
        asked.append((list(robots), list(assembled)))
        rest = [s for s in sites if s not in assembled]
        return [Task(len(assembled) + k, s, robots[k % len(robots)], np.array(sites[s]),
                     30.0) for k, s in enumerate(rest)]

    plan = straight_plan(60.0)
    ex = CellExecutor(opts, depots, _losing(plan, 2, after_calls=1))
    res = ex.run(tasks, replan=replan)
    assert res.success, res.message
    order = [r.task.strut_id for r in res.records]
    assert sorted(order) == list(sites)                              # once each
    assert asked == [([1, 3], [1, 2, 3, 4])]        # robot 2 lost at task 4 (strut 5)
    assert ex.replans == [(2, [1, 2, 3, 4])]
    assert ex.scheduler.lost == {2} and ex.scheduler.active_robots == [1, 3]
    by_robot2 = [r.task.strut_id for r in res.records if r.task.robot_id == 2]
    assert by_robot2 == [2]                          # nothing after the loss
    # parked at its depot by a transfer robot 1's planner planned
    (park,) = ex.parked
    assert park is not None and park.robot_id == 2 and park.task_index == -1
    assert any(c.robot_id == 2 and c.planner_id == 1 for c in plan.calls)
    assert_allclose(res.tracks[2].final_position, depots[2])
    assert res.min_separation_m >= 2.0
    indices = [r.task.index for r in res.records]
    assert indices == sorted(set(indices))           # never repeated across the replan


def test_lost_robot_without_replan_fails_the_mission_cleanly():
    opts = ideal_options(min_separation_m=2.0)
    depots = {1: [-20.0, 0.0, 0.0], 2: [20.0, 0.0, 0.0]}
    tasks = tasks_for({1: (1, [-5.0, 0.0, 0.0]), 2: (2, [5.0, 0.0, 0.0])})
    ex = CellExecutor(opts, depots, _losing(straight_plan(60.0), 2, after_calls=0))
    res = ex.run(tasks)
    assert not res.success and "robot 2 lost" in res.message
    assert [r.task.strut_id for r in res.records] == [1]
    assert not any(t.robot_id == 2 for t in ex.scheduler.transfers)   # nothing half-done


def test_a_site_next_to_a_lost_robot_fails_with_the_reason():
    """A lost robot is never moved to make room: a task whose site it blocks fails."""
    opts = ideal_options(min_separation_m=2.0)
    s = CellScheduler(opts, {1: [-20.0, 0.0, 0.0], 2: [5.0, 1.0, 0.0]}, straight_plan(60.0))
    s.retire(2)
    with pytest.raises(SchedulingError, match="lost robot 2"):
        s.commit_task(Task(0, 1, 1, np.array([5.0, 0.0, 0.0]), 30.0))
    with pytest.raises(SchedulingError, match="robot 2 is lost"):
        s.commit_task(Task(0, 1, 2, np.array([-5.0, 0.0, 0.0]), 30.0))
    with pytest.raises(KeyError):
        s.retire(9)


def test_lost_robot_replanned_by_the_core_sequencer_on_the_paper_case():
    """The replan is the sequencer's (paper's allowed-set rule with the committed struts
    as assembled) and the transfers the real planner's: the paper case (structure frame
    as LVLH, installed struts as capsules), robot 3 lost after 2 transfers, the greedy
    solver for the robots left -- every strut once, the replanned part by robots 1 and 2
    only, separation and clearance held."""
    from pathlib import Path

    from truss_assembly.core.coordination import planner_plan_function
    from truss_assembly.core.planning import Planner, PlannerOptions
    from truss_assembly.core.sequencing import RobotFleet, Sequencer, SequencerOptions
    from truss_assembly.core.truss import load_truss

    root = Path(__file__).resolve().parents[1]
    truss = load_truss(root / "config" / "trusses" / "paper_case.yaml")
    ends = truss.strut_endpoints()
    caps = {int(s): CapsuleKeepOut(ends[i, 0], ends[i, 1], truss.strut_radius_m,
                                   f"strut_{s}")
            for i, s in enumerate(truss.strut_ids)}
    depots = {1: [-12.0, -4.0, 2.0], 2: [12.0, -4.0, 2.0], 3: [0.0, -12.0, 8.0]}
    seqr = Sequencer(SequencerOptions())

    def as_tasks(result):
        # (the sequencer numbers a replanned sequence's tasks after its assembled struts)
        return [replace(t, strut=caps[t.strut_id]) for t in result.tasks]

    fleet = RobotFleet.at([depots[r] for r in (1, 2, 3)], ids=(1, 2, 3))
    first = seqr.solve(truss, fleet, solver="greedy")

    def replan(robots, assembled):
        f = RobotFleet.at([depots[r] for r in robots], ids=robots)
        return as_tasks(seqr.solve(truss, f, solver="greedy", assembled=assembled))

    planner = Planner(PlannerOptions(time_budget_s=2.0, t_max_s=400.0, refine=False))
    ex = CellExecutor(ideal_options(min_separation_m=2.0, base_seed=3), depots,
                      _losing(planner_plan_function(planner), 3, after_calls=2))
    res = ex.run(as_tasks(first), replan=replan)
    assert res.success, res.message
    order = [r.task.strut_id for r in res.records]
    assert sorted(order) == sorted(int(s) for s in truss.strut_ids)
    lost_at = ex.replans[0][1]
    assert order[:len(lost_at)] == lost_at
    assert all(r.task.robot_id != 3 for r in res.records[len(lost_at):])
    assert res.min_separation_m >= 2.0 and res.min_obstacle_clearance_m >= 0.0


# ------------------------------------------------------------------- concurrent strategy
def _cross_tasks():
    """Four struts at the corners of a 20 m square, two robots: each robot's pair."""
    corners = {1: [-10.0, -10.0, 0.0], 2: [10.0, 10.0, 0.0], 3: [-10.0, 10.0, 0.0],
               4: [10.0, -10.0, 0.0]}
    ends = {s: (np.asarray(p) - [0, 0, 2.0], np.asarray(p) - [0, 0, 1.0]) for s, p in
            corners.items()}
    return [Task(i, s, 1 + i % 2, np.asarray(corners[s]), 50.0,
                 strut=CapsuleKeepOut(*ends[s], 0.05, f"strut_{s}"))
            for i, s in enumerate(corners)]


def test_concurrent_installations_overlap_only_far_apart_and_never_sharing_a_node():
    depots = {1: [-30.0, 0.0, 5.0], 2: [30.0, 0.0, 5.0]}
    tasks = _cross_tasks()
    serial = CellExecutor(ideal_options(plume_length_m=0.0), depots,
                          straight_plan(60.0)).run(tasks)
    concurrent = CellExecutor(ideal_options(plume_length_m=0.0, strategy="concurrent",
                                            concurrent_separation_m=4.0), depots,
                              straight_plan(60.0)).run(tasks)
    assert serial.success and concurrent.success
    r = concurrent.records
    assert r[1].install_start_s < r[0].install_end_s          # they overlap ...
    assert concurrent.makespan_s < serial.makespan_s
    starts = [x.install_start_s for x in r]
    assert starts == sorted(starts)                             # ... starts in order
    # sites closer than the concurrent separation: no overlap
    close = CellExecutor(ideal_options(plume_length_m=0.0, strategy="concurrent",
                                       concurrent_separation_m=50.0), depots,
                         straight_plan(60.0)).run(tasks)
    assert all(b.install_start_s >= a.install_end_s for a, b in zip(close.records,
                                                                     close.records[1:]))
    # struts sharing a node never overlap, however far their sites
    shared = [t if t.index != 1 else replace(t, strut=CapsuleKeepOut(
        tasks[0].strut.b, tasks[0].strut.b + [0.0, 0.0, 1.0], 0.05, "shares")) for t in tasks]
    res = CellExecutor(ideal_options(plume_length_m=0.0, strategy="concurrent"), depots,
                       straight_plan(60.0)).run(shared)
    assert res.records[1].install_start_s >= res.records[0].install_end_s
    with pytest.raises(ValueError, match="strategy"):
        ideal_options(strategy="parallel")


def test_an_installation_waits_for_earlier_flights_through_its_strut():
    """A flight committed before a strut was (here robot 2's trip home after its own
    installation, crossing strut 2's axis at t = 175 s) did not have that strut among its
    keep-outs: the strut's installation waits until the flight has passed (serial: it
    could have started at 150 s), and the exhaust of a burn aimed at a strut's space
    counts too."""
    plan = straight_plan(100.0)
    depots = {1: [0.0, -30.0, 0.0], 2: [0.0, 30.0, 0.0]}
    opts = ideal_options(park_after_installs=1, min_separation_m=2.0)
    s = CellScheduler(opts, depots, plan)
    s.commit_task(Task(0, 1, 2, np.array([0.0, -10.0, 0.0]), 50.0), upcoming=[
        Task(1, 2, 1, np.array([0.0, 0.0, 5.0]), 50.0)])
    retreat = s.records[-1].retreat
    assert retreat is not None and retreat.t_start_s == pytest.approx(150.0)
    strut = CapsuleKeepOut(np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0]), 0.05)
    need = opts.robot_radius_m + 0.05
    crossing_end = 175.0 + need / 0.4 + 1.0        # 0.4 m/s, 1 s samples
    assert 175.0 < s.strut_clear_from(strut, 1, 0.0) <= crossing_end
    assert s.strut_clear_from(strut, 2, 0.0) == -math.inf     # its own flights: never
    assert s.strut_clear_from(strut, 1, 260.0) == -math.inf   # all passed by then
    rec = s.commit_task(Task(1, 2, 1, np.array([0.0, 0.0, 5.0]), 50.0, strut=strut))
    assert rec.install_start_s == pytest.approx(s.strut_clear_from(strut, 1, 0.0))
    assert any("waits until" in d for d in rec.decisions)
    # the braking burn at robot 2's depot (t = 250 s) fires its exhaust along +y
    beyond = CapsuleKeepOut(np.array([-1.0, 33.0, 0.0]), np.array([1.0, 33.0, 0.0]), 0.05)
    assert s.strut_clear_from(beyond, 1, 200.0) == pytest.approx(250.0)
    aside = CapsuleKeepOut(np.array([20.0, 33.0, 0.0]), np.array([22.0, 33.0, 0.0]), 0.05)
    assert s.strut_clear_from(aside, 1, 200.0) == -math.inf
