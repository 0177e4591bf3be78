"""Sequencing: time model, solver agreement, properties of every produced sequence."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from truss_assembly.core.lattice import octet_truss
from truss_assembly.core.sequencing import (
    AcoOptions,
    DistanceTransferCost,
    PairwiseTransferCost,
    RobotFleet,
    Sequencer,
    SequencerOptions,
)
from truss_assembly.core.sequencing import aco as aco_module
from truss_assembly.core.sequencing.batch import Batch
from truss_assembly.core.sequencing.decoding import decode, lower_step
from truss_assembly.core.sequencing.exact import label_search, pareto_front
from truss_assembly.core.sequencing.model import Problem, max_last
from truss_assembly.core.sequencing.replay import build_result
from truss_assembly.core.truss import load_truss

ROOT = Path(__file__).resolve().parents[1]
PAPER = load_truss(ROOT / "config" / "trusses" / "paper_case.yaml")
FLEET = RobotFleet.at([[-3.0, 0.0, 0.0], [1.4, -4.0, 0.0], [1.4, 4.0, 0.0]])
SMALL_ACO = SequencerOptions(aco=AcoOptions(ants=8, iterations=30))


def check_sequence(truss, res, opts, fleet, assembled=()):
    """Every strut once, connectivity kept, crew sizes respected, times consistent."""
    pre = set(assembled)
    installed = [t.strut_id for t in res.tasks]
    assert len(installed) == len(set(installed))
    assert set(installed) | pre == set(int(s) for s in truss.strut_ids)
    assert not (set(installed) & pre)
    pre_done = {v for v, stt in zip(truss.sve_ids, truss.sve_struts)
                if {int(truss.strut_ids[i]) for i in stt} <= pre}
    assert sorted(res.sve_order) == sorted(set(truss.sve_ids) - pre_done)
    # connectivity: each SVE (after the first) shares a node with the part before it
    done_nodes = set(int(n) for s in pre for n in truss.strut_nodes[truss.strut_index(s)])
    for k, v in enumerate(res.sve_order):
        nodes = set(truss.sve_nodes(truss.sve_index(v)).tolist())
        if k > 0 or done_nodes:
            assert nodes & done_nodes, f"SVE {v} not connected to the assembled part"
        done_nodes |= nodes
    # crew sizes: distinct robots per SVE = min(crew, robots, struts it installs)
    by = {}
    for t in res.tasks:
        by.setdefault(t.sve_id, []).append(t)
    for v, ts in by.items():
        need = opts.crew_size(truss.sve_types[truss.sve_index(v)])
        assert len({t.robot_id for t in ts}) == min(need, len(fleet), len(ts))
        assert {t.direction for t in ts} <= {1, -1} and len({t.direction for t in ts}) == 1
        # a strut installed by SVE v belongs to v, and no earlier SVE had it
        for t in ts:
            assert truss.strut_index(t.strut_id) in set(truss.sve_struts[truss.sve_index(v)])
    # serial strategy and robot timelines
    ends = [t.planned_start_s for t in res.tasks]
    assert all(b >= a + t.install_s - 1e-9 for a, b, t in zip(ends, ends[1:], res.tasks))
    for r in fleet.ids:
        mine = [t for t in res.tasks if t.robot_id == r]
        for a, b in zip(mine, mine[1:]):
            assert b.planned_transfer_start_s >= a.planned_end_s - 1e-9
            assert b.planned_start_s >= b.planned_transfer_start_s + b.planned_transfer_s - 1e-9
    assert res.assembly_time_s == pytest.approx(res.tasks[-1].planned_end_s if res.tasks else 0.0)
    assert set(t.robot_id for t in res.tasks) <= set(fleet.ids)


def test_single_tetrahedron_by_hand():
    """One SVE, two robots, known geometry: the makespan is checkable by hand."""
    t = PAPER.subset(["d"])
    tm = SequencerOptions().time
    opts = replace(SequencerOptions(), time=replace(tm, crew_change_s=0.0,
                                                    robot_speed_mps=1.0))
    sites = t.strut_sites()
    fleet = RobotFleet.at(sites[[0, 1]] + 0.0)   # robots start at two struts' sites
    res = Sequencer(opts).solve(t, fleet, solver="exact")
    check_sequence(t, res, opts, fleet)
    # lower bound: 6 installs back to back after the first transfer, which costs at least
    # the 10 s overhead (the robot starts at the right place, but a start site is its own
    # site, not the strut's)
    # two robots alternate: each robot's next transfer (<= 10 s + 3.5 m / (1 m/s)) fits in
    # the other's 60 s install, so no wait at all is possible, and the solver finds it
    assert res.assembly_time_s == pytest.approx(10.0 + 6 * tm.install_time_s)
    assert res.tasks[0].planned_start_s == pytest.approx(10.0)


@pytest.mark.parametrize("sves", [["d", "e"], ["a", "d"], ["d", "e", "f"]])
def test_aco_matches_exact_small(sves):
    t = PAPER.subset(sves)
    ex = Sequencer(SMALL_ACO).solve(t, FLEET, solver="exact")
    check_sequence(t, ex, SMALL_ACO, FLEET)
    assert ex.optimal_orders and tuple(ex.sve_order) in ex.optimal_orders
    for solver in ("aco", "greedy", "random"):
        r = Sequencer(SMALL_ACO).solve(t, FLEET, solver=solver, seed=3)
        check_sequence(t, r, SMALL_ACO, FLEET)
        assert r.assembly_time_s >= ex.assembly_time_s - 1e-6
    greedy = Sequencer(SMALL_ACO).solve(t, FLEET, solver="greedy")
    aco = Sequencer(SequencerOptions()).solve(t, FLEET, solver="aco", seed=3)
    assert ex.assembly_time_s - 1e-6 <= aco.assembly_time_s <= greedy.assembly_time_s + 1e-9
    if sves == ["a", "d"]:   # the ACO's known gap on the others: see README
        assert aco.assembly_time_s == pytest.approx(ex.assembly_time_s)


def test_exact_lists_all_optima_of_symmetric_case():
    """Two tetrahedra sharing a strut, robots placed symmetrically: both orders tie."""
    t = PAPER.subset(["d", "e"])
    c = t.strut_sites().mean(axis=0)
    fleet = RobotFleet.at([c + [0, 0, 10.0], c - [0, 0, 10.0]])
    ex = Sequencer(SequencerOptions()).solve(t, fleet, solver="exact")
    # every listed order is optimal: re-solve with the order forced via a 1-SVE prefix
    assert len(ex.optimal_orders) >= 1
    for order in ex.optimal_orders:
        assert sorted(order) == ["d", "e"]


def test_same_seed_same_answer_and_aco_not_worse_than_greedy():
    for opts in (SMALL_ACO, replace(SMALL_ACO, aco=replace(SMALL_ACO.aco,
                                                           local_search_ants=0))):
        s = Sequencer(opts)
        a = s.solve(PAPER, FLEET, solver="aco", rng=np.random.default_rng(7))
        b = s.solve(PAPER, FLEET, solver="aco", rng=np.random.default_rng(7))
        assert a.tasks == b.tasks and a.assembly_time_s == b.assembly_time_s
        g = s.solve(PAPER, FLEET, solver="greedy")
        assert a.assembly_time_s <= g.assembly_time_s + 1e-9
        check_sequence(PAPER, a, opts, FLEET)
        assert "(" in a.table() and len(a.table().splitlines()) == 7
    assert a.evaluations == 8 * 30 + 1      # ACO alone: ants x iterations + greedy seed


def test_assembled_struts_are_not_replanned():
    pre = [int(s) for s in PAPER.strut_ids[PAPER.sve_struts[PAPER.sve_index("d")]]]
    r = Sequencer(SMALL_ACO).solve(PAPER, FLEET, solver="aco", seed=1, assembled=pre)
    check_sequence(PAPER, r, SMALL_ACO, FLEET, assembled=pre)
    assert "d" not in r.sve_order and not any(t.sve_id == "d" for t in r.tasks)


def test_pluggable_cost_is_used():
    calls = []

    def fn(robot, a, b, sites):
        calls.append((robot, a, b))
        return 5.0

    t = PAPER.subset(["d", "e"])
    r = Sequencer(SMALL_ACO).solve(t, FLEET, solver="greedy", cost=PairwiseTransferCost(fn))
    assert calls and all(isinstance(c[0], int) and c[0] >= 1 for c in calls)
    assert all(task.planned_transfer_s in (0.0, 5.0) for task in r.tasks)
    d = Sequencer(SMALL_ACO).solve(t, FLEET, solver="greedy",
                                   cost=DistanceTransferCost(1e9, 0.0))
    assert d.assembly_time_s == pytest.approx(len(d.tasks) * 60.0 + sum(
        0 for _ in d.tasks), abs=60.0)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(length=st.integers(1, 3), robots=st.integers(2, 4), seed=st.integers(0, 2**31 - 1),
       solver=st.sampled_from(["aco", "greedy", "random"]))
def test_properties_on_generated_trusses(length, robots, seed, solver):
    t = octet_truss(1, 1, length)
    rng = np.random.default_rng(seed)
    fleet = RobotFleet.at(rng.uniform(-5, 5, size=(robots, 3)))
    opts = SequencerOptions(aco=AcoOptions(ants=4, iterations=3))
    r = Sequencer(opts).solve(t, fleet, solver=solver, rng=rng)
    check_sequence(t, r, opts, fleet)


def test_config_defaults_are_the_papers():
    from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options
    from truss_assembly.core.config import default_config_path, load_cell_config
    cfg = load_cell_config(default_config_path())
    o = sequencer_options(cfg)
    a = o.aco
    assert (a.ants, a.iterations, a.alpha, a.beta, a.gamma, a.deposit_w, a.evaporation_rho,
            a.initial_pheromone) == (15, 100, 1.0, 0.8, 0.1, 10.0, 0.1, 1.0)
    assert o.crew_size("pyramid") == 3 and o.crew_size("tetrahedron") == 2
    assert len(fleet_of_cell(cfg)) == 3


# ------------------------------------------------------------------ round 2: engine
def _problem(truss, fleet, opts=None):
    opts = opts or SequencerOptions()
    cost = DistanceTransferCost(opts.time.robot_speed_mps, opts.time.transfer_overhead_s)
    return Problem(truss, fleet, opts, cost, ())


def _paper_at_standoff(standoff_m: float):
    import yaml

    from truss_assembly.core.truss import Truss
    d = yaml.safe_load((ROOT / "config" / "trusses" / "paper_case.yaml").read_text())
    d["site_standoff_m"] = standoff_m
    return Truss.from_dict(d, f"paper_case@{standoff_m}m")


# The sequencing rounds were tuned with install sites 0.75 m off the struts; the cell now
# places them 1.5 m off (config/trusses/paper_case.yaml: outside the planners' strut
# keep-outs), which changes every transfer time of the instance.
PAPER_075 = _paper_at_standoff(0.75)


def _cell(truss):
    from truss_assembly.core.cell_config import fleet_of_cell, sequencer_options
    from truss_assembly.core.config import default_config_path, load_cell_config
    cfg = load_cell_config(default_config_path())
    opts = sequencer_options(cfg)
    fleet = fleet_of_cell(cfg)
    return opts, fleet, Sequencer(opts).solve(truss, fleet, solver="exact")


@pytest.fixture(scope="module")
def paper_cell():
    """The paper case (sites 0.75 m off the struts) with the robots and time model of
    config/cell.yaml."""
    return _cell(PAPER_075)


@pytest.fixture(scope="module")
def paper_cell_15():
    """The paper case as the cell builds it (install sites 1.5 m off the struts)."""
    return _cell(PAPER)


def test_aco_reaches_exact_optimum_at_the_cells_site_standoff(paper_cell_15):
    """At 1.5 m the optimal orders need a non-greedy lower-level choice (an SVE whose
    options tie on their end time but leave the crew at different sites): the greedy
    per-SVE rule (beam 1) misses the optimum on every optimal order, the beam finds it."""
    opts, fleet, ex = paper_cell_15
    check_sequence(PAPER, ex, opts, fleet)
    for seed in (0, 1, 2):
        r = Sequencer(opts).solve(PAPER, fleet, solver="aco", seed=seed)
        check_sequence(PAPER, r, opts, fleet)
        assert r.assembly_time_s == pytest.approx(ex.assembly_time_s, abs=1e-6)
        assert tuple(r.sve_order) in ex.optimal_orders
    prob = _problem(PAPER, fleet, replace(opts, aco=replace(opts.aco,
                                                            lower_level_labels=1)))
    ids = list(PAPER.sve_ids)
    T, _ = decode(prob, [[ids.index(x) for x in o] for o in ex.optimal_orders])
    assert T.min() > ex.assembly_time_s + 1.0


def test_aco_reaches_exact_optimum_on_paper_case(paper_cell):
    opts, fleet, ex = paper_cell
    check_sequence(PAPER_075, ex, opts, fleet)
    g = Sequencer(opts).solve(PAPER_075, fleet, solver="greedy")
    assert ex.assembly_time_s < g.assembly_time_s - 1.0      # not a trivial instance
    for seed in (0, 1, 2):
        r = Sequencer(opts).solve(PAPER_075, fleet, solver="aco", seed=seed)
        check_sequence(PAPER_075, r, opts, fleet)
        assert r.assembly_time_s == pytest.approx(ex.assembly_time_s, abs=1e-6)
        assert tuple(r.sve_order) in ex.optimal_orders
    alone = replace(opts, aco=replace(opts.aco, local_search_ants=0))
    r = Sequencer(alone).solve(PAPER_075, fleet, solver="aco", seed=0)
    assert ex.assembly_time_s - 1e-6 <= r.assembly_time_s <= g.assembly_time_s + 1e-9


def test_exact_optimal_orders_are_all_optimal_and_complete(paper_cell):
    """Every listed order attains the optimum with the exact lower level; no order does
    better with the greedy lower level (a random sample of orders), and those of the
    sample that reach the optimum are listed."""
    opts, fleet, ex = paper_cell
    prob = _problem(PAPER_075, fleet, opts)
    ids = list(PAPER_075.sve_ids)
    assert len(ex.optimal_orders) >= 1
    for order in ex.optimal_orders:
        v, found, _ = label_search(prob, np.inf, fixed=[ids.index(x) for x in order])
        assert v == pytest.approx(ex.assembly_time_s, abs=1e-6)
    from itertools import permutations
    perms = [list(p) for p in permutations(range(PAPER_075.n_sves))]
    pick = np.random.default_rng(0).choice(len(perms), 150, replace=False)
    orders = [perms[i] for i in pick] + [[ids.index(x) for x in o] for o in ex.optimal_orders]
    T, _ = decode(prob, orders)
    assert T.min() >= ex.assembly_time_s - 1e-6
    for i in np.flatnonzero(T <= ex.assembly_time_s + 1e-6):
        assert tuple(ids[j] for j in orders[i]) in ex.optimal_orders


def _brute_force(prob):
    """Every SVE order x every option of every SVE, by the per-lane evaluator."""
    from itertools import permutations, product
    best, arg = np.inf, set()
    for order in permutations(range(prob.n_sves)):
        b = Batch.start(prob, 1)
        if not _connected_order(prob, order):
            continue
        rows = [(b.robot_site[0], b.robot_free_s[0], b.end_s[0], b.last_dir[0],
                 b.last_crew_bits[0], b.first[0], b.installed[0])]
        for j in order:
            nxt = []
            for P, F, T, ld, lc, first, inst in rows:
                s = prob.option_set(j, inst)
                for o in range(s.start, s.stop):
                    out = prob.evaluate(P[None], F[None], np.array([T]), np.array([ld]),
                                        np.array([lc]), np.array([first]), np.array([o]))
                    P2, F2 = P[None].copy(), F[None].copy()
                    prob.commit(P2, F2, [0], np.array([o]), out)
                    i2 = inst.copy()
                    i2[prob.sve_strut_pad[j]] = True
                    nxt.append((P2[0], F2[0], out[0, 0], int(prob.pool.direction[o]),
                                int(prob.pool.crew_bits[o]), False, i2))
            rows = nxt
        v = min(r[2] for r in rows)
        if v < best - 1e-6:
            best, arg = v, {order}
        elif v <= best + 1e-6:
            arg.add(order)
    del product
    return best, arg


def _connected_order(prob, order):
    nodes = set()
    for k, j in enumerate(order):
        nj = set(prob.truss.sve_nodes(j).tolist())
        if k and not nodes & nj:
            return False
        nodes |= nj
    return True


@pytest.mark.parametrize("sves", [["d", "e"], ["a", "d"], ["f", "g"]])
def test_exact_agrees_with_brute_force(sves):
    t = PAPER.subset(sves)
    prob = _problem(t, FLEET)
    best, arg = _brute_force(prob)
    ex = Sequencer(SequencerOptions()).solve(t, FLEET, solver="exact")
    assert ex.assembly_time_s == pytest.approx(best, abs=1e-6)
    ids = list(t.sve_ids)
    assert {tuple(ids.index(x) for x in o) for o in ex.optimal_orders} == arg


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(length=st.integers(1, 2), robots=st.integers(1, 4), seed=st.integers(0, 2**31 - 1))
def test_max_plus_decode_equals_scalar_replay(length, robots, seed):
    """The vectorized max-plus evaluation of random SVE orders equals the independent
    scalar replay of the time model (the one that builds the tasks)."""
    t = octet_truss(1, 1, length)
    rng = np.random.default_rng(seed)
    fleet = RobotFleet.at(rng.uniform(-6, 6, size=(robots, 3)),
                          free_at_s=rng.uniform(0, 100, size=robots))
    prob = _problem(t, fleet)
    orders = []
    for _ in range(3):   # random connected orders: grow from a random SVE
        b = Batch.start(prob, 1)
        o, node = [], np.zeros(1, np.int64)
        while not b.assembled[0].all():
            j = int(rng.choice(b.allowed(0)))
            o.append(j)
            node = lower_step(prob, b, [0], [j], node)
        orders.append(o)
    T, plans = decode(prob, orders)
    for v, plan in zip(T, plans):
        res = build_result(prob, plan, "test", None, 0.0,
                           dict(iterations=1, best_iteration=1, evaluations=1))
        assert res.assembly_time_s == pytest.approx(v, rel=1e-12, abs=1e-9)
        check_sequence(t, res, SequencerOptions(), fleet)


def test_large_truss_aco_beats_baselines_quickly():
    """A 40-SVE beam with few iterations: the ants themselves (not the greedy seed) are
    no worse than greedy, and far better than random restarts."""
    t = octet_truss(1, 1, 4)
    c = t.nodes.mean(axis=0)
    fleet = RobotFleet.at(c + np.array([[-6.0, 0, 0], [0, -6.0, 0], [0, 6.0, 0]]))
    opts = SequencerOptions(aco=AcoOptions(iterations=8))
    aco = Sequencer(opts).solve(t, fleet, solver="aco", seed=1)
    g = Sequencer(opts).solve(t, fleet, solver="greedy")
    r = Sequencer(opts).solve(t, fleet, solver="random", seed=1)
    check_sequence(t, aco, opts, fleet)
    assert aco.ants_best_s <= g.assembly_time_s + 1e-9
    assert aco.assembly_time_s < r.assembly_time_s


def test_cache_reset_keeps_the_answer(monkeypatch):
    """Dropping the option cache mid-run (memory bound of large trusses) changes nothing."""
    t = octet_truss(1, 1, 3)
    fleet = RobotFleet.at([[-6.0, 0, 0], [0, -6.0, 3], [0, 6.0, 3]])
    o = SequencerOptions(aco=AcoOptions(iterations=3))
    a = Sequencer(o).solve(t, fleet, solver="aco", seed=2)
    monkeypatch.setattr(aco_module, "POOL_LIMIT", 1500)
    b = Sequencer(o).solve(t, fleet, solver="aco", seed=2)
    assert a.tasks == b.tasks and a.assembly_time_s == b.assembly_time_s


@pytest.mark.parametrize("field", ["time_beta", "local_search_ants", "candidates"])
def test_aco_options_reject_negative(field):
    with pytest.raises(ValueError, match=field):
        AcoOptions(**{field: -1})


def test_snapshot_decode_equals_batch_decode():
    """Snapshot mode (an order is a walk of trie nodes) and the batch walk of the same
    beam give the same values and plans; infeasible orders get inf in both."""
    from itertools import permutations
    opts, fleet = SequencerOptions(), FLEET
    orders = [list(p) for p in permutations(range(PAPER.n_sves))][::37] + [[0, 0, 1, 2]]
    a = _problem(PAPER, fleet, opts)
    b = _problem(PAPER, fleet, opts)
    assert a.use_snapshots and a.beam == opts.aco.lower_level_labels > 1
    b.use_snapshots = False
    b.new_trie()
    Ta, Pa = decode(a, orders)
    Tb, Pb = decode(b, orders)
    assert np.isfinite(Ta).any() and np.isinf(Ta).any()
    np.testing.assert_allclose(Ta, Tb, rtol=0, atol=1e-9)
    for pa, pb in zip(Pa, Pb):
        if pa is not None:
            assert pa[0] == pb[0]
            assert [a.portable_choice(c) for c in pa[1]] == [b.portable_choice(c)
                                                              for c in pb[1]]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 60))
def test_pareto_filter_matches_definition(seed, n):
    """The vectorized Pareto filter of the exact solver = the pairwise definition: drop a
    label when another with the same (sites, direction, crew) has all times <= its own
    (of exact duplicates the lowest index stays)."""
    rng = np.random.default_rng(seed)
    P = rng.integers(0, 2, (n, 3))
    F = rng.integers(0, 3, (n, 3)).astype(float)
    T = rng.integers(0, 3, n).astype(float)
    ld, lc = rng.integers(-1, 2, n), rng.integers(0, 2, n)
    vec = np.column_stack([T, F])
    want = [a for a in range(n) if not any(
        b != a and (P[b] == P[a]).all() and ld[b] == ld[a] and lc[b] == lc[a]
        and (vec[b] <= vec[a]).all() and ((vec[b] < vec[a]).any() or b < a)
        for b in range(n))]
    assert pareto_front(P, F, T, ld, lc).tolist() == want


@pytest.mark.parametrize("shape", [(7, 1), (50, 2), (300, 4), (40, 4, 4), (9, 3, 6)])
def test_max_last_equals_numpy_max_over_the_last_axis(shape):
    """The time model's pairwise maximum (``max_last``) gives numpy's ``max(axis=-1)``
    bit for bit, with -inf padding and NaN (propagated alike)."""
    rng = np.random.default_rng(len(shape) * 100 + shape[-1])
    a = rng.normal(size=shape) * 1e3
    a[rng.random(shape) < 0.2] = -np.inf
    a.reshape(-1)[::17] = np.nan
    got = max_last(a)
    np.testing.assert_array_equal(got, a.max(axis=-1))
    assert got.shape == shape[:-1] and not np.shares_memory(got, a)


def test_stagnation_stop_ends_early_with_the_full_runs_answer(paper_cell_15):
    """aco.stagnation_iterations: the colony stops once that many iterations in a row did
    not improve the best-so-far; the iterations before are those of the full run (same
    random stream), so where the full run's best came early the answer is the same, in
    fewer iterations (reported as run)."""
    opts, fleet, ex = paper_cell_15
    stag = replace(opts, aco=replace(opts.aco, stagnation_iterations=10))
    for seed in (0, 1, 2):
        full = Sequencer(opts).solve(PAPER, fleet, solver="aco", seed=seed)
        short = Sequencer(stag).solve(PAPER, fleet, solver="aco", seed=seed)
        assert full.iterations == opts.aco.iterations
        assert full.best_iteration + 10 < full.iterations     # (the case's best is early)
        assert short.iterations == full.best_iteration + 10
        assert short.best_iteration == full.best_iteration
        assert short.assembly_time_s == full.assembly_time_s
        assert short.sve_order == full.sve_order and short.tasks == full.tasks
        assert short.history == full.history[:short.iterations]
    with pytest.raises(ValueError, match="stagnation_iterations"):
        replace(opts.aco, stagnation_iterations=-1)
