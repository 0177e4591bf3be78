"""Access judged while the colony orders (``aco.access_aware``, core/sequencing/
access_guard.py): the judge agrees with core/access.py, and on a small octet block where
the time-only colony leaves sites without plume-free access the access-aware one leaves
none. Seeded; structure frame, m."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from truss_assembly.core.access import AccessOptions, _horizons, access_sites, sequence_access
from truss_assembly.core.lattice import octet_truss
from truss_assembly.core.sequencing import AcoOptions, RobotFleet, Sequencer, SequencerOptions
from truss_assembly.core.sequencing.access_guard import AccessGuard, halfline_segment_distance

#: the cell's exhaust cone (8 m, 15 deg), sites chosen among every standoff direction
CONE = AccessOptions(plume_length_m=8.0, plume_half_angle_rad=0.2618, candidates=24)


def _block():
    """The 2 x 1 x 1 octet block (68 struts, 20 SVEs) and 4 robots on a 15 m ring."""
    truss = octet_truss(2, 1, 1, 4.0)
    c = truss.nodes.mean(axis=0)
    ang = np.linspace(0, 2 * np.pi, 5)[:4]
    fleet = RobotFleet.at(c + 15.0 * np.column_stack([np.cos(ang), np.sin(ang), np.zeros(4)]))
    return truss, fleet


def _solve(truss, fleet, aware: bool):
    opts = SequencerOptions(aco=AcoOptions(ants=4, iterations=5, access_aware=aware,
                                           access_stride=1))
    return Sequencer(opts).solve(truss, fleet, solver="aco", seed=1, sites="access",
                                 access=CONE)


def test_halfline_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(7)
    p, a, b = (rng.normal(size=(60, 3)) * 3 for _ in range(3))
    d = rng.normal(size=(60, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    got = halfline_segment_distance(p, d, a, b)
    t = np.linspace(0.0, 40.0, 1001)[:, None]                          # 4 cm apart
    lam = np.linspace(0.0, 1.0, 401)[:, None]                          # < 4 cm apart
    brute = np.array([np.min(np.linalg.norm((p[i] + t * d[i])[:, None]
                                            - (a[i] + lam * (b[i] - a[i]))[None], axis=2))
                      for i in range(len(p))])
    assert np.all(got <= brute + 1e-9)               # a lower bound of the samples ...
    np.testing.assert_allclose(got, brute, atol=0.05)  # ... and within their spacing


def test_the_judge_finds_the_sites_access_sites_leaves_without_access():
    """On the time-only colony's order, the sites the judge finds without a free
    (standoff, corridor) pair -- on arrival, or for departure against the struts in
    place until the robot's next installation -- are exactly those access_sites (every
    standoff direction a candidate) leaves inaccessible."""
    truss, fleet = _block()
    res = _solve(truss, fleet, aware=False)
    order = np.array([truss.strut_index(t.strut_id) for t in res.tasks])
    robots = [t.robot_id for t in res.tasks]
    bench = access_sites(truss, order, CONE, robots=robots).inaccessible(CONE, departure=True)
    guard = AccessGuard(truss, CONE)
    horizon, _ = _horizons(order, robots)
    judged = []
    for i, k in enumerate(order.tolist()):
        before = np.zeros(truss.n_struts, bool)
        before[order[:i]] = True
        until = np.zeros(truss.n_struts, bool)
        until[order[:horizon[i]]] = True
        until[k] = False
        if (guard.dead_sites(guard.blocked_by(before), k, False)
                or guard.dead_sites(guard.blocked_by(until), k, True)):
            judged.append(i)
    assert len(bench) > 0
    assert judged == bench.tolist()
    # a subset of the directions is conservative: it finds at least those
    coarse = AccessGuard(truss, CONE, 2, 2)
    for i in bench.tolist():
        until = np.zeros(truss.n_struts, bool)
        until[order[:horizon[i]]] = True
        until[order[i]] = False
        assert coarse.dead_sites(coarse.blocked_by(until), order[i], True)


def test_the_access_aware_colony_leaves_no_site_without_access():
    """Same block, seed and budget: the time-only colony's order leaves sites without
    plume-free access in or out (judged on the tasks' own sites, as bench/access.py and
    ``truss-cell sequence`` count them); the access-aware colony's leaves none, and its
    own judge agrees."""
    truss, fleet = _block()
    plain = _solve(truss, fleet, aware=False)
    aware = _solve(truss, fleet, aware=True)
    assert len(sequence_access(truss, plain.tasks, CONE).inaccessible(CONE, True)) >= 1
    assert plain.access_dead_sites == -1
    assert len(sequence_access(truss, aware.tasks, CONE).inaccessible(CONE, True)) == 0
    assert aware.access_dead_sites == 0
    assert sorted(t.strut_id for t in aware.tasks) == sorted(truss.strut_ids.tolist())


def test_access_options_are_validated_and_off_by_default():
    assert AcoOptions().access_aware is False
    for bad in (dict(access_factor=0.0), dict(access_factor=1.5),
                dict(access_penalty_s=-1.0), dict(access_stride=0)):
        with pytest.raises(ValueError, match="access"):
            AcoOptions(**bad)
    assert dataclasses.replace(AcoOptions(), access_aware=True).access_stride == 2
