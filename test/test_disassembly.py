"""The disassembly solver (core/sequencing/disassembly.py) and access judged with parked
robots (``AccessOptions.park_after_installs``): a parked robot's site is held one
installation long; the solver's order keeps the part connected and, on blocks where the
one-step judges leave sites without plume-free access, leaves none. Seeded; structure
frame, m."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from truss_assembly.core.access import AccessOptions, _horizons, access_sites, sequence_access
from truss_assembly.core.lattice import octet_truss
from truss_assembly.core.sequencing import AcoOptions, RobotFleet, Sequencer, SequencerOptions
from truss_assembly.core.sequencing.access_guard import AccessGuard
from truss_assembly.core.sequencing.costs import DistanceTransferCost
from truss_assembly.core.sequencing.disassembly import Disassembler, _articulation_points
from truss_assembly.core.sequencing.model import Problem

#: the cell's exhaust cone (8 m, 15 deg), sites among every standoff direction, robots
#: home after every installation (the scale cells' coordination.park_after_installs: 1)
PARKED = AccessOptions(plume_length_m=8.0, plume_half_angle_rad=0.2618, candidates=24,
                       park_after_installs=1)


def _block(nx=2, ny=2, nz=1, robots=6):
    truss = octet_truss(nx, ny, nz, 4.0)
    c = truss.nodes.mean(axis=0)
    ang = np.linspace(0, 2 * np.pi, robots + 1)[:robots]
    ring = 6.0 + 0.5 * np.linalg.norm(truss.nodes.max(axis=0) - truss.nodes.min(axis=0))
    fleet = RobotFleet.at(c + ring * np.column_stack([np.cos(ang), np.sin(ang),
                                                      np.zeros(robots)]))
    return truss, fleet


def _solve(truss, fleet, solver, seed=1, access=PARKED, peels=4):
    opts = SequencerOptions(aco=AcoOptions(ants=4, iterations=5, access_aware=True,
                                           access_stride=2, access_peels=peels))
    return Sequencer(opts).solve(truss, fleet, solver=solver, seed=seed, sites="access",
                                 access=access)


def test_a_parked_robot_holds_its_site_one_installation():
    order = np.arange(6)
    robots = [1, 2, 1, 3, 2, 1]
    hold, parked = _horizons(order, robots)
    assert hold.tolist() == [2, 4, 5, 6, 6, 6] and not parked.any()
    hold, parked = _horizons(order, robots, park_after_installs=1)
    assert hold.tolist() == [1, 2, 3, 4, 5, 6] and parked.all()
    # park only when the next installation is 3 or more away (or there is none)
    hold, parked = _horizons(order, robots, park_after_installs=3)
    assert parked.tolist() == [False, True, True, True, True, True]
    assert hold.tolist() == [2, 2, 3, 4, 5, 6]
    with pytest.raises(ValueError, match="park_after_installs"):
        AccessOptions(park_after_installs=-1)


def test_parked_robots_are_judged_on_the_struts_up_to_their_own():
    """With parking, the judge's departure test for a site is against the struts up to
    and including its own (the robot flies home at once), never the later ones: an
    order's sites judged so are exactly access_sites' with the parking options (every
    standoff direction a candidate), and among those with holding robots."""
    truss, fleet = _block()
    res = _solve(truss, fleet, "greedy", access=dataclasses.replace(PARKED,
                                                                  park_after_installs=0))
    order = np.array([truss.strut_index(t.strut_id) for t in res.tasks])
    robots = [t.robot_id for t in res.tasks]
    parked = access_sites(truss, order, PARKED, robots=robots).inaccessible(PARKED, True)
    holding_options = dataclasses.replace(PARKED, park_after_installs=0)
    held = access_sites(truss, order, holding_options, robots=robots).inaccessible(
        holding_options, True)
    guard = AccessGuard(truss, PARKED)
    assert guard.parks
    judged = []
    for i, k in enumerate(order.tolist()):
        before = np.zeros(truss.n_struts, bool)
        before[order[:i]] = True
        state = guard.blocked_by(before)     # (the departure test adds the strut itself)
        if guard.dead_sites(state, k, False) or guard.dead_sites(state, k, True):
            judged.append(i)
    assert judged == parked.tolist()
    assert set(parked.tolist()) <= set(held.tolist())     # a shorter hold only helps


def test_articulation_points_are_the_vertices_whose_removal_disconnects():
    rng = np.random.default_rng(7)
    for _ in range(40):
        n = int(rng.integers(2, 12))
        adj = np.triu(rng.random((n, n)) < 0.3, 1)
        adj = adj | adj.T
        neighbours = [np.flatnonzero(adj[i]).tolist() for i in range(n)]
        present = rng.random(n) < 0.85

        def components(keep, neighbours=neighbours):
            seen, count = set(), 0
            for s in np.flatnonzero(keep).tolist():
                if s in seen:
                    continue
                count += 1
                stack = [s]
                seen.add(s)
                while stack:
                    u = stack.pop()
                    for v in neighbours[u]:
                        if keep[v] and v not in seen:
                            seen.add(v)
                            stack.append(v)
            return count

        base = components(present)
        brute = set()
        for v in np.flatnonzero(present).tolist():
            keep = present.copy()
            keep[v] = False
            if components(keep) > base:
                brute.add(v)
        assert _articulation_points(present, neighbours) == brute or present.sum() <= 2


def test_the_disassembly_order_is_an_assembly_that_keeps_the_part_connected():
    truss, fleet = _block()
    prob = Problem(truss, fleet, SequencerOptions(), DistanceTransferCost(0.05, 10.0), ())
    guard = AccessGuard(truss, PARKED, 2, 2)
    peeler = Disassembler(guard, truss.sve_struts, prob.ccw_struts, prob.neighbours)
    order = peeler.peel(np.random.default_rng(3)).order
    assert sorted(order) == list(range(truss.n_sves))
    adjacency = truss.sve_graph().adjacency
    for i, sve in enumerate(order[1:], start=1):
        assert adjacency[sve, list(order[:i])].any(), (i, sve)
    # the randomness is the injected generator's only
    assert peeler.peel(np.random.default_rng(3)).order == order


@pytest.mark.slow
def test_disassembly_leaves_no_site_without_access_where_the_greedy_does():
    """The 2 x 2 x 1 octet block (128 struts), 6 robots, the 8 m cone, parked robots: the
    time-greedy with the access judge leaves sites without plume-free access (judged on
    the tasks' own sites, as bench/access.py and ``truss-cell sequence`` count them); the
    disassembly solver leaves none, its own judge agrees, every strut is installed once
    and the same seed gives the same sequence."""
    truss, fleet = _block()
    greedy = _solve(truss, fleet, "greedy")
    peeled = _solve(truss, fleet, "disassembly")
    assert len(sequence_access(truss, greedy.tasks, PARKED).inaccessible(PARKED, True)) >= 1
    assert len(sequence_access(truss, peeled.tasks, PARKED).inaccessible(PARKED, True)) == 0
    assert peeled.access_dead_sites == 0 and peeled.solver == "disassembly"
    assert sorted(t.strut_id for t in peeled.tasks) == sorted(truss.strut_ids.tolist())
    again = _solve(truss, fleet, "disassembly")
    assert [(t.strut_id, t.robot_id) for t in again.tasks] == \
        [(t.strut_id, t.robot_id) for t in peeled.tasks]


def test_access_peels_are_validated():
    for bad in (0, -2, 1.5):
        with pytest.raises(ValueError, match="access_peels"):
            AcoOptions(access_peels=bad)
