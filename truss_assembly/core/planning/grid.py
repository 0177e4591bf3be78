"""The request's time grid: STM tables, explicit equation, arcs and the exact plan check.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); states
``[x, y, z, vx, vy, vz]`` in m, m/s; impulses m/s; grid times ``t_j = t0 + j dt`` (s since
the target's periapsis), j = 0..n_steps. Flight times are multiples of dt, so one table of
STMs ``G[j] = Phi(t_j, t0)`` serves every arc of the search. See docs/planning.md.
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.geometry import KeepOutGrid, KeepOuts, relative_accel_bound
from truss_assembly.core.planning.arc_screen import ArcScreen
from truss_assembly.core.planning.lower_bound import lower_bound_from_w
from truss_assembly.core.planning.options import PlannerOptions
from truss_assembly.core.planning.result import Verification

__all__ = ["PlanGrid"]

# burns farther than plume length + margin + this (m) from every body skip the plume
# test (PlanGrid.plume_free_around): its answer there is known
_PLUME_FREE_SLACK_M = 1e-6


class PlanGrid(ArcScreen):
    """The time grid ``t_j = t0 + j dt`` (j = 0..n_steps) of one request, its STM table
    and the exact constraint check of plans on it (SI, LVLH).

    ``stm[j] = G[j] = Phi(t_j, t0)`` and ``stm_inv[j] = G^-1[j] = Phi(t0, t_j)``: the state
    at ``t_j`` of a coasting arc whose state at ``t_m`` is x equals ``G[j] @ G^-1[m] @ x``.
    A *plan* on the grid is impulse indices ``idx`` (sorted, unique) with impulses ``dvs``
    (n,3); its post-burn state at grid j is ``G[j] (x0 + sum_{idx_i <= j} G^-1[idx_i] B
    dv_i)`` with ``B = [0; I]`` (``stm_inv_b[j] = G^-1[j] B``). ``keepout_grid`` holds the
    keep-outs on the grid; ``required_clearance_m`` is robot radius + safety margin (m).
    The adaptive arc screen (:class:`~.arc_screen.ArcScreen`) is mixed in.
    """

    def __init__(self, orbit: Orbit, options: PlannerOptions, t0: float, keepouts: KeepOuts,
                 n_steps: int, tables: tuple | None = None):
        self.orbit = orbit
        self.options = options
        self.t0 = float(t0)
        self.dt = float(options.dt_s)
        self.n_steps = int(n_steps)
        times = self.t0 + self.dt * np.arange(self.n_steps + 1)
        self.times = times
        if tables is None:
            tables = self.stm_tables(orbit, self.t0, self.dt, self.n_steps)
        # (J+1, 6, 6), (J+1, 6, 6), (J+1, 6, 3)
        self.stm, self.stm_inv, self.stm_inv_b = tables
        self.keepouts = keepouts
        self.keepout_grid = KeepOutGrid(keepouts, self.t0, self.dt, self.n_steps)
        self.required_clearance_m = options.required_clearance_m
        self._orbit_elements = (orbit.a, orbit.e, orbit.mu)
        # relative_accel_bound(r, v) = _accel_per_mps v + _accel_per_m r (its coefficients,
        # m/s^2 per m/s and per m) and the position rows of G, contiguous, for the screen
        self._accel_per_m = float(relative_accel_bound(*self._orbit_elements, 1.0, 0.0))
        self._accel_per_mps = float(relative_accel_bound(*self._orbit_elements, 0.0, 1.0))
        self._stm_pos = np.ascontiguousarray(self.stm[:, :3, :])
        # G as one (6, 6 (J+1)) matrix, stm_component_major[k, i (J+1) + j] = G[j][i, k]:
        # a @ it gives every row i of G[j] a for all grid times j, component-major
        self.stm_component_major = np.ascontiguousarray(
            self.stm.transpose(2, 1, 0).reshape(6, -1))

    @staticmethod
    def stm_tables(orbit: Orbit, t0: float, dt: float, n_steps: int) -> tuple:
        """(G, G^-1, G^-1 B) of the grid ``t_j = t0 + j dt``, j = 0..n_steps (read-only:
        :class:`~.planner.Planner` shares them between requests with the same t0, dt,
        n_steps)."""
        times = float(t0) + float(dt) * np.arange(int(n_steps) + 1)
        stm = orbit.stm(float(t0), times)
        stm_inv = orbit.stm(times, float(t0))
        stm_inv_b = np.ascontiguousarray(stm_inv[:, :, 3:])
        for table in (stm, stm_inv, stm_inv_b):
            table.flags.writeable = False
        return stm, stm_inv, stm_inv_b

    # -------------------------------------------------------------- arcs (tree edges)
    def explicit_equation(self, m, steps, r0, v0, r1, rcond: float = 1e-10):
        """Batched eqs. 9-11 on the grid (same maths as :meth:`Orbit.two_impulse`, with
        ``Phi(t_{m+p}, t_m) = G[m+p] G^-1[m]`` from the table instead of new Kepler solves).

        m (A,) departure grid indices, steps (A,) flight steps, r0/v0 (A,3) position and
        velocity before the departure burn, r1 (3,) or (A,3) arrival position (m, m/s).
        Returns (v_depart (A,3) = paper's Delta V^-, v_arrive (A,3) = Delta V^+, singular
        (A,) bool: Phi12 ill-conditioned, |det| < rcond * (|Phi12|_F / sqrt 3)^3)."""
        m = np.asarray(m, int)
        Gj = self.stm[m + np.asarray(steps, int)]                # G[m+p] (A,6,6)
        Qi = self.stm_inv[m]                                     # G^-1[m] (A,6,6)
        yr = np.einsum("aij,aj->ai", Qi[:, :, :3], r0)           # G^-1[m] [r0; 0]
        p12 = np.matmul(Gj[:, :3, :], Qi[:, :, 3:])              # Phi12 (A,3,3)
        rhs = r1 - np.einsum("aij,aj->ai", Gj[:, :3, :], yr)     # r1 - Phi11 r0
        det = np.linalg.det(p12)
        scale = (np.sqrt(np.einsum("aij,aij->a", p12, p12)) / np.sqrt(3.0)) ** 3
        singular = ~(np.abs(det) > rcond * scale)
        safe = np.where(singular[:, None, None], np.eye(3), p12)
        vd = np.linalg.solve(safe, rhs[..., None])[..., 0]      # eq. 9
        y = yr + np.einsum("aij,aj->ai", Qi[:, :, 3:], vd)
        va = np.einsum("aij,aj->ai", Gj[:, 3:, :], y)            # eq. 10
        return vd, va, singular

    def arc_states(self, m0: int, x_post: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """States (A, L, 6) of arcs leaving grid index ``m0`` with post-burn states
        ``x_post`` (A,6) for ``steps`` (A,) grid steps; samples beyond an arc's end repeat
        its last state. L = max(steps) + 1."""
        steps = np.asarray(steps, int)
        n_samples = int(steps.max()) + 1
        y = x_post @ self.stm_inv[m0].T                        # (A, 6) epoch-equivalent
        stm = self.stm[m0:m0 + n_samples]                      # (L, 6, 6) view
        states = np.einsum("lij,aj->ali", stm, y, optimize=False)
        over = np.arange(n_samples)[None, :] > steps[:, None]
        if np.any(over):
            last = states[np.arange(len(steps)), steps]        # (A, 6)
            states = np.where(over[..., None], last[:, None, :], states)
        return states

    def arc_pad(self, states: np.ndarray) -> np.ndarray:
        """Conservative sampling pad (m) per arc (A,) from its sampled states (A,L,6)."""
        speed = np.sqrt(np.einsum("ali,ali->al", states[..., 3:], states[..., 3:])).max(axis=1)
        rmax = np.sqrt(np.einsum("ali,ali->al", states[..., :3], states[..., :3])).max(axis=1)
        return self.pad_from(rmax, speed)

    def pad_from(self, rmax, speed) -> np.ndarray:
        """Conservative sampling pad (m) of arcs whose samples stay within ``rmax`` (m) of
        the target at speeds <= ``speed`` (m/s): ``(v + a_max dt/2) dt/2``."""
        a_max = relative_accel_bound(*self._orbit_elements, rmax, speed)
        return (speed + a_max * self.dt / 2.0) * self.dt / 2.0

    def plume_free_around(self, points, j) -> np.ndarray:
        """(A,) bool: every burn fired at point (A,3) at grid index j (A,) passes
        :meth:`plume_ok` -- no body within plume length + margin of it (by a micrometre
        more, against rounding): its exhaust cone, inside that ball, cannot reach one."""
        options = self.options
        return (self.keepout_grid.plume_body_gap(points, j)
                >= options.plume_length_m + options.plume_margin_m + _PLUME_FREE_SLACK_M)

    def plume_ok(self, apex, dv, j) -> np.ndarray:
        """(A,) bool: burns dv (A,3) at positions apex (A,3), grid indices j, plume no
        body (eq. 14)."""
        options = self.options
        gap = self.keepout_grid.plume_clearance(apex, dv, j, options.plume_half_angle_rad,
                                                options.plume_length_m,
                                                cutoff=options.plume_margin_m + 1.0)
        return gap >= options.plume_margin_m

    def lower_bound(self, x0, goal, j_end: int, n_lp: int):
        """LP floor on sum |dv|_1 for flight time ``j_end*dt`` (:mod:`.lower_bound`), with
        W(t_j) = G[j_end] G^-1[j] B from the table: LP on <= n_lp grid times, certified
        on every grid time (step dt)."""
        W = np.matmul(self.stm[j_end], self.stm_inv_b[:j_end + 1])  # (j_end+1, 6, 3)
        b = np.asarray(goal, float) - self.stm[j_end] @ np.asarray(x0, float)
        lp_times = np.unique(np.round(np.linspace(0, j_end, min(n_lp, j_end + 1))).astype(int))
        return lower_bound_from_w(W[lp_times], W, self.dt, b)

    # ------------------------------------------------------------------ whole plans
    def plan_states(self, x0: np.ndarray, idx: np.ndarray, dvs: np.ndarray,
                    j_end: int) -> np.ndarray:
        """Post-burn states (j_end+1, 6) of a plan at grid indices 0..j_end."""
        # epoch-equivalent state y_j = G^-1[0] x0 + sum_{idx_i <= j} G^-1[idx_i] B dv_i as a
        # running sum of the increments (the same additions, in the same order, as adding
        # each increment to every later row)
        increments = np.zeros((j_end + 1, 6))
        increments[0] = x0 @ self.stm_inv[0].T
        idx = np.asarray(idx, int)
        inside = idx <= j_end
        np.add.at(increments, idx[inside],
                  np.einsum("nij,nj->ni", self.stm_inv_b[idx[inside]],
                            np.asarray(dvs, float)[inside]))
        y = np.cumsum(increments, axis=0)
        return np.einsum("jik,jk->ji", self.stm[:j_end + 1], y)

    def verify(self, x0, goal, idx, dvs, j_end: int, goal_tol_m: float = 1e-6,
               goal_tol_mps: float = 1e-8) -> Verification:
        """Exact constraint check of a plan (eqs. 12-14 and the goal), as in the search:
        every coasting segment sampled at every grid step, padded by its own
        conservative pad; every burn's plume at its grid time."""
        options = self.options
        idx = np.asarray(idx, int)
        dvs = np.asarray(dvs, float).reshape(-1, 3)
        norms = np.linalg.norm(dvs, axis=1)
        max_dv = float(norms.max()) if len(norms) else 0.0
        dv_ok = bool(np.all(norms <= options.delta_v_max_mps * (1 + 1e-9)))
        post = self.plan_states(x0, idx, dvs, j_end)
        goal_ok = bool(np.linalg.norm(post[-1, :3] - goal[:3]) <= goal_tol_m
                       and np.linalg.norm(post[-1, 3:] - goal[3:]) <= goal_tol_mps)
        # coasting segments [a_k, b_k] between consecutive burn indices, all at once: the
        # positions are the plan's at every grid index, a segment's velocities its post-burn
        # ones on [a_k, b_k) and the pre-burn one at b_k; each segment padded by its own
        # conservative pad (arc_pad), a sample shared by two segments by the larger one
        starts = np.unique(np.concatenate([[0], idx[idx < j_end]]))
        min_clear = np.inf
        min_margin = np.inf
        bad = np.zeros(0, int)
        if not self.keepouts.empty and j_end > 0:
            ends = np.append(starts[1:], j_end)
            burn = np.zeros((j_end + 1, 3))
            inside = idx <= j_end
            burn[idx[inside]] = dvs[inside]
            v_post = np.sqrt(np.einsum("ji,ji->j", post[:, 3:], post[:, 3:]))
            v_pre = post[:, 3:] - burn
            v_pre = np.sqrt(np.einsum("ji,ji->j", v_pre, v_pre))
            r = np.sqrt(np.einsum("ji,ji->j", post[:, :3], post[:, :3]))
            speed = np.maximum(np.maximum.reduceat(v_post[:j_end], starts), v_pre[ends])
            rmax = np.maximum(np.maximum.reduceat(r[:j_end], starts), r[ends])
            pad = self.pad_from(rmax, speed)                                 # (segments,)
            seg = np.searchsorted(starts, np.arange(j_end + 1), side="right") - 1
            pad_at = pad[seg]
            pad_at[starts[1:]] = np.maximum(pad_at[starts[1:]], pad[:-1])
            clear = self.keepout_grid.clearance(post[:, :3], np.arange(j_end + 1))
            slack = clear - self.required_clearance_m - pad_at
            min_clear = float(clear.min()) - options.robot_radius_m
            min_margin = float(slack.min())
            bad = np.flatnonzero(slack < 0)
        # plume of every non-zero burn at its (post-burn) position
        live = norms > 1e-12
        gaps = np.full(len(idx), np.inf)
        if np.any(live):
            gaps[live] = self.keepout_grid.plume_clearance(
                post[idx[live], :3], dvs[live], idx[live], options.plume_half_angle_rad,
                options.plume_length_m)
        bad_burns = np.nonzero(gaps < options.plume_margin_m)[0]
        return Verification(
            delta_v_ok=dv_ok, collision_free=len(bad) == 0, plume_free=len(bad_burns) == 0,
            goal_ok=goal_ok, min_clearance_m=min_clear, min_margin_m=min_margin,
            min_plume_gap_m=float(gaps.min()) if len(gaps) else float("inf"),
            max_dv_mps=max_dv, bad_samples=bad,
            bad_burns=bad_burns, states=post)
