"""LP lower bound on the impulsive Delta V of a transfer, and LP/SCP refinement of plans.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); states
``[x, y, z, vx, vy, vz]`` in m, m/s; times in s since the target's periapsis; impulses in
m/s; Delta V measured as ``sum_i |dv_i|_1`` (axis-aligned thrusters, the measure of the
paper's cost J, eq. 15).

Lower bound. For boundary states x0 (at t0) and x_f (at t_f = t0 + T) and impulses u_i at
any times tau_i in [t0, t_f] under the linearized relative motion (eq. 8),

    x_f = Phi(t_f, t0) x0 + sum_i W(tau_i) u_i,      W(tau) = Phi(t_f, tau) [0; I]   (6x3)

so the least ``sum |u_i|_1`` is the semi-infinite LP  min sum |u_i|_1  s.t.  sum W(tau_i)
u_i = b = x_f - Phi(t_f, t0) x0. Its dual is  max b.lam  s.t.  |W(tau)^T lam|_inf <= 1 for
all tau in [t0, t_f]. By weak duality *any* lam with ``max_tau |W(tau)^T lam|_inf <= s``
certifies ``Delta V >= b.lam / s`` for every impulse schedule with flight time T -- with
or without keep-outs, any number of impulses. :func:`delta_v_lower_bound` solves the dual
on a grid of n impulse times with scipy's HiGHS (as the primal with its 6
equality rows; lam = the equality marginals), then certifies it between grid points: it
evaluates ``g(tau) = W(tau)^T lam`` on a finer grid of step h, bounds |g''| by twice the
largest second difference there (g is smooth on the scale of the orbital period, far
coarser than h) and takes ``s = max|g| + |g''|_max h^2 / 8`` (a function cannot exceed the
larger end of an interval by more than that). The grid primal value
(= the grid dual optimum, also returned) is the least Delta V with impulses restricted to
the grid -- an upper bound of the continuous optimum; the two meet as the grid refines
(:func:`lower_bound_convergence`).

Refinement (:func:`refine_plan`): with the flight time fixed, impulses on a grid of times
(the plan's own burn times plus ``refine_impulses`` evenly spread ones) are optimised by an
LP: min sum |u|_1 s.t. the boundary states, ``|u_i|_1 <= delta_v_max`` (inside the
Euclidean ball of eq. 12), and every keep-out near the current path replaced by the
half-space tangent to it at the current path point (sphere: normal from its centre;
capsule: from the nearest point of the strut; moving sphere: from its centre at that
time). Each half-space lies entirely outside its keep-out, so the constraints are a
conservative convexification (sequential convex programming: re-linearised around each
accepted plan). Every LP solution is re-verified with the planner's exact check
(:meth:`PlanGrid.verify`: samples every dt with the conservative pad, plumes of all burns);
violations add constraints (collision samples) or forbid burn times (plume) and the LP is
solved again, falling back to blends with the current plan (convex: boundary states and
half-spaces still hold). Only verified, cheaper plans replace the current one, so the
result is never worse and never infeasible.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

try:  # HiGHS as bundled with scipy, called directly (scipy.optimize.linprog's wrapper
    # costs ~1.5 ms per call in Python bookkeeping, more than these small LPs take)
    from scipy.optimize._highspy import _core as _highs
except ImportError:  # pragma: no cover - other scipy layouts: linprog is used
    _highs = None

__all__ = ["LPSolution", "solve_lp", "LowerBound", "delta_v_lower_bound", "lower_bound_from_w",
           "lower_bound_convergence", "reachable_within", "refine_plan"]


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


@dataclass(frozen=True)
class LPSolution:
    """ok: an optimum was found; x (n,), fun (objective), eq_duals (m_eq,): the equality
    rows' marginals (d fun / d b_eq, scipy's ``eqlin.marginals`` convention)."""

    ok: bool
    x: np.ndarray | None = None
    fun: float = math.inf
    eq_duals: np.ndarray | None = None


_SOLVERS = threading.local()


def _solver(dual_simplex: bool, time_limit: float):
    """This thread's HiGHS instance (creating one costs ~0.1 ms, a tenth of a refinement
    LP), emptied of the previous model and solution (no warm start: every LP is solved
    from scratch, as by a new instance), with this call's options."""
    h = getattr(_SOLVERS, "highs", None)
    if h is None:
        h = _highs._Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", "off")
        h.setOptionValue("simplex_strategy", 1)                # dual simplex, as linprog
        # no HiGHS scaling: these LPs are small and well scaled already (unit L1 rows,
        # STM rows of entries <= ~T, the floor's rows normalised by lower_bound_from_w);
        # equilibrating them cost ~15 % of a refinement (the same plans at every Table 7
        # step; one cell transfer of 60 moves by 1e-9 m/s)
        h.setOptionValue("simplex_scale_strategy", 0)
        # one thread: this serial dual simplex uses no more, and with the default (0 =
        # automatic) every run() asks the OS for the CPU count again (an open/read/close
        # of /sys/devices/system/cpu/online per LP, seen with strace and py-spy)
        h.setOptionValue("threads", 1)
        _SOLVERS.highs = h
    else:
        h.clearModel()
    h.setOptionValue("solver", "simplex" if dual_simplex else "choose")
    # HiGHS compares time_limit with the instance's run clock, which adds up the time of
    # every run() since the instance was made (clearModel does not reset it; scipy's
    # binding has no zeroAllClocks): the limit of this LP is therefore set past the clock
    # as it stands. (Before: once a thread's LPs had taken time_limit in all -- about 1 s
    # of them in a Monte Carlo process, or a planner node's time budget -- every LP
    # stopped at once, and refinements silently stopped improving plans.)
    h.setOptionValue("time_limit", h.getRunTime() + float(max(time_limit, 1e-3))
                     if math.isfinite(time_limit) else math.inf)
    return h


