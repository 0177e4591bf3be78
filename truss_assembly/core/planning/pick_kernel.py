"""Compiled kernels (numba) of the search at many neighbours: the candidate pick
(:meth:`.pick.CandidatePicker.pick` as one loop), the First_Milestone and goal
candidates (:func:`first_candidates`, :func:`goal_candidates`) and the parent bounds
(:func:`coarse_bounds`, :func:`block_bounds`, :func:`set_boxes`).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); positions
m, velocities and burns m/s, clearances m, costs J (eq. 15) in m/s, times as grid indices
and steps of dt s of the request's :class:`~.grid.PlanGrid`. See docs/planning.md and,
for why this one module is compiled, docs/benchmarks.md (paper settings: the compiled
pick).

Per group (one x_rand, or one milestone's goal connection) the candidates are visited in
J order (ties by column: a stable sort) and the first whose burns pass eq. 14 and whose
coasting arc passes eq. 13 is the answer -- the answer of the numpy picker, which checks
the same candidates in batched windows and rank passes (its docstring: the least-J
feasible candidate per group). The arc test is the adaptive screen of
:mod:`.arc_screen` for one arc at a time (prescreen at 1/8 ... 1/2 of the arc, level-0
samples every ``stride`` steps, Lipschitz-proven intervals refined, the full check at
every grid step where a sample lies between the two thresholds): its answer is the full
check's, as the numpy screen's is. The kernel handles keep-outs of static and moving
spheres (no struts: their grouped distances stay numpy, :mod:`~.geometry.grid`);
``CandidatePicker`` uses it only there. Arithmetic is plain IEEE double (nopython, no
fastmath, no contraction to fused multiply-adds): each quantity follows the numpy
formula it replaces; the only values that can differ are last-bit roundings of sums of
products inside the clearance tests (numpy's BLAS and einsum orders), which decide a
boolean only where a clearance equals a threshold to ~1e-15 m.

The candidates and bounds repeat their numpy forms' operations in the same order
(elementwise, no BLAS): the same bits. This module imports numba; :mod:`.pick` imports it
lazily (``load_kernel``) and the search keeps the numpy path when numba is missing,
``TRUSS_ASSEMBLY_NUMBA=0``, or n_n < 32 (TreeSearch).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["pick_groups", "arcs_clear", "screen", "plume_gap", "workspace",
           "first_candidates", "goal_candidates", "coarse_bounds", "block_bounds",
           "set_boxes"]

# the arc screen's constants (arc_screen.py: _FULL_SPLIT, _PRESCREEN_FRACTIONS)
_FULL_SPLIT = 16
_PRESCREEN_NUM = (1, 2, 3, 4)
_PRESCREEN_DEN = 8

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _clearance(px, py, pz, j, centers, radii, n_steps):
    """Signed clearance (m) of point (px, py, pz) at grid index j (clipped to
    0..n_steps) to the nearest sphere of ``centers`` (J+1, B, 3) / ``radii`` (B,)
    (KeepOutGrid.clearance for spheres and moving spheres, the latter grown by their
    motion pad); inf without bodies."""
    if j < 0:
        j = 0
    elif j > n_steps:
        j = n_steps
    out = np.inf
    for b in range(radii.shape[0]):
        dx = px - centers[j, b, 0]
        dy = py - centers[j, b, 1]
        dz = pz - centers[j, b, 2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz) - radii[b]
        if d < out:
            out = d
    return out


@_jit
def _position(stm_pos, j, y):
    """Position rows of G[j] y (m): the coasting position at grid j of epoch state y."""
    g = stm_pos[j]
    px = (g[0, 0] * y[0] + g[0, 1] * y[1] + g[0, 2] * y[2]
          + g[0, 3] * y[3] + g[0, 4] * y[4] + g[0, 5] * y[5])
    py = (g[1, 0] * y[0] + g[1, 1] * y[1] + g[1, 2] * y[2]
          + g[1, 3] * y[3] + g[1, 4] * y[4] + g[1, 5] * y[5])
    pz = (g[2, 0] * y[0] + g[2, 1] * y[1] + g[2, 2] * y[2]
          + g[2, 3] * y[3] + g[2, 4] * y[4] + g[2, 5] * y[5])
    return px, py, pz


@_jit
def _speed(stm, j, y):
    """|v| (m/s) of G[j] y."""
    g = stm[j]
    s = 0.0
    for i in range(3, 6):
        v = (g[i, 0] * y[0] + g[i, 1] * y[1] + g[i, 2] * y[2]
             + g[i, 3] * y[3] + g[i, 4] * y[4] + g[i, 5] * y[5])
        s += v * v
    return math.sqrt(s)


@_jit
def _fine(m0, y, steps, stm, stm_pos, centers, radii, n_steps, r_req, dt,
          accel_per_m, accel_per_mps):
    """The full check (ArcScreen._arcs_clear_fine) of one arc with epoch state y: every
    grid sample clears every body by r_req + the arc's own pad (PlanGrid.pad_from of its
    largest sampled |r| and |v|)."""
    speed = 0.0
    rmax = 0.0
    least = np.inf
    for s in range(steps + 1):
        j = m0 + s
        px, py, pz = _position(stm_pos, j, y)
        r = math.sqrt(px * px + py * py + pz * pz)
        if r > rmax:
            rmax = r
        v = _speed(stm, j, y)
        if v > speed:
            speed = v
        c = _clearance(px, py, pz, j, centers, radii, n_steps)
        if c < least:
            least = c
    a_max = accel_per_mps * speed + accel_per_m * rmax
    pad = (speed + a_max * dt / 2.0) * dt / 2.0
    return least - r_req - pad >= 0.0


@_jit
def workspace(n_steps, stride):
    """Buffers of :func:`screen` for arcs of up to ``n_steps`` steps: level-0 offsets and
    clearances, the interval stack (disjoint intervals of >= 2 steps: at most n_steps / 2
    + 1 at once) and a split's five ends."""
    n0 = n_steps // stride + 2
    cap = n_steps // 2 + n0 + 8
    return (np.empty(n0, np.int64), np.empty(n0), np.empty(cap, np.int64),
            np.empty(cap, np.int64), np.empty(cap), np.empty(cap), np.empty(5, np.int64),
            np.empty(5))


