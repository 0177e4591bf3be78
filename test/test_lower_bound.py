"""LP lower bound on sum |dv|_1 and the SCP refinement (LVLH, SI)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.geometry import KeepOuts
from truss_assembly.core.planning import PlanGrid, Planner, PlannerOptions
from truss_assembly.core.planning.lower_bound import delta_v_lower_bound, lower_bound_convergence
from truss_assembly.core.planning.refine import refine_plan

ORBIT = Orbit(7.1e6, 0.05)


def _random_plan_dv(rng, start, goal, t0, T, n_imp):
    """Delta V (sum |dv|_1) of a random feasible impulse schedule: random intermediate
    impulses, then the two-impulse arc that closes the boundary conditions."""
    times = np.sort(rng.uniform(t0, t0 + T, n_imp))
    times[0] = t0
    x = start.copy()
    total = 0.0
    t_prev = t0
    for t in times[1:-1] if n_imp > 2 else []:
        x = ORBIT.propagate(x, t_prev, t)
        dv = rng.normal(size=3) * 0.05
        x[3:] += dv
        total += np.abs(dv).sum()
        t_prev = t
    # close with a two-impulse transfer from t_prev
    arc = ORBIT.two_impulse(x[:3], x[3:], goal[:3], t_prev, t0 + T - t_prev)
    return total + np.abs(arc.dv_depart).sum() + np.abs(arc.dv_arrive_to(goal[3:])).sum()


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_bound_below_every_feasible_schedule(seed):
    rng = np.random.default_rng(seed)
    start = np.concatenate([rng.normal(size=3) * 30, rng.normal(size=3) * 0.05])
    goal = np.concatenate([rng.normal(size=3) * 30, rng.normal(size=3) * 0.05])
    t0 = rng.uniform(0, 6000)
    T = rng.uniform(60, 400)
    lb = delta_v_lower_bound(ORBIT, start, goal, t0, T, n_grid=120)
    assert lb.value <= lb.grid_value + 1e-12
    for n_imp in (2, 3, 5):
        assert lb.value <= _random_plan_dv(rng, start, goal, t0, T, n_imp) + 1e-9


def test_bound_converges_as_the_grid_refines():
    start = np.array([0.0, -30.0, 5.0, 0.01, 0.0, 0.0])
    goal = np.array([10.0, 35.0, -5.0, 0.0, 0.0, 0.0])
    res = lower_bound_convergence(ORBIT, start, goal, 500.0, 220.0, grids=(8, 32, 128, 512))
    gaps = [r.grid_value - r.value for r in res]
    assert all(g >= -1e-12 for g in gaps)
    assert gaps[-1] < 0.02 * gaps[0] + 1e-9
    assert gaps[-1] / res[-1].grid_value < 1e-3
    # a certified floor never exceeds a grid optimum of any other resolution
    assert max(r.value for r in res) <= min(r.grid_value for r in res) + 1e-12


def test_zero_transfer_has_zero_bound():
    x = np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0])   # along-track offset is an equilibrium
    lb = delta_v_lower_bound(Orbit(7.1e6, 0.0), x, x, 0.0, 100.0)
    assert lb.value == pytest.approx(0.0, abs=1e-12)


def test_refinement_never_returns_a_violating_or_worse_plan():
    o = PlannerOptions(dt_s=1.0, t_max_s=300.0, refine=False)
    planner = Planner(o, ORBIT)
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 10.0)],
                        capsules=[((-20.0, 10.0, 0.0), (20.0, 10.0, 0.0), 0.1)])
    start = np.array([0.0, -30.0, 0.0, 0.0, 0.0, 0.0])
    goal = np.array([0.0, 30.0, 0.0, 0.0, 0.0, 0.0])
    for seed in range(3):
        res = planner.plan(start, goal, 0.0, keepouts=ko, rng=np.random.default_rng(seed))
        assert res.success
        grid = PlanGrid(ORBIT, o, 0.0, ko, int(o.t_max_s / o.dt_s))
        idx = np.round((res.impulse_times - res.t0) / o.dt_s).astype(int)
        j_end = idx[-1]
        ver = grid.verify(start, goal, idx, res.impulse_dvs, j_end)
        assert ver.feasible
        idx2, dvs2, ver2, _ = refine_plan(grid, start, goal, idx, res.impulse_dvs, j_end, ver)
        again = grid.verify(start, goal, idx2, dvs2, j_end)
        assert again.feasible and ver2.feasible
        assert np.abs(dvs2).sum() <= np.abs(res.impulse_dvs).sum() + 1e-12
        lb = delta_v_lower_bound(ORBIT, start, goal, 0.0, j_end * o.dt_s).value
        assert lb <= np.abs(dvs2).sum() + 1e-9


def test_refinement_reaches_the_floor_in_free_space():
    o = PlannerOptions(dt_s=1.0, t_max_s=300.0)
    planner = Planner(o, ORBIT)
    res = planner.plan([0.0, -40.0, 0, 0, 0, 0], [10.0, 40.0, 5.0, 0, 0, 0], 0.0,
                       rng=np.random.default_rng(2))
    assert res.success
    assert res.delta_v <= 1.02 * res.lower_bound_delta_v


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_direct_highs_matches_linprog(seed):
    """solve_lp (scipy's HiGHS called directly) = scipy.optimize.linprog on random LPs
    with inequality and equality rows: same optimum, same equality duals."""
    from truss_assembly.core.planning.lp import solve_lp

    rng = np.random.default_rng(seed)
    n = 40
    A_eq = rng.normal(size=(6, n))
    b_eq = A_eq @ rng.uniform(0, 1, n)
    A_ub = rng.normal(size=(15, n))
    b_ub = A_ub @ rng.uniform(0, 1, n) + rng.uniform(0.1, 1.0, 15)
    c = rng.uniform(0.5, 2.0, n)
    direct = solve_lp(c, A_ub, b_ub, A_eq, b_eq)
    ref = solve_lp(c, A_ub, b_ub, A_eq, b_eq, use_linprog=True)
    assert direct.ok and ref.ok
    np.testing.assert_allclose(direct.fun, ref.fun, rtol=1e-9)
    np.testing.assert_allclose(direct.eq_duals, ref.eq_duals, rtol=1e-6, atol=1e-9)
    assert np.all(A_ub @ direct.x <= b_ub + 1e-7)
    np.testing.assert_allclose(A_eq @ direct.x, b_eq, atol=1e-7)
    infeasible = solve_lp(np.ones(2), A_eq=np.ones((1, 2)), b_eq=[-1.0])
    assert not infeasible.ok


def _in_a_new_thread(fn):
    """fn() in a thread of its own (a fresh thread-local HiGHS instance); its result."""
    import threading

    out = []
    th = threading.Thread(target=lambda: out.append(fn()))
    th.start()
    th.join()
    return out[0]


def test_lp_time_limit_holds_per_lp_not_for_all_lps_of_a_thread():
    """HiGHS adds the time of every run of an instance into one clock; solve_lp reuses a
    thread's instance, so each LP's time_limit must count from where that clock stands.
    Before the fix every LP failed once the thread's LPs had taken time_limit in all."""
    from truss_assembly.core.planning import lp as lbm

    rng = np.random.default_rng(0)
    n, m = 120, 80
    A_eq = rng.random((m, n))
    b_eq = A_eq @ rng.random(n)
    c = rng.random(n)
    # each LP takes ~10 ms on a quiet core: 0.1 s leaves room for a loaded machine (at
    # 0.02 s one LP in a few ran out at load 7, before and after the fix alike)
    limit = 0.1

    def many():
        oks, i = [], 0
        # until this thread's LPs have taken 3x the per-LP limit in all (bounded): before
        # the fix, every LP after the first 0.1 s of them failed
        while i < 20_000 and (i == 0 or lbm._SOLVERS.highs.getRunTime() < 3 * limit):
            oks.append(lbm.solve_lp(c, A_eq=A_eq, b_eq=b_eq, time_limit=limit).ok)
            i += 1
        return oks, lbm._SOLVERS.highs.getRunTime()

    oks, clock = _in_a_new_thread(many)
    assert clock >= 3 * limit
    assert all(oks), f"{oks.count(False)} of {len(oks)} LPs failed"
    # the limit still stops an LP that needs longer than it
    big = np.random.default_rng(1).random((400, 900))
    slow = _in_a_new_thread(lambda: lbm.solve_lp(np.ones(900), A_eq=big,
                                                 b_eq=big @ np.ones(900), time_limit=1e-3))
    assert not slow.ok


def test_a_long_lived_planner_refines_as_well_as_a_fresh_one():
    """The same request planned in a fresh thread and again after that thread's LPs have
    taken longer than the request's time budget: the same refined plan (a planner node
    serves requests for hours on the same threads)."""
    from truss_assembly.core.planning import lp as lbm

    o = PlannerOptions(dt_s=1.0, t_max_s=300.0, time_budget_s=0.3)
    ko = KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 10.0)])
    start = np.array([0.0, -30.0, 0.0, 0.0, 0.0, 0.0])
    goal = np.array([0.0, 30.0, 0.0, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(0)
    A_eq = rng.random((80, 120))
    b_eq = A_eq @ rng.random(120)

    def twice():
        planner = Planner(o, ORBIT)
        first = planner.plan(start, goal, 0.0, keepouts=ko, rng=np.random.default_rng(3))
        for _ in range(20_000):
            if lbm._SOLVERS.highs.getRunTime() > 2 * o.time_budget_s:
                break
            lbm.solve_lp(rng.random(120), A_eq=A_eq, b_eq=b_eq)
        again = planner.plan(start, goal, 0.0, keepouts=ko, rng=np.random.default_rng(3))
        return first, again

    first, again = _in_a_new_thread(twice)
    assert first.success and again.success
    assert first.refine_steps > 0 and first.delta_v < first.unrefined_delta_v
    assert again.refine_steps == first.refine_steps
    np.testing.assert_allclose(again.delta_v, first.delta_v, rtol=1e-12)
    np.testing.assert_allclose(again.impulse_dvs, first.impulse_dvs, atol=1e-12)


def test_old_lower_bound_module_re_exports_the_planning_functions():
    """truss_assembly.core.lower_bound (the module before the planning package) still
    gives the same functions under the same names."""
    from truss_assembly.core import lower_bound as old
    from truss_assembly.core.planning import lower_bound, lp, refine

    for name in old.__all__:
        new = next(m for m in (lower_bound, lp, refine) if hasattr(m, name))
        assert getattr(old, name) is getattr(new, name), name
