"""The impulsive motion planner (paper §4): plans re-propagated with the nonlinear truth.

Tolerances: a plan is computed with the linearized relative motion (Yamanaka-Ankersen
STM); re-propagated with two-body dynamics (``propagate_nonlinear``) at a step ten times
finer than the planner's, its final position must be within ``GOAL_TOL_M`` = 1 cm of the
goal and its final velocity within 1 mm/s (at these tens-of-metres ranges the linearization
error is micrometres). The robot body (``robot_radius_m``) must never touch a keep-out; the
planner's extra ``safety_margin_m`` is what absorbs the linearization error.
"""

import json
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from truss_assembly.core import planning
from truss_assembly.core.dynamics import propagate_nonlinear
from truss_assembly.core.geometry import KeepOuts, SphereKeepOut, plume_hits
from truss_assembly.core.planning import PlanGrid, Planner, PlannerOptions
from truss_assembly.core.planning import arc_screen as plan_arc_screen
from truss_assembly.core.planning import chunks as plan_chunks
from truss_assembly.core.planning import search as plan_search
from truss_assembly.core.planning.pick import CandidatePicker

GOAL_TOL_M = 1e-2
GOAL_TOL_MPS = 1e-3
OPT = PlannerOptions(dt_s=1.0, t_max_s=300.0, time_budget_s=5.0)
PLANNER = Planner(OPT)


def check_against_truth(planner, res, keepouts, fine=10):
    """Re-propagate ``res`` nonlinearly at dt/fine; check goal, keep-outs, plumes, dv."""
    o = planner.options
    assert res.success, res.reason
    n = int(round(res.flight_time_s / o.dt_s)) * fine
    te = res.t0 + np.arange(n + 1) * (o.dt_s / fine)
    te[-1] = res.impulse_times[-1]          # the final burn is included at the end
    X = propagate_nonlinear(planner.orbit, res.start, res.t0, te, impulses=res.impulses)
    assert np.linalg.norm(X[-1, :3] - res.goal[:3]) < GOAL_TOL_M
    assert np.linalg.norm(X[-1, 3:] - res.goal[3:]) < GOAL_TOL_MPS
    if not keepouts.empty:
        clear = keepouts.clearance(X[:, :3], te)
        assert clear.min() >= o.robot_radius_m, clear.min()
    for t, dv in res.impulses:
        assert np.linalg.norm(dv) <= o.delta_v_max_mps * (1 + 1e-9)
        k = int(np.argmin(np.abs(te - t)))
        assert not plume_hits(X[k, :3], dv, t, keepouts, o.plume_half_angle_rad,
                              o.plume_length_m)
    assert res.feasible and res.delta_v_ok and res.collision_free and res.plume_free
    # bookkeeping
    assert_allclose(res.delta_v, np.abs(res.impulse_dvs).sum())
    assert_allclose(res.cost_j, res.delta_v + o.k_weight * res.flight_time_s)
    assert res.flight_time_s <= o.t_max_s + 1e-9
    assert res.lower_bound_delta_v <= res.delta_v + 1e-9
    assert res.lower_bound_delta_v <= res.unrefined_delta_v + 1e-9
    assert res.delta_v <= res.unrefined_delta_v + 1e-9
    assert 0 < res.search_time_s and 0 <= res.refine_time_s
    assert res.search_time_s + res.refine_time_s <= res.planning_time_s
    return X


def test_free_space_transfer_is_near_the_lower_bound():
    start = np.array([0.0, -20.0, 0.0, 0.0, 0.0, 0.0])
    goal = np.array([5.0, 20.0, 3.0, 0.0, 0.0, 0.0])
    res = PLANNER.plan(start, goal, 100.0, rng=np.random.default_rng(0))
    check_against_truth(PLANNER, res, KeepOuts())
    assert res.delta_v <= 1.02 * res.lower_bound_delta_v
    assert res.impulse_times[0] == 100.0


def test_plan_around_a_sphere_is_safe_under_nonlinear_motion():
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 10.0)])
    start = np.array([0.0, -30.0, 0.0, 0.0, 0.0, 0.0])
    goal = np.array([0.0, 30.0, 0.0, 0.0, 0.0, 0.0])
    for seed in (1, 2):
        res = PLANNER.plan(start, goal, 600.0, keepouts=ko, rng=np.random.default_rng(seed))
        check_against_truth(PLANNER, res, ko)
        assert res.feasible_count >= 1
        assert res.min_clearance_m >= OPT.safety_margin_m - 1e-9


def test_struts_and_a_moving_robot_are_avoided_and_not_plumed():
    other = SphereKeepOut.along(600.0 + np.array([0.0, 100.0, 200.0]),
                         [(-15.0, 5.0, 0.0), (0.0, 0.0, 0.0), (15.0, -5.0, 0.0)], 0.5)
    struts = [((-3.0, -2.0, -6.0), (-3.0, -2.0, 6.0), 0.05),
              ((3.0, 2.0, -6.0), (3.0, 2.0, 6.0), 0.05),
              ((-3.0, -2.0, 0.0), (3.0, 2.0, 0.0), 0.05)]
    ko = KeepOuts.build(spheres=[((0.0, 12.0, 0.0), 4.0)], capsules=struts, moving=[other])
    start = np.array([0.0, -25.0, 1.0, 0.0, 0.0, 0.0])
    goal = np.array([0.0, 25.0, 1.0, 0.0, 0.0, 0.0])
    res = PLANNER.plan(start, goal, 600.0, keepouts=ko, rng=np.random.default_rng(5))
    check_against_truth(PLANNER, res, ko)