@_jit
def _epoch(stm_inv, m0, x_post, y):
    """y = G^-1[m0] x_post (6,): the epoch state of an arc leaving grid index m0."""
    gi = stm_inv[m0]
    for i in range(6):
        y[i] = (gi[i, 0] * x_post[0] + gi[i, 1] * x_post[1] + gi[i, 2] * x_post[2]
                + gi[i, 3] * x_post[3] + gi[i, 4] * x_post[4] + gi[i, 5] * x_post[5])


@_jit
def _prescreened_out(m0, y, steps, stm_pos, centers, radii, n_steps, r_req):
    """True when a position at 1/8, 1/4, 3/8 or 1/2 of the arc's way is inside r_req:
    the arc fails the fine test (ArcScreen._prescreen)."""
    for f in _PRESCREEN_NUM:
        j = m0 + steps * f // _PRESCREEN_DEN
        px, py, pz = _position(stm_pos, j, y)
        if _clearance(px, py, pz, j, centers, radii, n_steps) < r_req:
            return True
    return False


@_jit
def screen(m0, y, steps, stm, stm_pos, centers, radii, n_steps, r_req, dt, stride,
           accel_per_m, accel_per_mps, max_moving_speed, work):
    """Eq. 13 for the arc of epoch state ``y`` (6,) leaving grid index ``m0`` for
    ``steps`` grid steps, by level 0 and its refinement (ArcScreen._screen): True when
    clear. ``work``: the buffers of :func:`workspace` (no allocation per arc)."""
    off, clear, st_l, st_r, st_cl, st_cr, ends, ends_clear = work
    # level 0: offsets 0, stride, 2 stride, ... and the arc's end
    n0 = steps // stride + 1
    if (n0 - 1) * stride < steps:
        n0 += 1
    speed = 0.0
    rmax = 0.0
    for k in range(n0):
        o = min(k * stride, steps)
        off[k] = o
        j = m0 + o
        px, py, pz = _position(stm_pos, j, y)
        r = math.sqrt(px * px + py * py + pz * pz)
        if r > rmax:
            rmax = r
        v = _speed(stm, j, y)
        if v > speed:
            speed = v
        clear[k] = _clearance(px, py, pz, j, centers, radii, n_steps)
    half = stride * dt / 2.0
    a_max = (accel_per_mps * (speed + 1.0)
             + accel_per_m * (rmax + speed * (2.0 * half)))
    v_up = speed + a_max * half
    upper = r_req + (v_up + a_max * (dt / 2.0)) * (dt / 2.0)   # >= fine threshold
    lower = r_req + speed * (dt / 2.0)                         # <= fine threshold
    rel_speed = v_up + max_moving_speed
    ambiguous = False
    for k in range(n0):
        if clear[k] < lower:
            return False
        if clear[k] < upper:
            ambiguous = True
    # intervals still to prove: (left, right, D_left, D_right), as a stack
    top = 0
    for k in range(n0 - 1):
        a, b = off[k], off[k + 1]
        if b - a >= 2 and 0.5 * (clear[k] + clear[k + 1] - rel_speed * (b - a) * dt) < upper:
            st_l[top], st_r[top], st_cl[top], st_cr[top] = a, b, clear[k], clear[k + 1]
            top += 1
    while top > 0:
        top -= 1
        a, b, ca, cb = st_l[top], st_r[top], st_cl[top], st_cr[top]
        length = b - a
        if length <= _FULL_SPLIT:
            # every inner sample
            for o in range(a + 1, b):
                j = m0 + o
                px, py, pz = _position(stm_pos, j, y)
                c = _clearance(px, py, pz, j, centers, radii, n_steps)
                if c < lower:
                    return False
                if c < upper:
                    ambiguous = True
            continue
        # quarter points, then the four sub-intervals
        ends[0], ends_clear[0] = a, ca
        ends[4], ends_clear[4] = b, cb
        for q in range(1, 4):
            o = a + (length * q) // 4
            j = m0 + o
            px, py, pz = _position(stm_pos, j, y)
            c = _clearance(px, py, pz, j, centers, radii, n_steps)
            if c < lower:
                return False
            if c < upper:
                ambiguous = True
            ends[q], ends_clear[q] = o, c
        for q in range(4):
            lo, hi = ends[q], ends[q + 1]
            if hi - lo >= 2 and 0.5 * (ends_clear[q] + ends_clear[q + 1]
                                       - rel_speed * (hi - lo) * dt) < upper:
                st_l[top], st_r[top] = lo, hi
                st_cl[top], st_cr[top] = ends_clear[q], ends_clear[q + 1]
                top += 1
    if not ambiguous:
        return True
    return _fine(m0, y, steps, stm, stm_pos, centers, radii, n_steps, r_req, dt,
                 accel_per_m, accel_per_mps)


