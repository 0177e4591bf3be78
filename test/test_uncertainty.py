"""The linear covariance pad (truss_assembly.core.uncertainty) and its use by the scheduler.

Frame LVLH, m, m/s, s; the paper cell's orbit (a = 7.2e6 m, e = 0.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_coordination import ideal_options, straight_plan

from truss_assembly.core.coordination import CellScheduler
from truss_assembly.core.dispersions import DispersionOptions
from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.tasks import Task
from truss_assembly.core.uncertainty import (
    guided_legs,
    initial_covariance,
    position_sigma_m,
    uncertainty_pad_m,
)

ORBIT = Orbit(7.2e6, 0.1)
ISSUE = DispersionOptions(enabled=True, burn_magnitude_sigma=0.02,
                          burn_pointing_sigma_rad=math.radians(1.0),
                          nav_position_sigma_m=0.05, nav_velocity_sigma_mps=0.001)


def test_no_dispersions_no_pad():
    off = DispersionOptions(enabled=False, nav_position_sigma_m=0.05)
    assert uncertainty_pad_m(ORBIT, off, [(60.0, 0.5)]) == 0.0


def test_the_propagated_sigma_matches_sampled_deviations():
    """Deviations drawn from the initial covariance and flown with the STM spread as the
    covariance says (largest position sigma, within the sampling error of 4,000 draws)."""
    rng = np.random.default_rng(4)
    cov = initial_covariance(ISSUE, 0.3)
    t0, times = 800.0, 800.0 + np.array([0.0, 30.0, 90.0, 200.0])
    predicted = position_sigma_m(ORBIT, cov, t0, times)
    draws = rng.multivariate_normal(np.zeros(6), cov, size=4000)
    phi = ORBIT.stm(t0, times)                                   # (4, 6, 6)
    flown = np.einsum("tij,nj->tni", phi, draws)[:, :, :3]     # (4, n, 3)
    sampled = np.array([math.sqrt(np.linalg.eigvalsh(np.cov(x.T))[-1]) for x in flown])
    assert sampled == pytest.approx(predicted, rel=0.05)
    assert np.all(np.diff(predicted) > 0)                      # it grows between checks


def test_checks_bound_the_pad_and_bigger_burns_need_more():
    guided = uncertainty_pad_m(ORBIT, ISSUE, guided_legs(20.0, 60.0, 0.5, 0.01, True, 400.0))
    open_loop = uncertainty_pad_m(ORBIT, ISSUE, guided_legs(20.0, 60.0, 0.5, 0.01, False,
                                                            400.0))
    assert 0.0 < guided < open_loop
    small = uncertainty_pad_m(ORBIT, ISSUE, guided_legs(20.0, 60.0, 0.1, 0.01, True, 400.0))
    assert small < guided
    # k sigma scales it: 3 sigma of the navigation error alone is at least 3 x 5 cm
    assert small >= 3 * ISSUE.nav_position_sigma_m


def test_the_scheduler_keeps_nominal_tracks_two_pads_apart():
    """Two robots' transfers that pass 2.5 m apart: fine in an exact world (separation
    2 m), refused with a 0.5 m pad (nominal tracks must stay 3 m apart) -- the second is
    delayed until the first is past."""
    depots = {1: [0.0, -30.0, 0.0], 2: [2.5, 30.0, 0.0]}
    tasks = [Task(0, 1, 1, [0.0, 30.0, 0.0], 30.0), Task(1, 2, 2, [2.5, -30.0, 0.0], 30.0)]

    def schedule(pad):
        s = CellScheduler(ideal_options(max_delays=20, uncertainty_pad_m=pad,
                                        plume_length_m=0.0), depots, straight_plan(100.0))
        return [s.commit_task(t, upcoming=tasks[k + 1:]) for k, t in enumerate(tasks)], s

    exact, _ = schedule(0.0)
    padded, s = schedule(0.5)
    assert s.padded_separation_m == pytest.approx(3.0)
    assert exact[1].transfer_start_s < padded[1].transfer_start_s
    assert s.min_separation_all()[0] >= 3.0 - 1e-9


def test_the_cell_pad_is_the_larger_of_transfer_and_hold(tmp_path):
    """A dispersed Basilisk cell: the pad every node derives from the config is the hold
    pad (dead band 0.25 m + 3 x 5 cm) when that exceeds the transfer pad, and 0 with the
    dispersions off."""
    import yaml

    from truss_assembly.core.cell_config import uncertainty_pad
    from truss_assembly.core.config import DEFAULT_CONFIG, load_cell_config

    raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
    assert uncertainty_pad(load_cell_config(DEFAULT_CONFIG)) == 0.0
    raw["/**"]["ros__parameters"]["dispersions"]["enabled"] = True
    raw["simulator"]["ros__parameters"]["sim"]["propagator"] = "basilisk"
    raw["simulator"]["ros__parameters"]["guidance"]["enabled"] = True
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(raw))
    (tmp_path / "trusses").symlink_to(DEFAULT_CONFIG.parent / "trusses")
    pad = uncertainty_pad(load_cell_config(path))
    assert pad == pytest.approx(0.25 + 3 * 0.05)
    raw["/**"]["ros__parameters"]["uncertainty"]["burn_mps"] = 0.5    # a bigger burn
    path.write_text(yaml.safe_dump(raw))
    assert uncertainty_pad(load_cell_config(path)) > 0.5


def test_burns_commanded_within_the_limit_fly_within_eq_12():
    """A burn at the commanded limit executes within delta_v_max up to k-sigma magnitude
    errors and any quantisation; a burn at delta_v_max itself flies past it half the time
    (2 of 1,000 dispersed Monte Carlo missions did, before the limit)."""
    from truss_assembly.core.dispersions import disperse_burn
    from truss_assembly.core.uncertainty import commanded_burn_limit_mps

    dv_max = 0.5
    off = DispersionOptions()
    assert commanded_burn_limit_mps(dv_max, off, 3.0) == dv_max
    issue = DispersionOptions(enabled=True, burn_magnitude_sigma=0.02,
                              burn_pointing_sigma_rad=0.0174533, min_impulse_bit_mps=0.001,
                              nav_position_sigma_m=0.05, nav_velocity_sigma_mps=0.001)
    limit = commanded_burn_limit_mps(dv_max, issue, 3.0)
    assert limit == pytest.approx(dv_max / 1.06 - math.sqrt(3) / 2 * 0.001)
    rng = np.random.default_rng(4)
    directions = rng.standard_normal((20000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]

    def share_over(norm):
        flown = np.array([np.linalg.norm(disperse_burn(norm * u, issue, rng))
                          for u in directions])
        return float(np.mean(flown > dv_max))
    assert share_over(limit) < 0.003                 # P(eps > 3 sigma) = 0.13 %
    assert share_over(dv_max) > 0.4
    # quantisation alone never carries a burn at the limit past delta_v_max
    bits_only = DispersionOptions(enabled=True, min_impulse_bit_mps=0.03)
    at = commanded_burn_limit_mps(dv_max, bits_only, 3.0)
    assert max(np.linalg.norm(disperse_burn(at * u, bits_only, rng))
               for u in directions[:2000]) <= dv_max
    with pytest.raises(ValueError):
        commanded_burn_limit_mps(0.01, bits_only, 3.0)


def test_every_node_plans_and_corrects_to_the_same_burn_limit(tmp_path):
    """A dispersed cell: the planners' delta_v_max (cell_config.planner_options, what a
    planner node runs with) is the commanded limit, the shared robots.delta_v_max_mps stays
    the limit the verifier and the bag checks hold the flown burns to."""
    import yaml

    from truss_assembly.core.cell_config import burn_limit_mps, planner_options, robot_spec
    from truss_assembly.core.config import DEFAULT_CONFIG, load_cell_config

    raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
    assert planner_options(load_cell_config(DEFAULT_CONFIG)).delta_v_max_mps == 0.5
    raw["/**"]["ros__parameters"]["dispersions"]["enabled"] = True
    raw["/**"]["ros__parameters"]["dispersions"]["burn_magnitude_sigma"] = 0.02
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(raw))
    (tmp_path / "trusses").symlink_to(DEFAULT_CONFIG.parent / "trusses")
    cfg = load_cell_config(path)
    limit = burn_limit_mps(cfg, 0.5)
    assert limit < 0.5 / 1.059
    assert planner_options(cfg).delta_v_max_mps == pytest.approx(limit)
    assert planner_options(cfg, padded=False).delta_v_max_mps == 0.5
    assert robot_spec(cfg).delta_v_max_mps == 0.5
