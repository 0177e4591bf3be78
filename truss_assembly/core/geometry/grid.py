"""Keep-outs evaluated on the planner's time grid ``t_j = t0 + j dt`` (eqs. 13-14).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); m, m/s;
grid index j = 0..n_steps for times t0 + j dt (s since periapsis). The planner's hot
path: clearances of many sampled arc points and plume gaps of many burns, vectorised.
See docs/planning.md.
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.geometry.keepouts import KeepOuts, _Bounded, _readonly
from truss_assembly.core.geometry.plume import plume_distance, sector_distance

__all__ = ["KeepOutGrid"]

# strut groups (spatial median splits) hold at most this many struts
_GROUP_SIZE = 6
# (point, strut group) bounds evaluated per chunk of _capsule_clearance: at most this many
# pairs (a few float64 arrays of them: in cache), whatever the numbers of points and struts
_BOUND_CHUNK = 1 << 14


def _strut_groups(keepouts: KeepOuts) -> list:
    """Struts in spatial groups of <= ``_GROUP_SIZE`` (median splits along the widest
    axis of their midpoints), each as (strut indices, bounding-sphere centre (3,) m,
    radius m including the strut radii)."""
    groups = []
    if not len(keepouts.capsule_radii):
        return groups
    mids = 0.5 * (keepouts.capsule_a + keepouts.capsule_b)
    todo = [np.arange(len(mids))]
    while todo:
        ids = todo.pop()
        if len(ids) <= _GROUP_SIZE:
            ends = np.concatenate([keepouts.capsule_a[ids], keepouts.capsule_b[ids]])
            center = 0.5 * (ends.min(axis=0) + ends.max(axis=0))
            radius = float(np.max(np.linalg.norm(ends - center, axis=1))
                           + keepouts.capsule_radii[ids].max())
            groups.append((ids, center, radius))
            continue
        axis = int(np.argmax(np.ptp(mids[ids], axis=0)))
        order = ids[np.argsort(mids[ids, axis], kind="stable")]
        todo += [order[:len(order) // 2], order[len(order) // 2:]]
    return groups


def _strut_part(keepouts: KeepOuts) -> tuple:
    """The strut-only data of a :class:`KeepOutGrid` (read-only arrays): segment data for
    the BLAS form of point-segment distances -- direction ab = b - a (C,3), |ab|^2, a.ab
    and |a|^2 (C,) --, the strut groups (:func:`_strut_groups`) with their bounding
    spheres as arrays (G,3), (G,), and per group its plume sample points, their grown
    radii and their bounding sphere (centre, radius including the points' radii), with
    those spheres as arrays (G,3), (G,) for the plume test."""
    seg_dir = keepouts.capsule_b - keepouts.capsule_a
    seg_len2 = np.maximum(np.einsum("ci,ci->c", seg_dir, seg_dir), 1e-300)
    seg_a_dot_dir = np.einsum("ci,ci->c", keepouts.capsule_a, seg_dir)
    seg_a_len2 = np.einsum("ci,ci->c", keepouts.capsule_a, keepouts.capsule_a)
    groups = _strut_groups(keepouts)
    group_centers = np.array([c for _, c, _ in groups]).reshape(-1, 3)
    group_radii = np.array([r for _, _, r in groups])
    plume_groups = []
    # each sample's group (one pass over the samples instead of one per group; the same
    # samples in the same order as np.isin(owner, ids))
    group_of_strut = np.full(len(keepouts.capsule_radii), -1)
    for k, (ids, _, _) in enumerate(groups):
        group_of_strut[ids] = k
    sample_group = group_of_strut[keepouts.capsule_sample_owner]
    order = np.argsort(sample_group, kind="stable")
    bounds = np.searchsorted(sample_group[order], np.arange(len(groups) + 1))
    for k in range(len(groups)):
        sel = order[bounds[k]:bounds[k + 1]]
        points = keepouts.capsule_samples[sel]
        point_radii = keepouts.capsule_sample_radii[sel]
        center = 0.5 * (points.min(axis=0) + points.max(axis=0))
        radius = float(np.max(np.linalg.norm(points - center, axis=1) + point_radii))
        plume_groups.append((_readonly(points), _readonly(point_radii), _readonly(center), radius))
    plume_centers = np.array([c for _, _, c, _ in plume_groups]).reshape(-1, 3)
    plume_radii = np.array([r for _, _, _, r in plume_groups])
    groups = [(_readonly(ids), _readonly(c), r) for ids, c, r in groups]
    return tuple(x if not isinstance(x, np.ndarray) else _readonly(x) for x in (
        seg_dir, seg_len2, seg_a_dot_dir, seg_a_len2, groups, group_centers, group_radii,
        plume_groups, plume_centers, plume_radii))


# strut parts by the struts' digest (KeepOuts.capsule_key): consecutive planning requests
# carry the same ~1,000 struts, and rebuilding the groups cost a pass over every strut's
# samples per group (quadratic in struts)
_STRUT_PARTS = _Bounded(8)


class KeepOutGrid:
    """Keep-outs evaluated on the planner's time grid ``t_j = t0 + j*dt`` (j = 0..J).

    Moving centres are interpolated once at every grid time, so checking arcs sampled on
    the grid is one vectorised distance computation. ``clearance(points, j)`` returns the
    signed distance (m) to the nearest keep-out surface at grid indices ``j``, with moving
    keep-outs grown by their own motion pad ``v_obs_max*dt/2``
    (:mod:`~truss_assembly.core.geometry.padding`).
    """

    def __init__(self, keepouts: KeepOuts, t0: float, dt: float, n_steps: int):
        self.keepouts = keepouts
        self.t0 = float(t0)
        self.dt = float(dt)
        self.n_steps = int(n_steps)
        times = self.t0 + self.dt * np.arange(self.n_steps + 1)
        if keepouts.moving:
            self.moving_centers = np.stack([m.centers_at(times) for m in keepouts.moving],
                                           axis=1)                     # (J+1, M, 3)
            self.moving_radii = np.array(
                [m.radius_m + 0.5 * self.dt * min(m.max_speed, 1e6) for m in keepouts.moving])
        else:
            self.moving_centers = np.zeros((self.n_steps + 1, 0, 3))
            self.moving_radii = np.zeros(0)
        moving_bare_radii = np.array([m.radius_m for m in keepouts.moving])
        # moving centres per keep-out, component-major: (M, 3, J+1)
        self._moving_centers_soa = np.ascontiguousarray(self.moving_centers.transpose(1, 2, 0))
        self.max_moving_speed = max([min(m.max_speed, 1e6) for m in keepouts.moving],
                                    default=0.0)
        # the struts' part (segment data, spatial groups, plume sample groups) depends on
        # the struts only: shared by every grid of requests with the same struts
        strut_part = _STRUT_PARTS.lookup(keepouts.capsule_key)
        if strut_part is None:
            strut_part = _STRUT_PARTS.store(keepouts.capsule_key, _strut_part(keepouts))
        (self._seg_dir, self._seg_len2, self._seg_a_dot_dir, self._seg_a_len2,
         self._strut_groups, self._group_centers, self._group_radii,
         self._plume_strut_groups, self._plume_group_centers,
         self._plume_group_radii) = strut_part
        n_sph = len(keepouts.sphere_radii)
        # bodies a plume must miss that are single spheres -- obstacles and other
        # robots (bare radius) -- as one table per grid time: (J+1, S+M, 3), (S+M,)
        self.body_targets = np.concatenate(
            [np.broadcast_to(keepouts.sphere_centers, (self.n_steps + 1, n_sph, 3)),
             self.moving_centers], axis=1)
        self.body_target_radii = np.concatenate([keepouts.sphere_radii, moving_bare_radii])
        # few spheres and moving keep-outs (the usual case): all of them as one table of
        # centres per grid time, component-major (T*3, J+1) (T = spheres + moving), and
        # their radii (T,) -- clearance() then needs one gather and five array ops
        n_mov = len(self.moving_radii)
        self.few_bodies = 0 < n_sph + n_mov and n_sph <= 4 and n_mov <= 8
        if self.few_bodies:
            static = np.broadcast_to(keepouts.sphere_centers.reshape(n_sph, 3, 1),
                                     (n_sph, 3, self.n_steps + 1))
            self._body_centers_soa = np.ascontiguousarray(
                np.concatenate([static, self._moving_centers_soa])
                .reshape(3 * (n_sph + n_mov), -1))
            self._sphere_centers_soa = keepouts.sphere_centers.reshape(n_sph, 3, 1).copy()
            self._body_radii = np.concatenate([keepouts.sphere_radii,
                                               self.moving_radii])[:, None]

    def plume_body_gap(self, points, j) -> np.ndarray:
        """Lower bound (m) of the distance from each point (A,3) at grid index j (A,)
        (clipped to 0..n_steps) to the surface of every body a plume must miss: obstacle
        spheres, other robots (bare radius) and the strut groups' bounding spheres; inf
        if there is none. A plume of length L fired from the point is clear by at least
        this bound - L (its sector lies in the ball of radius L around the apex), so
        :meth:`plume_clearance` there is >= bound - L whatever the burn."""
        p = np.asarray(points, float).reshape(-1, 3)
        out = np.full(len(p), np.inf)
        if len(self.body_target_radii):
            q = self.body_targets.take(np.asarray(j).reshape(-1), axis=0, mode="clip") \
                - p[:, None, :]
            out = (np.sqrt(np.einsum("bti,bti->bt", q, q)) - self.body_target_radii).min(1)
        if len(self._plume_group_radii):
            q = p[:, None, :] - self._plume_group_centers
            group_gap = (np.sqrt(np.einsum("bgi,bgi->bg", q, q))
                         - self._plume_group_radii).min(1)
            out = np.minimum(out, group_gap)
        return out

    def plume_clearance(self, apex, dv, j, half_angle: float, length: float,
                        cutoff: float = np.inf) -> np.ndarray:
        """Smallest gap (m) between the plume of each burn and any keep-out body.

        Burns (A,): positions ``apex`` (A,3) m, impulses ``dv`` (A,3) m/s, grid indices
        ``j`` (A,) (other robots are taken at the burn's grid time, bare radius). Negative
        = the exhaust cone touches a body (eq. 14 violated); ``inf`` for a zero burn.
        Exact wherever it is below ``cutoff`` (m); elsewhere it may be a lower bound that
        is itself >= cutoff (a strut group whose bounding sphere is at least ``cutoff``
        from the plume sector -- the sector distance is 1-Lipschitz -- is not sampled).
        """
        apex = np.asarray(apex, float).reshape(-1, 3)
        dv = np.asarray(dv, float).reshape(-1, 3)
        j = np.asarray(j)
        if j.shape != (len(apex),):
            j = np.broadcast_to(j, (len(apex),))
        if length <= 0:
            return np.full(len(apex), np.inf)
        n2 = np.einsum("ai,ai->a", dv, dv)                  # |dv|^2
        live = n2 > 1e-24                                # |dv| > 1e-12 m/s
        all_live = bool(live.all())
        if not all_live and not live.any():
            return np.full(len(apex), np.inf)
        if all_live:
            jj, a3, dv3 = j, apex, dv
        else:
            jj, a3, dv3, n2 = j[live], apex[live], dv[live], n2[live]
        best = np.inf
        if len(self.body_target_radii):                 # obstacle spheres, other robots
            # plume_distance's arithmetic on (B, T) arrays without broadcasting copies;
            # grid indices outside 0..n_steps are clipped (np.take mode)
            u = dv3 / -np.sqrt(n2)[:, None]                                   # unit axis
            q = self.body_targets.take(jj, axis=0, mode="clip") - a3[:, None, :]
            d = sector_distance(np.einsum("bti,bti->bt", q, q),
                                np.einsum("bti,bi->bt", q, u), half_angle, length)
            best = (d - self.body_target_radii).min(axis=-1)
        if self._plume_strut_groups:
            a, u = a3[:, None, :], -dv3[:, None, :]
            # per strut group: the exact sector distance to its bounding sphere is a lower
            # bound of every point's gap; only groups closer than `cutoff` are sampled
            lb = (plume_distance(a, u, half_angle, length, self._plume_group_centers[None])
                  - self._plume_group_radii)                                      # (B,G)
            # (the groups' bounds at once; only groups with a burn nearer than `cutoff`
            # visited, each with the same burns as one at a time: the same values)
            near_all = lb < cutoff
            best = np.minimum(best, np.where(near_all, np.inf, lb).min(axis=1))
            for k in near_all.any(axis=0).nonzero()[0]:
                points, point_radii, _, _ = self._plume_strut_groups[k]
                near = near_all[:, k]
                d = plume_distance(a[near], u[near], half_angle, length, points[None])
                best[near] = np.minimum(best[near], (d - point_radii).min(axis=-1))
        if np.ndim(best) == 0:                           # no bodies, no struts
            best = np.full(len(jj), best)
        if all_live:
            return best
        out = np.full(len(apex), np.inf)
        out[live] = best
        return out

    def clearance(self, points, j, cutoff: float = np.inf) -> np.ndarray:
        """Signed clearance (m) of points (...,3) at grid indices j (...) to the nearest
        keep-out surface (moving ones grown by their motion pad).

        Exact wherever it is below ``cutoff`` (m); elsewhere it may be replaced by a lower
        bound that is itself >= cutoff (points far from every strut skip the per-strut
        distances) -- so any comparison against a threshold <= cutoff is unchanged.
        Few spheres / moving keep-outs are handled one at a time on component arrays
        (contiguous, no tiny trailing axes); many by one matrix product."""
        p = np.asarray(points, dtype=float)
        shape = p.shape[:-1]
        flat = p.reshape(-1, 3)
        n = len(flat)
        ko = self.keepouts
        if self.few_bodies:
            return self.clearance_soa(np.ascontiguousarray(flat.T), j, shape, cutoff)
        out = np.full(n, np.inf)
        comp = None
        if len(ko.sphere_radii) or len(self.moving_radii):
            comp = np.ascontiguousarray(flat.T)                       # (3, n)
        if 0 < len(ko.sphere_radii) <= 4:
            for c, r in zip(ko.sphere_centers, ko.sphere_radii):
                d = comp - c[:, None]
                np.minimum(out, np.sqrt(np.einsum("in,in->n", d, d)) - r, out=out)
        elif len(ko.sphere_radii):
            c = ko.sphere_centers
            d2 = (np.einsum("in,in->n", comp, comp)[:, None] - 2.0 * (flat @ c.T)
                  + np.einsum("ci,ci->c", c, c))
            out = np.minimum(out, (np.sqrt(np.maximum(d2, 0.0)) - ko.sphere_radii).min(axis=1))
        if len(ko.capsule_radii):
            out = np.minimum(out, self._capsule_clearance(flat, cutoff))
        if len(self.moving_radii):
            # grid indices outside 0..n_steps are clipped (np.take mode="clip")
            jj = np.asarray(j)
            if jj.shape != shape:
                jj = np.broadcast_to(jj, shape)
            jj = jj.reshape(-1)
            if len(self.moving_radii) <= 8:
                for m, r in enumerate(self.moving_radii):
                    d = comp - self._moving_centers_soa[m].take(jj, axis=1, mode="clip")
                    np.minimum(out, np.sqrt(np.einsum("in,in->n", d, d)) - r, out=out)
            else:
                diff = flat[:, None, :] - self.moving_centers.take(jj, axis=0, mode="clip")
                d = np.sqrt(np.einsum("nci,nci->nc", diff, diff)) - self.moving_radii
                out = np.minimum(out, d.min(axis=-1))
        return out.reshape(shape)

    def clearance_soa(self, comp, j, shape, cutoff=np.inf) -> np.ndarray:
        """:meth:`clearance` for few spheres and moving keep-outs (``few_bodies``), from
        component-major points ``comp`` (3, n) at grid indices ``j`` (``shape`` or
        broadcastable to it, n = prod(shape)); returns the clearance (m) of shape
        ``shape``."""
        n = comp.shape[1]
        if len(self.moving_radii):
            # grid indices outside 0..n_steps are clipped (np.take mode="clip")
            jj = np.asarray(j)
            if jj.shape != shape:
                jj = np.broadcast_to(jj, shape)
            c = self._body_centers_soa.take(jj.reshape(-1), axis=1, mode="clip")
            d = comp - c.reshape(-1, 3, n)                                # (T, 3, n)
        else:
            d = comp - self._sphere_centers_soa
        out = (np.sqrt(np.einsum("tin,tin->tn", d, d)) - self._body_radii).min(axis=0)
        if len(self.keepouts.capsule_radii):
            out = np.minimum(out, self._capsule_clearance(comp.T, cutoff))
        return out.reshape(shape)

    def _capsule_clearance(self, p, cutoff=np.inf) -> np.ndarray:
        """min over capsules of (distance to segment - radius) for points p (...,3), exact
        below ``cutoff`` (a strut group whose bounding sphere is farther contributes that
        lower bound instead). Per group by matrix products: |p-a|^2 - 2 s e + s^2 |ab|^2
        with e = (p-a).ab, s = clip(e/|ab|^2, 0, 1).

        The bounding-sphere bounds: first every (point, group) pair's from component
        arrays (fast; within ~1e-15 relative of the reference's einsum), then the
        reference's own arithmetic (einsum over the pair's three products) for the pairs
        that can matter -- those within a margin of ``cutoff`` and, per point, those
        within a margin of its smallest far bound --, so the near pairs and the far
        bounds are the reference's bit for bit. Only groups with a point nearer than
        ``cutoff`` are visited, each with exactly the rows it had when every group was (a
        group's matrix product over the same rows: the same bits -- BLAS results depend
        on the row count). The result is bit for bit
        :meth:`_capsule_clearance_reference`'s, without a Python step per strut group."""
        ko = self.keepouts
        flat = p.reshape(-1, 3)
        n = len(flat)
        out = np.full(n, np.inf)
        centers, radii = self._group_centers, self._group_radii
        n_groups = len(radii)
        if n == 0 or n_groups == 0:
            return out.reshape(p.shape[:-1])
        if not np.isfinite(flat).all():              # (NaN bounds: no margin holds)
            return self._capsule_clearance_reference(p, cutoff)
        comp = np.ascontiguousarray(flat.T)                          # (3, n)
        # near (point, group) pairs as (row, group) lists: memory O(near pairs), not
        # O(points x groups) (up to 400,000 points per query x ~250 groups at scale)
        near_rows, near_groups = [], []
        step = max(1, _BOUND_CHUNK // n_groups)
        for i0 in range(0, n if cutoff < np.inf else 0, step):
            i1 = min(n, i0 + step)
            d2 = np.square(comp[0, i0:i1, None] - centers[:, 0])
            d2 += np.square(comp[1, i0:i1, None] - centers[:, 1])
            d2 += np.square(comp[2, i0:i1, None] - centers[:, 2])
            approx = np.sqrt(d2, out=d2)
            approx -= radii                                          # (c, G)
            # |approx - reference| <= ~1e-15 (|approx| + radius): margins far wider
            margin = 1e-9 * (1.0 + np.abs(approx))
            maybe_near = approx - margin < cutoff
            far_min = np.where(maybe_near, np.inf, approx + margin).min(axis=1)
            maybe = maybe_near | (approx - margin <= far_min[:, None])
            rows, groups = maybe.nonzero()                           # (rows ascending)
            dd = flat[i0 + rows] - centers[groups]
            bound = np.sqrt(np.einsum("ki,ki->k", dd, dd)) - radii[groups]
            is_near = bound < cutoff
            near_rows.append(i0 + rows[is_near])
            near_groups.append(groups[is_near])
            bound[is_near] = np.inf
            starts = np.searchsorted(rows, np.arange(i1 - i0))       # every row has one
            out[i0:i1] = np.minimum.reduceat(bound, starts)
        if cutoff == np.inf:                # every finite bound is below it: all rows
            all_rows = np.arange(n)
            visits = [(k, all_rows) for k in range(n_groups)]
        else:
            rows = np.concatenate(near_rows)
            groups = np.concatenate(near_groups)
            # by group, rows ascending within each (the reference's boolean-mask order)
            order = np.argsort(groups, kind="stable")
            rows, groups = rows[order], groups[order]
            visit = np.unique(groups)
            first = np.searchsorted(groups, visit)
            last = np.searchsorted(groups, visit, side="right")
            visits = [(int(k), rows[a:b]) for k, a, b in zip(visit, first, last)]
        if not visits:
            return out.reshape(p.shape[:-1])
        pp = np.einsum("ni,ni->n", flat, flat)                       # |p|^2
        for k, sel in visits:
            ids = self._strut_groups[k][0]
            q = flat[sel]     # (fancy indexing: a contiguous copy, as the reference's mask)
            pa = q @ ko.capsule_a[ids].T                              # p.a (n,g)
            e = q @ self._seg_dir[ids].T - self._seg_a_dot_dir[ids]
            den = self._seg_len2[ids]
            sgm = np.clip(e / den, 0.0, 1.0)                          # s
            d2 = pp[sel, None] - 2.0 * pa + self._seg_a_len2[ids] - 2.0 * sgm * e \
                + sgm * sgm * den
            dist = (np.sqrt(np.maximum(d2, 0.0)) - ko.capsule_radii[ids]).min(axis=-1)
            out[sel] = np.minimum(out[sel], dist)
        return out.reshape(p.shape[:-1])

    def _capsule_clearance_reference(self, p, cutoff=np.inf) -> np.ndarray:
        """:meth:`_capsule_clearance` as one Python step per strut group (the form it
        replaced, kept as the tests' reference): the same values, bit for bit."""
        ko = self.keepouts
        flat = p.reshape(-1, 3)
        out = np.full(len(flat), np.inf)
        pp = np.einsum("ni,ni->n", flat, flat)                       # |p|^2
        for ids, center, radius in self._strut_groups:
            bound = np.sqrt(np.einsum("ni,ni->n", flat - center, flat - center)) - radius
            near = bound < cutoff
            out = np.minimum(out, np.where(near, np.inf, bound))
            if not np.any(near):
                continue
            q = flat[near]
            pa = q @ ko.capsule_a[ids].T                              # p.a (n,g)
            e = q @ self._seg_dir[ids].T - self._seg_a_dot_dir[ids]
            den = self._seg_len2[ids]
            sgm = np.clip(e / den, 0.0, 1.0)                          # s
            d2 = pp[near, None] - 2.0 * pa + self._seg_a_len2[ids] - 2.0 * sgm * e \
                + sgm * sgm * den
            d = (np.sqrt(np.maximum(d2, 0.0)) - ko.capsule_radii[ids]).min(axis=-1)
            out[near] = np.minimum(out[near], d)
        return out.reshape(p.shape[:-1])
