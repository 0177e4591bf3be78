"""Tests of truss_assembly.core.dynamics (LVLH: x radial out, y along-track, z normal; SI)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from truss_assembly.core.dynamics import MU_EARTH, Orbit, cw_stm

A_LEO = 7.0e6
ECCS = [0.0, 0.1, 0.5, 0.7]


@pytest.mark.parametrize("e", ECCS + [0.9])
def test_kepler_inverse_and_accuracy(e):
    o = Orbit(A_LEO, e)
    t = np.linspace(-3.2 * o.period, 4.7 * o.period, 2001)
    E = o.eccentric_anomaly(t)
    m = np.pi - np.mod(np.pi - o.n * t, 2 * np.pi)
    assert np.max(np.abs(E - e * np.sin(E) - m)) < 1e-12
    nu = o.true_anomaly(t)
    back = o.time_from_true_anomaly(nu, revolution=np.floor(t / o.period).astype(int))
    np.testing.assert_allclose(back, t, rtol=0, atol=1e-9 * o.period)


def test_true_anomaly_shape_and_known_values():
    o = Orbit(A_LEO, 0.3)
    assert o.true_anomaly(np.zeros((2, 3))).shape == (2, 3)
    assert o.true_anomaly(0.0) == 0.0
    np.testing.assert_allclose(o.true_anomaly(o.period / 2), np.pi, atol=1e-12)
    np.testing.assert_allclose(o.time_from_true_anomaly(np.pi / 2, 2),
                               2 * o.period + o.time_from_true_anomaly(np.pi / 2))


@pytest.mark.parametrize("e", ECCS)
def test_stm_identity(e):
    o = Orbit(A_LEO, e)
    t = np.linspace(0, 2 * o.period, 17)
    phi = o.stm(t, t)
    assert phi.shape == (17, 6, 6)
    S = np.diag([1, 1, 1, o.n, o.n, o.n])  # dimensionless: positions / 1 m, vel / (n 1 m)
    phi_s = np.linalg.inv(S) @ phi @ S
    np.testing.assert_allclose(phi_s, np.broadcast_to(np.eye(6), phi.shape), atol=1e-13)


@settings(max_examples=60, deadline=None)
@given(e=st.floats(0.0, 0.9), t0=st.floats(-2e4, 2e4), d1=st.floats(-1e4, 1e4),
       d2=st.floats(-1e4, 1e4))
def test_stm_composition(e, t0, d1, d2):
    o = Orbit(A_LEO, e)
    t1, t2 = t0 + d1, t0 + d1 + d2
    lhs = o.stm(t1, t2) @ o.stm(t0, t1)
    rhs = o.stm(t0, t2)
    # compare in a scaled basis (positions/1 m, velocities/(n * 1 m)) so blocks are O(1)
    S = np.diag([1, 1, 1, o.n, o.n, o.n])
    Si = np.diag(1 / np.diag(S))
    scale = max(1.0, np.abs(Si @ rhs @ S).max())
    np.testing.assert_allclose(Si @ lhs @ S, Si @ rhs @ S, atol=1e-9 * scale)


@pytest.mark.parametrize("a", [6.8e6, 4.2e7])
def test_stm_circular_equals_cw(a):
    o = Orbit(a, 0.0)
    t0 = 1234.5
    t = t0 + np.linspace(-1.5 * o.period, 2.5 * o.period, 101)
    S = np.diag([1, 1, 1, o.n, o.n, o.n])
    Si = np.diag(1 / np.diag(S))
    ya = Si @ o.stm(t0, t) @ S
    cw = Si @ cw_stm(o.n, t - t0) @ S
    np.testing.assert_allclose(ya, cw, atol=1e-9 * np.abs(cw).max())


def test_stm_small_e_tends_to_cw():
    base = Orbit(A_LEO, 0.0)
    dt = np.linspace(0, base.period, 50)
    errs = []
    for e in [1e-2, 1e-3, 1e-4]:
        o = Orbit(A_LEO, e)
        # start at periapsis (t0 = 0); same a, so n identical
        errs.append(np.abs(o.stm(0.0, dt)[..., :3, :] - cw_stm(o.n, dt)[..., :3, :]).max())
    # first order in e
    assert errs[0] > errs[1] > errs[2]
    assert errs[1] / errs[2] == pytest.approx(10, rel=0.2)


def _th_linear_rhs(o):
    """Linearized relative motion in time domain (independent of the YA derivation)."""
    def rhs(t, X):
        x, y, z, vx, vy, vz = X
        nu = o.true_anomaly(t)
        rho = 1 + o.e * np.cos(nu)
        w = o.k2 * rho**2
        wd = -2 * o.k2**2 * o.e * np.sin(nu) * rho**3
        mr3 = o.mu / (o.p / rho) ** 3
        return [vx, vy, vz,
                2 * w * vy + wd * y + w * w * x + 2 * mr3 * x,
                -2 * w * vx - wd * x + w * w * y - mr3 * y,
                -mr3 * z]
    return rhs


@pytest.mark.parametrize("e", [0.05, 0.5, 0.8])
def test_stm_matches_integrated_linear_equations(e):
    from scipy.integrate import solve_ivp
    o = Orbit(A_LEO, e)
    x0 = np.array([100.0, -50.0, 30.0, 0.1, -0.2, 0.05])
    t0, t1 = 300.0, 300.0 + 1.3 * o.period
    sol = solve_ivp(_th_linear_rhs(o), (t0, t1), x0, method="DOP853", rtol=1e-12,
                    atol=1e-10, dense_output=False)
    got = o.propagate(x0, t0, t1)
    scale = np.abs(sol.y[:3, -1]).max()
    np.testing.assert_allclose(got[:3], sol.y[:3, -1], atol=1e-8 * scale)
    np.testing.assert_allclose(got[3:], sol.y[3:, -1], atol=1e-8 * scale * o.n * 10)


def test_propagate_broadcasting():
    o = Orbit(A_LEO, 0.2)
    rng = np.random.default_rng(4)
    x0 = rng.normal(size=(5, 6))
    t = np.linspace(0, 3000, 7)
    one = o.propagate(x0[0], 10.0, t)
    assert one.shape == (7, 6)
    grid = o.propagate(x0[:, None, :], 10.0, t)
    assert grid.shape == (5, 7, 6)
    np.testing.assert_allclose(grid[0], one, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(o.propagate_grid(x0, 10.0, t), grid, rtol=1e-13, atol=1e-13)
    elementwise = o.propagate(x0, 10.0, t[:5])
    for i in range(5):
        np.testing.assert_allclose(elementwise[i], o.stm(10.0, t[i]) @ x0[i], rtol=1e-13,
                                   atol=1e-13)


@settings(max_examples=80, deadline=None)
@given(e=st.floats(0.0, 0.8), t0=st.floats(0, 1e4), dt=st.floats(30.0, 5000.0),
       seed=st.integers(0, 2**31))
def test_two_impulse_lands_on_r1(e, t0, dt, seed):
    o = Orbit(A_LEO, e)
    rng = np.random.default_rng(seed)
    r0, v0, r1 = rng.uniform(-200, 200, (3, 3))
    v0 = v0 * 1e-3
    arc = o.two_impulse(r0, v0, r1, t0, dt)
    if arc.singular:
        assert arc.reason
        assert np.all(np.isnan(arc.v_depart))
        return
    x = o.propagate(np.concatenate([r0, arc.v_depart]), t0, t0 + dt)
    scale = max(np.linalg.norm(r1), np.linalg.norm(r0))
    np.testing.assert_allclose(x[:3], r1, atol=1e-9 * scale)
    np.testing.assert_allclose(x[3:], arc.v_arrive, atol=1e-9 * max(1, np.abs(x[3:]).max()))
    np.testing.assert_allclose(arc.dv_depart, arc.v_depart - v0)


def test_two_impulse_batched_and_singular():
    o = Orbit(A_LEO, 0.0)
    r0 = np.array([[10.0, 0, 0], [0, 20, 5]])
    r1 = np.array([0.0, 50, 0])
    dt = np.array([[o.period / 4], [o.period], [0.0]])     # (3,1) x batch (2,) -> (3,2)
    arc = o.two_impulse(r0, np.zeros(3), r1, 0.0, dt)
    assert arc.v_depart.shape == (3, 2, 3)
    assert arc.singular.tolist() == [[False, False], [True, True], [True, True]]
    assert np.all(np.isnan(arc.v_arrive[1:]))
    assert "Phi12" in arc.reason[1, 0] and "dt == 0" in arc.reason[2, 1]
    # half period: the out-of-plane block of Phi12 vanishes on a circular orbit
    assert o.two_impulse(r0[0], np.zeros(3), r1, 0.0, o.period / 2).singular


@pytest.mark.parametrize("kwargs", [dict(a=7e6, e=1.0), dict(a=7e6, e=1.5), dict(a=-7e6, e=0.1),
                                    dict(a=0.0, e=0.1), dict(a=7e6, e=-0.1),
                                    dict(a=float("nan"), e=0.1), dict(a=7e6, e=float("nan")),
                                    dict(a=7e6, e=0.1, mu=-1.0)])
def test_bad_orbit(kwargs):
    with pytest.raises(ValueError, match="Orbit"):
        Orbit(**kwargs)


def test_bad_states():
    o = Orbit(A_LEO, 0.1, MU_EARTH)
    with pytest.raises(ValueError, match="finite"):
        o.propagate([np.nan, 0, 0, 0, 0, 0], 0.0, 10.0)
    with pytest.raises(ValueError, match="shape"):
        o.propagate([0, 0, 0], 0.0, 10.0)
    with pytest.raises(ValueError, match="finite"):
        o.stm(0.0, np.inf)
    with pytest.raises(ValueError, match="finite"):
        o.two_impulse([0, 0, np.nan], [0, 0, 0], [1, 0, 0], 0.0, 100.0)
    with pytest.raises(AttributeError):
        o.e = 0.5


# ------------------------------------------------------------------ nonlinear truth
from truss_assembly.core.dynamics import (  # noqa: E402
    inertial_to_lvlh,
    lvlh_to_inertial,
    propagate_nonlinear,
)


def _orbit_for(e):
    """Perigee radius 7000 km for every eccentricity (a = r_p / (1 - e))."""
    return Orbit(A_LEO / (1 - e), e)


@pytest.mark.parametrize("e", ECCS)
def test_nonlinear_exact_for_leader_follower(e):
    """A chaser on the target's own orbit, tau seconds ahead: the exact relative state is
    known in closed form (Kepler), at any separation."""
    o = _orbit_for(e)
    tau, t0 = 40.0, 500.0
    t = t0 + np.linspace(0, o.period, 9)
    rt, vt = o.target_state_eci(t)
    rc, vc = o.target_state_eci(t + tau)
    exact = inertial_to_lvlh(np.concatenate([rc - rt, vc - vt], -1), rt, vt)
    got = propagate_nonlinear(o, exact[0], t0, t)
    sep = np.linalg.norm(exact[:, :3], axis=1).max()
    assert sep > 1e5  # hundreds of km: a strongly nonlinear case
    np.testing.assert_allclose(got[:, :3], exact[:, :3], atol=1e-7 * sep)
    np.testing.assert_allclose(got[:, 3:], exact[:, 3:], atol=1e-7 * sep * o.n * 10)


def test_frame_roundtrip():
    o = Orbit(A_LEO, 0.4)
    rng = np.random.default_rng(0)
    t = rng.uniform(0, o.period, 20)
    rt, vt = o.target_state_eci(t)
    x = rng.normal(size=(20, 6))
    np.testing.assert_allclose(inertial_to_lvlh(lvlh_to_inertial(x, rt, vt), rt, vt), x,
                               atol=1e-12)
    # the LVLH rotation rate is the anomaly rate
    from truss_assembly.core.dynamics import lvlh_basis
    R, w = lvlh_basis(rt, vt)
    np.testing.assert_allclose(w, o.anomaly_rate(t), rtol=1e-12)
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-14)


def _periodic_state(o, t0, sep, seed):
    """A drift-free relative state whose linear orbit has max separation ``sep`` (m)."""
    rng = np.random.default_rng(seed)
    x0 = o.drift_free(np.concatenate([rng.normal(size=3), rng.normal(size=3) * o.n]), t0)
    t = t0 + np.linspace(0, o.period, 400)
    return x0 * sep / np.linalg.norm(o.propagate(x0, t0, t)[:, :3], axis=1).max()


def _ya_vs_truth(o, x0, t0, t):
    xn = propagate_nonlinear(o, x0, t0, t)
    xl = o.propagate(x0, t0, t)
    sep = np.linalg.norm(xn[:, :3], axis=1).max()
    return np.linalg.norm(xn[:, :3] - xl[:, :3], axis=1).max() / sep


@pytest.mark.parametrize("e", ECCS)
def test_ya_matches_truth_at_100m(e):
    o = _orbit_for(e)
    t0 = 0.3 * o.period
    t = t0 + np.linspace(0, o.period, 61)
    for seed in range(3):
        x0 = _periodic_state(o, t0, 100.0, seed)
        assert _ya_vs_truth(o, x0, t0, t) < 1e-3


@pytest.mark.parametrize("e", ECCS)
def test_ya_error_grows_linearly_with_separation(e):
    """Linearization theory: the neglected terms are O(|r|^2 / R), so the absolute error
    grows quadratically and the relative error linearly with separation. At 10 km it is
    ~100x the 100 m value (shown, not hidden)."""
    o = _orbit_for(e)
    t0 = 0.0
    t = np.linspace(0, o.period, 61)
    rel = {s: _ya_vs_truth(o, _periodic_state(o, t0, s, 7), t0, t) for s in (100.0, 1e3, 1e4)}
    assert 3.0 < rel[1e3] / rel[100.0] < 30.0
    assert 30.0 < rel[1e4] / rel[100.0] < 300.0
    assert rel[1e4] > 1e-3  # at 10 km the linear model visibly degrades (> 0.1 %)


def test_drift_free_is_periodic():
    o = Orbit(A_LEO, 0.6)
    rng = np.random.default_rng(2)
    x0 = o.drift_free(rng.normal(size=(4, 6)) * [1, 1, 1, o.n, o.n, o.n], 123.0)
    np.testing.assert_allclose(o.mode_amplitudes(x0, 123.0)[:, 3], 0, atol=1e-12)
    x1 = o.propagate(x0, 123.0, 123.0 + 2 * o.period)
    np.testing.assert_allclose(x1, x0, atol=1e-10)


@pytest.mark.parametrize("e", [0.0, 0.5])
def test_nonlinear_impulses(e):
    """Impulses in LVLH applied at their times; states right-continuous; at 1 m the
    linear model with the same impulses agrees to ~1e-5 of the separation."""
    o = _orbit_for(e)
    t0 = 100.0
    x0 = np.array([1.0, -0.5, 0.2, 0.0, 0.0, 0.0])
    imps = [(400.0, np.array([1e-3, -5e-4, 2e-4])), (900.0, np.array([0.0, 1e-3, 0.0]))]
    t = np.array([100.0, 300.0, 400.0, 650.0, 900.0, 1500.0])
    xn = propagate_nonlinear(o, x0, t0, t, impulses=imps)
    # linear reference with the same impulses
    x, tc = x0.copy(), t0
    for ti, dv in imps:
        x = o.propagate(x, tc, ti)
        x[3:] += dv
        tc = ti
    lin = np.array([o.propagate(x0, t0, 300.0),
                    o.propagate(x0, t0, 400.0) + np.r_[0, 0, 0, imps[0][1]]])
    np.testing.assert_allclose(xn[1:3], lin, atol=1e-6)
    np.testing.assert_allclose(xn[5], o.propagate(x, tc, 1500.0), atol=2e-5)
    assert xn[2, 3] - o.propagate(x0, t0, 400.0)[3] == pytest.approx(1e-3, abs=1e-9)
    no = propagate_nonlinear(o, x0, t0, t)
    np.testing.assert_allclose(no[:2], xn[:2], atol=1e-12)


def test_nonlinear_bad_arguments():
    o = Orbit(A_LEO, 0.1)
    x0 = np.zeros(6)
    with pytest.raises(ValueError, match="ascending"):
        propagate_nonlinear(o, x0, 0.0, [10.0, 5.0])
    with pytest.raises(ValueError, match="before t0"):
        propagate_nonlinear(o, x0, 10.0, [20.0], impulses=[(5.0, [0, 0, 0])])
    with pytest.raises(ValueError, match="finite"):
        propagate_nonlinear(o, [np.nan] * 6, 0.0, [1.0])
    with pytest.raises(ValueError, match="dv"):
        propagate_nonlinear(o, x0, 0.0, [1.0], impulses=[(0.5, [0, 0])])
    assert propagate_nonlinear(o, x0, 0.0, 5.0).shape == (1, 6)


@settings(max_examples=100, deadline=None)
@given(e=st.floats(0.0, 0.9), t=st.floats(-1e6, 1e6))
def test_scalar_and_batched_paths_agree(e, t):
    o = Orbit(A_LEO, e)
    ts = np.array([t, t + 1.0])
    assert abs(float(o.true_anomaly(t)) - o.true_anomaly(ts)[0]) < 1e-12
    np.testing.assert_allclose(o.stm(37.0, t), o.stm(np.array([37.0, 1.0]), ts)[0],
                               rtol=1e-12, atol=1e-12 * np.abs(o.stm(37.0, t)).max())
