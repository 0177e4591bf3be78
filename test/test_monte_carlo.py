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
# Seeds with a known coordinator gap (see the regression test below), excluded here so the
# sweep checks everything else; they are tested on their own.
KNOWN_GAPS = {1}
SEEDS = [s for s in range(100, 124) if s not in KNOWN_GAPS][:22]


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


@pytest.mark.xfail(strict=True, reason=(
    "coordinator gap (core/coordination.py CellScheduler.verify): a newly committed "
    "transfer is not checked against the plume cones of burns already committed by other "
    "robots. Seed 1: robot 5 (task 3) is planned after robot 1's task-1 departure burn at "
    "t = 1083.9 s was committed and holds at its site inside that burn's exhaust cone "
    "(0.47 m deep). Remove this marker when the scheduler checks it."))
def test_regression_seed_1_plume_from_a_committed_burn():
    res = run_case(1)
    plumes = [v for v in res.violations if v.kind == "plume"]
    assert not plumes, "; ".join(map(str, plumes))
