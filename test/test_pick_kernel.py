"""The compiled candidate pick (core/planning/pick_kernel.py, numba) against the numpy
path it replaces where it applies: the arc screen against the full check at every grid
step, the plume gap against KeepOutGrid.plume_clearance, every pick and First_Milestone
candidate table of paper-settings searches against the numpy ones on the same inputs,
and whole plans bit for bit with and
without it (TRUSS_ASSEMBLY_NUMBA=0). Skipped without numba.

Frame and units: LVLH, m, m/s, s (docs/planning.md)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from truss_assembly.core.geometry import KeepOuts, SphereKeepOut
from truss_assembly.core.planning import PlanGrid, Planner, PlannerOptions, paper_search
from truss_assembly.core.planning import pick as plan_pick
from truss_assembly.core.planning import search as plan_search
from truss_assembly.core.planning.parent_bound import ParentBounds
from truss_assembly.core.planning.pick import GoalBurns
from truss_assembly.core.planning.pools import MilestonePools

kernel = pytest.importorskip("truss_assembly.core.planning.pick_kernel")

OPT = PlannerOptions(dt_s=1.0, t_max_s=300.0, time_budget_s=60.0)
PLANNER = Planner(OPT)
MOVING = SphereKeepOut.along(600.0 + np.array([0.0, 150.0, 300.0]),
                             [(-15.0, 5.0, 0.0), (0.0, 0.0, 0.0), (15.0, -5.0, 0.0)], 0.5)
SPHERES = [((0.0, 12.0, 0.0), 6.0), ((0.0, -8.0, 2.0), 4.0), ((2.0, 2.0, -1.0), 1.5)]


def _grid(dt, moving=True, plume=8.0):
    ko = KeepOuts.build(spheres=SPHERES, moving=[MOVING] if moving else [])
    return PlanGrid(PLANNER.orbit, OPT.replace(dt_s=dt, plume_length_m=plume), 600.0, ko,
                    int(round(300.0 / dt)))


def _tables(grid, stride):
    """The kernel's grid and keep-out arguments, as CandidatePicker builds them."""
    picker = plan_pick.CandidatePicker(grid, None, None, 1, np.inf, compiled=True)
    picker.stride = stride
    _, tables = picker._kernel_args()
    return tables


def _arcs(grid, n, seed):
    rng = np.random.default_rng(seed)
    n_steps = grid.n_steps
    m0 = rng.integers(0, n_steps // 2, n)
    steps = rng.integers(2, n_steps // 2, n)
    r = rng.uniform(-20, 20, (n, 3))
    aim = rng.uniform(-8, 8, (n, 3)) + np.array([0.0, 2.0, 0.0])      # towards the bodies
    v = (aim - r) / rng.uniform(40, 200, (n, 1)) + rng.normal(0, 0.02, (n, 3))
    return m0, np.concatenate([r, v], axis=1), steps


@pytest.mark.parametrize("dt, stride, moving", [(1.0, 16, True), (0.5, 7, True),
                                                (2.0, 8, False), (1.0, 1, True)])
def test_compiled_arc_screen_equals_the_full_check(dt, stride, moving):
    """pick_kernel.arcs_clear (prescreen, level 0, Lipschitz-proven intervals, the full
    check where a sample is ambiguous) gives the full check's answer at every grid step
    (ArcScreen._arcs_clear_fine) and the numpy screen's, on arcs that graze, cross and
    miss two spheres and a moving robot."""
    grid = _grid(dt, moving)
    m0, x_post, steps = _arcs(grid, 600, 7)
    (_, _, _, _, _, _, stm, stm_inv, stm_pos, centers, radii, n_steps, r_req, dt_s, _,
     per_m, per_mps, moving_speed) = _tables(grid, stride)
    got = kernel.arcs_clear(m0, x_post, steps, stm, stm_inv, stm_pos, centers, radii,
                            n_steps, r_req, dt_s, stride, per_m, per_mps, moving_speed)
    full = grid._arcs_clear_fine(m0, x_post, steps, np.arange(len(steps)))
    assert 0.1 < full.mean() < 0.9           # a real mix of passing and failing arcs
    assert np.array_equal(got, full)
    assert np.array_equal(got, grid.arcs_clear_screened(m0, x_post, steps, stride))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), length=st.sampled_from([8.0, 20.0, 0.0]),
       half_angle=st.floats(0.05, 1.5))