def test_fine_dt_plan_verifies():
    o = OPT.replace(dt_s=0.1, t_max_s=250.0)
    planner = Planner(o)
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 6.0)])
    res = planner.plan([2.0, -20.0, 0, 0, 0, 0], [-2.0, 20.0, 0, 0, 0, 0], 0.0, keepouts=ko,
                       rng=np.random.default_rng(3))
    check_against_truth(planner, res, ko)


def test_same_seed_same_plan_and_json():
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 8.0)])
    args = ([0.0, -25.0, 0, 0, 0, 0], [0.0, 25.0, 0, 0, 0, 0], 50.0)
    a = PLANNER.plan(*args, keepouts=ko, rng=np.random.default_rng(11))
    b = PLANNER.plan(*args, keepouts=ko, rng=np.random.default_rng(11))
    assert a.success and b.success
    assert_allclose(a.impulse_times, b.impulse_times)
    assert_allclose(a.impulse_dvs, b.impulse_dvs)
    assert a.feasible_count == b.feasible_count
    d = json.loads(json.dumps(a.to_dict()))
    assert d["impulses"][0]["t"] == 50.0 and len(d["impulses"][0]["dv"]) == 3


def test_explicit_equation_matches_orbit_two_impulse():
    grid = PlanGrid(PLANNER.orbit, OPT, 321.0, KeepOuts(), 300)
    rng = np.random.default_rng(0)
    m = rng.integers(0, 150, 50)
    steps = rng.integers(10, 150, 50)
    r0, v0, r1 = rng.normal(size=(50, 3)) * 20, rng.normal(size=(50, 3)) * 0.1, \
        rng.normal(size=(50, 3)) * 20
    vd, va, sing = grid.explicit_equation(m, steps, r0, v0, r1)
    arc = PLANNER.orbit.two_impulse(r0, v0, r1, grid.times[m], steps * OPT.dt_s)
    assert not sing.any()
    assert_allclose(vd, arc.v_depart, rtol=1e-8, atol=1e-10)
    assert_allclose(va, arc.v_arrive, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("start,goal,reason", [
    ([0.0, 0.5, 0, 0, 0, 0], [0.0, 30.0, 0, 0, 0, 0], "start_in_keepout"),
    ([0.0, -30.0, 0, 0, 0, 0], [9.0, 0.0, 0, 0, 0, 0], "goal_in_keepout"),
    ([0.0, -30.0, 0, 0, 0, 0], [0.0, 5000.0, 0, 0, 0, 0], "unreachable"),
    ([0.0, -30.0, 0, 0, 0, np.nan], [0.0, 30.0, 0, 0, 0, 0], "invalid_request"),
])
def test_infeasible_requests_fail_with_reason(start, goal, reason):
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 10.0)])
    planner = Planner(OPT.replace(delta_v_max_mps=0.1))
    t = time.perf_counter()
    res = planner.plan(start, goal, 0.0, keepouts=ko, rng=np.random.default_rng(0))
    assert not res.success and res.reason == reason
    assert time.perf_counter() - t < 2.0
    assert len(res.impulse_times) == 0


def test_a_start_inside_the_pad_by_at_most_the_start_tolerance_is_planned_from():
    """A robot that held or stopped under its errors can stand inside its padded margin
    (robot radius + safety margin): within ``start_tolerance_m`` it is planned from with
    the margins lowered by the tolerance (and says so), beyond it refused as before."""
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 10.0)])
    padded = OPT.replace(safety_margin_m=0.6, start_tolerance_m=0.4)     # 0.2 + a 0.4 pad
    required = padded.required_clearance_m                              # 0.5 + 0.6
    inside = [0.0, -(10.0 + required - 0.3), 0, 0, 0, 0]   # 0.3 m inside the padded margin
    goal = [0.0, -30.0, 0, 0, 0, 0]
    res = Planner(padded).plan(inside, goal, 0.0, keepouts=ko, rng=np.random.default_rng(1))
    assert res.success, res.reason
    assert "lowered by start_tolerance_m = 0.400 m" in res.detail
    lowered = Planner(padded.replace(safety_margin_m=0.2, start_tolerance_m=0.0))
    check_against_truth(lowered, res, ko)
    # the plan keeps at least the lowered margin's clearance everywhere
    clear = ko.clearance(res.sample_states[:, :3], res.sample_times)
    assert clear.min() >= 0.5 + 0.2 - 1e-9
    # a start the errors cannot explain (deeper than the tolerance) is refused, as is
    # every intrusion without a tolerance
    deep = [0.0, -(10.0 + required - 0.45), 0, 0, 0, 0]
    for options, start in ((padded, deep), (padded.replace(start_tolerance_m=0.0), inside)):
        res = Planner(options).plan(start, goal, 0.0, keepouts=ko,
                                    rng=np.random.default_rng(1))
        assert not res.success and res.reason == "start_in_keepout"
        assert "(nearest: sphere 0)" in res.detail
    # a clear start plans exactly as without a tolerance (same seed, same plan)
    clear_start = [0.0, -15.0, 0, 0, 0, 0]
    a = Planner(padded).plan(clear_start, goal, 0.0, keepouts=ko, rng=np.random.default_rng(2))
    b = Planner(padded.replace(start_tolerance_m=0.0)).plan(
        clear_start, goal, 0.0, keepouts=ko, rng=np.random.default_rng(2))
    assert a.success and a.detail == "" and same_impulses(a, b)
    with pytest.raises(ValueError, match="start_tolerance_m must be <= safety_margin_m"):
        OPT.replace(start_tolerance_m=OPT.safety_margin_m + 0.1)