def solve_lp(c, A_ub=None, b_ub=None, A_eq=None, b_eq=None, time_limit: float = math.inf,
             dual_simplex: bool = False, use_linprog: bool = False) -> LPSolution:
    """min c.x s.t. A_ub x <= b_ub, A_eq x = b_eq, x >= 0 (dense matrices), with HiGHS,
    presolve off, no scaling. Calls scipy's bundled HiGHS directly (same solver, the same
    optimum as ``scipy.optimize.linprog(method="highs")``, without its per-call overhead); falls
    back to ``linprog`` when that module is unavailable or ``use_linprog``."""
    c = np.asarray(c, float)
    n = len(c)
    blocks, lo, hi = [], [], []
    m_ub = 0
    if A_ub is not None and len(A_ub):
        A_ub = np.asarray(A_ub, float).reshape(-1, n)
        m_ub = len(A_ub)
        blocks.append(A_ub)
        lo.append(np.full(m_ub, -np.inf))
        hi.append(np.asarray(b_ub, float))
    m_eq = 0
    if A_eq is not None and len(A_eq):
        A_eq = np.asarray(A_eq, float).reshape(-1, n)
        m_eq = len(A_eq)
        blocks.append(A_eq)
        lo.append(np.asarray(b_eq, float))
        hi.append(np.asarray(b_eq, float))
    if _highs is None or use_linprog:
        opts = {"presolve": False}
        if math.isfinite(time_limit):
            opts["time_limit"] = float(max(time_limit, 1e-3))
        res = linprog(c, A_ub=A_ub if m_ub else None, b_ub=b_ub if m_ub else None,
                      A_eq=A_eq if m_eq else None, b_eq=b_eq if m_eq else None,
                      bounds=(0, None), method="highs-ds" if dual_simplex else "highs",
                      options=opts)
        if res.status != 0:
            return LPSolution(False)
        duals = np.asarray(res.eqlin.marginals) if m_eq else np.zeros(0)
        return LPSolution(True, np.asarray(res.x), float(res.fun), duals)
    A = np.concatenate(blocks) if blocks else np.zeros((0, n))
    inf = _highs.kHighsInf
    # CSC, column by column: the non-zeros of A^T in row-major order
    At = np.ascontiguousarray(A.T)
    mask = At != 0
    nz = np.flatnonzero(mask)
    start = np.zeros(n + 1, np.int32)
    np.cumsum(mask.sum(axis=1), out=start[1:])
    row = nz % max(len(A), 1)
    rl = np.concatenate(lo) if lo else np.zeros(0)
    ru = np.concatenate(hi) if hi else np.zeros(0)
    h = _solver(dual_simplex, time_limit)
    # the array form of passModel: numpy buffers straight into HiGHS (assigning a HighsLp's
    # vector fields converts element by element, ~3 ms for the 20 k non-zeros of a
    # refinement LP); integrality all continuous (0)
    status = h.passModel(
        n, len(A), len(row), int(_highs.MatrixFormat.kColwise),
        int(_highs.ObjSense.kMinimize), 0.0, np.ascontiguousarray(c), np.zeros(n),
        np.full(n, inf), np.where(np.isfinite(rl), rl, -inf),
        np.where(np.isfinite(ru), ru, inf), start, row.astype(np.int32),
        At.ravel()[nz], np.zeros(n, np.int32))
    if status == _highs.HighsStatus.kError:                  # (kWarning: e.g. tiny entries)
        return LPSolution(False)
    h.run()
    if h.getModelStatus() != _highs.HighsModelStatus.kOptimal:
        return LPSolution(False)
    sol = h.getSolution()
    return LPSolution(True, np.array(sol.col_value), float(h.getInfo().objective_function_value),
                      np.array(sol.row_dual)[m_ub:])


