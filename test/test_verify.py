"""Tests of the independent verifier (truss_assembly.core.verify).

Hand-made plans: for every violation kind one plan that violates it and a nearby clean
one. Frame: target LVLH (x radial out, y along-track, z orbit normal), SI units, t in s
since periapsis.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from truss_assembly.core.dynamics import Orbit, propagate_nonlinear
from truss_assembly.core.geometry import CapsuleKeepOut, SphereKeepOut
from truss_assembly.core.trajectory import Trajectory
from truss_assembly.core.verify import (
    Scene,
    Verifier,
    VerifierOptions,
    sector_point_distance,
    sector_segment_distance,
    segment_point_distance,
    segment_segment_distance,
)

ORBIT = Orbit(7.1e6, 0.05)
OPTS = VerifierOptions(robot_radius_m=0.5, min_separation_m=2.0, delta_v_max_mps=0.5,
                       plume_half_angle_rad=math.radians(15), plume_length_m=8.0,
                       step_s=0.5)


def commanded(robot, t0, start, impulses, goal, t_end, label=""):
    """A commanded transfer as the shared plan type (no sampled arc: the verifier reads
    the start, the burns and the goal)."""
    times = [t for t, _ in impulses]
    dvs = np.array([dv for _, dv in impulses], float).reshape(-1, 3)
    return Trajectory(robot, t0, t_end, start, goal, times, dvs, [], [], label=label)


def transfer(robot, r0, r1, t0=100.0, dt=200.0, label=""):
    """Clean two-impulse rest-to-rest transfer r0 -> r1 (linear-model impulses)."""
    r0, r1 = np.asarray(r0, float), np.asarray(r1, float)
    arc = ORBIT.two_impulse(r0, np.zeros(3), r1, t0, dt)
    return commanded(robot, t0, np.r_[r0, 0, 0, 0],
                     ((t0, arc.dv_depart), (t0 + dt, arc.dv_arrive_to(np.zeros(3)))),
                     np.r_[r1, 0, 0, 0], t0 + dt, label=label)


def truth_at(plan, t):
    return propagate_nonlinear(ORBIT, plan.start_state, plan.t_start_s, [t], plan.impulses)[0]


def verify(plans, scene=None, **kw):
    return Verifier(OPTS, ORBIT).verify(plans, scene, **kw)


# ----------------------------------------------------------------------- geometry
def test_segment_distances_match_brute_force():
    rng = np.random.default_rng(1)
    for _ in range(50):
        p0, p1, q0, q1 = rng.normal(size=(4, 3)) * 3
        s = np.linspace(0, 1, 801)
        P = p0 + s[:, None] * (p1 - p0)
        Q = q0 + s[:, None] * (q1 - q0)
        brute = np.min(np.linalg.norm(P[:, None] - Q[None], axis=-1))
        assert segment_segment_distance(p0, p1, q0, q1) == pytest.approx(brute, abs=2e-2)
        assert segment_segment_distance(p0, p1, q0, q1) <= brute + 1e-12
        c = rng.normal(size=3)
        assert segment_point_distance(p0, p1, c) == pytest.approx(
            np.min(np.linalg.norm(P - c, axis=-1)), abs=2e-2)
    # parallel and degenerate segments
    assert segment_segment_distance([0, 0, 0], [1, 0, 0], [0, 2, 0], [1, 2, 0]) == \
        pytest.approx(2.0)
    assert segment_segment_distance([0, 0, 0], [0, 0, 0], [3, 4, 0], [3, 4, 0]) == \
        pytest.approx(5.0)


def test_sector_point_distance_against_dense_samples():
    rng = np.random.default_rng(2)
    ha, L = math.radians(25), 5.0
    # dense sample of the sector
    r = L * rng.random(200000) ** (1 / 3)
    cosang = 1 - rng.random(200000) * (1 - math.cos(ha))
    phi = rng.random(200000) * 2 * math.pi
    sin_a = np.sqrt(1 - cosang**2)
    pts = np.c_[r * cosang, r * sin_a * np.cos(phi), r * sin_a * np.sin(phi)]
    # add the boundary surface points (cone and cap) for accuracy
    apex, axis = np.zeros(3), np.array([1.0, 0, 0])
    for _ in range(30):
        q = rng.normal(size=3) * 6
        d = sector_point_distance(apex, axis, ha, L, q[None])[0]
        brute = np.min(np.linalg.norm(pts - q, axis=-1))
        assert d <= brute + 1e-9
        assert d == pytest.approx(brute, abs=0.25)
    assert sector_point_distance(apex, axis, ha, L, np.array([[2.0, 0, 0]]))[0] == 0.0
    assert sector_point_distance(apex, axis, ha, L, np.array([[7.0, 0, 0]]))[0] == \
        pytest.approx(2.0)
    assert sector_point_distance(apex, axis, ha, L, np.array([[-3.0, 0, 0]]))[0] == \
        pytest.approx(3.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-8, 8), min_size=6, max_size=6),
       st.floats(math.radians(5), math.pi / 2))
def test_sector_segment_distance_is_min_over_segment(coords, ha):
    a, b = np.array(coords[:3]), np.array(coords[3:])
    apex, axis, L = np.array([0.5, -0.2, 0.1]), np.array([0.3, 1.0, -0.2]), 4.0
    lam = np.linspace(0, 1, 2001)
    dense = sector_point_distance(apex, axis, ha, L, a + lam[:, None] * (b - a)).min()
    got = sector_segment_distance(apex, axis, ha, L, a[None], b[None])[0]
    assert got <= dense + 1e-9
    assert got == pytest.approx(dense, abs=1e-2 * max(1.0, np.linalg.norm(b - a)))


# ----------------------------------------------------------------------- clean plans
def test_clean_transfer_passes_and_reports_figures():
    plan = transfer(1, [0, -30, 0], [5, 30, 2])
    res = verify([plan], Scene(spheres=(SphereKeepOut.at([30, 0, 0], 3.0, "far"),)))
    assert res.ok, res.summary()
    assert res.n_plans == 1 and res.n_burns == 2
    assert 0 <= res.max_goal_miss_m < 0.05
    assert res.max_dv_mps < 0.5
    assert math.isfinite(res.min_clearance_m) and res.min_clearance_m > 0


def test_real_planner_plan_is_clean_if_planner_available():
    planning = pytest.importorskip("truss_assembly.core.planning")
    geometry = pytest.importorskip("truss_assembly.core.geometry")
    opts = planning.PlannerOptions(time_budget_s=2.0, t_max_s=300.0)
    ko = geometry.KeepOuts.build(spheres=[([0.0, 0.0, 0.0], 4.0)])
    res = planning.Planner(opts, ORBIT).plan(np.r_[0, -25.0, 0, 0, 0, 0],
                                             np.r_[0, 25.0, 0, 0, 0, 0], t0=50.0,
                                             keepouts=ko, rng=np.random.default_rng(3))
    assert res.success, res.reason
    plan = Trajectory.from_plan(res, 1)
    v = Verifier(VerifierOptions(robot_radius_m=opts.robot_radius_m,
                                 delta_v_max_mps=opts.delta_v_max_mps,
                                 plume_half_angle_rad=opts.plume_half_angle_rad,
                                 plume_length_m=opts.plume_length_m, step_s=0.2), ORBIT)
    out = v.verify([plan], Scene.from_keepouts(ko))
    assert out.ok, out.summary()


# ----------------------------------------------------------------------- collisions
def test_collision_with_sphere_on_the_path_is_caught_and_clean_when_moved():
    plan = transfer(1, [0, -30, 0], [0, 30, 0])
    mid = truth_at(plan, plan.t_start_s + 100.0)[:3]
    bad = verify([plan], Scene(spheres=(SphereKeepOut.at(mid, 1.0, "rock"),)))
    kinds = {v.kind for v in bad.violations}
    assert kinds == {"collision"}, bad.summary()
    (v,) = bad.violations
    assert v.other == "rock" and v.robot == 1
    assert v.amount == pytest.approx(1.5, abs=0.05)      # centre passes through the centre
    assert abs(v.time_s - (plan.t_start_s + 100.0)) < 5.0
    good = verify([plan], Scene(spheres=(SphereKeepOut.at(mid + [8.0, 0, 0], 1.0, "rock"),)))
    assert good.ok, good.summary()


def test_collision_between_samples_is_not_missed():
    """A thin keep-out crossed between two coarse samples is still found (chord test)."""
    plan = transfer(1, [0, -30, 0], [0, 30, 0])
    coarse = Verifier(VerifierOptions(step_s=10.0, robot_radius_m=0.0, plume_length_m=0.0),
                      ORBIT)
    p = truth_at(plan, plan.t_start_s + 95.0)[:3]
    res = coarse.verify([plan], Scene(spheres=(SphereKeepOut.at(p, 0.05, "pin"),)))
    assert [v.kind for v in res.violations] == ["collision"]


def test_installed_strut_counts_only_after_install_time():
    plan = transfer(1, [0, -30, 0], [0, 30, 0])
    p = truth_at(plan, plan.t_start_s + 100.0)[:3]
    strut = CapsuleKeepOut(a=p + [0, 0, -3], b=p + [0, 0, 3], radius_m=0.1, label="strut_7")
    early = verify([plan], Scene(capsules=(strut,), capsule_from_s=(plan.t_start_s + 50,)))
    assert [v.kind for v in early.violations] == ["collision"]
    assert early.violations[0].other == "strut_7"
    late = verify([plan], Scene(capsules=(strut,), capsule_from_s=(plan.t_start_s + 150,)))
    assert late.ok, late.summary()


def test_moving_keepout_collision():
    plan = transfer(1, [0, -30, 0], [0, 30, 0])
    t_hit = plan.t_start_s + 100.0
    p = truth_at(plan, t_hit)[:3]
    # an object sweeping along x through p at t_hit
    mov = SphereKeepOut.along([t_hit - 20, t_hit + 20], [p + [-10, 0, 0], p + [10, 0, 0]], 0.5,
                              "r9")
    assert [v.kind for v in verify([plan], Scene(moving=(mov,))).violations] == ["collision"]
    late = SphereKeepOut.along([t_hit + 30, t_hit + 70], [p + [-10, 0, 0], p + [10, 0, 0]], 0.5)
    assert verify([plan], Scene(moving=(late,))).ok


# ----------------------------------------------------------------------- separation
def test_separation_violation_between_two_robots():
    a = transfer(1, [0, -30, 0], [0, 30, 0])
    b = transfer(2, [1.0, -30, 0], [1.0, 30, 0])   # parallel, 1 m apart
    res = verify([a, b])
    seps = res.of_kind("separation")
    assert seps and all(v.robot == 1 and v.other == "robot_2" for v in seps)
    assert seps[0].amount == pytest.approx(1.0, abs=0.05)
    assert res.min_separation_m == pytest.approx(1.0, abs=0.05)
    far = transfer(2, [10.0, -30, 0], [10.0, 30, 0])
    assert not verify([a, far]).of_kind("separation")


def test_separation_against_a_holding_robot():
    a = transfer(1, [0, -30, 0], [0, 30, 0])
    p = truth_at(a, a.t_start_s + 70.0)[:3]
    res = verify([a], initial_positions={5: p + [0, 0, 1.0]})
    assert {v.kind for v in res.violations} == {"separation"}
    assert res.violations[0].other == "robot_5"
    assert verify([a], initial_positions={5: p + [0, 0, 9.0]}).ok


# ----------------------------------------------------------------------- plume
def _burn_plan(dv, at=(0.0, 0.0, 0.0), t0=200.0):
    """Robot at rest at ``at`` fires ``dv`` at t0 and stops again 60 s later."""
    at = np.asarray(at, float)
    x1 = propagate_nonlinear(ORBIT, np.r_[at, 0, 0, 0], t0, [t0 + 60.0], [(t0, dv)])[0]
    return commanded(1, t0, np.r_[at, 0, 0, 0], ((t0, dv), (t0 + 60.0, -x1[3:])),
                     np.r_[x1[:3], 0, 0, 0], t0 + 60.0)


def test_plume_on_sphere_strut_and_robot():
    plan = _burn_plan(np.array([0.0, 0.05, 0.0]))     # exhaust towards -y
    behind = SphereKeepOut.at([0, -5.0, 0], 0.8, "behind")
    ahead = SphereKeepOut.at([0, 25.0, 40.0], 0.8, "ahead")        # away from the path and plume
    res = verify([plan], Scene(spheres=(behind, ahead)))
    assert [(v.kind, v.other) for v in res.violations] == [("plume", "behind")]
    assert res.violations[0].time_s == pytest.approx(200.0)
    # a strut crossing the exhaust axis 6 m behind
    strut = CapsuleKeepOut([-3, -6.0, 0], [3, -6.0, 0], 0.05, label="s1")
    res = verify([plan], Scene(capsules=(strut,)))
    assert [(v.kind, v.other) for v in res.violations] == [("plume", "s1")]
    off_axis = CapsuleKeepOut([-3, -6.0, 4.0], [3, -6.0, 4.0], 0.05, label="s2")  # 34 deg off
    assert verify([plan], Scene(capsules=(off_axis,))).ok
    # another robot 6 m behind, holding
    res = verify([plan], initial_positions={2: [0, -6.0, 0]})
    assert ("plume", "robot_2") in [(v.kind, v.other) for v in res.violations]
    # a burn the other way does not plume anything behind
    res = verify([_burn_plan(np.array([0.0, -0.05, 0.0]), at=(0, 20.0, 0))],
                 Scene(spheres=(SphereKeepOut.at([0, 26.0, 0], 0.5, "x"),)))
    assert [v.kind for v in res.violations] == ["plume"]        # exhaust towards +y hits x


def test_plume_beyond_length_is_clean():
    plan = _burn_plan(np.array([0.0, 0.05, 0.0]))
    res = verify([plan], Scene(spheres=(SphereKeepOut.at([0, -9.0, 0], 0.8, "far"),)))
    assert res.ok, res.summary()      # 9 - 0.8 = 8.2 m > 8 m plume


# ----------------------------------------------------------------------- delta v, goal
def test_delta_v_limit():
    plan = _burn_plan(np.array([0.0, 0.6, 0.0]))
    res = verify([plan])
    dv = res.of_kind("delta_v")
    assert len(dv) >= 1 and dv[0].amount == pytest.approx(0.1, abs=1e-6)
    assert dv[0].other == "impulse_0"
    assert not verify([_burn_plan(np.array([0.0, 0.49, 0.0]))]).of_kind("delta_v")


def test_goal_miss_position_and_velocity():
    plan = transfer(1, [0, -30, 0], [5, 30, 2])
    wrong = commanded(1, plan.t_start_s, plan.start_state, plan.impulses,
                      plan.goal_state + [0, 1.0, 0, 0, 0, 0], plan.t_end_s)
    res = verify([wrong])
    assert [(v.kind, v.detail) for v in res.violations] == [("goal_miss", "position")]
    assert res.violations[0].amount == pytest.approx(1.0, abs=0.01)
    dv_last = plan.impulses[-1][1] + [0.01, 0, 0]
    fast = commanded(1, plan.t_start_s, plan.start_state,
                     (plan.impulses[0], (plan.t_end_s, dv_last)), plan.goal_state, plan.t_end_s)
    res = verify([fast])
    assert [(v.kind, v.detail) for v in res.violations] == [("goal_miss", "velocity")]


def test_sequence_of_plans_discontinuity_and_overlap():
    a = transfer(1, [0, -30, 0], [0, 30, 0], t0=100, dt=200)
    b = transfer(1, [0, 30, 0], [10, 30, 0], t0=320, dt=80)
    assert verify([a, b]).ok
    jump = transfer(1, [0, 35, 0], [10, 30, 0], t0=320, dt=80)
    assert [v.kind for v in verify([a, jump]).violations] == ["discontinuity"]
    overlap = transfer(1, [0, 30, 0], [10, 30, 0], t0=280, dt=80)
    assert "invalid" in [v.kind for v in verify([a, overlap]).violations]


def test_invalid_plans_are_reported_not_raised():
    bad = commanded(1, 0.0, [math.nan, 0, 0, 0, 0, 0], ((0.0, [0, 0, 0]),), np.zeros(6), 1.0)
    late = commanded(2, 0.0, [0, 0, 0, 0, 0, 0], ((5.0, [0, 0.01, 0]),), np.zeros(6), 1.0)
    res = verify([bad, late])
    assert [v.kind for v in res.violations] == ["invalid", "invalid"]


def test_options_validation():
    with pytest.raises(ValueError):
        VerifierOptions(step_s=0)
    with pytest.raises(ValueError):
        VerifierOptions(plume_half_angle_rad=2.0)
    with pytest.raises(ValueError):
        VerifierOptions(delta_v_max_mps=math.nan)


# ----------------------------------------------------------------- flown truth
def test_a_flown_record_is_checked_as_recorded():
    """verify_flown checks a simulation's record itself: two robots' sampled truth, every
    executed burn -- a near pass, a burn above the limit and a plume on a sphere are found;
    the same record away from them is clean."""
    t = np.linspace(0.0, 100.0, 11)
    a = np.column_stack([np.linspace(-20, 20, 11), np.zeros(11), np.zeros(11)])
    b = np.column_stack([np.zeros(11), np.full(11, 1.5), np.zeros(11)])   # 1.5 m at t = 50
    res = Verifier(OPTS, ORBIT).verify_flown({1: (t, a), 2: (t, b)})
    assert [v.kind for v in res.violations] == ["separation"]
    assert res.violations[0].time_s == pytest.approx(50.0, abs=1.0)
    far = b + [0.0, 10.0, 0.0]
    burns = [(1, 0.0, [0.6, 0.0, 0.0], "kick"),                  # above 0.5 m/s
             (2, 30.0, [0.0, 0.05, 0.0], "station_keeping")]     # exhaust along -y
    rock = SphereKeepOut.at([0.0, 8.0, 0.0], 0.5, "rock")        # 3.5 m behind robot 2
    res = Verifier(OPTS, ORBIT).verify_flown({1: (t, a), 2: (t, far)}, burns,
                                             Scene(spheres=(rock,)))
    assert sorted(v.kind for v in res.violations) == ["delta_v", "plume"]
    assert Verifier(OPTS, ORBIT).verify_flown({1: (t, a), 2: (t, far)}).ok