def same_impulses(a, b) -> bool:
    return (np.array_equal(a.impulse_times, b.impulse_times)
            and np.array_equal(a.impulse_dvs, b.impulse_dvs))


def _hopeless():
    """Pre-check cannot rule it out (3 impulses could deliver the LP floor in free space)
    but the 44 m detour around a 20 m sphere in 40 s needs far more than 3 x 0.5 m/s."""
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 20.0)])
    o = OPT.replace(t_max_s=40.0, max_impulses=3, n_solutions=1)
    return Planner(o), ko, [0.0, -22.0, 0, 0, 0, 0], [0.0, 22.0, 0, 0, 0, 0]


def test_iteration_budget_fails_with_reason():
    planner, ko, s, g = _hopeless()
    res = planner.plan(s, g, 0.0, keepouts=ko, rng=np.random.default_rng(0), max_iterations=40)
    assert not res.success and res.reason == "iterations_exhausted"
    assert res.iterations == 40


def test_time_budget_is_respected():
    planner, ko, s, g = _hopeless()
    res = planner.plan(s, g, 0.0, keepouts=ko, rng=np.random.default_rng(0),
                       time_budget_s=0.2, max_iterations=10**9)
    assert not res.success and res.reason == "budget_exhausted"
    assert res.planning_time_s < 0.2 + 0.3


def test_options_validation():
    with pytest.raises(ValueError):
        PlannerOptions(dt_s=0.0)
    with pytest.raises(ValueError):
        PlannerOptions(plume_half_angle_rad=2.0)
    with pytest.raises(ValueError):
        PlannerOptions(n_flight_times=0)


