"""Small Monte Carlo (>= 20 seeded in-process cell runs) checked by the independent
verifier, plus regression tests for violations the full bench found.

Frame: target LVLH (x radial out, y along-track, z orbit normal); SI units.
"""

from __future__ import annotations

import pytest

from truss_assembly.core.montecarlo import MonteCarloOptions, generate_case, run_case

# Small missions keep the test fast (~1 s per run); bench/monte_carlo.py runs the full
# ranges (2-8 struts) over >= 200 seeds.
SMALL = MonteCarloOptions(struts_min=2, struts_max=3, planner_time_budget_s=0.5,
                          verify_step_s=0.25)
SEEDS = list(range(200, 222))   # disjoint from the bench's seeds 0-199


def test_generated_cases_are_seeded_and_varied():
    a, b = generate_case(7), generate_case(7)
    assert a.orbit == b.orbit and a.t0 == b.t0
    assert [t.strut_id for t in a.tasks] == [t.strut_id for t in b.tasks]
    counts = {len(generate_case(s).depots) for s in range(40)}
    assert counts == {2, 3, 4, 5}
    assert generate_case(8).orbit != a.orbit


@pytest.mark.parametrize("seed", SEEDS)
def test_monte_carlo_run_has_no_violations(seed):
    res = run_case(seed, SMALL)
    assert res.verification is not None
    assert res.verification.n_plans == res.n_transfers
    assert res.violations == [], res.verification.summary()
    # a failed mission is not unsafe, but the small cases must all complete
    assert res.success, res.message
    assert res.delta_v_mps > 0.0 if res.n_transfers else res.delta_v_mps == 0.0


def test_a_case_run_again_in_the_same_process_gives_the_same_mission():
    """Seeded runs depend on nothing a process keeps between them (the 4,000-run bench
    once differed between two runs in one process: HiGHS time limits added up)."""
    first = [run_case(s, SMALL) for s in SEEDS[:3]]
    again = [run_case(s, SMALL) for s in SEEDS[:3]]
    for a, b in zip(first, again):
        assert (a.n_transfers, a.verification.n_burns) == (b.n_transfers, b.verification.n_burns)
        assert a.delta_v_mps == b.delta_v_mps and a.makespan_s == b.makespan_s


# Every violation the 200-run bench found (bench/monte_carlo.py, seeds 0-199) before the
# scheduler checked plumes between robots (CellScheduler._plume_gaps): all were plume
# impingement of one robot's burn on another robot whose position at the burn time came
# from a transfer committed *after* the burning one (e.g. seed 1: robot 5 held at its site
# 0.47 m deep inside the exhaust cone of robot 1's departure burn at t = 1083.9 s).
PLUME_GAP_SEEDS = [1, 91, 97, 107, 132, 135]


@pytest.mark.parametrize("seed", PLUME_GAP_SEEDS)
def test_regression_plume_from_a_committed_burn(seed):
    res = run_case(seed)
    plumes = [v for v in res.violations if v.kind == "plume"]
    assert not plumes, "; ".join(map(str, plumes))
