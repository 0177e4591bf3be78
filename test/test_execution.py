"""Execution under uncertainty in the core simulation: station keeping at holds, closed-loop
guidance during transfers, both against the scene's constraints (LVLH: x radial out, y
along-track, z normal; SI units). Numbers measured: docs/execution.md."""

from __future__ import annotations

import numpy as np
import pytest

from truss_assembly.core.dispersions import DispersionOptions
from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.geometry import KeepOuts, plume_hits, point_segment_distance
from truss_assembly.core.guidance import GuidanceOptions
from truss_assembly.core.scene import Scene
from truss_assembly.core.simulation import Mode, Simulation, SimulationOptions
from truss_assembly.core.station_keeping import (
    StationKeepingOptions,
    analytic_hold_cost,
    hold_acceleration,
)

pytest.importorskip("Basilisk")

PAPER = Orbit(7.2e6, 0.1)
SITE = np.array([-3.0, 2.0, 1.0])
DEPOT = np.array([-8.0, -8.0, 0.0])
VIA = np.array([-4.0, -6.0, 2.5])
GOAL = np.array([-2.0, -1.0, 0.5])
TOLERANCE = 0.5                                   # m, the cell's site tolerance


def issue_dispersions(seed: int, correlation_s: float = 50.0) -> DispersionOptions:
    """The issue's 1 sigma values: 2 % magnitude, 1 deg pointing, 5 cm / 1 mm/s nav (a
    filter's error, correlated over ``correlation_s``; 0 = white)."""
    return DispersionOptions(enabled=True, burn_magnitude_sigma=0.02,
                             burn_pointing_sigma_rad=np.radians(1.0),
                             nav_position_sigma_m=0.05, nav_velocity_sigma_mps=0.001,
                             nav_correlation_s=correlation_s, seed=seed)


def _hold_for_an_hour(options: SimulationOptions, scene: Scene | None = None):
    sim = Simulation(PAPER, options, scene=scene)
    sim.add_robot(1, np.r_[SITE, 0.0, 0.0, 0.0])
    worst = 0.0
    for t in np.arange(5.0, 3600.0 + 1e-9, 5.0):
        sim.step_to(t)
        worst = max(worst, float(np.linalg.norm(sim.state(1)[:3] - SITE)))
    return sim, worst


def test_hold_acceleration_is_minus_the_stm_acceleration_of_a_point_at_rest():
    for t in (0.0, 1500.0, 4000.0):
        rest = np.r_[SITE, 0.0, 0.0, 0.0]
        h = 1e-2
        later = PAPER.propagate(rest, t, t + h)
        natural = 2 * (later[:3] - SITE) / h**2               # x(h) = x0 + a h^2 / 2
        np.testing.assert_allclose(hold_acceleration(PAPER, t, SITE), -natural,
                                   atol=1e-4 * np.linalg.norm(natural))


def test_holds_are_ideal_with_stm_and_station_kept_otherwise_under_auto():
    assert not SimulationOptions(holds="auto").station_kept
    assert SimulationOptions(propagator="nonlinear", holds="auto").station_kept
    assert not SimulationOptions(propagator="nonlinear").station_kept      # default ideal
    with pytest.raises(ValueError, match="holds"):
        SimulationOptions(holds="magic")
    with pytest.raises(ValueError, match="need propagator 'basilisk'"):
        SimulationOptions(propagator="nonlinear", j2=True)
    with pytest.raises(ValueError, match="install_wait_s"):
        SimulationOptions(install_wait_s=-1.0)


@pytest.mark.parametrize("propagator,j2", [("nonlinear", False), ("basilisk", True)])
def test_station_keeping_hovers_a_robot_in_its_dead_band_for_an_hour(propagator, j2):
    """A robot held 3.7 m from the target for 3,600 s (no dispersions): its hover arcs keep
    it within arc_fraction x dead band (0.175 m; measured 0.158 m), its burns are counted
    as station keeping, and they cost about the continuous-thrust hold cost (0.040 m/s,
    L1; measured 0.041 m/s in 24 burns: each burn reverses what the drift built up)."""
    options = SimulationOptions(propagator=propagator, j2=j2, holds="station_keeping")
    sim, worst = _hold_for_an_hour(options)
    keeping = StationKeepingOptions()
    assert 0.05 < worst < keeping.arc_fraction * keeping.dead_band_m + 0.01
    status = sim.status(1)
    burns = [e for e in sim.events if e.kind == "impulse"]
    assert burns and {e.purpose for e in burns} == {"station_keeping"}
    assert status.impulses_applied == len(burns)
    spent = sum(float(np.abs(e.dv).sum()) for e in burns)
    assert status.delta_v_spent_mps == pytest.approx(spent)
    assert status.delta_v_by_purpose_mps == {"station_keeping": pytest.approx(spent)}
    assert max(np.linalg.norm(e.dv) for e in burns) <= keeping.delta_v_max_mps
    analytic = analytic_hold_cost(PAPER, SITE, 0.0, 3600.0)
    assert analytic == pytest.approx(0.0396, rel=0.01)
    assert 0.8 * analytic < spent < 1.5 * analytic
    np.testing.assert_allclose(status.hold_position, SITE)
    assert status.mode == Mode.IDLE