def test_plan_command_json_and_user_errors(tmp_path, capsys):
    from truss_assembly.cli import main

    scen = tmp_path / "s.yaml"
    scen.write_text("""
orbit: {a_m: 7100000.0, e: 0.05}
t0_s: 600.0
planner: {max_first_milestones: 20, n_solutions: 1, t_max_s: 250.0}
obstacles: [{center: [0.0, 0.0, 0.0], radius_m: 6.0}]
robots:
  - {name: r1, start: [-4, -18, 0, 0, 0, 0], goal: [4, 18, 0, 0, 0, 0]}
  - {name: r2, start: [4, -18, 0, 0, 0, 0], goal: [-4, 18, 0, 0, 0, 0]}
""")
    assert main(["plan", str(scen), "--json", "--seed", "4"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["orbit"]["a"] == 7.1e6 and d["obstacles"][0]["radius"] == 6.0
    assert set(d["plume"]) == {"half_angle_rad", "length_m"} and d["delta_v_max"] > 0
    for p, name in zip(d["plans"], ("r1", "r2")):
        assert p["robot"] == name and p["success"] and p["reason"] == ""
        for key in ("t0", "start", "goal", "impulses", "flight_time_s", "delta_v_mps",
                    "cost_j", "lower_bound_delta_v_mps", "planning_time_s",
                    "feasible_count"):
            assert key in p
        assert p["lower_bound_delta_v_mps"] <= p["delta_v_mps"] + 1e-9
        assert 0 < p["search_time_s"] and 0 <= p["refine_time_s"]
        assert p["search_time_s"] + p["refine_time_s"] <= p["planning_time_s"]
        assert abs(sum(abs(v) for i in p["impulses"] for v in i["dv"])
                   - p["delta_v_mps"]) < 1e-9
    assert d["plans"][0]["impulses"][0]["t"] == 600.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("orbit: {a_m: -1.0, e: 0.1}\nrobots: [{start: [0,0,0,0,0,0], "
                   "goal: [1,0,0,0,0,0]}]\n")
    assert main(["plan", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("truss-cell: error:") and "orbit" in err and len(err.splitlines()) == 1
    bad.write_text("orbit: {a_m: 7.1e+6}\nplanner: {dt_s: 'x'}\nrobots: []\n")
    assert main(["plan", str(bad)]) == 2
    assert "dt_s" in capsys.readouterr().err


@pytest.mark.parametrize("kw, field", [
    (dict(t_max_s=-5.0), "t_max_s"),
    (dict(t_max_s=5.0), "t_max_s"),              # 0 < T_max < t_edge_min_s (10 s)
    (dict(t_max_s=float("nan")), "t_max_s"),
    (dict(delta_v_max_mps=-1.0), "delta_v_max_mps"),
    (dict(time_budget_s=float("inf")), "time_budget_s"),
])
def test_bad_overrides_are_an_answer_not_an_exception(kw, field):
    res = PLANNER.plan([0.0, -20, 0, 0, 0, 0], [0.0, 20, 0, 0, 0, 0], 0.0, **kw)
    assert not res.success and res.reason == "invalid_request"
    assert res.detail.startswith(field) and len(res.impulse_times) == 0
    assert res.to_dict()["detail"] == res.detail


def test_overrides_at_the_limits_are_planned():
    # T_max equal to the shortest arc is a valid (if tight) request: an answer, no error
    res = PLANNER.plan([0.0, -2, 0, 0, 0, 0], [0.0, 2, 0, 0, 0, 0], 0.0,
                       t_max_s=OPT.t_edge_min_s)
    assert res.reason in ("", "unreachable", "milestones_exhausted") and res.detail == ""
    bad_state = PLANNER.plan([0.0, -2, 0, 0, 0], [0.0, 2, 0, 0, 0, 0], 0.0)
    assert bad_state.reason == "invalid_request" and "6 entries" in bad_state.detail


@pytest.mark.parametrize("dt, stride", [(1.0, 16), (0.5, 7), (2.0, 8), (1.0, 1)])
def test_adaptive_arc_screen_equals_the_full_check(dt, stride):
    """PlanGrid.arcs_clear_screened (coarse samples, Lipschitz-proven intervals, local
    refinement) gives exactly the answer of the full check at every grid step, on arcs
    that graze, cross and miss spheres, struts and a moving robot."""
    o = OPT.replace(dt_s=dt)
    other = SphereKeepOut.along(600.0 + np.array([0.0, 150.0, 300.0]),
                         [(-15.0, 5.0, 0.0), (0.0, 0.0, 0.0), (15.0, -5.0, 0.0)], 0.5)
    struts = [((-3.0, -2.0, -6.0), (-3.0, -2.0, 6.0), 0.05),
              ((3.0, 2.0, -6.0), (3.0, 2.0, 6.0), 0.05),
              ((-3.0, -2.0, 0.0), (3.0, 2.0, 0.0), 0.05)]
    ko = KeepOuts.build(spheres=[((0.0, 12.0, 0.0), 4.0), ((0.0, -8.0, 2.0), 2.5)],
                        capsules=struts, moving=[other])
    n_steps = int(round(300.0 / dt))
    grid = PlanGrid(PLANNER.orbit, o, 600.0, ko, n_steps)
    rng = np.random.default_rng(7)
    A = 600
    m0 = rng.integers(0, n_steps // 2, A)
    steps = rng.integers(2, n_steps // 2, A)
    r = rng.uniform(-20, 20, (A, 3))
    aim = rng.uniform(-8, 8, (A, 3)) + np.array([0.0, 2.0, 0.0])     # towards the bodies
    v = (aim - r) / rng.uniform(40, 200, (A, 1)) + rng.normal(0, 0.02, (A, 3))
    x_post = np.concatenate([r, v], axis=1)
    full = grid._arcs_clear_fine(m0, x_post, steps, np.arange(A))
    fast = grid.arcs_clear_screened(m0, x_post, steps, stride)
    assert 0.1 < full.mean() < 0.9           # a real mix of passing and failing arcs
    assert np.array_equal(full, fast)
    # batches below _PRESCREEN_MIN skip the prescreen: the same answers
    few = np.concatenate([grid.arcs_clear_screened(m0[s:s + 10], x_post[s:s + 10],
                                                   steps[s:s + 10], stride)
                          for s in range(0, A, 10)])
    assert np.array_equal(full, few)
    # the prescreen (positions at 1/8 ... 1/2 of each arc's way; or at every other
    # level-0 offset) rejects only failing arcs -- and rejects many of them
    y = np.einsum("aij,aj->ai", grid.stm_inv[m0], x_post)
    numerators, denominator = plan_arc_screen._PRESCREEN_FRACTIONS
    # (these arcs graze small bodies: four samples catch fewer of them than on the paper's
    # rows, where they catch more than every other level-0 offset does)
    for offsets, share in ((steps[:, None] * numerators // denominator, 0.1),
                           (grid._level0_offsets(steps, stride)[2:-1:2], 0.3)):
        dead = grid._prescreen(m0, steps, y, offsets)
        assert not (dead & full).any() and dead.sum() > share * (~full).sum()


def test_grid_cache_shared_between_requests_gives_the_same_plans():
    """The Planner's cache of STM tables / explicit-equation rows (same t0, dt, grid) is
    shared by later requests, changes no answer, and stays bounded."""
    o = OPT.replace(dt_s=2.0, t_max_s=250.0, n_second=1, max_first_milestones=40,
                    n_solutions=1000)
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 5.0)])
    reqs = [([-3.0, -15, 0, 0, 0, 0], [3.0, 15, 0, 0, 0, 0]),
            ([0.0, -16, 3, 0, 0, 0], [0.0, 16, -3, 0, 0, 0])]
    warm = Planner(o)
    for seed, (s, g) in enumerate(reqs):
        a = warm.plan(s, g, 600.0, keepouts=ko, rng=np.random.default_rng(seed))
        b = Planner(o).plan(s, g, 600.0, keepouts=ko, rng=np.random.default_rng(seed))
        assert a.success and b.success
        assert a.feasible_count == b.feasible_count
        assert_allclose(a.impulse_dvs, b.impulse_dvs, rtol=0, atol=0)
        assert_allclose(a.impulse_times, b.impulse_times, rtol=0, atol=0)
    assert len(warm._cache) == 1 and "rows" in next(iter(warm._cache.values()))
    for k in range(Planner.CACHE_ENTRIES + 2):                # other t0: bounded LRU
        warm.plan([0.0, -10, 0, 0, 0, 0], [0.0, 10, 0, 0, 0, 0], 700.0 + k)
    assert len(warm._cache) == Planner.CACHE_ENTRIES


# Fig. 2-like request of one robot around the 6 m sphere, growing a tree of
# ``first`` first milestones (every one tested for the goal): (options, keep-outs, args)
GROWN_ARGS = ([-4.0, -18, 0, 0, 0, 0], [4.0, 18, 0, 0, 0, 0], 600.0)


def _grown_tree_request(dt, first, moving=(), spheres=()):
    o = OPT.replace(dt_s=dt, t_max_s=250.0, max_first_milestones=first, n_solutions=10_000,
                    time_budget_s=60.0)
    return o, KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 6.0), *spheres], moving=list(moving))


@pytest.mark.parametrize("dt", [2.0, 0.5])
def test_deferred_goal_tests_give_the_plans_of_testing_every_batch(monkeypatch, dt):
    """Build_Tree may defer the goal tests of new milestones (while even all of them
    succeeding could not complete I solutions); the tree, the feasible count and the plan
    equal testing after every batch -- also where RandomTime draws pools (dt = 0.5 s:
    more admissible flight times than N_s)."""
    o, ko = _grown_tree_request(dt, 60)
    args = GROWN_ARGS
    deferred = Planner(o).plan(*args, keepouts=ko, rng=np.random.default_rng(4))
    batches = []
    real_try = plan_search.TreeSearch._try_goals
    monkeypatch.setattr(plan_search.TreeSearch, "_try_goals",
                        lambda self, nodes: (batches.append(len(nodes)), real_try(self, nodes)))
    for name, value in (("_GOAL_BATCH", 1), ("_GOAL_WAIT", 0.0)):   # by count, by time
        with monkeypatch.context() as m:
            m.setattr(plan_search, name, value)
            batches.clear()
            every = Planner(o).plan(*args, keepouts=ko, rng=np.random.default_rng(4))
        assert max(batches) <= 2 * o.milestone_batch         # tested after every batch
        assert deferred.success and every.success
        assert deferred.feasible_count == every.feasible_count > 1
        assert (deferred.n_first, deferred.n_second) == (every.n_first, every.n_second)
        assert_allclose(deferred.unrefined_delta_v, every.unrefined_delta_v, rtol=0, atol=0)
        assert_allclose(deferred.impulse_dvs, every.impulse_dvs, rtol=0, atol=0)
        assert_allclose(deferred.impulse_times, every.impulse_times, rtol=0, atol=0)


def _verify_by_segments(grid, x0, idx, dvs, j_end):
    """Reference for PlanGrid.verify's keep-out part: each coasting segment propagated on
    its own (arc_states) and padded by its own arc_pad."""
    post = grid.plan_states(x0, idx, dvs, j_end)
    bounds = sorted(set([0] + [int(m) for m in idx if m <= j_end] + [j_end]))
    margin, bad = np.inf, []
    for a, b in zip(bounds[:-1], bounds[1:]):
        seg = grid.arc_states(a, post[a][None, :], np.array([b - a]))[0]
        slack = (grid.keepout_grid.clearance(seg[:, :3], a + np.arange(len(seg)))
                 - grid.required_clearance_m
                 - grid.arc_pad(seg[None])[0])
        margin = min(margin, float(slack.min()))
        bad.extend((a + np.nonzero(slack < 0)[0]).tolist())
    return margin, np.unique(np.array(bad, int))


def test_plan_verification_equals_checking_each_segment_on_its_own():
    """verify() checks all coasting segments in one pass; random multi-burn plans past a
    sphere, a strut and a moving robot give the same margins and the same bad samples as
    propagating and padding every segment separately."""
    other = SphereKeepOut.along([600.0, 800.0], [(-10.0, 0.0, 0.0), (10.0, 0.0, 0.0)], 0.5)
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 5.0)],
                        capsules=[((-3.0, 8.0, -4.0), (-3.0, 8.0, 4.0), 0.05)], moving=[other])
    grid = PlanGrid(PLANNER.orbit, OPT, 600.0, ko, 200)
    rng = np.random.default_rng(7)
    n_bad = 0
    for _ in range(40):
        j_end = int(rng.integers(20, 200))
        idx = np.unique(np.concatenate([[0], rng.integers(0, j_end + 1, rng.integers(1, 6)),
                                        [j_end]]))
        dvs = rng.normal(0.0, 0.08, (len(idx), 3))
        x0 = np.concatenate([rng.uniform(-9, 9, 3), rng.normal(0.0, 0.1, 3)])
        ver = grid.verify(x0, np.zeros(6), idx, dvs, j_end)
        margin, bad = _verify_by_segments(grid, x0, idx, dvs, j_end)
        assert_allclose(ver.min_margin_m, margin, rtol=0, atol=1e-9)
        assert np.array_equal(ver.bad_samples, bad)
        assert ver.collision_free == (len(bad) == 0)
        n_bad += len(bad) > 0
    assert 5 < n_bad < 35                         # both outcomes exercised