@_jit
def arcs_clear(m0, x_post, steps, stm, stm_inv, stm_pos, centers, radii, n_steps, r_req,
               dt, stride, accel_per_m, accel_per_mps, max_moving_speed):
    """Eq. 13 for arcs leaving grid indices ``m0`` (A,) with post-burn states ``x_post``
    (A, 6) for ``steps`` (A,) grid steps: ArcScreen.arcs_clear_screened's answer (the
    full check's), ok (A,)."""
    n_arcs = len(steps)
    ok = np.ones(n_arcs, np.bool_)
    if radii.shape[0] == 0:
        return ok
    work = workspace(n_steps, stride)
    y = np.empty(6)
    for a in range(n_arcs):
        _epoch(stm_inv, m0[a], x_post[a], y)
        if _prescreened_out(m0[a], y, steps[a], stm_pos, centers, radii, n_steps, r_req):
            ok[a] = False
        else:
            ok[a] = screen(m0[a], y, steps[a], stm, stm_pos, centers, radii, n_steps,
                           r_req, dt, stride, accel_per_m, accel_per_mps,
                           max_moving_speed, work)
    return ok


@_jit
def plume_gap(ax, ay, az, dx, dy, dz, j, targets, target_radii, n_steps, cos_a, sin_a,
              length):
    """KeepOutGrid.plume_clearance of one burn (dx, dy, dz) m/s fired at (ax, ay, az) m
    at grid index j (clipped to 0..n_steps) against sphere bodies ``targets`` (J+1, T,
    3) / ``target_radii`` (T,) (bare radii): the least distance (m) of its exhaust
    sector (half-angle cos/sin ``cos_a``, ``sin_a``, slant ``length`` m) to a body
    surface; inf for a zero burn, no plume or no body."""
    if length <= 0.0:
        return np.inf
    n2 = dx * dx + dy * dy + dz * dz
    if not n2 > 1e-24:
        return np.inf
    if j < 0:
        j = 0
    elif j > n_steps:
        j = n_steps
    norm = -math.sqrt(n2)
    ux, uy, uz = dx / norm, dy / norm, dz / norm          # unit exhaust axis (-dv)
    best = np.inf
    for b in range(target_radii.shape[0]):
        qx = targets[j, b, 0] - ax
        qy = targets[j, b, 1] - ay
        qz = targets[j, b, 2] - az
        d2 = qx * qx + qy * qy + qz * qz
        along = qx * ux + qy * uy + qz * uz
        # plume.sector_distance
        d = math.sqrt(d2)
        perp = math.sqrt(max(d2 - along * along, 0.0))
        s = along * cos_a + perp * sin_a
        off = perp * cos_a - along * sin_a
        if off <= 0.0:
            dist = max(d - length, 0.0)
        elif s <= 0.0:
            dist = d
        elif s <= length:
            dist = off
        else:
            dist = math.sqrt(max(d2 + length * length - 2.0 * length * s, 0.0))
        g = dist - target_radii[b]
        if g < best:
            best = g
    return best


