"""LP/SCP refinement of a verified plan toward the LP lower bound, at fixed flight time.

Frame and units: target LVLH; states m, m/s; impulses m/s; Delta V as ``sum_i
|dv_i|_1``. Not in the paper (its plans are the search's): a sequential convex program
whose every accepted step passes the planner's exact check, so the result is never
worse and never infeasible. See docs/planning.md.
"""

from __future__ import annotations

import math
import time

import numpy as np

from truss_assembly.core.planning.lp import solve_lp

__all__ = ["refine_plan"]


def _lp_rows(grid, x0, lin_states, samples, j_end, pad_extra, act, per_sample=3):
    """Half-space rows (normals (R,3), anchors q (R,3), radius (R,), sample index (R,))
    for every keep-out within ``act`` (m, per sample (S,)) of the linearisation path: the
    half-space tangent to the keep-out at the path point (sphere: normal from its centre;
    capsule: from the strut's nearest point; moving sphere: from its centre then), which
    lies entirely outside the keep-out (a conservative convexification)."""
    ko = grid.keepouts
    act = np.asarray(act, float)[:, None]
    rs = lin_states[samples, :3]                              # path positions (S,3)
    normals, anchors, radii, where = [], [], [], []
    r_base = grid.required_clearance_m + pad_extra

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
    if len(grid.keepout_grid.moving_radii):
        q = grid.keepout_grid.moving_centers[samples]                   # (S,M,3)
        diff = rs[:, None, :] - q
        d = np.linalg.norm(diff, axis=-1)
        n = diff / np.maximum(d, 1e-9)[..., None]
        rad = np.broadcast_to(grid.keepout_grid.moving_radii + r_base, d.shape)
        add(d - grid.keepout_grid.moving_radii < act, n, q, rad, d)
    if not normals:
        return None
    normal, anchor, radius, sample, clearance = (
        np.concatenate(x) for x in (normals, anchors, radii, where, clears))
    # at most `per_sample` rows per sample: its nearest keep-outs (verification adds more)
    order = np.lexsort((clearance, sample))
    sorted_sample = sample[order]
    first = np.searchsorted(sorted_sample, sorted_sample, side="left")
    keep = order[np.arange(len(order)) - first < per_sample]
    return normal[keep], anchor[keep], radius[keep], sample[keep]


def _refinement_lp(grid, x0, goal, burn_index, j_end, lin_states, samples, pad_extra, act,
                   time_limit=math.inf):
    """One refinement LP: impulses u_i at grid indices ``burn_index`` (n,) minimising
    sum |u_i|_1 (u = u+ - u-, both >= 0) subject to the boundary states, |u_i|_1 <=
    delta_v_max (inside eq. 12's ball) and the keep-out half-spaces of :func:`_lp_rows`
    at ``samples``; returns the impulses (n,3) m/s or None."""
    n = len(burn_index)
    B = grid.stm_inv_b[burn_index]                                # G^-1[i] B (n,6,3)
    E = B.transpose(1, 0, 2).reshape(6, 3 * n)
    b_eq = grid.stm_inv[j_end] @ goal - x0
    A_eq = np.hstack([E, -E])
    # |u_i|_1 <= delta_v_max
    L1 = np.zeros((n, 6 * n))
    burn, col = np.repeat(np.arange(n), 3), np.arange(3 * n)
    L1[burn, col] = 1.0                                       # u+ of burn i
    L1[burn, 3 * n + col] = 1.0                               # u- of burn i
    A_ub = [L1]
    b_ub = [np.full(n, grid.options.delta_v_max_mps)]
    rows = _lp_rows(grid, x0, lin_states, samples, j_end, pad_extra, act) \
        if not grid.keepouts.empty else None
    if rows is not None:
        normal, anchor, radius, s = rows
        Hn = np.einsum("ri,rij->rj", normal, grid.stm[s][:, :3, :])  # n^T G[s] (R,6)
        coef = (Hn @ E).reshape(len(s), n, 3)                    # Hn B_i for every burn i
        coef *= (burn_index[None, :] <= s[:, None])[..., None]
        coef = coef.reshape(len(s), 3 * n)
        rhs = Hn @ x0 - np.einsum("ri,ri->r", normal, anchor) - radius
        A_ub.append(np.hstack([-coef, coef]))
        b_ub.append(rhs)
    res = solve_lp(np.ones(6 * n), A_ub=np.vstack(A_ub), b_ub=np.concatenate(b_ub),
                   A_eq=A_eq, b_eq=b_eq, time_limit=time_limit)
    if not res.ok:
        return None
    u = res.x[:3 * n] - res.x[3 * n:]
    return u.reshape(n, 3)