def test_reachability_precheck_from_the_grid_table_agrees_with_kepler_solves():
    """reachable_within on the request's STM table (flight times on its steps) gives the
    answer of the orbit's own two-impulse solves: near goals pass at once, far ones fail
    (the LP floor), in between both agree."""
    from truss_assembly.core.planning.lower_bound import reachable_within
    o = OPT.replace(dt_s=1.0)
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 3.0)])
    grid = PlanGrid(PLANNER.orbit, o, 600.0, ko, int(round(o.t_max_s / o.dt_s)))
    rng = np.random.default_rng(3)
    answers = []
    for dist in (10.0, 60.0, 200.0, 400.0, 1000.0, 5000.0):
        for _ in range(3):
            start = np.concatenate([rng.uniform(-20, 20, 3), rng.normal(0, 0.01, 3)])
            goal = np.concatenate([start[:3] + dist * rng.normal(size=3) / np.sqrt(3), [0, 0, 0]])
            a = reachable_within(PLANNER.orbit, start, goal, 600.0, o, grid=grid)
            b = reachable_within(PLANNER.orbit, start, goal, 600.0, o)
            assert a == b, (dist, start, goal)
            answers.append(a)
    assert answers[0] and not answers[-1]


@pytest.mark.parametrize("dt, chunks", [(2.0, 3), (2.0, 1), (0.5, 3), (0.5, 7)])
def test_first_milestone_candidates_equal_the_dense_evaluation(monkeypatch, dt, chunks):
    """TreeSearch._first_candidates evaluates each (x_rand, neighbour) pair only on the pool
    columns that can give a first milestone, in chunks of similar length: J and dV^- are
    those of the dense evaluation over every column (bit for bit where J is finite, inf
    elsewhere) -- on a grown tree, with shared rows (dt = 2 s) and RandomTime draws
    (dt = 0.5 s), however many chunks."""
    monkeypatch.setattr(plan_chunks, "_N_CHUNKS", chunks)
    o, ko = _grown_tree_request(dt, 60)
    seen = []
    real = plan_search.TreeSearch._first_candidates

    def spy(self, xr, nb):
        J, dv = real(self, xr, nb)
        X, k = nb.shape
        rows = self.pools.row[nb]
        Kx = np.einsum("xkijq,xj->xkiq", self.rows.phi12_inv[rows], xr)
        dense = Kx + self.pools.depart_offset[nb]
        Jd = self.pools.base_cost[nb] + np.abs(dense).sum(axis=2)
        Jd[np.einsum("xkiq,xkiq->xkq", dense, dense) > o.delta_v_max_mps ** 2] = np.inf
        assert np.isinf(Jd[:, :, J.shape[2]:]).all()       # the columns not stored
        Jd = Jd[:, :, :J.shape[2]]
        fin = np.isfinite(Jd)
        assert np.array_equal(np.isfinite(J), fin)
        assert_allclose(J[fin], Jd[fin], rtol=1e-13, atol=0)
        g, n, q = np.nonzero(fin)
        assert_allclose(dv.at(g, n, q), dense[g, n, :, q], rtol=1e-13, atol=1e-15)
        seen.append(fin.mean())
        return J, dv

    monkeypatch.setattr(plan_search.TreeSearch, "_first_candidates", spy)
    res = Planner(o).plan(*GROWN_ARGS, keepouts=ko, rng=np.random.default_rng(4))
    assert res.success and len(seen) > 5
    assert 0 < min(seen) and max(seen) < 1


