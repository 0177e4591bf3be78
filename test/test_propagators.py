"""The propagator interface and its backends (core/propagators; LVLH: x radial out,
y along-track, z normal; SI units). Tolerances measured and documented in
docs/execution.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from truss_assembly.core.dynamics import Orbit, propagate_nonlinear
from truss_assembly.core.propagators import PROPAGATORS, make_propagator

pytest.importorskip("Basilisk")

from truss_assembly.core.propagators.basilisk import (  # noqa: E402
    BasiliskOptions,
    BasiliskPropagator,
    perifocal_to_inertial,
)

PAPER = Orbit(7.2e6, 0.1)                      # = config/cell.yaml
STARTS = {1: np.array([-8.0, -8.0, 0.0, 0.0, 0.0, 0.0]),      # the cell's depots, robot 2
          2: np.array([8.0, -8.0, 0.0, 0.001, -0.002, 0.0]),  # and 3 moving
          3: np.array([0.0, -10.0, 6.0, 0.0, 0.0, 0.001])}


def _fly(prop, t_end, tick=10.0, starts=STARTS, t0=0.0):
    for robot_id, x in starts.items():
        prop.set_state(robot_id, t0, x)
    for t in np.arange(t0 + tick, t_end, tick):
        prop.advance_all(t)
    return np.array([prop.state(r, t_end) for r in starts])


def test_backend_names_and_bad_combinations():
    assert PROPAGATORS == ("stm", "nonlinear", "basilisk")
    with pytest.raises(ValueError, match="one of stm, nonlinear, basilisk"):
        make_propagator("kepler", PAPER)
    with pytest.raises(ValueError, match="need the basilisk"):
        make_propagator("nonlinear", PAPER, j2=True)


@pytest.mark.parametrize("name", PROPAGATORS)
def test_time_only_moves_forward_and_robots_must_exist(name):
    prop = make_propagator(name, PAPER, 100.0)
    prop.set_state(1, 100.0, STARTS[1])
    prop.advance(1, 200.0)
    if name != "stm":                    # the STM keeps its anchor at 100 s
        with pytest.raises(ValueError, match="before"):
            prop.state(1, 150.0)
    with pytest.raises(ValueError, match="before"):
        prop.state(1, 50.0)
    with pytest.raises(ValueError, match="unknown"):
        prop.state(7, 200.0)
    with pytest.raises(ValueError, match="6 finite values"):
        prop.set_state(1, 200.0, [0.0] * 5)


def test_stm_and_nonlinear_backends_wrap_the_dynamics_module():
    t0, t1, dv = 300.0, 1700.0, np.array([0.01, -0.02, 0.005])
    stm = make_propagator("stm", PAPER)
    stm.set_state(1, t0, STARTS[2])
    x_burn = stm.apply_impulse(1, 900.0, dv)
    assert_allclose(x_burn, PAPER.propagate(STARTS[2], t0, 900.0) + np.r_[0, 0, 0, dv],
                    rtol=0, atol=1e-15)
    assert_allclose(stm.state(1, t1), PAPER.propagate(x_burn, 900.0, t1), rtol=0, atol=0)
    nonlinear = make_propagator("nonlinear", PAPER)
    nonlinear.set_state(1, t0, STARTS[2])
    for t in (500.0, 900.0):
        nonlinear.advance(1, t)
    nonlinear.apply_impulse(1, 900.0, dv)
    nonlinear.advance(1, t1)
    truth = propagate_nonlinear(PAPER, STARTS[2], t0, [t1], impulses=[(900.0, dv)])[0]
    assert_allclose(nonlinear.state(1, t1), truth, atol=1e-7)


def test_basilisk_matches_the_nonlinear_backend_without_perturbations():
    """Two orbits (12,160 s) of the paper's orbit, 3 robots, 30 s ticks, an impulse on the
    way: relative states agree to < 2e-6 m and 2e-9 m/s (measured: 4e-7 m, 1e-10 m/s)."""
    t_end = 2 * PAPER.period
    impulse_t, dv = 4321.5, np.array([0.02, -0.01, 0.004])
    props = {}
    for name in ("nonlinear", "basilisk"):
        prop = make_propagator(name, PAPER)
        for robot_id, x in STARTS.items():
            prop.set_state(robot_id, 0.0, x)
        for t in np.r_[np.arange(30.0, impulse_t, 30.0), impulse_t]:
            prop.advance_all(t)
        prop.apply_impulse(2, impulse_t, dv)
        for t in np.arange(impulse_t + 30.0, t_end, 30.0):
            prop.advance_all(t)
        props[name] = np.array([prop.state(r, t_end) for r in STARTS])
    err = props["basilisk"] - props["nonlinear"]
    assert np.abs(err[:, :3]).max() < 2e-6
    assert np.abs(err[:, 3:]).max() < 2e-9
    assert np.linalg.norm(props["nonlinear"][1, :3] - STARTS[2][:3]) > 50.0   # it moved


def test_basilisk_reads_relative_states_in_basilisks_own_hill_frame():
    from Basilisk.utilities import orbitalMotion

    prop = make_propagator("basilisk", PAPER, 0.0, j2=True)
    prop.set_state(1, 0.0, STARTS[2])
    x = prop.state(1, 1234.0)
    r_t, v_t = prop.target_state_inertial()
    rc, vc = prop._inertial(prop._robots[1])
    rho, rho_dot = orbitalMotion.rv2hill(r_t, v_t, rc, vc)
    assert_allclose(x, np.r_[rho, rho_dot], atol=1e-9)


def test_target_starts_on_the_oriented_keplerian_orbit():
    options = BasiliskOptions(inclination_rad=0.3, raan_rad=1.1, arg_periapsis_rad=-0.4)
    prop = BasiliskPropagator(PAPER, 500.0, options=options)
    r_t, v_t = prop.target_state_inertial()
    r_p, v_p = PAPER.target_state_eci(500.0)
    rot = perifocal_to_inertial(options)
    assert_allclose(r_t, rot @ r_p, rtol=1e-12)
    assert_allclose(v_t, rot @ v_p, rtol=1e-12)
    h_hat = np.cross(r_t, v_t) / np.linalg.norm(np.cross(r_t, v_t))
    assert math.acos(h_hat[2]) == pytest.approx(0.3, abs=1e-12)     # the inclination


def test_j2_changes_the_relative_motion_measurably():
    """J2 on against off, two orbits of the paper's orbit at 51.6 deg: the robots end
    1-5 m apart (measured 2.8, 2.4, 0.03 m: the differential J2 acceleration of ~1e-8
    m/s^2 per m of separation, integrated); within one 400 s transfer it stays < 1 cm."""
    t_end = 2 * PAPER.period
    off = _fly(make_propagator("basilisk", PAPER), t_end)
    on = _fly(make_propagator("basilisk", PAPER, j2=True), t_end)
    diff = np.linalg.norm(on[:, :3] - off[:, :3], axis=1)
    assert 1.0 < diff[:2].min() and diff.max() < 5.0
    short_off = _fly(make_propagator("basilisk", PAPER), 400.0)
    short_on = _fly(make_propagator("basilisk", PAPER, j2=True), 400.0)
    assert 1e-5 < np.linalg.norm(short_on[:, :3] - short_off[:, :3], axis=1).max() < 1e-2


def test_differential_drag_matches_the_clohessy_wiltshire_forced_response():
    """Circular orbit at 400 km, robot B = 50 kg/m^2, target B = 100 kg/m^2, starting
    together: the differential drag f = -0.5 rho v^2 (1/B_r - 1/B_t) along-track drives
    y = (f/n^2) (4 (1 - cos nt) - 1.5 (nt)^2), x = (2 f/n^2)(nt - sin nt) (CW). Same
    ballistic coefficients: no relative motion."""
    orbit = Orbit(6778136.3, 0.0)
    options = BasiliskOptions(robot_ballistic_coefficients_kgpm2=(50.0, 100.0))
    prop = make_propagator("basilisk", orbit, 0.0, drag=True, basilisk=options)
    starts = {1: np.zeros(6), 2: np.zeros(6)}
    t_end = orbit.period
    got = _fly(prop, t_end, tick=30.0, starts=starts)
    rho = options.atmosphere_reference_density_kgpm3
    v = math.sqrt(orbit.mu / orbit.a)
    f = -0.5 * rho * v * v * (1 / 50.0 - 1 / 100.0)
    n, nt = orbit.n, orbit.n * t_end
    expected = np.array([2 * f / n**2 * (nt - math.sin(nt)),
                         f / n**2 * (4 * (1 - math.cos(nt)) - 1.5 * nt**2)])
    assert expected[1] > 0.3                      # lower B decays faster: drifts ahead
    assert_allclose(got[0, :2], expected, rtol=0.02)
    assert np.abs(got[1, :3]).max() < 1e-6


def test_basilisk_snapshot_restore_continues_the_same_motion():
    prop = make_propagator("basilisk", PAPER, 0.0, j2=True)
    for robot_id, x in STARTS.items():
        prop.set_state(robot_id, 0.0, x)
    prop.advance_all(1000.0)
    snap = prop.snapshot()
    prop.advance_all(2000.0)
    straight = prop.states(2000.0)
    other = make_propagator("basilisk", PAPER, 0.0, j2=True)
    other.restore(snap)
    assert other.robot_ids == [1, 2, 3]
    other.advance_all(2000.0)
    for robot_id, x in other.states(2000.0).items():
        assert_allclose(x, straight[robot_id], atol=1e-9)