@pytest.mark.parametrize("seed", [3, 4])
def test_station_keeping_under_the_issues_dispersions_keeps_the_truth_in_tolerance(seed):
    """Basilisk + J2, the issue's dispersions, one hour: the true position stays within
    0.4 m of the point (the 0.5 m site tolerance with 0.1 m to spare; measured 0.25-0.28
    m), for under 0.15 m/s (measured 0.075-0.093 m/s). The same errors drawn as white
    noise (no filter) cost more: measured 0.14-0.21 m/s."""
    filtered, worst = _hold_for_an_hour(SimulationOptions(
        propagator="basilisk", j2=True, holds="station_keeping",
        dispersions=issue_dispersions(seed)))
    assert worst < TOLERANCE - 0.1
    cost = filtered.status(1).delta_v_spent_mps
    assert cost < 0.15
    burns = [e for e in filtered.events if e.kind == "impulse"]
    assert all(not np.array_equal(e.dv, e.commanded_dv) for e in burns)   # errors act
    assert all(e.estimate is not None for e in burns)
    white, _ = _hold_for_an_hour(SimulationOptions(
        propagator="basilisk", j2=True, holds="station_keeping",
        dispersions=issue_dispersions(seed, correlation_s=0.0)))
    assert white.status(1).delta_v_spent_mps > 1.3 * cost


def _strut_pair() -> Scene:
    """Two installed struts 1.2 m either side (x) of SITE, 3 m long (y): many burn
    directions would fire at one of them."""
    scene = Scene()
    scene.set_struts({1: (SITE + [1.2, -1.5, 0.0], SITE + [1.2, 1.5, 0.0], 0.05),
                      2: (SITE + [-1.2, -1.5, 0.0], SITE + [-1.2, 1.5, 0.0], 0.05)})
    scene.mark_installed(1)
    scene.mark_installed(2)
    return scene


def _plume_hits(sim: Simulation, scene: Scene, kinds=("station_keeping",)) -> int:
    struts = KeepOuts.build(capsules=[scene.struts[s] for s in scene.installed])
    robot = scene.robot
    return sum(plume_hits(e.state[:3], e.dv, e.t_s, struts, robot.plume_half_angle_rad,
                          robot.plume_length_m)
               for e in sim.events if e.kind == "impulse" and e.purpose in kinds)


def test_station_keeping_burns_obey_eq14_and_keep_the_body_out_of_the_struts():
    """Between two struts, with the issue's dispersions: without the scene 11 of 30
    station-keeping burns (executed, dispersed) would fire at a strut; with it none does,
    the body never gets near them, and the robot stays within the site tolerance."""
    options = SimulationOptions(propagator="basilisk", j2=True, holds="station_keeping",
                                dispersions=issue_dispersions(0))
    blind, _ = _hold_for_an_hour(options)
    assert _plume_hits(blind, _strut_pair()) > 3
    scene = _strut_pair()
    sim, worst = _hold_for_an_hour(options, scene=scene)
    assert _plume_hits(sim, scene) == 0
    assert not [e for e in sim.events if e.kind == "off_station"]
    assert worst < TOLERANCE - 0.1
    assert sim.scene is scene


def test_no_compliant_arc_is_reported_off_station_once_and_nothing_is_fired():
    """Held inside a keep-out sphere: every burn's exhaust would reach it, every arc but
    one deeper in would be deeper in."""
    sim = Simulation(PAPER, SimulationOptions(propagator="nonlinear",
                                              holds="station_keeping"),
                     scene=Scene(spheres=[(SITE + [0.3, 0.0, 0.0], 2.0)]))
    sim.add_robot(1, np.r_[SITE, 0.0, 0.0, 0.0])
    events = sim.step_to(300.0)
    off = [e for e in events if e.kind == "off_station"]
    assert len(off) == 1 and "keep-out sphere" in off[0].message
    # reported once the drift took it out of its dead band, not at the first failed plan
    assert np.linalg.norm(off[0].estimate[:3] - SITE) > StationKeepingOptions().dead_band_m
    assert not [e for e in events if e.kind == "impulse"]