@pytest.mark.parametrize("dt, chunk, plume", [(2.0, 1, 8.0), (1.0, 1, 8.0), (2.0, 8, 8.0),
                                              (1.0, 3, 8.0), (2.0, 1, 20.0)])
def test_candidate_windows_pick_the_least_cost_feasible_arc(monkeypatch, dt, chunk, plume):
    """CandidatePicker.pick (windows in J order -- the first one the least-J candidate
    alone (check_chunk 1, a min reduction) or a partial sort of check_chunk -- passes by
    rank within a window) returns, per group, exactly the least-J candidate whose burns'
    plumes and whose whole arc (every grid sample, _arcs_clear_fine) are clear -- checked
    by brute force over every finite candidate, for first milestones and goal
    connections -- also with a 20 m plume, which rules out many least-J candidates (and
    lets fewer burns skip the plume test: PlanGrid.plume_free_around)."""
    o, ko = _grown_tree_request(
        dt, 40, moving=[SphereKeepOut.along(np.array([600.0, 900.0]),
                                     np.array([[0.0, -12.0, 2.0], [0.0, 12.0, -2.0]]), 0.5)],
        # (behind the start, at the goal's far side: in the way of long plumes)
        spheres=[((-4.0, -27.0, 0.0), 2.0), ((4.0, 27.0, 0.0), 2.0)] if plume > 10 else ())
    o = o.replace(check_chunk=chunk, plume_length_m=plume)
    plume_ruled_out = [0]
    plumed_later = [0]
    real = CandidatePicker.pick
    checked = {"first": 0, "goal": 0}

    def spy(self, J, par, dv, end_pos, final_burns=None):
        best = real(self, J, par, dv, end_pos, final_burns)
        final_dv = final_burns
        kind = "first" if final_dv is None else "goal"
        if checked[kind] >= 4:
            return best
        checked[kind] += 1
        g, t = self.grid, self.tree
        G, C = J.shape
        Q = C // par.shape[1]
        gi, ci = np.nonzero(np.isfinite(J))
        cn, cq = np.divmod(ci, Q)
        pn = par[gi, cn]
        d = dv[gi, cn, :, cq] if isinstance(dv, np.ndarray) else dv.at(gi, cn, cq)
        jp, stp = t.grid_index[pn], self.pools.steps[pn, cq]
        ok = g.plume_ok(t.pos[pn], d, jp)
        if final_dv is not None:
            ok &= g.plume_ok(end_pos[gi], final_dv[gi, cn, :, cq], jp + stp)
        x_post = np.concatenate([t.pos[pn], t.vel[pn] + d], axis=1)
        plume_clear = ok.copy()
        arc_clear = g._arcs_clear_fine(jp, x_post, stp, np.arange(len(gi)))
        ok &= arc_clear
        for group in range(G):
            every = np.flatnonzero(gi == group)
            if len(every):                     # is the group's least-J candidate plumed?
                least = every[np.argmin(J[group, ci[every]])]
                plume_ruled_out[0] += not plume_clear[least]
                if kind == "goal":
                    # candidates past the least-J one (the second window, where goal
                    # connections screen arcs before plumes) whose arc is clear but not
                    # their plumes
                    later = every[every != least]
                    plumed_later[0] += int((arc_clear[later] & ~plume_clear[later]).sum())
            mine = np.flatnonzero(ok & (gi == group))
            want = -1
            if len(mine):
                want = ci[mine][np.argsort(J[group, ci[mine]], kind="stable")[0]]
            assert best[group] == want, (kind, group, best[group], want)
        return best

    monkeypatch.setattr(CandidatePicker, "pick", spy)
    res = Planner(o).plan(*GROWN_ARGS, keepouts=ko, rng=np.random.default_rng(3))
    assert res.success
    assert checked["first"] == 4 and checked["goal"] >= 1     # goals: one deferred batch
    if plume > 10.0:
        assert plume_ruled_out[0] >= 5, plume_ruled_out
        assert plumed_later[0] >= 5, plumed_later


