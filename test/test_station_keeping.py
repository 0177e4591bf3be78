"""The station keeper's candidate arcs and the guidance's checkpoints (core/station_keeping.py,
core/guidance.py; LVLH, m, m/s, s) -- unit level, on the STM."""

from __future__ import annotations

import numpy as np

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.guidance import Guidance, GuidanceOptions, GuidedTransfer
from truss_assembly.core.scene import Scene
from truss_assembly.core.station_keeping import StationKeeper, StationKeepingOptions

PAPER = Orbit(7.2e6, 0.1)


def test_hover_arcs_stay_in_the_band_and_returns_come_straight_back():
    opts = StationKeepingOptions()
    keeper = StationKeeper(PAPER, opts)
    hold = np.array([-3.0, 2.0, 1.0])
    inside = np.r_[hold + [0.1, 0.0, 0.0], 0.0, 0.002, 0.0]
    arcs = keeper.candidates(100.0, inside, hold)
    assert arcs and all(a.kind == "hover" for a in arcs)
    radius = opts.arc_fraction * opts.dead_band_m
    for arc in arcs:
        assert np.linalg.norm(arc.positions - hold, axis=1).max() <= radius + 1e-9
        assert np.linalg.norm(arc.dv) <= opts.delta_v_max_mps
        assert arc.t_end_s - arc.t_s <= opts.max_coast_s
    rates = [a.cost_mps / (a.t_end_s - a.t_s) for a in arcs]
    assert rates == sorted(rates)                        # cheapest per second first
    far = np.r_[hold + [0.6, 0.0, 0.0], 0.0, 0.0, 0.0]
    back = keeper.candidates(100.0, far, hold)
    assert back[0].kind == "return" and back[0].t_end_s == 100.0 + opts.hop_time_s
    np.testing.assert_allclose(back[0].positions[-1], hold, atol=1e-9)
    forced = keeper.candidates(100.0, inside, hold, force_return=True)
    assert forced[0].kind == "return"
    # the plan takes the first compliant candidate, or says why none is
    coast, why = keeper.plan(100.0, inside, hold, Scene().checker())
    np.testing.assert_array_equal(coast.dv, arcs[0].dv)
    assert len(coast.burns) == 1 and why == ""
    inside_a_sphere = Scene(spheres=[(hold, 2.0)]).checker()
    coast, why = keeper.plan(100.0, inside, hold, inside_a_sphere)
    assert coast is None and "none of" in why and "eq. 14" in why
    tight = StationKeeper(PAPER, StationKeepingOptions(delta_v_max_mps=1e-6))
    assert tight.plan(100.0, far, hold) == (None, "no arc back within delta_v_max")


def test_a_hover_burn_eq14_refuses_is_flown_as_a_compliant_pair():
    """A sphere 4 m along +x of the hold point: the cheapest arcs whose exhaust would reach
    it are flown as split pairs or replaced by other arcs; whatever is flown clears it."""
    keeper = StationKeeper(PAPER)
    hold = np.array([-3.0, 2.0, 1.0])
    estimate = np.r_[hold + [0.2, 0.0, 0.0], 0.003, 0.0, 0.0]       # drifting out along +x
    scene = Scene(spheres=[(hold + [4.0, 0.0, 0.0], 1.0)])
    check = scene.checker()
    best = keeper.candidates(100.0, estimate, hold)[0]
    assert check.burn(100.0, estimate[:3], best.dv) is not None     # fires at the sphere
    coast, _ = keeper.plan(100.0, estimate, hold, check)
    assert coast is not None
    np.testing.assert_allclose(sum(coast.burns), coast.dv, atol=1e-15)
    assert all(check.burn(100.0, estimate[:3], part) is None for part in coast.burns)


def test_checkpoints_come_after_each_planned_burn():
    guidance = Guidance(PAPER, GuidanceOptions(enabled=True, first_check_s=20.0,
                                               correction_interval_s=60.0,
                                               min_time_to_go_s=30.0))
    plan = GuidedTransfer.from_impulses(100.0, [(100.0, np.zeros(3)), (300.0, np.zeros(3)),
                                               (340.0, np.zeros(3))], 500.0)
    # leg 100-300: 120, 180, 240 (< 270); leg 300-340: too short for those, one at its
    # middle (20 s to go); leg 340-500: 360, 420 (< 470)
    assert guidance.checkpoint_times(plan) == [120.0, 180.0, 240.0, 320.0, 360.0, 420.0]
    short = GuidedTransfer.from_impulses(0.0, [(0.0, np.zeros(3)), (15.0, np.zeros(3))], 15.0)
    assert guidance.checkpoint_times(short) == []          # under 20 s: none