def _compact(idx, dvs, tol=1e-10):
    """The burns whose |dv|_1 exceeds ``tol`` (m/s)."""
    keep = np.abs(dvs).sum(axis=1) > tol
    return idx[keep], dvs[keep]


def _verified_if_cheaper(grid, x0, goal, idx, dvs, j_end, current_dv):
    """(Delta V (m/s), its exact verification) of a candidate plan; the verification is
    None when the plan is not cheaper than ``current_dv`` by a relative 1e-6."""
    dv = float(np.abs(dvs).sum())
    if dv >= current_dv * (1 - 1e-6):
        return dv, None
    return dv, grid.verify(x0, goal, idx, dvs, j_end, goal_tol_m=1e-5, goal_tol_mps=1e-7)


def refine_plan(grid, x0, goal, idx, dvs, j_end, ver, deadline=math.inf):
    """Lower the Delta V of a verified plan at fixed flight time.

    ``grid`` a :class:`~truss_assembly.core.planning.PlanGrid`; ``idx``/``dvs`` the plan's
    burn grid indices and impulses (m/s); ``ver`` its verification. Returns ``(idx, dvs,
    verification, accepted_steps)`` -- the input plan if nothing better verifies.

    Impulses on the plan's own burn times plus ``refine_impulses`` evenly spread ones are
    optimised by an LP (:func:`_refinement_lp`) with every keep-out near the current path
    replaced by a tangent half-space (sequential convex programming: re-linearised around
    each accepted plan). Every LP solution is re-verified with :meth:`PlanGrid.verify`;
    violations add constraints (collision samples) or forbid burn times (plume) and the LP
    is solved again, falling back to blends with the current plan (convex: boundary
    states and half-spaces still hold). Only verified, cheaper plans are accepted.
    """
    options = grid.options
    x0 = np.asarray(x0, float)
    goal = np.asarray(goal, float)
    cur_idx, cur_dvs, cur_ver = np.asarray(idx, int), np.asarray(dvs, float), ver
    cur_dv = float(np.abs(cur_dvs).sum())
    base = np.unique(np.round(np.linspace(0, j_end, options.refine_impulses)).astype(int))
    h = max(1, int(round(options.refine_sample_step_s / grid.dt)))     # sample stride (steps)
    coarse = np.unique(np.concatenate([np.arange(0, j_end + 1, h), [j_end]]))
    forbidden: set[int] = set()
    extra: set[int] = set()
    # the states the verification checked (a hand-made Verification may carry none)
    lin_states = (ver.states if ver.states is not None
                  else grid.plan_states(x0, cur_idx, cur_dvs, j_end))
    accepted = 0
    for _ in range(options.refine_rounds):
        if time.perf_counter() > deadline:
            break
        burn_index = np.array(sorted((set(base.tolist()) | set(cur_idx.tolist())) - forbidden),
                              int)
        if len(burn_index) == 0 or burn_index[-1] != j_end and j_end in forbidden:
            break
        vmax = float(np.linalg.norm(lin_states[:, 3:], axis=1).max())
        pad_extra = (1.5 * vmax + 0.02) * (h + 1) * grid.dt / 2.0
        samples = np.array(sorted(set(coarse.tolist()) | extra), int)
        # activation distance (m) per sample: keep-outs near the path everywhere; every
        # keep-out at samples that violated
        act = np.where(np.isin(samples, list(extra)), np.inf, options.refine_active_m + pad_extra)
        u = _refinement_lp(grid, x0, goal, burn_index, j_end, lin_states, samples, pad_extra,
                           act, time_limit=deadline - time.perf_counter())
        if u is None:
            break
        new_idx, new_dvs = _compact(burn_index, u)
        new_dv, new_ver = _verified_if_cheaper(grid, x0, goal, new_idx, new_dvs, j_end, cur_dv)
        if new_ver is None:
            break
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
            blend = np.zeros((len(all_idx), 3))
            blend[np.searchsorted(all_idx, cur_idx)] += (1 - alpha) * cur_dvs
            blend[np.searchsorted(all_idx, new_idx)] += alpha * new_dvs
            b_idx, b_dvs = _compact(all_idx, blend)
            b_dv, b_ver = _verified_if_cheaper(grid, x0, goal, b_idx, b_dvs, j_end, cur_dv)
            if b_ver is not None and b_ver.feasible:
                cur_idx, cur_dvs, cur_ver, cur_dv = b_idx, b_dvs, b_ver, b_dv
                lin_states = b_ver.states
                accepted += 1
                break
    return cur_idx, cur_dvs, cur_ver, accepted