@pytest.mark.parametrize("junk", [np.nan, 1e300, -np.inf])
def test_unset_pool_columns_change_nothing(monkeypatch, junk):
    """Pools, rows' K r_goal and candidate burns are computed only on the columns that can
    matter; the others stay unset (np.empty). Whatever they hold -- NaN, huge, -inf --
    the plan is the same and no floating-point warning is raised."""
    import warnings

    o, ko = _grown_tree_request(2.0, 40)
    args = GROWN_ARGS
    ref = Planner(o).plan(*args, keepouts=ko, rng=np.random.default_rng(4))
    real_init = plan_search.TreeSearch.__init__

    def init(self, *a, **kw):
        real_init(self, *a, **kw)
        for name in ("depart_offset", "arrive_offset", "k_goal"):
            getattr(self.pools, name).fill(junk)

    monkeypatch.setattr(plan_search.TreeSearch, "__init__", init)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        res = Planner(o).plan(*args, keepouts=ko, rng=np.random.default_rng(4))
    assert ref.success and res.success
    assert res.feasible_count == ref.feasible_count
    assert_allclose(res.impulse_dvs, ref.impulse_dvs, rtol=0, atol=0)
    assert_allclose(res.impulse_times, ref.impulse_times, rtol=0, atol=0)


@pytest.mark.parametrize("growth, batch", [(2, 32), (4, 128), (1, 1), (3, 20)])
def test_first_milestone_rounds_grow_by_milestone_growth(monkeypatch, growth, batch):
    """Build_Tree's First_Milestone rounds take 1, g, g^2, ... x_rand up to
    milestone_batch (g = milestone_growth; g = 1, batch 1: one x_rand at a time, as the
    paper), cut only by the first milestones still to grow; every x_rand counts as one
    iteration, and the plan is verified whatever the rounds."""
    o, ko = _grown_tree_request(2.0, 60)
    o = o.replace(milestone_growth=growth, milestone_batch=batch)
    sizes, left = [], []
    real = plan_search.TreeSearch.first_milestones

    def spy(self, n):
        sizes.append(n)
        left.append(o.max_first_milestones - self.n_first)
        return real(self, n)

    monkeypatch.setattr(plan_search.TreeSearch, "first_milestones", spy)
    res = Planner(o).plan(*GROWN_ARGS, keepouts=ko, rng=np.random.default_rng(4))
    assert res.success and res.feasible and res.n_first == 60
    want, b = [], 1
    for _ in sizes:
        want.append(b)
        b = min(growth * b, batch)
    assert sizes == [min(w, r) for w, r in zip(want, left)]
    assert len(sizes) >= 3 and sizes[:3] == want[:3]
    assert res.iterations == sum(sizes)


def test_milestone_growth_must_be_a_positive_integer():
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="milestone_growth"):
            PlannerOptions(milestone_growth=bad)


@pytest.mark.parametrize("dt, max_impulses", [(2.0, 12), (0.5, 12), (2.0, 4)])
def test_pool_first_milestone_costs_equal_their_definition(monkeypatch, dt, max_impulses):
    """Every pooled milestone's first-milestone cost columns (base_cost, first_count; built
    from per-row parts) equal the definition (Table 3, eq. 15): cost-to-come + k * flight
    time where the flight leaves room for the goal connection (j + p <= n_steps - p_min),
    the explicit equation is not singular and the tree is below its depth limit, else
    inf; first_count is one past the last such column -- with shared rows (dt = 2 s),
    RandomTime draws (0.5 s) and milestones at the depth limit (max_impulses 4)."""
    o, ko = _grown_tree_request(dt, 40)
    o = o.replace(max_impulses=max_impulses)
    seen = []
    real = plan_search.TreeSearch.build_tree

    def spy(self):
        real(self)
        t, g, pools = self.tree, self.grid, self.pools
        done = (pools.count[:t.size] >= 0).nonzero()[0]
        st = pools.steps[done]
        ok = ((t.grid_index[done][:, None] + st <= g.n_steps - self.min_arc_steps)
              & ~pools.singular[done] & (t.depth[done] + 3 <= o.max_impulses)[:, None])
        want = np.where(ok, t.cost[done][:, None] + o.k_weight * g.dt * st, np.inf)
        assert_allclose(pools.base_cost[done], want, rtol=0, atol=0)
        nfm = np.where(ok.any(axis=1), ok.shape[1] - np.argmax(ok[:, ::-1], axis=1), 0)
        assert np.array_equal(pools.first_count[done], nfm)
        seen.append((len(done), int((~ok.any(axis=1)).sum()), bool(ok.any())))

    monkeypatch.setattr(plan_search.TreeSearch, "build_tree", spy)
    res = Planner(o).plan(*GROWN_ARGS, keepouts=ko, rng=np.random.default_rng(4))
    assert res.success and len(seen) == 1
    n, none_ok, any_ok = seen[0]
    assert n > 40 and any_ok
    if max_impulses == 4:
        assert none_ok > 0                     # some milestones at the depth limit


