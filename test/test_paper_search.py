"""The paper's search settings (N_n = V, N_s = 256, 200 + 200 milestones, the whole tree):
the lazy First_Milestone evaluation (core/planning/parent_bound.py, TreeSearch.
_pick_first_lazy) gives the dense evaluation's plans bit for bit, its bounds are below
every candidate's J, and the feasible counts of one Table 7 row are pinned (docs/
benchmarks.md: same seeds, same counts before and after the speed-ups).

Frame and units: LVLH, m, m/s, s (docs/planning.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from truss_assembly.commands.plan import load_scenario, plan_scenario
from truss_assembly.core.geometry import KeepOuts, SphereKeepOut
from truss_assembly.core.planning import Planner, PlannerOptions, paper_search
from truss_assembly.core.planning import search as plan_search

ROOT = Path(__file__).resolve().parents[1]
ARGS = ([-4.0, -18, 0, 0, 0, 0], [4.0, 18, 0, 0, 0, 0], 600.0)    # Fig. 2-like, robot 1


def _request(dt, first=60, crowded=False):
    o = paper_search(PlannerOptions(dt_s=dt, t_max_s=250.0, time_budget_s=60.0)).replace(
        max_first_milestones=first, milestone_batch=16)
    if not crowded:
        return o, KeepOuts.build(spheres=[((0.0, 0.0, 0.0), 6.0)])
    # a strut across the way, another robot flying through and a 20 m plume
    return o.replace(plume_length_m=20.0), KeepOuts.build(
        spheres=[((0.0, 0.0, 0.0), 6.0)],
        capsules=[((-6.0, 9.0, -2.0), (6.0, 9.0, 2.0), 0.05)],
        moving=[SphereKeepOut.along([600.0, 850.0], [[10.0, -12.0, 0.0], [-10.0, 12.0, 0.0]],
                                    0.5)])


def _same_plan(a, b):
    assert (a.success, a.reason, a.feasible_count, a.n_first, a.n_second) == (
        b.success, b.reason, b.feasible_count, b.n_first, b.n_second)
    for name in ("impulse_times", "impulse_dvs", "sample_times", "sample_states"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.delta_v == b.delta_v and a.cost_j == b.cost_j


@pytest.mark.parametrize("dt, crowded", [(2.0, False), (0.5, False), (1.0, True)])
def test_lazy_first_milestones_give_the_dense_plans(monkeypatch, dt, crowded):
    """Evaluating only the parents whose bound is below a J already reached gives the plan
    of evaluating every parent, bit for bit (shared rows at dt = 2 s, RandomTime draws at
    0.5 s; a strut, a moving robot and a long plume at 1 s), from far fewer evaluated
    pairs."""
    o, ko = _request(dt, crowded=crowded)
    pairs = []
    real = plan_search.TreeSearch._first_candidates

    def counting(self, x_rand, neighbours, valid=None):
        pairs.append(neighbours.size if valid is None else int(valid.sum()))
        return real(self, x_rand, neighbours, valid)

    monkeypatch.setattr(plan_search.TreeSearch, "_first_candidates", counting)
    lazy = Planner(o).plan(*ARGS, keepouts=ko, rng=np.random.default_rng(3))
    lazy_pairs = sum(pairs)
    pairs.clear()
    monkeypatch.setattr(plan_search.TreeSearch, "_pick_first_lazy",
                        lambda self, x_rand, neighbours: self._pick_first(
                            x_rand, self.tree.neighbours(x_rand, neighbours.shape[1]))[:5])
    dense = Planner(o).plan(*ARGS, keepouts=ko, rng=np.random.default_rng(3))
    assert lazy.success and lazy.feasible_count > 5
    _same_plan(lazy, dense)
    assert lazy_pairs < 0.5 * sum(pairs)


@pytest.mark.parametrize("dt", [2.0, 0.5])
def test_parent_bounds_are_below_every_candidate(monkeypatch, dt):
    """ParentBounds' coarse bound <= its block-wise bound <= the least J of every
    (x_rand, parent) pair's candidates (inf bound: no finite candidate) -- checked against
    the dense evaluation each round."""
    o, ko = _request(dt, first=80)
    checked = []
    real = plan_search.TreeSearch._pick_first_lazy

    def check(self, x_rand, neighbours):
        answer = real(self, x_rand, neighbours)
        if self.n_bounded == self.tree.size:
            coarse = np.take_along_axis(self.bounds.lower_bound(
                x_rand, self.tree.size, o.delta_v_max_mps), neighbours, axis=1)
            rows = np.repeat(np.arange(len(x_rand)), neighbours.shape[1])
            fine = self.bounds.refine(x_rand[rows], neighbours.reshape(-1),
                                      o.delta_v_max_mps).reshape(neighbours.shape)
            cost, _ = self._first_candidates(x_rand, neighbours)
            least = cost.min(axis=2)
            assert (coarse <= fine).all() and (fine <= least).all()
            assert np.isfinite(least).sum() < np.isfinite(fine).sum()
            checked.append((np.mean(coarse > least.min(axis=1, keepdims=True)),
                            np.mean(fine > least.min(axis=1, keepdims=True))))
        return answer

    monkeypatch.setattr(plan_search.TreeSearch, "_pick_first_lazy", check)
    res = Planner(o).plan(*ARGS, keepouts=ko, rng=np.random.default_rng(5))
    assert res.success and len(checked) >= 3
    coarse_out, fine_out = np.max(checked, axis=0)
    assert fine_out > 0.8 and coarse_out > 0.3    # most parents are ruled out by the bound


def test_paper_search_table7_row_feasible_counts_are_pinned():
    """The Table 7 row at dt = 2 s at the paper's search settings (bench/planner.py
    --settings paper): the same seed gives the same feasible counts, milestones and J
    before and after every speed-up of the search."""
    sc = load_scenario(ROOT / "config" / "scenarios" / "paper_fig2.yaml")
    o = paper_search(sc.options).replace(dt_s=2.0, time_budget_s=600.0)
    res = plan_scenario(sc, seed=1, options=o)
    assert [r.feasible_count for r in res] == [87, 84, 99]
    assert [(r.n_first, r.n_second) for r in res] == [(200, 200)] * 3
    assert [r.flight_time_s for r in res] == [246.0, 202.0, 250.0]
    np.testing.assert_allclose([r.unrefined_cost_j for r in res],      # the tree's J
                               [1.19304, 1.21746, 1.23479], atol=5e-6)
    np.testing.assert_allclose([r.cost_j for r in res],                # refined
                               [1.01351, 1.14366, 1.01245], atol=5e-6)
