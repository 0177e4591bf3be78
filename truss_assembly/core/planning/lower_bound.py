"""Certified LP lower bound on the impulsive Delta V of a transfer, and the planner's
reachability pre-check.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); states
``[x, y, z, vx, vy, vz]`` in m, m/s; times in s since the target's periapsis; Delta V as
``sum_i |dv_i|_1`` (m/s, the measure of J, eq. 15). The floor holds for any impulse times
and any number of impulses, with or without keep-outs (weak LP duality). Not in the
paper: the planner uses it to reject unreachable requests and to stop refining. See
docs/planning.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from truss_assembly.core.planning.lp import solve_lp

__all__ = ["LowerBound", "delta_v_lower_bound", "lower_bound_from_w",
           "lower_bound_convergence", "reachable_within"]


@dataclass(frozen=True)
class LowerBound:
    """value: certified floor on sum |dv|_1 (m/s) at flight time T; grid_value: the LP
    optimum with impulses restricted to the n-point grid (an achievable Delta V, >= the
    continuous optimum); n_grid; scale: certified max |W^T lam|_inf (>= 1 means the grid
    dual was shrunk); lam (6,): the dual certificate."""

    value: float
    grid_value: float
    n_grid: int
    scale: float
    lam: np.ndarray


def _w_matrices(orbit, t0: float, T: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Impulse times tau (n,) evenly in [t0, t0 + T] (s) and W(tau) = Phi(t_f, tau) [0; I]
    (n, 6, 3): the change of the final state per unit impulse at tau."""
    tau = t0 + T * np.linspace(0.0, 1.0, n)
    phi = orbit.stm(tau, np.full_like(tau, t0 + T))          # Phi(t_f, tau)
    return tau, phi[:, :, 3:]                                 # (n, 6, 3)


def delta_v_lower_bound(orbit, start, goal, t0: float, T: float,
                        n_grid: int = 240) -> LowerBound:
    """Certified lower bound on sum |dv|_1 (m/s) of *any* impulsive transfer from ``start``
    (6, at t0 s) to ``goal`` (6, at t0 + T) -- m, m/s, LVLH -- under the linearized motion
    (eq. 8): ``x_f = Phi(t_f, t0) x0 + sum_i W(tau_i) u_i`` with ``W(tau) = Phi(t_f, tau)
    [0; I]``. ``n_grid`` impulse times for the LP, certified on a 4x finer grid
    (:func:`lower_bound_from_w`)."""
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    if T <= 0:
        same = np.allclose(start[:3], goal[:3])
        v = float(np.abs(goal[3:] - start[3:]).sum()) if same else math.inf
        return LowerBound(v, v, 1, 1.0, np.zeros(6))
    n = max(int(n_grid), 2)
    b = goal - orbit.stm(t0, t0 + T) @ start
    nf = 4 * (n - 1) + 1
    _, Wf = _w_matrices(orbit, t0, T, nf)
    return lower_bound_from_w(Wf[::4], Wf, T / (nf - 1), b)