def test_compiled_plume_gap_equals_the_numpy_one(seed, length, half_angle):
    """pick_kernel.plume_gap equals KeepOutGrid.plume_clearance (spheres and a moving
    robot, bare radii; zero burns and no plume: inf) to rounding, and gives the same
    eq. 14 answer at the margin."""
    grid = _grid(1.0)
    kg = grid.keepout_grid
    rng = np.random.default_rng(seed)
    n = 200
    apex = rng.uniform(-20, 20, (n, 3))
    dv = rng.normal(0, 0.05, (n, 3)) * rng.integers(0, 2, (n, 1))   # some zero burns
    j = rng.integers(0, grid.n_steps + 1, n)
    want = kg.plume_clearance(apex, dv, j, half_angle, length)
    got = np.array([kernel.plume_gap(*a, *d, int(jj), np.ascontiguousarray(kg.body_targets),
                                     kg.body_target_radii, grid.n_steps, np.cos(half_angle),
                                     np.sin(half_angle), length)
                    for a, d, jj in zip(apex, dv, j)])
    assert np.array_equal(np.isinf(got), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(got[finite], want[finite], rtol=1e-12, atol=1e-12)
    margin = 0.5
    near = np.abs(want - margin) < 1e-9          # (none in practice: boolean at rounding)
    assert np.array_equal((got >= margin)[~near], (want >= margin)[~near])


def _paper_request(dt, plume=8.0, moving=(), spheres=()):
    o = paper_search(PlannerOptions(dt_s=dt, t_max_s=250.0, time_budget_s=60.0)).replace(
        max_first_milestones=60, milestone_batch=16, plume_length_m=plume)
    return o, KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 6.0), *spheres], moving=list(moving))


ARGS = ([-4.0, -18, 0, 0, 0, 0], [4.0, 18, 0, 0, 0, 0], 600.0)
CROWDED = dict(plume=20.0, spheres=[((-4.0, -27.0, 0.0), 2.0), ((4.0, 27.0, 0.0), 2.0)],
               moving=[SphereKeepOut.along([600.0, 850.0],
                                           [[10.0, -12.0, 0.0], [-10.0, 12.0, 0.0]], 0.5)])


