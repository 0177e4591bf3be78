"""In-process missions flown in a core Simulation (core.inprocess.SimulatedCell) and checked
from the flown truth by the independent verifier (Verifier.verify_flown). Frame LVLH, m,
m/s, s."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from truss_assembly.core.coordination import planner_plan_function
from truss_assembly.core.geometry import SphereKeepOut
from truss_assembly.core.inprocess import CellExecutor
from truss_assembly.core.montecarlo import (
    MonteCarloOptions,
    coordination_options,
    generate_case,
    planner_options,
)
from truss_assembly.core.planning import Planner
from truss_assembly.core.simulation import Simulation, SimulationOptions
from truss_assembly.core.verify import Scene, Verifier, VerifierOptions

SMALL = MonteCarloOptions(robots_min=2, robots_max=3, struts_min=2, struts_max=4,
                          planner_time_budget_s=2.0)


def _fly(seed: int, sim_options: SimulationOptions):
    case = generate_case(seed, SMALL)
    popts = planner_options(SMALL, case.orbit)
    copts = coordination_options(SMALL, popts, seed)
    sim = Simulation(case.orbit, sim_options, t0=case.t0)
    for r, p in case.depots.items():
        sim.add_robot(r, np.r_[np.asarray(p, float), 0.0, 0.0, 0.0])
    static = [SphereKeepOut.at(c, r, f"obstacle_{i}") for i, (c, r) in
              enumerate(case.obstacles)]
    ex = CellExecutor(copts, case.depots, planner_plan_function(Planner(popts, case.orbit)),
                      t0_s=case.t0, static_keep_outs=static, simulation=sim)
    result = ex.run(case.tasks)
    ex.cell.finish(60.0)
    return case, popts, ex, result, static


@pytest.mark.parametrize("seed", [3, 11])
def test_an_exact_world_flies_the_schedule_and_its_truth_is_clean(seed):
    """stm, no dispersions: the simulation installs every strut of the schedule, at the
    scheduled times, and the flown truth breaks no constraint."""
    case, popts, ex, result, static = _fly(seed, SimulationOptions())
    assert result.success, result.message
    assert sorted(ex.cell.installed()) == sorted(t.strut_id for t in case.tasks)
    assert [r.task.strut_id for r in result.records] == ex.cell.installed()
    assert max(ex.cell.arrival_misses) < 1e-6
    scheduled = sum(t.plan.trajectory.delta_v_mps for t in ex.scheduler.transfers)
    assert result.total_delta_v_mps == pytest.approx(scheduled, rel=1e-9)
    installed = [r for r in result.records if r.task.strut is not None]
    scene = Scene(spheres=tuple(static), capsules=tuple(r.task.strut for r in installed),
                  capsule_from_s=tuple(r.install_start_s for r in installed))
    burns = [(r, t, dv, p) for r, t, dv, p in ex.cell.burns]
    truth = Verifier(VerifierOptions(robot_radius_m=popts.robot_radius_m,
                                     min_separation_m=SMALL.min_separation_m,
                                     delta_v_max_mps=popts.delta_v_max_mps,
                                     plume_half_angle_rad=popts.plume_half_angle_rad,
                                     plume_length_m=popts.plume_length_m, step_s=1.0),
                     case.orbit).verify_flown(ex.cell.flown(), burns, scene)
    assert truth.ok, truth.summary()
    assert truth.n_burns == len(burns) > 0


@pytest.mark.slow
def test_a_dispersed_monte_carlo_of_50_flown_missions_breaks_nothing():
    """50 small seeded missions flown on Basilisk + J2 with the issue's dispersions (the
    Monte Carlo's flown execution, bench/monte_carlo.py --dispersed runs 1,000 of the
    full-size ones): every mission completes and the independent verifier finds no
    violation in any flown truth; the GNC's Delta-V is reported for each."""
    from truss_assembly.core.montecarlo import run_case

    small = MonteCarloOptions(robots_min=2, robots_max=3, struts_min=1, struts_max=3,
                              execution="flown")
    results = [run_case(seed, small) for seed in range(5000, 5050)]
    failed = [(r.seed, r.message) for r in results if not r.success]
    assert not failed
    bad = [(r.seed, [str(v) for v in r.violations[:2]]) for r in results if r.violations]
    assert not bad
    assert all(r.nominal_delta_v_mps > 0 and r.correction_delta_v_mps >= 0
               and r.station_keeping_delta_v_mps > 0 for r in results)
    assert max(r.max_site_error_m for r in results) <= small.site_tolerance_m


def test_regression_a_planned_burn_at_the_limit_flew_past_it():
    """Seed 10731 of the 1,000-mission dispersed Monte Carlo: robot 3's planned burn of
    0.5 m/s flew 0.5026 m/s (+2 % magnitude error). The planners now plan to the
    commanded burn limit (core/uncertainty.py), and the mission's flown truth is clean."""
    from truss_assembly.core.montecarlo import run_case

    result = run_case(10731, MonteCarloOptions(execution="flown"))
    assert result.success and not result.violations, [str(v) for v in result.violations]
    assert result.planner_options.delta_v_max_mps < 0.5 / 1.059


def test_without_corrections_the_same_dispersed_mission_misses_its_sites():
    """One dispersed mission flown twice on Basilisk + J2, planned alike (the nodes pad for
    robots that correct): with the robots' guidance correcting, every arrival lands within
    the site tolerance and every installation stays within it; flown open loop, arrivals
    miss by more than the tolerance, installations are refused, and the mission needs
    re-plans from where the robots held."""
    from truss_assembly.core.montecarlo import run_case

    base = MonteCarloOptions(robots_min=2, robots_max=3, struts_min=3, struts_max=5,
                             execution="flown")
    guided = run_case(5, base)
    open_loop = run_case(5, replace(base, guidance=False))
    assert guided.success and not guided.violations
    assert guided.max_arrival_miss_m < base.site_tolerance_m
    assert guided.max_site_error_m <= base.site_tolerance_m
    assert guided.correction_delta_v_mps > 0.0 and open_loop.correction_delta_v_mps == 0.0
    assert open_loop.max_arrival_miss_m > base.site_tolerance_m
    assert open_loop.replans_from_here > 0 or not open_loop.success