@_jit
def pick_groups(cost, parents, mode, k, buf, off, span, k_goal, goal_rows, depart_offset,
                goal_nodes, final_burns, end_pos, grid_index, tree_pos, tree_vel,
                pool_steps, plume_free, goal_plume_free, targets, target_radii, cos_a,
                sin_a, plume_length, plume_margin, stm, stm_inv, stm_pos, centers, radii,
                n_steps, r_req, dt, stride, accel_per_m, accel_per_mps, max_moving_speed):
    """Per group (row of ``cost`` (G, C), J with inf = excluded) the column of its
    least-J candidate (ties: the lowest column) that passes eqs. 14 and 13, or -1 --
    CandidatePicker.pick's answer. ``parents`` (G, k'); column c = neighbour c // Q,
    flight column c % Q (Q = C // k'). Departure burns by ``mode``: 0 PackedBurns
    (``buf``, ``off``, ``span``, ``k``), 1 GoalBurns (K r_goal of row ``goal_rows[g]`` +
    the depart offset of node ``goal_nodes[g]``); for goal connections (mode 1) the final
    burns ``final_burns`` (G, 3, Q) are plume-tested at ``end_pos`` (G, 3) where
    ``goal_plume_free`` (per grid index) is False. The candidate test is written out
    here, not called: a call with this many array arguments cost more than the
    prescreen that rejects most arcs."""
    n_groups, n_cols = cost.shape
    width = n_cols // parents.shape[1]
    best = np.full(n_groups, -1, np.int64)
    burn = np.empty(3)
    x_post = np.empty(6)
    y = np.empty(6)
    work = workspace(n_steps, stride)
    no_bodies = radii.shape[0] == 0
    for g in range(n_groups):
        row = cost[g]
        # the least-J candidate first (most groups' answer), by a min reduction
        first = -1
        least = np.inf
        n_live = 0
        for c in range(n_cols):
            v = row[c]
            if v < np.inf:
                n_live += 1
                if v < least:
                    least = v
                    first = c
        if first < 0:
            continue
        cols = np.empty(0, np.int64)
        order = np.empty(0, np.int64)
        for rank in range(n_live):
            if rank == 0:
                c = first
            else:
                if rank == 1:
                    # the rest in J order (stable: equal J by column)
                    cols = np.empty(n_live - 1, np.int64)
                    vals = np.empty(n_live - 1)
                    at = 0
                    for c2 in range(n_cols):
                        if row[c2] < np.inf and c2 != first:
                            cols[at] = c2
                            vals[at] = row[c2]
                            at += 1
                    order = np.argsort(vals, kind="mergesort")
                c = cols[order[rank - 1]]
            n = c // width
            q = c - n * width
            parent = parents[g, n]
            m0 = grid_index[parent]
            steps = pool_steps[parent, q]
            if mode == 0:                                       # PackedBurns.at
                pair = g * k + n
                at0 = off[pair] + q
                for i in range(3):
                    burn[i] = buf[at0 + span[pair] * i]
            else:                                               # GoalBurns.at
                for i in range(3):
                    burn[i] = (k_goal[goal_rows[g], i, q]
                               + depart_offset[goal_nodes[g], i, q])
            # eq. 14: the departure plume, and a goal connection's final burn's
            if not plume_free[parent]:
                if plume_gap(tree_pos[parent, 0], tree_pos[parent, 1], tree_pos[parent, 2],
                             burn[0], burn[1], burn[2], m0, targets, target_radii,
                             n_steps, cos_a, sin_a, plume_length) < plume_margin:
                    continue
            if mode == 1:
                arrive = m0 + steps
                if not goal_plume_free[arrive]:
                    if plume_gap(end_pos[g, 0], end_pos[g, 1], end_pos[g, 2],
                                 final_burns[g, 0, q], final_burns[g, 1, q],
                                 final_burns[g, 2, q], arrive, targets, target_radii,
                                 n_steps, cos_a, sin_a, plume_length) < plume_margin:
                        continue
            # eq. 13: the coasting arc
            if not no_bodies:
                for i in range(3):
                    x_post[i] = tree_pos[parent, i]
                    x_post[3 + i] = tree_vel[parent, i] + burn[i]
                _epoch(stm_inv, m0, x_post, y)
                if _prescreened_out(m0, y, steps, stm_pos, centers, radii, n_steps, r_req):
                    continue
                if not screen(m0, y, steps, stm, stm_pos, centers, radii, n_steps, r_req,
                              dt, stride, accel_per_m, accel_per_mps, max_moving_speed,
                              work):
                    continue
            best[g] = c
            break
    return best