# ---------------------------------------------------------------- random scenes
SCENE_OPT = OPT.replace(max_first_milestones=60, time_budget_s=10.0)
SCENE_PLANNERS = {dt: Planner(SCENE_OPT.replace(dt_s=dt)) for dt in (0.5, 1.0, 2.0)}
# every stated reason but success, a malformed request and a bug (planning.REASONS)
_SCENE_FAILURES = set(planning.REASONS) - {"", "invalid_request", "internal_error"}


def random_scene(rng):
    """A random request (m, m/s, LVLH), ``open`` or ``lattice`` at even odds.

    open: 0-3 spheres (radius 1-6 m) in the way (centres within 5 m of the y axis, |y| <=
    12 m) and 0-8 struts (2-8 m, radius 0.05-0.15 m) in the box |x|, |y|, |z| <= 12 m;
    start near y = -25 m, goal near y = +25 m, each at rest or drifting at up to 2 cm/s
    per axis. lattice: 3-11 struts (4 m, radius 0.1 m) of a cubic lattice, a sphere
    (radius 1-4 m) anywhere in the box, the goal at rest 0.85-2 m from a point of a strut
    (a strut site), the start 0.75-3 m outside the sphere drifting at up to 5 cm/s per
    axis. Both: at 6 of 10 scenes another robot (radius 0.5 m) moving through the box on
    a three-point path over 250 s; t0 anywhere on the first two orbits."""
    box = 12.0
    t0 = rng.uniform(0.0, 12_000.0)
    moving = []
    if rng.random() < 0.6:
        moving.append(SphereKeepOut.along(t0 + np.array([0.0, 100.0, 250.0]),
                                   rng.uniform(-box, box, (3, 3)), 0.5))
    if rng.random() < 0.5:                                        # open
        spheres = [(rng.uniform([-5.0, -box, -5.0], [5.0, box, 5.0]), rng.uniform(1.0, 6.0))
                   for _ in range(rng.integers(0, 4))]
        struts = []
        for _ in range(rng.integers(0, 9)):
            a = rng.uniform(-box, box, 3)
            d = rng.normal(size=3)
            struts.append((a, a + rng.uniform(2.0, 8.0) * d / np.linalg.norm(d),
                           rng.uniform(0.05, 0.15)))

        def end(y):
            v = rng.uniform(-0.02, 0.02, 3) if rng.random() < 0.5 else np.zeros(3)
            return np.concatenate([[rng.uniform(-8, 8), y + rng.uniform(-5, 5),
                                    rng.uniform(-8, 8)], v])

        start, goal = end(-25.0), end(25.0)
    else:                                                         # lattice
        base = rng.uniform(-6.0, 6.0, 3)
        struts = []
        for _ in range(rng.integers(3, 12)):
            a = base + 4.0 * rng.integers(-1, 2, 3)
            struts.append((a, a + 4.0 * np.eye(3)[rng.integers(0, 3)], 0.1))
        center, radius = rng.uniform(-box, box, 3), rng.uniform(1.0, 4.0)
        spheres = [(center, radius)]
        a, b, _ = struts[rng.integers(len(struts))]
        u, w = rng.normal(size=3), rng.normal(size=3)
        goal = np.concatenate([a + rng.uniform() * (b - a)
                               + rng.uniform(0.85, 2.0) * u / np.linalg.norm(u), np.zeros(3)])
        start = np.concatenate([center + (radius + rng.uniform(0.75, 3.0)) * w
                                / np.linalg.norm(w), rng.uniform(-0.05, 0.05, 3)])
    ko = KeepOuts.build(spheres=spheres, capsules=struts, moving=moving)
    return ko, start, goal, t0


def _plan_random_scene(seed):
    """Plan random_scene(seed) at dt = 0.5, 1 or 2 s (by seed); check the answer: a plan
    against the nonlinear truth (check_against_truth), a failure for its reason and
    empty plan; both within the budget. Returns the result."""
    rng = np.random.default_rng(seed)
    ko, start, goal, t0 = random_scene(rng)
    planner = SCENE_PLANNERS[(0.5, 1.0, 2.0)[seed % 3]]
    res = planner.plan(start, goal, t0, keepouts=ko, rng=rng)
    if res.success:
        check_against_truth(planner, res, ko)
    else:
        assert res.reason in _SCENE_FAILURES, (res.reason, res.detail)
        assert len(res.impulse_times) == 0
    assert res.planning_time_s <= SCENE_OPT.time_budget_s + 0.5
    return res


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_scenes_plans_are_safe_under_nonlinear_motion(seed):
    """Any scene, any seed, dt = 0.5, 1 or 2 s: a returned plan, re-propagated with the
    nonlinear truth at a ten times finer step, reaches its goal, never touches a
    keep-out (spheres, struts, the moving robot), never plumes one and keeps every burn
    within delta_v_max; a request that cannot be planned says why, within its budget."""
    _plan_random_scene(seed)


def test_random_scenes_are_mostly_planned():
    """The scene generator is no vacuous input for the test above: of 30 fixed scenes
    (both kinds, all three steps) most are planned -- and checked -- and the rest fail
    for a stated reason (at the time of writing 27 of 30 planned; two goals lie inside a
    keep-out, one search ran out of milestones)."""
    results = [_plan_random_scene(seed) for seed in range(30)]
    assert sum(r.success for r in results) >= 20