def _dispersed_transfer(seed: int, guidance: bool, legs: int = 1, scene: Scene | None = None,
                        start_s: float = 0.0, **guidance_options):
    """Depot -> site on Basilisk + J2 with the issue's dispersions, departing at 400 s
    from a station-kept hold: one 300 s arc, or two 150 s legs via VIA."""
    t0 = 400.0
    if legs == 1:
        arc = PAPER.two_impulse(DEPOT, np.zeros(3), GOAL, t0, 300.0)
        impulses = [(t0, arc.dv_depart), (t0 + 300.0, arc.dv_arrive_to(np.zeros(3)))]
    else:
        first = PAPER.two_impulse(DEPOT, np.zeros(3), VIA, t0, 150.0)
        second = PAPER.two_impulse(VIA, first.v_arrive, GOAL, t0 + 150.0, 150.0)
        impulses = [(t0, first.dv_depart), (t0 + 150.0, second.dv_depart),
                    (t0 + 300.0, second.dv_arrive_to(np.zeros(3)))]
    sim = Simulation(PAPER, SimulationOptions(
        propagator="basilisk", j2=True, holds="station_keeping",
        dispersions=issue_dispersions(seed),
        guidance=GuidanceOptions(enabled=guidance, **guidance_options)), t0=start_s,
        scene=scene)
    sim.add_robot(1, np.r_[DEPOT, 0.0, 0.0, 0.0])
    sim.step_to(max(start_s, t0 - 10.0))
    sim.command_transfer(1, impulses, t0 + 300.0, goal_state=np.r_[GOAL, 0.0, 0.0, 0.0],
                         task_index=3, start_state=np.r_[DEPOT, 0.0, 0.0, 0.0])
    events = sim.step_to(t0 + 301.0)
    return sim, events, float(sum(np.abs(dv).sum() for _, dv in impulses))


@pytest.mark.parametrize("legs", [1, 2])
def test_corrections_bring_a_dispersed_transfer_within_the_site_tolerance(legs):
    """Without guidance the dispersed transfers miss the 0.5 m site tolerance (measured,
    seeds 0-4, one leg: 0.34-1.02 m, two legs: 0.20-1.33 m: the burn errors and the
    velocity station keeping left at the departure); closed loop every seed lands within
    0.3 m (measured 0.07-0.17 m, 0.14-0.25 m) for 0.004-0.031 m/s of correction."""
    open_loop = [[e for e in _dispersed_transfer(s, False, legs)[1]
                  if e.kind == "arrived"][0].miss_m for s in range(5)]
    assert np.median(open_loop) > TOLERANCE and max(open_loop) > 2 * TOLERANCE
    departures = 0
    for seed in range(5):
        sim, events, nominal = _dispersed_transfer(seed, True, legs)
        arrival = [e for e in events if e.kind == "arrived"][0]
        assert arrival.miss_m < 0.3
        corrections = [e for e in events if e.purpose == "correction"]
        assert corrections and all(e.kind == "impulse" and e.task_index == 3
                                   for e in corrections)
        # the departure burn is flown closed loop: a correction fired with it, unless
        # station keeping left the robot too close to its plan for one
        departures += corrections[0].t_s == 400.0 and "planned burn 0" in corrections[0].message
        spent = sim.status(1).delta_v_by_purpose_mps
        assert spent["correction"] == pytest.approx(
            sum(float(np.abs(e.dv).sum()) for e in corrections))
        assert spent["correction"] < 0.05
        assert spent["planned"] == pytest.approx(nominal, rel=0.1)
    assert departures >= 2
    # seeded: the same seed flies the same transfer
    a = _dispersed_transfer(2, True, legs)[1]
    b = _dispersed_transfer(2, True, legs)[1]
    assert [(e.kind, e.t_s) for e in a] == [(e.kind, e.t_s) for e in b]
    np.testing.assert_array_equal(a[-1].state, b[-1].state)


def test_a_large_deviation_or_a_correction_beyond_delta_v_max_is_reported_off_plan():
    _, events, _ = _dispersed_transfer(0, guidance=True, replan_threshold_m=0.05)
    off = [e for e in events if e.kind == "off_plan"]
    assert len(off) == 1 and "from the committed trajectory" in off[0].message
    assert off[0].miss_m > 0.05 and off[0].estimate is not None
    later = [e for e in events if e.purpose == "correction" and e.t_s > off[0].t_s]
    assert not later                                  # no correction after
    _, events, _ = _dispersed_transfer(0, guidance=True, delta_v_max_mps=1e-3)
    off = [e for e in events if e.kind == "off_plan"]
    assert len(off) == 1 and "limit 0.001 m/s" in off[0].message