@_jit
def first_candidates(x_rand, neighbours, valid, first_count, pool_rows, phi12_inv,
                     depart_offset, base_cost, limit):
    """TreeSearch._first_candidates (its elementwise form, the one of searches with n_n
    >= 32) in one loop: per (x_rand, neighbour) pair where ``valid`` (X, k) and per flight
    column q below the neighbour's ``first_count``, dV^- = K x_rand + depart_offset (eq.
    9; K = ``phi12_inv`` of the neighbour's explicit-equation row, its sum over j in
    order: the bits of numpy's einsum), J = base_cost + |dV^-|_1 where |dV^-|^2 <=
    ``limit`` (eq. 12), else inf. Returns (J (X k, Q'), burns buf, off, span) -- Q' the
    largest first_count of a valid pair (1 if none) and each pair's burns a (3, span)
    block at buf[off:] (PackedBurns) -- with the same J bits as the numpy form."""
    n_samples, k = neighbours.shape
    n_pairs = n_samples * k
    width = 1
    total = 0
    for s in range(n_samples):
        for n in range(k):
            if valid[s, n]:
                count = first_count[neighbours[s, n]]
                if count > width:
                    width = count
                total += 3 * count
    cost = np.full((n_pairs, width), np.inf)
    buf = np.empty(total)
    off = np.zeros(n_pairs, np.int64)
    span = np.zeros(n_pairs, np.int64)
    at = 0
    for s in range(n_samples):
        x0, x1, x2 = x_rand[s, 0], x_rand[s, 1], x_rand[s, 2]
        for n in range(k):
            if not valid[s, n]:
                continue
            node = neighbours[s, n]
            count = first_count[node]
            if count <= 0:
                continue
            pair = s * k + n
            off[pair] = at
            span[pair] = count
            row = pool_rows[node]
            for q in range(count):
                d0 = (phi12_inv[row, 0, 0, q] * x0 + phi12_inv[row, 0, 1, q] * x1
                      + phi12_inv[row, 0, 2, q] * x2) + depart_offset[node, 0, q]
                d1 = (phi12_inv[row, 1, 0, q] * x0 + phi12_inv[row, 1, 1, q] * x1
                      + phi12_inv[row, 1, 2, q] * x2) + depart_offset[node, 1, q]
                d2 = (phi12_inv[row, 2, 0, q] * x0 + phi12_inv[row, 2, 1, q] * x1
                      + phi12_inv[row, 2, 2, q] * x2) + depart_offset[node, 2, q]
                buf[at + q] = d0
                buf[at + count + q] = d1
                buf[at + 2 * count + q] = d2
                a0, a1, a2 = abs(d0), abs(d1), abs(d2)
                n2 = a0 * a0 + a1 * a1
                n2 += a2 * a2
                if n2 <= limit:
                    l1 = a0 + a1
                    l1 += a2
                    cost[pair, q] = base_cost[node, q] + l1
            at += 3 * count
    return cost, buf, off, span


