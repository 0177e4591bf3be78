"""The ACO reaches the exact optimum on trusses it was not tuned on (issue 25): random
rigid octet trusses of 5-10 SVEs (test/aco_random_support.py), >= 9 of 10 seeds each, and
the paper case 20 of 20; robots and time model of config/cell.yaml.

The full check -- all 20 random trusses x 10 seeds, the exact optima recomputed, the CPU
time per run against another checkout -- is the bench, ``python bench/aco_random_trusses.py``
(~3 min; figures in docs/benchmarks.md). This test keeps a subset short enough for CI
(:data:`HARD_TRUSSES`): four of the five trusses on which the ACO's pre-issue-25 defaults
(beam 2, local search from 1 ant, no polish) missed the optimum -- 0/10 on trusses 7, 13
and 15, 8/10 on truss 1 -- chosen so that removing any one added part fails the test
(seeds at the optimum of 10 on trusses 1, 7, 13, 15: no polish 10, 0, 10, 0; beam 2 10,
10, 0, 0; one local-search ant 8, 10, 10, 3). Truss 15 is one of the two at 9/10 with the
new defaults; the other, the 10-SVE truss 11 (~12 s CPU alone), and truss 9 (8 SVEs, 0/10
before, fixed by the polish as truss 7 is; ~6 s CPU) are left to the bench for CI time.

The exact optima are stored (test/data/aco_random_optima.json, from
``python bench/aco_random_trusses.py --write-optima``): the exact solver takes minutes on
the 10-SVE trusses. Each record carries the truss's greedy time, recomputed here, so a
change of the time model, the robots or the generator fails loudly instead of testing the
ACO against stale optima; the small trusses' optima are also recomputed by the exact
solver here.
"""

from collections import Counter

import numpy as np
import pytest
from aco_random_support import cell_setting, paper_case, random_octet_set, stored_optima

from truss_assembly.core.lattice import random_octet_truss
from truss_assembly.core.sequencing import Sequencer

TOL_S = 1e-6
#: trusses whose exact optimum is recomputed in the test (~0.1-0.3 s each)
EXACT_IN_TEST_MAX_SVES = 6
#: the random trusses the test runs (the bench runs all 20): old defaults' misses
HARD_TRUSSES = (1, 7, 13, 15)
STALE = ("the time model, the robots or the truss generator changed: rerun "
         "`python bench/aco_random_trusses.py --write-optima`")


@pytest.fixture(scope="module")
def setting():
    opts, fleet = cell_setting()
    return opts, fleet, stored_optima()


def test_random_set_is_seeded_rigid_and_varied():
    trusses = random_octet_set()
    assert len(trusses) >= 20
    assert Counter(t.n_sves for _, t in trusses) == {5: 4, 6: 4, 7: 3, 8: 3, 9: 3, 10: 3}
    for k, truss in trusses:
        report = truss.rigidity_report()
        assert report["rigid"], (k, report)
        assert set(truss.sve_types) == {"pyramid", "tetrahedron"} or truss.n_sves < 5
        lengths = truss.strut_lengths()
        np.testing.assert_allclose(lengths, 2.0, rtol=1e-12)
    decompositions = {frozenset((typ, frozenset(tuple(np.round(t.nodes[v], 6))
                                                for v in t.sve_nodes(j)))
                                for j, typ in enumerate(t.sve_types)) for _, t in trusses}
    assert len(decompositions) == len(trusses)                    # no truss twice
    again = random_octet_truss(np.random.default_rng(7), 6, name="random_7")
    np.testing.assert_array_equal(again.nodes, trusses[7][1].nodes)   # seeded


@pytest.mark.slow
def test_aco_reaches_the_exact_optimum_on_random_octet_trusses(setting):
    opts, fleet, optima = setting
    seq = Sequencer(opts)
    misses = {}
    for k, truss in random_octet_set():
        if k not in HARD_TRUSSES:
            continue
        record = optima[k]
        assert (truss.n_sves, truss.n_struts) == (record["n_sves"], record["n_struts"]), STALE
        greedy = seq.solve(truss, fleet, solver="greedy").assembly_time_s
        assert greedy == pytest.approx(record["greedy_s"], abs=TOL_S), STALE
        if truss.n_sves <= EXACT_IN_TEST_MAX_SVES:
            exact = seq.solve(truss, fleet, solver="exact").assembly_time_s
            assert exact == pytest.approx(record["exact_s"], abs=TOL_S)
        values = np.array([seq.solve(truss, fleet, solver="aco", seed=seed).assembly_time_s
                           for seed in range(10)])
        assert (values >= record["exact_s"] - TOL_S).all(), STALE    # nothing beats it
        hits = int(np.sum(values <= record["exact_s"] + TOL_S))
        if hits < 9:
            misses[k] = (hits, record["exact_s"], values.max())
    assert not misses, f"truss: (seeds at the optimum of 10, optimum s, worst s): {misses}"


@pytest.mark.slow
def test_aco_reaches_the_exact_optimum_on_the_paper_case_in_every_seed(setting):
    opts, fleet, optima = setting
    record, truss, seq = optima["paper_case"], paper_case(), Sequencer(opts)
    assert seq.solve(truss, fleet, solver="greedy").assembly_time_s == pytest.approx(
        record["greedy_s"], abs=TOL_S), STALE
    values = [seq.solve(truss, fleet, solver="aco", seed=seed).assembly_time_s
              for seed in range(20)]
    np.testing.assert_allclose(values, record["exact_s"], atol=TOL_S)