@pytest.mark.parametrize("dt, crowded", [(2.0, False), (0.5, False), (1.0, True)])
def test_compiled_picks_equal_the_numpy_picks(monkeypatch, dt, crowded):
    """Every pick of a paper-settings search (first milestones, dense and lazy, and goal
    connections) returns, compiled, the numpy picker's answer on the same inputs, and
    every First_Milestone and goal candidate table, parent bound and box (coarse and
    block-wise) and pool's terms the numpy one's bit for bit; the plans with and without
    the kernel are the same bit for bit (shared rows at dt 2 s, RandomTime draws at 0.5
    s; two more spheres, a moving robot and a 20 m plume at 1 s)."""
    o, ko = _paper_request(dt, **(CROWDED if crowded else {}))
    real = plan_pick.CandidatePicker.pick
    kinds = {"first": 0, "goal": 0}
    calls = []
    real_groups = kernel.pick_groups
    monkeypatch.setattr(kernel, "pick_groups",
                        lambda *a: (calls.append(1), real_groups(*a))[1])

    def both(self, cost, parents, burns, end_pos, final_burns=None):
        compiled = real(self, cost.copy(), parents, burns, end_pos, final_burns)
        with monkeypatch.context() as m:
            m.setenv(plan_pick.NUMBA_ENV, "0")
            reference = real(self, cost.copy(), parents, burns, end_pos, final_burns)
        assert np.array_equal(compiled, reference)
        kinds["first" if final_burns is None else "goal"] += int((compiled >= 0).sum())
        return compiled

    real_candidates = plan_search.TreeSearch._first_candidates
    real_bounds = {name: getattr(ParentBounds, name) for name in ("lower_bound", "refine")}
    cells = []

    def candidates_both(self, x_rand, neighbours, valid=None):
        cost, burns = real_candidates(self, x_rand, neighbours, valid)
        with monkeypatch.context() as m:
            m.setenv(plan_pick.NUMBA_ENV, "0")
            want_cost, want_burns = real_candidates(self, x_rand, neighbours, valid)
        assert np.array_equal(cost, want_cost)          # J bit for bit (inf: excluded)
        s, n, q = np.isfinite(cost).nonzero()
        assert np.array_equal(burns.at(s, n, q), want_burns.at(s, n, q))
        cells.append(len(s))
        return cost, burns

    bounded = []

    def bounds_both(name):
        real_bound = getattr(ParentBounds, name)

        def run(self, *args):
            got = real_bound(self, *args)
            kernel_of = self.kernel
            self.kernel = None
            try:
                want = real_bound(self, *args)
            finally:
                self.kernel = kernel_of
            assert kernel_of is not None and np.array_equal(got, want), name
            bounded.append(got.size)
            return got
        return run

    for name in ("lower_bound", "refine"):
        monkeypatch.setattr(ParentBounds, name, bounds_both(name))
    real_update = ParentBounds.update
    boxes = ("centre", "half", "inv_norm_1", "inv_norm_2", "base")
    updated = []

    def update_both(self, nodes, *args):
        before = [{k: getattr(b, k).copy() for k in boxes} for b in (self.fine, self.coarse)]
        real_update(self, nodes, *args)
        got = [{k: getattr(b, k).copy() for k in boxes} for b in (self.fine, self.coarse)]
        kernel_of, self.kernel = self.kernel, None
        for b, saved in zip((self.fine, self.coarse), before):
            for k in boxes:
                setattr(b, k, saved[k].copy())
        try:
            real_update(self, nodes, *args)
        finally:
            self.kernel = kernel_of
        for b, mine in zip((self.fine, self.coarse), got):
            for k in boxes:
                assert np.array_equal(getattr(b, k), mine[k]), k     # bit for bit
        updated.append(len(nodes))

    monkeypatch.setattr(ParentBounds, "update", update_both)
    real_goal = kernel.goal_candidates
    goals = []

    def goal_both(*args):
        cost, final = real_goal(*args)
        goals.append((args, cost, final))
        return cost, final

    real_connect = plan_search.TreeSearch.connect_goals
    connected = []

    def connect_both(self, nodes):
        goals.clear()
        out = real_connect(self, nodes)
        if goals:
            (node_ids, rows, *_), cost, final = goals[-1]
            want_cost, want_final = self._goal_candidates(
                node_ids, rows, GoalBurns(self.pools.k_goal, rows, self.pools.depart_offset,
                                          node_ids), self.options.delta_v_max_mps ** 2)
            if want_cost is None:
                assert not np.isfinite(cost).any()
            else:
                assert np.array_equal(cost, want_cost)       # J bit for bit (inf: excluded)
                g, q = np.isfinite(cost).nonzero()
                assert np.array_equal(final[g, :, q], want_final[g, :, q])
                connected.append(len(g))
        return out

    real_terms = MilestonePools._terms
    termed = []

    def terms_both(self, nodes, node_index, steps, counts, rows, at_grid):
        names = ("depart_offset", "arrive_offset", "base_cost", "first_count")
        before = {k: getattr(self, k).copy() for k in names}
        real_terms(self, nodes, node_index, steps, counts, rows, at_grid)
        got = {k: getattr(self, k)[nodes].copy() for k in names}
        kernel_of, self.kernel = self.kernel, None
        for k in names:
            setattr(self, k, before[k].copy())
        try:
            real_terms(self, nodes, node_index, steps, counts, rows, at_grid)
        finally:
            self.kernel = kernel_of
        assert kernel_of is not None
        assert np.array_equal(got["base_cost"], self.base_cost[nodes])   # inf included
        assert np.array_equal(got["first_count"], self.first_count[nodes])
        for k in ("depart_offset", "arrive_offset"):              # the pools' own columns
            for r, node in enumerate(nodes):
                assert np.array_equal(got[k][r][:, :counts[r]],
                                      getattr(self, k)[node][:, :counts[r]]), k
        termed.append(len(nodes))

    monkeypatch.setattr(MilestonePools, "_terms", terms_both)
    monkeypatch.setattr(kernel, "goal_candidates", goal_both)
    monkeypatch.setattr(plan_search.TreeSearch, "connect_goals", connect_both)
    monkeypatch.setattr(plan_pick.CandidatePicker, "pick", both)
    monkeypatch.setattr(plan_search.TreeSearch, "_first_candidates", candidates_both)
    res = Planner(o).plan(*ARGS, keepouts=ko, rng=np.random.default_rng(3))
    monkeypatch.setattr(plan_pick.CandidatePicker, "pick", real)
    monkeypatch.setattr(plan_search.TreeSearch, "_first_candidates", real_candidates)
    for name, method in real_bounds.items():
        monkeypatch.setattr(ParentBounds, name, method)
    monkeypatch.setattr(ParentBounds, "update", real_update)
    monkeypatch.setattr(plan_search.TreeSearch, "connect_goals", real_connect)
    monkeypatch.setattr(MilestonePools, "_terms", real_terms)
    assert sum(termed) >= 40, termed
    assert sum(connected) >= 20, connected
    assert sum(updated) >= 40, updated
    assert len(calls) >= 10 and kinds["first"] >= 30 and kinds["goal"] >= 3, (calls, kinds)
    assert len(cells) >= 10 and sum(cells) > 1000, cells
    assert len(bounded) >= 6 and sum(bounded) > 1000, bounded
    monkeypatch.setenv(plan_pick.NUMBA_ENV, "0")
    reference = Planner(o).plan(*ARGS, keepouts=ko, rng=np.random.default_rng(3))
    assert res.success and res.feasible_count == reference.feasible_count
    assert (res.reason, res.n_first, res.n_second) == (reference.reason, reference.n_first,
                                                       reference.n_second)
    for name in ("impulse_times", "impulse_dvs", "sample_times", "sample_states"):
        assert np.array_equal(getattr(res, name), getattr(reference, name)), name
    assert res.delta_v == reference.delta_v and res.cost_j == reference.cost_j


