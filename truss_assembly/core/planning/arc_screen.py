"""Adaptive keep-out screen of coasting arcs on the time grid (eq. 13), exact answer.

Frame and units: target LVLH; positions m, speeds m/s, clearances m; arcs leave grid
index m0 and coast ``steps`` grid steps of dt s. The screen evaluates a coarse level of
samples and proves the intervals between them by a Lipschitz bound, refining only where
that fails; its answer equals the full check at every grid step (the ``_arcs_clear_fine``
reference). See docs/planning.md.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ArcScreen", "SCREEN_STRIDE_S"]

# first-level sample spacing (s) of the adaptive arc screen (its answer does not depend
# on it: 16 s took 2 % fewer instructions per Table 7 row at dt = 0.5, 1 and 2 s than
# 24 s, 12 / 20 s about the same as 16 s, 36 s 4 % more)
SCREEN_STRIDE_S = 16.0
# unproven screen intervals of at most this many grid steps get every inner sample in one
# level (fewer numpy calls per screen; the same answer)
_FULL_SPLIT = 16
# arc batches of at least this many arcs are prescreened (ArcScreen._prescreen) at the
# samples floor(steps * _PRESCREEN_FRACTIONS) of each arc (1/8, 1/4, 3/8 and 1/2 of its
# way: on the Table 7 rows at the paper's settings, dt 1 s, these four samples reject
# 16.6k of 19.4k failing first-milestone arcs and 23.1k of 24.2k goal arcs, against 12.8k
# and 22.5k by the 7-8 samples of every other level-0 offset -- first-milestone arcs
# enter the obstacle early, goal arcs cross it in the middle; two samples, 1/4 and 1/2,
# reject 13.3k and 22.5k)
_PRESCREEN_MIN = 64
_PRESCREEN_FRACTIONS = (np.array([1, 2, 3, 4]), 8)          # numerators, denominator
# inner sample offsets of a fully split screen interval, quarter points of a longer one
_INNER = np.arange(1, _FULL_SPLIT)
_FRAC = np.array([1, 2, 3])
# samples gathered per block (arcs x offsets), bounding the temporaries
_GATHER = 400_000


class ArcScreen:
    """The arc screen of :class:`~.grid.PlanGrid` (a mixin: it uses the grid's ``dt``,
    ``keepouts``, ``keepout_grid``, STM tables ``stm``/``stm_inv``/``_stm_pos``,
    ``required_clearance_m``, acceleration-bound coefficients and ``arc_pad``)."""

    def arcs_clear_screened(self, m0, x_post: np.ndarray, steps: np.ndarray,
                            stride: int) -> np.ndarray:
        """Same answer as the full check at every grid step (:meth:`_arcs_clear_fine`),
        for arcs leaving grid indices ``m0`` (A,) (or one int) with post-burn states
        ``x_post`` (A,6) for ``steps`` (A,) grid steps, computed coarse-first and refined
        only where needed. Returns ok (A,).

        Level 0 evaluates every ``stride``-th sample of each arc (and its end): the
        clearance D and the speed. Clearance is Lipschitz in time with constant ``V =
        v_up + v_obstacle`` (``v_up`` = coarse max speed + a_max stride dt/2 bounds the
        robot's speed everywhere on the arc), so every fine sample strictly between two
        evaluated samples a < b has clearance >= (D_a + D_b - V (b - a) dt) / 2. An
        interval whose bound reaches ``r_req + pad(v_up)`` (>= the fine test's threshold)
        is proven; the others are split in four and their new samples evaluated, until
        every interval is proven or has no inner sample. An evaluated sample (itself a
        fine sample) below ``r_req + pad(coarse max speed)`` (<= the fine threshold)
        rejects its arc; an arc with a sample between the two thresholds gets the full
        fine test. Accepted arcs therefore pass the fine test and rejected ones fail it.
        Batches of at least ``_PRESCREEN_MIN`` arcs first go through :meth:`_prescreen`
        (positions at every other level-0 offset); only its survivors get level 0."""
        steps = np.asarray(steps)
        n_arcs = len(steps)
        if self.keepouts.empty or n_arcs == 0:
            return np.ones(n_arcs, bool)
        m0 = np.asarray(m0)
        if m0.shape != (n_arcs,):
            m0 = np.broadcast_to(m0, (n_arcs,))
        stride = max(1, int(stride))
        epoch_states = np.einsum("aij,aj->ai", self.stm_inv.take(m0, axis=0), x_post)
        offsets = self._level0_offsets(steps, stride)
        numerators, denominator = _PRESCREEN_FRACTIONS
        if (_PRESCREEN_MIN <= n_arcs <= _GATHER // len(numerators)
                and len(offsets) >= 4):
            # most rejected arcs are inside a keep-out at one of these four samples:
            # positions alone there reject them, before the states of the whole level
            # (at most _GATHER samples gathered at once, as elsewhere)
            dead = self._prescreen(m0, steps, epoch_states,
                                   steps[:, None] * numerators // denominator)
            if dead.any():
                live = (~dead).nonzero()[0]
                ok = np.zeros(n_arcs, bool)
                if len(live):
                    ok[live] = self._screen(m0[live], x_post[live], steps[live],
                                            epoch_states[live], stride)
                return ok
        return self._screen(m0, x_post, steps, epoch_states, stride, offsets)

    @staticmethod
    def _level0_offsets(steps, stride: int) -> np.ndarray:
        """Level-0 offsets 0, stride, 2 stride, ... <= L = max(steps) and a last column
        beyond every arc's end (clipped to each arc's end by the caller: its end sample)."""
        longest = int(steps.max())
        return np.concatenate((np.arange(0, longest + 1, stride), (longest + 1,)))

    def _screen(self, m0, x_post, steps, epoch_states, stride: int,
                offsets=None) -> np.ndarray:
        """Level 0 and its refinement (:meth:`arcs_clear_screened`) for arcs with epoch
        states ``epoch_states`` (A,6) (= G^-1[m0] x_post); ``offsets`` its level-0 offsets
        when known."""
        n_arcs = len(steps)
        if offsets is None:
            offsets = self._level0_offsets(steps, stride)
        block = max(1, _GATHER // len(offsets))                   # arcs per gather block
        if n_arcs <= block:
            reject, ambiguous, upper, lower, rel_speed, pending = self._screen_level0(
                m0, steps, epoch_states, offsets, stride)
        else:
            parts = [self._screen_level0(m0[s0:s0 + block], steps[s0:s0 + block],
                                         epoch_states[s0:s0 + block], offsets, stride)
                     for s0 in range(0, n_arcs, block)]
            reject, ambiguous, upper, lower, rel_speed = (
                np.concatenate([q[n] for q in parts]) for n in range(5))
            pending = [np.concatenate([q[5][n] + (s0 if n == 0 else 0)
                                       for s0, q in zip(range(0, n_arcs, block), parts)])
                       for n in range(5)]
        # intervals still to prove: their arc, end offsets and clearances there
        arc, left, right, clear_left, clear_right = pending
        half = stride * self.dt / 2.0
        dt = self.dt
        stm_pos = self._stm_pos
        while len(arc):
            keep = ~reject[arc]
            if not keep.all():
                arc, left, right = arc[keep], left[keep], right[keep]
                clear_left, clear_right = clear_left[keep], clear_right[keep]
                if len(arc) == 0:
                    break
            length = right - left
            # intervals of <= _FULL_SPLIT steps: every inner sample at once (no further
            # level for them); longer ones: split in four (padding columns = right: unused)
            full = length <= _FULL_SPLIT
            if full.all():
                inner = left[:, None] + _INNER
            else:
                quarter = np.concatenate([(length[:, None] * _FRAC) // 4,
                                          np.broadcast_to(length[:, None],
                                                          (len(length), len(_INNER) - 3))],
                                         axis=1)
                inner = left[:, None] + np.where(full[:, None], _INNER, quarter)
            valid = inner < right[:, None]
            sample_arc = np.repeat(arc, valid.sum(axis=1))     # arc of each sample
            j = m0.take(sample_arc) + inner[valid]
            pos = np.einsum("pij,pj->pi", stm_pos.take(j, axis=0),
                            epoch_states.take(sample_arc, axis=0))
            sample_upper = upper.take(sample_arc)
            cutoff = float((sample_upper + rel_speed.take(sample_arc) * half).max()) + 1.0
            clear = self.keepout_grid.clearance(pos, j, cutoff=cutoff)
            reject[sample_arc[clear < lower.take(sample_arc)]] = True
            ambiguous[sample_arc[clear < sample_upper]] = True
            if full.all():                      # every inner sample evaluated: done
                break
            inner_clear = np.broadcast_to(clear_right[:, None], inner.shape).copy()
            inner_clear[valid] = clear
            inner = np.where(valid, inner, right[:, None])
            ends = np.concatenate([left[:, None], inner, right[:, None]], axis=1)   # (n, 5)
            ends_clear = np.concatenate([clear_left[:, None], inner_clear,
                                         clear_right[:, None]], axis=1)
            lo_k, hi_k = ends[:, :-1], ends[:, 1:]
            bound = 0.5 * (ends_clear[:, :-1] + ends_clear[:, 1:]
                           - rel_speed[arc][:, None] * (hi_k - lo_k) * dt)
            todo = (hi_k - lo_k >= 2) & (bound < upper[arc][:, None])
            arc_i, sub_i = todo.nonzero()
            arc, left, right = arc[arc_i], lo_k[arc_i, sub_i], hi_k[arc_i, sub_i]
            clear_left, clear_right = ends_clear[arc_i, sub_i], ends_clear[arc_i, sub_i + 1]
        ok = ~(reject | ambiguous)
        undecided = (ambiguous & ~reject).nonzero()[0]
        if len(undecided):
            m0 = np.ascontiguousarray(m0)
            ok[undecided] = self._arcs_clear_fine(m0, x_post, steps, undecided)[undecided]
        return ok

    def _prescreen(self, m0, steps, epoch_states, offsets) -> np.ndarray:
        """(a,) bool: arcs (as in :meth:`_screen_level0`) with a position at ``offsets``
        ((K,) for all arcs or (a, K) per arc; clipped to each arc's end) whose clearance
        is below ``r_req``. Every such sample is a fine sample and the fine test's
        threshold is ``r_req`` + a pad >= 0, so these arcs fail it."""
        r_req = self.required_clearance_m
        off = np.minimum(offsets, steps[:, None])
        idx = off + m0[:, None]
        n_arcs, n_off = off.shape
        pos = np.matmul(self._stm_pos.take(idx, axis=0).reshape(n_arcs, n_off * 3, 6),
                        epoch_states[:, :, None]).reshape(n_arcs, n_off, 3)
        keepout_grid = self.keepout_grid
        if keepout_grid.few_bodies:
            comp = np.ascontiguousarray(pos.transpose(2, 0, 1)).reshape(3, -1)
            clear = keepout_grid.clearance_soa(comp, idx, (n_arcs, n_off), r_req + 1.0)
        else:
            clear = keepout_grid.clearance(pos, idx, cutoff=r_req + 1.0)
        return (clear < r_req).any(axis=1)

    def _screen_level0(self, m0, steps, epoch_states, offsets, stride):
        """Level 0 of :meth:`arcs_clear_screened` for arcs leaving grid indices ``m0``
        (a,) for ``steps`` (a,) with epoch states (a,6) (= G^-1[m] x_post): samples at
        ``offsets`` clipped to each arc's end. Returns reject, ambiguous, the upper/lower
        thresholds and the relative speed bound (a,) each, and the intervals still to
        prove (arc, left, right, D_left, D_right)."""
        dt = self.dt
        r_req = self.required_clearance_m
        half = stride * dt / 2.0
        n_arcs = len(steps)
        off = np.minimum(offsets, steps[:, None])                 # (a, K+1)
        idx = off + m0[:, None]
        n_off = off.shape[1]
        # states (a, K+1, 6): one small matrix product per arc (BLAS)
        states = np.matmul(self.stm.take(idx, axis=0).reshape(n_arcs, n_off * 6, 6),
                           epoch_states[:, :, None]).reshape(n_arcs, n_off, 6)
        sq = np.square(states).reshape(n_arcs, n_off, 2, 3)     # |r|^2, |v|^2 per sample
        n2 = sq[..., 0] + sq[..., 1]
        n2 += sq[..., 2]
        # (max over the samples of a contiguous (a, 2, K+1) copy: 2.5x faster than over
        # the middle axis of (a, K+1, 2))
        rmax, speed = np.sqrt(np.ascontiguousarray(n2.transpose(0, 2, 1)).max(axis=2)).T
        # relative_accel_bound(rmax + speed * stride dt, speed + 1) with its
        # coefficients precomputed
        a_max = (self._accel_per_mps * (speed + 1.0)
                 + self._accel_per_m * (rmax + speed * (2.0 * half)))
        v_up = speed + a_max * half
        upper = r_req + (v_up + a_max * (dt / 2.0)) * (dt / 2.0)   # >= fine threshold
        lower = r_req + speed * (dt / 2.0)                         # <= fine threshold
        keepout_grid = self.keepout_grid
        rel_speed = v_up + keepout_grid.max_moving_speed
        cutoff = float((upper + rel_speed * half).max()) + 1.0
        if keepout_grid.few_bodies:                             # component-major input
            comp = np.ascontiguousarray(states[..., :3].transpose(2, 0, 1)).reshape(3, -1)
            clear = keepout_grid.clearance_soa(comp, idx, (n_arcs, n_off), cutoff)
        else:
            clear = keepout_grid.clearance(states[..., :3], idx, cutoff=cutoff)
        reject = (clear < lower[:, None]).any(axis=1)
        ambiguous = (clear < upper[:, None]).any(axis=1)
        # intervals between consecutive evaluated samples still to prove
        left, right = off[:, :-1], off[:, 1:]
        bound = 0.5 * (clear[:, :-1] + clear[:, 1:] - rel_speed[:, None] * (right - left) * dt)
        todo = (right - left >= 2) & (bound < upper[:, None]) & ~reject[:, None]
        flat = todo.ravel().nonzero()[0]
        arc = flat // (n_off - 1)
        at = flat + arc                                         # flat index in (a, K+1)
        off_flat, clear_flat = off.ravel(), clear.ravel()
        return (reject, ambiguous, upper, lower, rel_speed,
                (arc, off_flat[at], off_flat[at + 1], clear_flat[at], clear_flat[at + 1]))

    def _gather(self, m0, x_post, steps, offsets):
        """States (a,K,6) of arcs at ``offsets`` clipped to their ends, plus the end
        sample, and their grid indices (a,K)."""
        idx = np.concatenate([m0[:, None] + np.minimum(offsets[None, :], steps[:, None]),
                              (m0 + steps)[:, None]], axis=1)
        y = np.einsum("aij,aj->ai", self.stm_inv[m0], x_post)
        return np.einsum("akij,aj->aki", self.stm[idx], y), idx

    def _arcs_clear_fine(self, m0, x_post, steps, which) -> np.ndarray:
        """The full check (the reference of the screen): ok (A,) where every grid sample
        of arc ``which`` clears every keep-out by robot radius + safety margin + the arc's
        own pad (eq. 13); arcs gathered in blocks, False for arcs not in ``which``."""
        r_req = self.required_clearance_m
        ok = np.zeros(len(steps), bool)
        longest = int(steps[which].max()) if len(which) else 0
        offsets = np.arange(longest + 1)
        block = max(1, _GATHER // (longest + 2))
        for s0 in range(0, len(which), block):
            w = which[s0:s0 + block]
            states, idx = self._gather(m0[w], x_post[w], steps[w], offsets)
            pad = self.arc_pad(states)
            clear = self.keepout_grid.clearance(states[..., :3], idx,
                                                cutoff=r_req + float(pad.max()) + 1.0)
            ok[w] = clear.min(axis=1) - r_req - pad >= 0.0
        return ok
