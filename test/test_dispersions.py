"""Burn and navigation dispersions (core/dispersions.py; m/s, m, LVLH)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from truss_assembly.core.dispersions import (
    DispersionOptions,
    Dispersions,
    GaussMarkovError,
    disperse_burn,
    navigation_estimate,
    quantise_burn,
)

ISSUE = DispersionOptions(enabled=True, burn_magnitude_sigma=0.02,
                          burn_pointing_sigma_rad=np.radians(1.0),
                          nav_position_sigma_m=0.05, nav_velocity_sigma_mps=0.001,
                          nav_correlation_s=0.0, seed=7)               # white navigation
FILTERED = DispersionOptions(**{**ISSUE.as_dict(), "nav_correlation_s": 50.0})
N = 20000      # draws: the standard deviation estimate is within ~0.5 % (1 sigma) of sigma


def test_burn_magnitude_and_pointing_have_the_configured_sigma():
    rng = np.random.default_rng(3)
    dv = np.array([0.08, -0.05, 0.02])
    norm = np.linalg.norm(dv)
    u = dv / norm
    out = np.array([disperse_burn(dv, ISSUE, rng) for _ in range(N)])
    magnitude_error = np.linalg.norm(out, axis=1) / norm - 1.0
    assert abs(magnitude_error.mean()) < 4 * 0.02 / np.sqrt(N)
    assert np.std(magnitude_error) == pytest.approx(0.02, rel=0.03)
    # pointing: the tilt's two components perpendicular to dv each have sigma 1 deg
    direction = out / np.linalg.norm(out, axis=1)[:, None]
    e1 = np.cross(u, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    for axis in (e1, e2):
        tilt = np.arcsin(direction @ axis)
        assert np.std(tilt) == pytest.approx(np.radians(1.0), rel=0.03)
        assert abs(tilt.mean()) < 4 * np.radians(1.0) / np.sqrt(N)
    angle = np.arccos(np.clip(direction @ u, -1, 1))
    assert angle.mean() == pytest.approx(np.radians(1.0) * np.sqrt(np.pi / 2), rel=0.03)


def test_navigation_noise_has_the_configured_sigma_per_axis():
    rng = np.random.default_rng(4)
    truth = np.array([1.0, -2.0, 3.0, 0.01, 0.02, -0.03])
    est = np.array([navigation_estimate(truth, ISSUE, rng) for _ in range(N)])
    err = est - truth
    assert_allclose(err.std(axis=0), [0.05] * 3 + [0.001] * 3, rtol=0.03)
    assert_allclose(err.mean(axis=0), 0.0, atol=4 * 0.05 / np.sqrt(N))
    corr = np.corrcoef(err.T)
    assert np.abs(corr - np.eye(6)).max() < 0.05            # independent axes


def test_the_default_navigation_error_is_a_filter_output_correlated_over_50_s():
    options = DispersionOptions()
    assert options.nav_correlation_s == 50.0
    with pytest.raises(ValueError, match="nav_correlation_s"):
        DispersionOptions(nav_correlation_s=-1.0)


def test_gauss_markov_error_has_the_steady_state_sigma_and_correlation_time():
    """Samples 10 tau apart (nearly independent): each axis' standard deviation is its
    sigma; at a lag of tau the correlation is exp(-1); the process starts stationary."""
    tau = 5.0
    sigmas = np.array([0.05, 0.05, 0.05, 0.001, 0.001, 0.001])
    error = GaussMarkovError(sigmas, tau, np.random.default_rng(11))
    times = np.arange(0.0, 4000 * 10 * tau, 10 * tau)
    pairs = np.array([[error.at(t), error.at(t + tau)] for t in times])
    assert_allclose(pairs[:, 0].std(axis=0), sigmas, rtol=0.06)
    assert np.all(np.abs(pairs[:, 0].mean(axis=0)) < 4 * sigmas / np.sqrt(len(times)))
    lag = [np.corrcoef(pairs[:, 0, i], pairs[:, 1, i])[0, 1] for i in range(6)]
    assert_allclose(lag, np.exp(-1.0), atol=0.05)
    first = np.array([GaussMarkovError(sigmas, tau, np.random.default_rng(s)).at(0.0)
                      for s in range(2000)])
    assert_allclose(first.std(axis=0), sigmas, rtol=0.06)


def test_a_correlated_error_is_a_function_of_time_shared_by_gnc_and_observers():
    state = np.array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0])
    a, b = Dispersions(FILTERED), Dispersions(FILTERED)
    times = np.arange(0.0, 300.0, 7.3)
    gnc = np.array([a.estimate(1, state, t) for t in times])
    for t in times[::3]:                     # observers asking in between change nothing
        b.published_estimate(1, state, t)
    assert_array_equal(gnc, [b.estimate(1, state, t) for t in times])
    assert_array_equal(a.published_estimate(1, state, times[4]), gnc[4])   # same belief
    # continuous and slowly varying: 1 s apart it barely moves, 200 s apart it has changed
    near = a.estimate(1, state, 100.0) - a.estimate(1, state, 101.0)
    assert np.abs(near[:3]).max() < 0.05 * 0.3
    far = np.array([a.estimate(1, state, t) for t in np.arange(1000.0, 21000.0, 200.0)])
    assert far[:, 0].std() > 0.03
    with pytest.raises(ValueError, match="needs the time"):
        a.estimate(1, state)


def test_quantisation_to_the_minimum_impulse_bit():
    bit = 0.001
    dv = np.array([0.01234, -0.00049, 0.00051])
    assert_allclose(quantise_burn(dv, bit), [0.012, 0.0, 0.001], atol=1e-15)
    assert_array_equal(quantise_burn(dv, 0.0), dv)
    exact = DispersionOptions(enabled=True, min_impulse_bit_mps=bit)
    out = disperse_burn(dv, exact, np.random.default_rng(0))     # no other error
    assert_allclose(out, [0.012, 0.0, 0.001], atol=1e-15)
    assert_array_equal(disperse_burn([0.0003, 0, 0], exact, np.random.default_rng(0)),
                       np.zeros(3))                                 # below half a bit
    # with errors: the commanded (quantised) burn is what gets dispersed
    both = DispersionOptions(enabled=True, min_impulse_bit_mps=bit, burn_magnitude_sigma=0.02)
    out = np.array([disperse_burn(dv, both, np.random.default_rng(s)) for s in range(500)])
    magnitude_error = np.linalg.norm(out, axis=1) / np.linalg.norm([0.012, 0, 0.001]) - 1
    assert magnitude_error.std() == pytest.approx(0.02, rel=0.15)


def test_same_seed_same_draws_and_robots_have_their_own_streams():
    dv = np.array([0.1, 0.0, -0.05])
    state = np.arange(6.0)

    def draws(options, order):
        disp = Dispersions(options)
        out = {1: [], 2: []}
        for robot_id in order:
            out[robot_id].append(np.r_[disp.execute(robot_id, dv),
                                       disp.estimate(robot_id, state)])
        return {r: np.array(v) for r, v in out.items()}

    a = draws(ISSUE, [1, 2, 1, 2, 1])
    b = draws(ISSUE, [1, 1, 1, 2, 2])                  # another interleaving of robots
    for robot_id in (1, 2):
        assert_array_equal(a[robot_id], b[robot_id])
    assert not np.allclose(a[1][0], a[2][0])
    c = draws(DispersionOptions(**{**ISSUE.as_dict(), "seed": 8}), [1, 2, 1, 2, 1])
    assert not np.allclose(a[1], c[1])
    # published estimates draw from their own stream: they do not shift the robot's GNC
    disp = Dispersions(ISSUE)
    for _ in range(5):
        disp.published_estimate(1, state)
    assert_array_equal(disp.estimate(1, state), Dispersions(ISSUE).estimate(1, state))


def test_disabled_dispersions_change_nothing():
    disp = Dispersions(DispersionOptions(**{**ISSUE.as_dict(), "enabled": False}))
    dv = np.array([0.1, -0.2, 0.3])
    assert_array_equal(disp.execute(1, dv), dv)
    assert_array_equal(disp.estimate(1, np.arange(6.0)), np.arange(6.0))
    assert_array_equal(Dispersions().published_estimate(2, np.ones(6)), np.ones(6))


def test_options_are_validated():
    with pytest.raises(ValueError, match="burn_magnitude_sigma"):
        DispersionOptions(burn_magnitude_sigma=-0.1)
    with pytest.raises(ValueError, match="seed"):
        DispersionOptions(seed=-1)
    with pytest.raises(ValueError, match="enabled"):
        DispersionOptions(enabled="yes")
    with pytest.raises(ValueError, match="unknown keys"):
        DispersionOptions.from_mapping({"enabled": True, "sigma": 1.0})
    assert DispersionOptions.from_mapping(ISSUE.as_dict()) == ISSUE