@_jit
def _box_bound(px, py, pz, centre, half, inv_norm_1, inv_norm_2, base, node, block,
               delta_v_max, slack):
    """parent_bound._Boxes.bound of one point against box ``block`` of milestone
    ``node`` (the same operations in the same order)."""
    g0 = max(abs(px - centre[0, node, block]) - half[0, node, block], 0.0)
    g1 = max(abs(py - centre[1, node, block]) - half[1, node, block], 0.0)
    g2 = max(abs(pz - centre[2, node, block]) - half[2, node, block], 0.0)
    gap_1 = g0 + g1
    gap_1 += g2
    gap_2 = g0 * g0 + g1 * g1
    gap_2 += g2 * g2
    bound = gap_1 * inv_norm_1[node, block] + base[node, block]
    if math.sqrt(gap_2) * inv_norm_2[node, block] > delta_v_max + slack:
        bound = np.inf
    return bound * (1.0 - slack) - slack


@_jit
def coarse_bounds(x_rand, n_nodes, centre, half, inv_norm_1, inv_norm_2, base,
                  delta_v_max, slack):
    """ParentBounds.lower_bound: (X, n_nodes) coarse bounds of x_rand (X, 3) against
    the one-box rows of the first ``n_nodes`` milestones."""
    out = np.empty((x_rand.shape[0], n_nodes))
    for s in range(x_rand.shape[0]):
        px, py, pz = x_rand[s, 0], x_rand[s, 1], x_rand[s, 2]
        for node in range(n_nodes):
            out[s, node] = _box_bound(px, py, pz, centre, half, inv_norm_1, inv_norm_2,
                                      base, node, 0, delta_v_max, slack)
    return out


@_jit
def block_bounds(points, nodes, centre, half, inv_norm_1, inv_norm_2, base, delta_v_max,
                 slack):
    """ParentBounds.refine: (P,) the least block-wise bound of points (P, 3) against
    milestones ``nodes`` (P,)."""
    n_blocks = base.shape[1]
    out = np.empty(points.shape[0])
    for p in range(points.shape[0]):
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        node = nodes[p]
        least = np.inf
        for b in range(n_blocks):
            v = _box_bound(px, py, pz, centre, half, inv_norm_1, inv_norm_2, base, node, b,
                           delta_v_max, slack)
            if v < least:
                least = v
        out[p] = least
    return out