def lower_bound_from_w(W_lp: np.ndarray, W_cert: np.ndarray, h_cert: float,
                       b: np.ndarray) -> LowerBound:
    """The bound from impulse-response matrices: ``W_lp`` (n,6,3) at the LP's impulse
    times, ``W_cert`` (m,6,3) on a grid of step ``h_cert`` (s) covering [t0, t0+T] that
    contains them, ``b`` (6,) the state change to produce (x_f - Phi(t_f, t0) x0).

    The least ``sum |u_i|_1`` with ``sum W(tau_i) u_i = b`` is a semi-infinite LP whose
    dual is ``max b.lam s.t. |W(tau)^T lam|_inf <= 1`` for all tau: by weak duality any
    lam with ``max_tau |W(tau)^T lam|_inf <= s`` certifies ``Delta V >= b.lam / s`` for
    every impulse schedule of flight time T. Solves the primal grid LP (6 equality rows;
    HiGHS dual simplex), reads lam from its equality marginals and certifies it between
    the grid points: ``g(tau) = W(tau)^T lam`` on ``W_cert``, |g''| bounded by twice its
    largest second difference (g is smooth on the scale of the orbital period, far
    coarser than the step) and ``s = max|g| + |g''|_max h^2 / 8``. The grid optimum (also
    returned) is an achievable Delta V; the two meet as the grid refines."""
    n = len(W_lp)
    if not np.any(np.abs(b) > 1e-14):
        return LowerBound(0.0, 0.0, n, 1.0, np.zeros(6))
    A = W_lp.transpose(1, 0, 2).reshape(6, 3 * n)
    # scale position rows so the LP is well conditioned (T-sized entries)
    row_scale = np.concatenate([np.full(3, 1.0 / max(np.abs(A[:3]).max(), 1e-12)),
                                np.ones(3)])
    A_s = A * row_scale[:, None]
    res = solve_lp(np.ones(6 * n), A_eq=np.hstack([A_s, -A_s]), b_eq=b * row_scale,
                   dual_simplex=True)
    if not res.ok:                                            # pragma: no cover
        return LowerBound(0.0, math.inf, n, 1.0, np.zeros(6))
    lam = res.eq_duals * row_scale                            # the dual certificate
    grid_value = float(res.fun)
    g = np.einsum("nij,i->nj", W_cert, lam)                   # g(tau) = W^T lam (m, 3)
    if len(g) >= 3:
        # between samples a function with |g''| <= M exceeds the larger endpoint by at
        # most M h^2 / 8; M = twice the largest second difference / h^2
        curv = 2.0 * np.abs(g[2:] - 2.0 * g[1:-1] + g[:-2]).max()
        s = float(np.abs(g).max() + curv / 8.0)              # certified max |g|_inf
    else:
        slope = np.abs(np.diff(g, axis=0)).max() if len(g) > 1 else 0.0
        s = float(np.abs(g).max() + slope)
    value = max(0.0, float(b @ lam)) / max(1.0, s)
    return LowerBound(min(value, grid_value), grid_value, n, s, lam)


def lower_bound_convergence(orbit, start, goal, t0: float, T: float,
                            grids=(8, 16, 32, 64, 128, 256, 512)) -> list[LowerBound]:
    """The bound and the grid optimum for refining grids: they close on the continuous
    optimum from below and above."""
    return [delta_v_lower_bound(orbit, start, goal, t0, T, n) for n in grids]


def reachable_within(orbit, start, goal, t0: float, options, n_times: int = 4,
                     n_grid: int = 48, grid=None) -> bool:
    """Pre-check: False when, at every one of ``n_times`` flight times evenly spread in
    (0, T_max], even the Delta V floor exceeds what ``max_impulses`` impulses of
    ``delta_v_max`` can deliver (``max_impulses * sqrt(3) * delta_v_max`` in the 1-norm),
    by a 20 % margin (the test runs at sampled T only). A two-impulse transfer within
    eq. 12 at one of 16 flight times proves reachability without any LP. With the
    request's :class:`~truss_assembly.core.planning.PlanGrid` ``grid`` (starting at t0)
    those 16 arcs come from its STM table (flight times rounded to its steps) instead of
    new Kepler solves."""
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    probe_times = np.linspace(options.t_edge_min_s, options.t_max_s, 16)        # s
    if grid is not None:
        steps = np.unique(np.clip(np.round(probe_times / grid.dt).astype(int), 1, grid.n_steps))
        n = len(steps)
        v_depart, v_arrive, singular = grid.explicit_equation(
            np.zeros(n, int), steps, np.broadcast_to(start[:3], (n, 3)),
            np.broadcast_to(start[3:], (n, 3)), goal[:3])
        dv_dep, dv_arr = v_depart - start[3:], goal[3:] - v_arrive
    else:
        arc = orbit.two_impulse(start[:3], start[3:], goal[:3], t0, probe_times)
        singular, dv_dep, dv_arr = arc.singular, arc.dv_depart, arc.dv_arrive_to(goal[3:])
    with np.errstate(invalid="ignore"):
        ok = (~singular
              & (np.linalg.norm(dv_dep, axis=-1) <= options.delta_v_max_mps)
              & (np.linalg.norm(dv_arr, axis=-1) <= options.delta_v_max_mps))
    if np.any(ok):
        return True
    cap = options.max_impulses * math.sqrt(3.0) * options.delta_v_max_mps
    floor_times = options.t_max_s * np.arange(1, n_times + 1) / n_times
    for T in floor_times:
        if T < options.t_edge_min_s:
            continue
        if delta_v_lower_bound(orbit, start, goal, t0, float(T), n_grid).value <= 1.2 * cap:
            return True
    return False
