"""The execution model (core/sequencing/execution.py, issue 25): the planner surrogate's
flight times and the replay of the coordinator's serial rules. Pure core, no ROS.
LVLH, m, s."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from truss_assembly.core.cell_config import (
    coordination_options,
    execution_model,
    planner_options,
)
from truss_assembly.core.config import load_cell_config
from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.sequencing import RobotFleet, Sequencer, SequencerOptions
from truss_assembly.core.sequencing.execution import (
    ExecutionRules,
    SurrogateTransferCost,
    predict_execution,
)
from truss_assembly.core.truss import load_truss

ROOT = Path(__file__).resolve().parents[1]
A_M = 7.2e6
MU = 3.986004418e14


def _dense_t_star(r0, r1, k, dv_max, times):
    """Independent: the J-optimal flight time by Orbit.two_impulse on a circular orbit
    (its own STM, not cw_stm), at rest to at rest, over ``times``."""
    orbit = Orbit(A_M, 0.0, MU)
    arc = orbit.two_impulse(np.broadcast_to(r0, (len(times), 3)), np.zeros(3),
                            np.broadcast_to(r1, (len(times), 3)), 0.0, times)
    dv1, dv2 = arc.dv_depart, arc.dv_arrive_to(np.zeros(3))
    j = np.abs(dv1).sum(-1) + np.abs(dv2).sum(-1) + k * times
    j[(np.linalg.norm(dv1, axis=-1) > dv_max) | (np.linalg.norm(dv2, axis=-1) > dv_max)] = np.inf
    return times[int(np.argmin(j))], float(np.min(j))


def test_surrogate_flight_time_is_the_j_optimal_two_impulse_time():
    n = np.sqrt(MU / A_M ** 3)
    cost = SurrogateTransferCost(n, k_weight=2e-3, t_min_s=10.0, t_max_s=400.0,
                                 delta_v_max_mps=0.5, n_flight_times=391)
    rng = np.random.default_rng(7)
    r0 = rng.uniform(-12, 12, (12, 3))
    r1 = rng.uniform(-12, 12, (12, 3))
    got = cost.flight_time(r0, r1)
    times = np.linspace(10.0, 400.0, 391)
    for a, b, t in zip(r0, r1, got):
        t_ref, _ = _dense_t_star(a, b, 2e-3, 0.5, times)
        assert t == pytest.approx(t_ref, abs=1.0 + 1e-9)
    # farther moves take longer (eq. 15's trade: T* ~ sqrt(2 |d|_1 / k) in free space)
    near, far = cost.flight_time([[0, 0, 0], [0, 0, 0]], [[2.0, 0, 0], [0, 0, 8.0]])
    assert 20.0 < near < far < 150.0
    # a huge k makes it fly fast, the impulse limit caps how fast
    fast = SurrogateTransferCost(n, k_weight=1.0, delta_v_max_mps=0.05)
    t = fast.flight_time([[0.0, 0, 0]], [[10.0, 0, 0]])[0]
    assert 190.0 < t < 260.0                    # |dv| <= 0.05 m/s: ~ 10 m / 0.05 m/s


def test_surrogate_costs_are_a_transfer_cost_the_sequencer_can_search_with():
    truss = load_truss(ROOT / "config" / "trusses" / "paper_case.yaml")
    fleet = RobotFleet.at([[-8.0, -8.0, 0.0], [8.0, -8.0, 0.0], [0.0, 10.0, 0.0]])
    n = np.sqrt(MU / A_M ** 3)
    cost = SurrogateTransferCost(n, factor=1.4, overhead_s=60.0)
    res = Sequencer(SequencerOptions()).solve(truss, fleet, solver="greedy", cost=cost)
    plain = Sequencer(SequencerOptions()).solve(truss, fleet, solver="greedy")
    transfers = [t.planned_transfer_s for t in res.tasks if t.planned_transfer_s > 0]
    assert min(transfers) >= 60.0 + 1.4 * 10.0 - 1e-9      # overhead + factor * t_min
    assert res.assembly_time_s > plain.assembly_time_s
    xyz = np.vstack([truss.strut_sites(), fleet.start_xyz])
    np.testing.assert_allclose(np.diag(cost.table(xyz)), 0.0)
    np.testing.assert_allclose(cost.table(xyz)[3, 5], cost.seconds(xyz[3][None],
                                                                   xyz[5][None])[0])


class _Constant:
    """Every move takes ``seconds`` (0 for staying)."""

    def __init__(self, seconds):
        self.s = seconds

    def seconds(self, a, b):
        return np.where(np.linalg.norm(np.asarray(b) - np.asarray(a), axis=1) > 1e-3,
                        self.s, 0.0)


RULES = ExecutionRules(turnaround_s=20.0, room_m=2.5, standby_m=0.5, clear_s=60.0)


def test_make_room_to_the_next_site_then_install_there():
    """Robot 1 holds at the first site, robot 2 installs 1 m from it: robot 1 first moves
    to its own next site (free), robot 2 arrives clear_s after it left, robot 1 then
    installs where it already is. By hand: 0-50 fly, 50-110 install, robot 1 leaves at
    130 (turnaround), robot 2 arrives at 190 and installs 190-250, robot 1 250-310."""
    sites = [[20.0, 0, 0], [20.0, 1.0, 0], [30.0, 0, 0]]
    pred = predict_execution([1, 2, 1], sites, 60.0,
                             {1: [0.0, 0, 0], 2: [10.0, 0, 0]}, _Constant(50.0), RULES)
    np.testing.assert_allclose(pred.arrive_s, [50.0, 190.0, 180.0])
    np.testing.assert_allclose(pred.install_start_s, [50.0, 190.0, 250.0])
    assert pred.makespan_s == 310.0 and pred.make_room_moves == 1


def test_make_room_to_a_standby_point_when_the_next_site_is_taken():
    """The next site of robot 1 is within the room of robot 2's site: it goes to a
    standby point (and later robot 2 makes room for it the same way). By hand: robot 1
    130-180 to standby, 200-250 to its site; robot 2, done at 250, leaves at 270, so
    robot 1 may arrive at 330 and installs 330-390."""
    sites = [[20.0, 0, 0], [20.0, 1.0, 0], [21.0, 2.0, 0]]
    pred = predict_execution([1, 2, 1], sites, 60.0,
                             {1: [0.0, 0, 0], 2: [10.0, 0, 0]}, _Constant(50.0), RULES)
    np.testing.assert_allclose(pred.install_start_s, [50.0, 190.0, 330.0])
    assert pred.makespan_s == 390.0 and pred.make_room_moves == 2
    # without the rules' gaps the same tasks are back to back after the first flight
    free = ExecutionRules(turnaround_s=0.0, room_m=0.0, standby_m=0.0, clear_s=0.0)
    bare = predict_execution([1, 2, 1], sites, 60.0, {1: [0.0, 0, 0], 2: [10.0, 0, 0]},
                             _Constant(50.0), free)
    assert bare.makespan_s == 50.0 + 3 * 60.0 and bare.make_room_moves == 0
    with pytest.raises(ValueError, match="no start"):
        predict_execution([3], [[0.0, 0, 0]], 60.0, {1: [1.0, 0, 0]}, _Constant(1.0))


def test_the_cells_execution_model_is_its_planners_and_coordinators():
    cfg = load_cell_config(ROOT / "config" / "cell.yaml")
    model = execution_model(cfg)
    popts, copts = planner_options(cfg), coordination_options(cfg)
    assert model.rules.turnaround_s == copts.turnaround_s == 20.0
    assert model.rules.room_m == pytest.approx(copts.min_separation_m
                                               + 2 * copts.keep_out_pad_m)
    assert model.cost.k_weight == popts.k_weight
    assert model.cost.flight_times_s[[0, -1]].tolist() == [popts.t_edge_min_s, popts.t_max_s]
    assert model.cost.mean_motion_radps == pytest.approx(
        np.sqrt(popts.orbit_mu / popts.orbit_a_m ** 3))


def test_parking_robots_fly_home_and_leave_it_just_in_time():
    """coordination.park_after_installs = 1, park_lead_s = 100 s: after every install a
    robot flies back to its depot; from there it leaves no earlier than 100 s before the
    previous installation's end. By hand (50 s per move): robot 1 installs 50-110 and is
    home at 180 (free 200); robot 2 leaves at 10 (110 - 100), installs 110-170; robot 1
    leaves home at 200 and installs 250-310."""
    rules = ExecutionRules(turnaround_s=20.0, room_m=0.0, standby_m=0.0, clear_s=0.0,
                           park_after_installs=1, park_lead_s=100.0)
    sites = [[20.0, 0, 0], [20.0, 5.0, 0], [30.0, 0, 0]]
    starts = {1: [0.0, 0, 0], 2: [10.0, 0, 0]}
    pred = predict_execution([1, 2, 1], sites, 60.0, starts, _Constant(50.0), rules)
    np.testing.assert_allclose(pred.arrive_s, [50.0, 60.0, 250.0])
    np.testing.assert_allclose(pred.install_start_s, [50.0, 110.0, 250.0])
    assert pred.makespan_s == 310.0
    # holding instead (the paper's behaviour): robot 1 goes straight on, 130-180
    hold = predict_execution([1, 2, 1], sites, 60.0, starts, _Constant(50.0),
                             ExecutionRules(20.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(hold.install_start_s, [50.0, 110.0, 180.0])
    with pytest.raises(ValueError, match="park_after_installs"):
        ExecutionRules(park_after_installs=-1)