@_jit
def set_boxes(nodes, live, drift, norm_1, norm_2, base, centre, half, inv_norm_1,
              inv_norm_2, base_out, slack):
    """parent_bound._Boxes.set (the same operations, block by block): from the columns
    of ``nodes`` (n,) cut in b blocks of L -- ``live`` (n, b, L) columns with a finite
    J, coasting positions ``drift`` (n, 3, b, L) m, the norms of Phi12 ``norm_1``,
    ``norm_2`` (n, b, L) s and J without the burn ``base`` (n, b, L) m/s -- the boxes
    ``centre``, ``half`` (3, N, B), ``inv_norm_1``, ``inv_norm_2`` (N, B) and
    ``base_out`` (N, B) of those nodes' first b blocks."""
    n, n_blocks, length = live.shape
    for r in range(n):
        node = nodes[r]
        for b in range(n_blocks):
            any_live = False
            worst_1 = 0.0
            worst_2 = 0.0
            least = np.inf
            for q in range(length):
                if base[r, b, q] < least:
                    least = base[r, b, q]
                if live[r, b, q]:
                    any_live = True
                    if norm_1[r, b, q] > worst_1:
                        worst_1 = norm_1[r, b, q]
                    if norm_2[r, b, q] > worst_2:
                        worst_2 = norm_2[r, b, q]
            for c in range(3):
                hi = -np.inf
                lo = np.inf
                if any_live:
                    for q in range(length):
                        if live[r, b, q]:
                            d = drift[r, c, b, q]
                            if d > hi:
                                hi = d
                            if d < lo:
                                lo = d
                else:
                    hi = 0.0
                    lo = 0.0
                mid = 0.5 * (hi + lo)
                centre[c, node, b] = mid
                half[c, node, b] = max(hi - mid, mid - lo) * (1.0 + slack) + slack
            if any_live:
                # (1 / 0 = inf, as numpy's division; numba's would raise)
                w1 = worst_1 * (1.0 + slack)
                w2 = worst_2 * (1.0 + slack)
                inv_norm_1[node, b] = 1.0 / w1 if w1 != 0.0 else np.inf
                inv_norm_2[node, b] = 1.0 / w2 if w2 != 0.0 else np.inf
            else:
                inv_norm_1[node, b] = 0.0
                inv_norm_2[node, b] = 0.0
            base_out[node, b] = least


@_jit
def goal_candidates(nodes, rows, count, k_goal, depart_offset, singular, arrive_offset,
                    phi22, tree_vel, tree_cost, pool_steps, goal_vel, limit, k_dt, width):
    """TreeSearch.connect_goals' candidates in one loop: per node of ``nodes`` (n,) with
    explicit-equation row ``rows`` (n,) (K r_goal ``k_goal``) and per flight column q below
    its ``count``, not ``singular``: dV^- = K r_goal + depart_offset (eq. 9), eq. 12 on
    it, the arrival velocity u + Phi22 (dV^- + v) (eq. 10; Phi22 of the same row), the
    final burn dV^+ = v_goal - v_arrive and eq. 12 on it; where
    both pass, J = cost-to-come + |dV^-|_1 + |dV^+|_1 + k dt steps (eq. 15), else inf.
    Returns (J (n, width), dV^+ (n, 3, width), read where J is finite) with the numpy
    form's bits (the same operations in the same order)."""
    n = nodes.shape[0]
    cost = np.full((n, width), np.inf)
    final = np.empty((n, 3, width))
    for r in range(n):
        node = nodes[r]
        row = rows[r]
        v0, v1, v2 = tree_vel[node, 0], tree_vel[node, 1], tree_vel[node, 2]
        for q in range(count[node]):
            if singular[node, q]:
                continue
            d0 = k_goal[row, 0, q] + depart_offset[node, 0, q]
            d1 = k_goal[row, 1, q] + depart_offset[node, 1, q]
            d2 = k_goal[row, 2, q] + depart_offset[node, 2, q]
            if not (d0 * d0 + d1 * d1) + d2 * d2 <= limit:
                continue
            w0, w1, w2 = d0 + v0, d1 + v1, d2 + v2
            p = phi22[row, q]
            f0 = goal_vel[0] - (arrive_offset[node, 0, q]
                                + ((p[0, 0] * w0 + p[0, 1] * w1) + p[0, 2] * w2))
            f1 = goal_vel[1] - (arrive_offset[node, 1, q]
                                + ((p[1, 0] * w0 + p[1, 1] * w1) + p[1, 2] * w2))
            f2 = goal_vel[2] - (arrive_offset[node, 2, q]
                                + ((p[2, 0] * w0 + p[2, 1] * w1) + p[2, 2] * w2))
            if not (f0 * f0 + f1 * f1) + f2 * f2 <= limit:
                continue
            cost[r, q] = (((tree_cost[node] + ((abs(d0) + abs(d1)) + abs(d2)))
                           + ((abs(f0) + abs(f1)) + abs(f2)))
                          + k_dt * pool_steps[node, q])
            final[r, 0, q] = f0
            final[r, 1, q] = f1
            final[r, 2, q] = f2
    return cost, final