def test_struts_and_few_neighbours_keep_the_numpy_pick():
    """The kernel applies to sphere keep-outs and to searches with n_n >= 32 only: with a
    strut, or at the cell's n_n = 12, the picker takes the numpy path."""
    spheres = KeepOuts.build(spheres=SPHERES)
    struts = KeepOuts.build(spheres=SPHERES, capsules=[((-3.0, -2.0, -6.0),
                                                        (-3.0, -2.0, 6.0), 0.05)])
    for ko, compiled, applies in ((spheres, True, True), (struts, True, False),
                                  (spheres, False, False)):
        grid = PlanGrid(PLANNER.orbit, OPT, 600.0, ko, 300)
        picker = plan_pick.CandidatePicker(grid, None, None, 1, np.inf, compiled=compiled)
        assert (picker._kernel_args() is not None) == applies


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), rows=st.integers(1, 6), cols=st.integers(1, 40),
       share=st.floats(0.0, 1.0))
def test_compact_and_kth_bound_equal_the_numpy_forms(seed, rows, cols, share):
    """The lazy pick's helpers compiled (pick_kernel.compact, kth_smallest) return the
    numpy forms' arrays and values exactly (chosen parents first, in order; the k-th
    least bound, inf included)."""
    rng = np.random.default_rng(seed)
    neighbours = rng.integers(0, 500, (rows, cols))
    chosen = rng.random((rows, cols)) < share
    want = plan_search._compact(neighbours, chosen)
    got = plan_search._compact(neighbours, chosen, kernel)
    assert all(np.array_equal(a, b) for a, b in zip(got, want))
    bound = np.where(rng.random((rows, cols)) < 0.3, np.inf,
                     rng.choice([0.5, 1.0, 2.0, 3.25], (rows, cols)))
    kth = rng.integers(1, cols + 5, rows)
    assert np.array_equal(plan_search._kth_bound(bound, kth, kernel),
                          plan_search._kth_bound(bound, kth))
    assert np.array_equal(plan_search._kth_bound(bound, 2, kernel),
                          plan_search._kth_bound(bound, 2))