# A transfer of the paper-case cell run that put robot 1's body 0.41 m into strut 10
# (planned body clearance 0.52 m): its start, burns and goal as committed (LVLH, SI).
STRUT_10 = (np.array([1.41421356, -1.41421356, 0.0]), np.array([2.82842712, 0.0, 0.0]), 0.05)
START_5 = np.array([-0.34733246, -1.76154602, -0.16222142])
GOAL_5 = np.array([2.13706337, 1.63648511, 1.63648511])
BURNS_5 = [(649.0, [0.09186826, 0.02003333, -0.15021153]),
           (672.0, [-0.09287529, 0.01824347, 0.20776661]),
           (763.0, [-0.00782861, -0.03237673, -0.05773376])]


def _past_strut_10(seed: int, guidance: bool, **guidance_options):
    scene = Scene()
    scene.set_struts({10: STRUT_10})
    scene.mark_installed(10)
    sim = Simulation(PAPER, SimulationOptions(
        propagator="basilisk", j2=True, holds="station_keeping",
        dispersions=issue_dispersions(seed),
        guidance=GuidanceOptions(enabled=guidance, **guidance_options)), t0=500.0,
        scene=scene)
    sim.add_robot(1, np.r_[START_5, 0.0, 0.0, 0.0])
    sim.step_to(640.0)
    sim.command_transfer(1, BURNS_5, 763.0, goal_state=np.r_[GOAL_5, 0.0, 0.0, 0.0],
                         task_index=5, start_state=np.r_[START_5, 0.0, 0.0, 0.0],
                         t_depart=649.0)
    clearance = np.inf
    for t in np.arange(641.0, 800.0, 1.0):
        sim.step_to(t)
        centre = point_segment_distance(sim.state(1)[:3], STRUT_10[0][None],
                                        STRUT_10[1][None])[0]
        clearance = min(clearance, float(centre - STRUT_10[2] - scene.robot.radius_m))
    return sim, clearance


def test_closed_loop_keeps_the_body_out_of_the_strut_it_flew_into():
    """The cell run's keep-out entry: flown open loop (as then: no correction on that leg
    until 57 s after its 0.23 m/s burn) 3 of 20 seeds put the body into strut 10 (down to
    -0.52 m); closed loop none does (measured >= 0.36 m), every correction's exhaust
    clears the strut, and the robot arrives within the tolerance."""
    entered = sum(_past_strut_10(seed, guidance=False)[1] < 0 for seed in range(20))
    assert entered >= 1
    for seed in range(6):
        sim, clearance = _past_strut_10(seed, guidance=True)
        assert clearance > 0.1
        assert _plume_hits(sim, sim.scene, kinds=("correction",)) == 0
        arrival = [e for e in sim.events if e.kind == "arrived"][0]
        assert arrival.miss_m < TOLERANCE


def test_a_correction_eq14_refuses_is_split_into_two_compliant_burns():
    """Seed 38: 20 s after the mid-course burn (692 s) the correction as commanded would
    fire its exhaust at strut 10; it is fired as two burns of the same sum, both clear."""
    sim, clearance = _past_strut_10(38, guidance=True)
    pair = [e for e in sim.events if e.purpose == "correction" and e.t_s == 692.0]
    assert len(pair) == 2
    commanded = pair[0].commanded_dv + pair[1].commanded_dv
    check = sim.scene.checker()
    assert check.burn(692.0, pair[0].estimate[:3], commanded) is not None
    assert _plume_hits(sim, sim.scene, kinds=("correction",)) == 0
    assert clearance > 0.1


def test_corrections_refused_at_every_try_are_reported_off_plan_at_the_last():
    """The whole transfer inside a keep-out sphere (every exhaust reaches it; the robot
    departs as soon as it is placed, before station keeping would drift it): no
    correction is ever fired; the checkpoints of the second leg (570, 630 s) are retried
    every 10 s up to 30 s before its end (700 s), and at the last try (660 s) the robot
    reports itself off plan if the predicted miss exceeds report_blocked_miss_m: seed 3
    (0.25 m) only with 0, seed 2 (0.55 m) with the default 0.5 m too."""
    def off_plan(seed, **options):
        _, events, _ = _dispersed_transfer(
            seed, True, legs=2, start_s=399.0,
            scene=Scene(spheres=[(0.5 * (DEPOT + GOAL), 20.0)]), **options)
        assert not [e for e in events if e.purpose == "correction"]
        return [e for e in events if e.kind == "off_plan"]

    off = off_plan(3, report_blocked_miss_m=0.0)
    assert [e.t_s for e in off] == [660.0]
    assert "no compliant correction" in off[0].message and "eq. 14" in off[0].message
    assert "predicted miss 0.25 m" in off[0].message
    assert off_plan(3) == []
    assert [e.t_s for e in off_plan(2)] == [660.0]