@_jit
def compact(neighbours, chosen):
    """search._compact: per row of ``neighbours`` (X, k) the ``chosen`` (X, k) entries
    first, in their order, then the others in theirs, cut to k' = the most chosen in a
    row (at least 1); and the mask of the chosen ones -- a stable argsort of ~chosen's
    order, without the sort."""
    n_rows, k = neighbours.shape
    width = 1
    for r in range(n_rows):
        n = 0
        for c in range(k):
            if chosen[r, c]:
                n += 1
        if n > width:
            width = n
    width = min(width, k)
    out = np.empty((n_rows, width), neighbours.dtype)
    real = np.zeros((n_rows, width), np.bool_)
    for r in range(n_rows):
        at = 0
        for c in range(k):
            if at < width and chosen[r, c]:
                out[r, at] = neighbours[r, c]
                real[r, at] = True
                at += 1
        for c in range(k):
            if at < width and not chosen[r, c]:
                out[r, at] = neighbours[r, c]
                at += 1
    return out, real


@_jit
def kth_smallest(bound, kth):
    """search._kth_bound: per row of ``bound`` (X, k) its ``kth[r]``-th smallest value
    (1-based, clipped to k) -- an order statistic, the same value as sorting the row."""
    n_rows, k = bound.shape
    out = np.empty(n_rows)
    for r in range(n_rows):
        j = min(kth[r], k) - 1
        out[r] = np.partition(bound[r].copy(), j)[j]
    return out


@_jit
def pool_terms(at_grid, nodes, node_index, counts, steps, rows, phi12_inv, tree_vel,
               tree_cost, deep, steps_float, first_ok, first_count_rows, k_dt, n_grid,
               depart_offset, arrive_offset, base_cost, first_count):
    """MilestonePools.ensure's explicit-equation terms of new milestones ``nodes`` (n,)
    from ``at_grid`` (n, 6 n_grid) = [w; u] at every grid time (component-major, numpy's
    product), per flight column q below the node's ``counts``: depart_offset = -(K w) - v
    (K = ``phi12_inv`` of row ``rows[r]``, summed over j in order as numpy's einsum),
    arrive_offset = u, base_cost = steps k dt + cost-to-come (inf where not ``first_ok``
    or ``deep``) and first_count (0 when ``deep``) -- MilestonePools._costs -- with the
    numpy form's bits. Columns from a node's count on are left as they are (never read:
    base_cost stays inf there)."""
    for r in range(nodes.shape[0]):
        node = nodes[r]
        row = rows[r]
        base = r * 6 * n_grid + node_index[r]
        v0, v1, v2 = tree_vel[node, 0], tree_vel[node, 1], tree_vel[node, 2]
        cost_in = tree_cost[node]
        for q in range(counts[r]):
            at = base + steps[r, q]
            w0 = at_grid[at]
            w1 = at_grid[at + n_grid]
            w2 = at_grid[at + 2 * n_grid]
            depart_offset[node, 0, q] = -((phi12_inv[row, 0, 0, q] * w0
                                           + phi12_inv[row, 0, 1, q] * w1)
                                          + phi12_inv[row, 0, 2, q] * w2) - v0
            depart_offset[node, 1, q] = -((phi12_inv[row, 1, 0, q] * w0
                                           + phi12_inv[row, 1, 1, q] * w1)
                                          + phi12_inv[row, 1, 2, q] * w2) - v1
            depart_offset[node, 2, q] = -((phi12_inv[row, 2, 0, q] * w0
                                           + phi12_inv[row, 2, 1, q] * w1)
                                          + phi12_inv[row, 2, 2, q] * w2) - v2
            arrive_offset[node, 0, q] = at_grid[at + 3 * n_grid]
            arrive_offset[node, 1, q] = at_grid[at + 4 * n_grid]
            arrive_offset[node, 2, q] = at_grid[at + 5 * n_grid]
            if deep[r] or not first_ok[row, q]:
                base_cost[node, q] = np.inf
            else:
                base_cost[node, q] = steps_float[row, q] * k_dt + cost_in
        first_count[node] = 0 if deep[r] else first_count_rows[row]