def _w_matrices(orbit, t0: float, T: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    tau = t0 + T * np.linspace(0.0, 1.0, n)
    phi = orbit.stm(tau, np.full_like(tau, t0 + T))          # Phi(t_f, tau)
    return tau, phi[:, :, 3:]                                 # (n, 6, 3)


def delta_v_lower_bound(orbit, start, goal, t0: float, T: float,
                        n_grid: int = 240) -> LowerBound:
    """Certified lower bound on sum |dv|_1 (m/s) of *any* impulsive transfer from ``start``
    (6, at t0 s) to ``goal`` (6, at t0 + T) -- m, m/s, LVLH -- under the linearized motion
    (module doc). ``n_grid`` impulse times for the LP, certified on a 4x finer grid."""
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
    contains them, ``b`` (6,) the state change to produce. Solves the primal grid LP
    (6 equality rows; HiGHS dual simplex), reads the dual ``lam`` from its equality
    marginals and certifies it on ``W_cert`` (module doc)."""
    n = len(W_lp)
    if not np.any(np.abs(b) > 1e-14):
        return LowerBound(0.0, 0.0, n, 1.0, np.zeros(6))
    A = W_lp.transpose(1, 0, 2).reshape(6, 3 * n)
    # scale position rows so the LP is well conditioned (T-sized entries)
    rs = np.concatenate([np.full(3, 1.0 / max(np.abs(A[:3]).max(), 1e-12)), np.ones(3)])
    A_s = A * rs[:, None]
    res = solve_lp(np.ones(6 * n), A_eq=np.hstack([A_s, -A_s]), b_eq=b * rs,
                   dual_simplex=True)
    if not res.ok:                                            # pragma: no cover
        return LowerBound(0.0, math.inf, n, 1.0, np.zeros(6))
    lam = res.eq_duals * rs
    grid_value = float(res.fun)
    g = np.einsum("nij,i->nj", W_cert, lam)                   # (m, 3)
    if len(g) >= 3:
        # between samples a function with |g''| <= M exceeds the larger endpoint by at
        # most M h^2 / 8; M = twice the largest second difference / h^2
        curv = 2.0 * np.abs(g[2:] - 2.0 * g[1:-1] + g[:-2]).max()
        s = float(np.abs(g).max() + curv / 8.0)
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
    Tq = np.linspace(options.t_edge_min_s, options.t_max_s, 16)
    if grid is not None:
        steps = np.unique(np.clip(np.round(Tq / grid.dt).astype(int), 1, grid.n_steps))
        n = len(steps)
        vd, va, singular = grid.explicit_equation(np.zeros(n, int), steps,
                                                  np.broadcast_to(start[:3], (n, 3)),
                                                  np.broadcast_to(start[3:], (n, 3)), goal[:3])
        dv_dep, dv_arr = vd - start[3:], goal[3:] - va
    else:
        arc = orbit.two_impulse(start[:3], start[3:], goal[:3], t0, Tq)
        singular, dv_dep, dv_arr = arc.singular, arc.dv_depart, arc.dv_arrive_to(goal[3:])
    with np.errstate(invalid="ignore"):
        ok = (~singular
              & (np.linalg.norm(dv_dep, axis=-1) <= options.delta_v_max_mps)
              & (np.linalg.norm(dv_arr, axis=-1) <= options.delta_v_max_mps))
    if np.any(ok):
        return True
    cap = options.max_impulses * math.sqrt(3.0) * options.delta_v_max_mps
    Ts = options.t_max_s * np.arange(1, n_times + 1) / n_times
    for T in Ts:
        if T < options.t_edge_min_s:
            continue
        if delta_v_lower_bound(orbit, start, goal, t0, float(T), n_grid).value <= 1.2 * cap:
            return True
    return False


# ------------------------------------------------------------------------- refinement
def _lp_rows(grid, x0, lin_states, samples, j_end, pad_extra, act, per_sample=3):
    """Half-space rows (normals (R,3), anchors q (R,3), radius (R,), sample index (R,))
    for every keep-out within ``act`` (m, per sample (S,)) of the linearisation path."""
    ko = grid.keepouts
    act = np.asarray(act, float)[:, None]
    rs = lin_states[samples, :3]                              # (S,3)
    normals, anchors, radii, where = [], [], [], []
    r_base = grid.r_req + pad_extra

    clears = []

    def add(mask, n, q, rad, d):
        if np.any(mask):
            normals.append(n[mask])
            anchors.append(q[mask])
            radii.append(rad[mask])
            clears.append((d - rad)[mask])
            where.append(np.broadcast_to(samples[:, None], mask.shape)[mask])

    if len(ko.sphere_radii):
        diff = rs[:, None, :] - ko.sphere_centers               # (S,K,3)
        d = np.linalg.norm(diff, axis=-1)
        n = diff / np.maximum(d, 1e-9)[..., None]
        q = np.broadcast_to(ko.sphere_centers, diff.shape)
        rad = np.broadcast_to(ko.sphere_radii + r_base, d.shape)
        add(d - ko.sphere_radii < act, n, q, rad, d)
    if len(ko.capsule_radii):
        ab = ko.capsule_b - ko.capsule_a
        den = np.maximum(np.einsum("ci,ci->c", ab, ab), 1e-12)
        sgm = np.clip(np.einsum("sci,ci->sc", rs[:, None, :] - ko.capsule_a, ab) / den, 0, 1)
        q = ko.capsule_a + sgm[..., None] * ab                  # (S,C,3)
        diff = rs[:, None, :] - q
        d = np.linalg.norm(diff, axis=-1)
        n = diff / np.maximum(d, 1e-9)[..., None]
        rad = np.broadcast_to(ko.capsule_radii + r_base, d.shape)
        add(d - ko.capsule_radii < act, n, q, rad, d)
    if len(grid.grid.moving_radii):
        q = grid.grid.moving_centers[samples]                   # (S,M,3)
        diff = rs[:, None, :] - q
        d = np.linalg.norm(diff, axis=-1)
        n = diff / np.maximum(d, 1e-9)[..., None]
        rad = np.broadcast_to(grid.grid.moving_radii + r_base, d.shape)
        add(d - grid.grid.moving_radii < act, n, q, rad, d)
    if not normals:
        return None
    nrm, anc, rad, whr, clr = (np.concatenate(x) for x in (normals, anchors, radii, where,
                                                             clears))
    # at most `per_sample` rows per sample: its nearest keep-outs (verification adds more)
    order = np.lexsort((clr, whr))
    whr_s = whr[order]
    first = np.searchsorted(whr_s, whr_s, side="left")
    keep = order[np.arange(len(order)) - first < per_sample]
    return nrm[keep], anc[keep], rad[keep], whr[keep]


def _solve_lp(grid, x0, goal, imp, j_end, lin_states, samples, pad_extra, act,
              time_limit=math.inf):
    """One refinement LP on impulse indices ``imp``; returns impulses (n,3) or None."""
    o = grid.options
    n = len(imp)
    B = grid.GinvB[imp]                                       # (n,6,3)
    E = B.transpose(1, 0, 2).reshape(6, 3 * n)
    b_eq = grid.Ginv[j_end] @ goal - x0
    A_eq = np.hstack([E, -E])
    # |u_i|_1 <= delta_v_max
    L1 = np.zeros((n, 6 * n))
    burn, col = np.repeat(np.arange(n), 3), np.arange(3 * n)
    L1[burn, col] = 1.0                                       # u+ of burn i
    L1[burn, 3 * n + col] = 1.0                               # u- of burn i
    A_ub = [L1]
    b_ub = [np.full(n, o.delta_v_max_mps)]
    rows = _lp_rows(grid, x0, lin_states, samples, j_end, pad_extra, act) \
        if not grid.keepouts.empty else None
    if rows is not None:
        nrm, q, rad, s = rows
        Hn = np.einsum("ri,rij->rj", nrm, grid.G[s][:, :3, :])   # (R,6)
        coef = (Hn @ E).reshape(len(s), n, 3)                    # Hn B_i for every burn i
        coef *= (imp[None, :] <= s[:, None])[..., None]
        coef = coef.reshape(len(s), 3 * n)
        rhs = Hn @ x0 - np.einsum("ri,ri->r", nrm, q) - rad
        A_ub.append(np.hstack([-coef, coef]))
        b_ub.append(rhs)
    res = solve_lp(np.ones(6 * n), A_ub=np.vstack(A_ub), b_ub=np.concatenate(b_ub),
                   A_eq=A_eq, b_eq=b_eq, time_limit=time_limit)
    if not res.ok:
        return None
    u = res.x[:3 * n] - res.x[3 * n:]
    return u.reshape(n, 3)


def _compact(idx, dvs, tol=1e-10):
    keep = np.abs(dvs).sum(axis=1) > tol
    return idx[keep], dvs[keep]


def refine_plan(grid, x0, goal, idx, dvs, j_end, ver, deadline=math.inf):
    """Lower the Delta V of a verified plan at fixed flight time (module doc).

    ``grid`` a :class:`~truss_assembly.core.planning.PlanGrid`; ``idx``/``dvs`` the plan's
    burn grid indices and impulses (m/s); ``ver`` its verification. Returns ``(idx, dvs,
    verification, accepted_steps)`` -- the input plan if nothing better verifies.
    """
    o = grid.options
    x0 = np.asarray(x0, float)
    goal = np.asarray(goal, float)
    cur_idx, cur_dvs, cur_ver = np.asarray(idx, int), np.asarray(dvs, float), ver
    cur_dv = float(np.abs(cur_dvs).sum())
    base = np.unique(np.round(np.linspace(0, j_end, o.refine_impulses)).astype(int))
    h = max(1, int(round(o.refine_sample_step_s / grid.dt)))
    coarse = np.unique(np.concatenate([np.arange(0, j_end + 1, h), [j_end]]))
    forbidden: set[int] = set()
    extra: set[int] = set()
    # the states the verification checked (a hand-made Verification may carry none)
    lin_states = (ver.states if ver.states is not None
                  else grid.plan_states(x0, cur_idx, cur_dvs, j_end))
    accepted = 0
    for _ in range(o.refine_rounds):
        if time.perf_counter() > deadline:
            break
        imp = np.array(sorted((set(base.tolist()) | set(cur_idx.tolist())) - forbidden), int)
        if len(imp) == 0 or imp[-1] != j_end and j_end in forbidden:
            break
        vmax = float(np.linalg.norm(lin_states[:, 3:], axis=1).max())
        pad_extra = (1.5 * vmax + 0.02) * (h + 1) * grid.dt / 2.0
        samples = np.array(sorted(set(coarse.tolist()) | extra), int)
        # keep-outs near the path everywhere; every keep-out at samples that violated
        act = np.where(np.isin(samples, list(extra)), np.inf, o.refine_active_m + pad_extra)
        u = _solve_lp(grid, x0, goal, imp, j_end, lin_states, samples, pad_extra, act,
                      time_limit=deadline - time.perf_counter())
        if u is None:
            break
        new_idx, new_dvs = _compact(imp, u)
        new_dv = float(np.abs(new_dvs).sum())
        if new_dv >= cur_dv * (1 - 1e-6):
            break
        new_ver = grid.verify(x0, goal, new_idx, new_dvs, j_end, goal_tol_m=1e-5,
                              goal_tol_mps=1e-7)
        if new_ver.feasible:
            gain = (cur_dv - new_dv) / max(cur_dv, 1e-12)
            cur_idx, cur_dvs, cur_ver, cur_dv = new_idx, new_dvs, new_ver, new_dv
            lin_states = new_ver.states             # (= plan_states of the new plan)
            accepted += 1
            if gain < 0.005:
                break
            continue
        # infeasible: learn from the violation, try blends with the current plan
        if not new_ver.plume_free:
            forbidden |= {int(new_idx[b]) for b in new_ver.bad_burns}
        if not new_ver.collision_free:
            extra |= set(int(s) for s in new_ver.bad_samples)
        for alpha in (0.5, 0.25):
            all_idx = np.union1d(cur_idx, new_idx)
            bl = np.zeros((len(all_idx), 3))
            bl[np.searchsorted(all_idx, cur_idx)] += (1 - alpha) * cur_dvs
            bl[np.searchsorted(all_idx, new_idx)] += alpha * new_dvs
            b_idx, b_dvs = _compact(all_idx, bl)
            b_dv = float(np.abs(b_dvs).sum())
            if b_dv >= cur_dv * (1 - 1e-6):
                continue
            b_ver = grid.verify(x0, goal, b_idx, b_dvs, j_end, goal_tol_m=1e-5,
                                goal_tol_mps=1e-7)
            if b_ver.feasible:
                cur_idx, cur_dvs, cur_ver, cur_dv = b_idx, b_dvs, b_ver, b_dv
                lin_states = b_ver.states
                accepted += 1
                break
    return cur_idx, cur_dvs, cur_ver, accepted

