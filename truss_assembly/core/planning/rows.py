"""Explicit-equation rows: the flight-time-only parts of eqs. 9-10 on the time grid.

For a departure at grid index m and a flight of p steps, ``Phi = Phi(t_{m+p}, t_m) =
G[m+p] G^-1[m]`` (the :class:`~.grid.PlanGrid` STM table); the explicit equation needs
``Phi12^-1`` and ``Phi22``, which depend only on (m, p), not on the milestone. A *row*
holds them for up to ``width`` flight times (SI: s for times, m and m/s in the products
that use them; frame LVLH). See docs/planning.md.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ExplicitEquationRows", "invert_3x3", "ROW_BLOCK"]

# shared explicit-equation rows are computed for aligned blocks of this many grid indices
ROW_BLOCK = 16


def invert_3x3(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverses (3,3,...) and determinants (...) of 3x3 matrices stored component-major
    (``a[i, j]`` is the array of all (i, j) entries), by cofactors as elementwise array
    operations on contiguous arrays (much faster than LAPACK per tiny matrix). Singular
    matrices give inf/nan entries; the caller masks them."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det = 1.0 / det
    out = np.empty(a.shape)
    np.multiply(c00, inv_det, out=out[0, 0])
    np.multiply(c01, inv_det, out=out[1, 0])
    np.multiply(c02, inv_det, out=out[2, 0])
    np.multiply(a02 * a21 - a01 * a22, inv_det, out=out[0, 1])
    np.multiply(a00 * a22 - a02 * a20, inv_det, out=out[1, 1])
    np.multiply(a01 * a20 - a00 * a21, inv_det, out=out[2, 1])
    np.multiply(a01 * a12 - a02 * a11, inv_det, out=out[0, 2])
    np.multiply(a02 * a10 - a00 * a12, inv_det, out=out[1, 2])
    np.multiply(a00 * a11 - a01 * a10, inv_det, out=out[2, 2])
    return out, det


class ExplicitEquationRows:
    """Explicit-equation rows: per row, for ``width`` (Q) flight columns, ``phi12_inv`` =
    Phi12^-1 (R,3,3,Q), ``phi22`` (R,Q,3,3: one flight time's matrix contiguous, as the
    goal test gathers them), flight ``steps`` and ``singular`` flags (R,Q), ``count``
    (R,) of real columns; ``row_of_index`` maps a departure grid index to its shared row
    (-1: none yet). They depend only on the orbit, the grid (t0, dt, n_steps) and the
    flight-time range (``min_steps`` = p_min), not on the request's start, goal or
    keep-outs, so when every row is a shared one (each milestone's pool is every
    admissible flight time) :class:`~.planner.Planner` keeps the table between
    requests."""

    _COLUMNS = ("phi12_inv", "phi22", "steps", "singular", "count", "steps_float",
                "first_ok", "first_count", "phi12_norm_1", "phi12_norm_2")

    def __init__(self, capacity: int, width: int, n_grid: int, min_steps: int):
        self.width = width
        self.min_steps = min_steps
        self.n_rows = 0
        # rows below n_rows are written whole by add() before any read: no zeroing
        self.phi12_inv = np.empty((capacity, 3, 3, width))
        self.phi22 = np.empty((capacity, width, 3, 3))
        self.steps = np.empty((capacity, width), int)
        self.singular = np.ones((capacity, width), bool)
        self.count = np.zeros(capacity, int)
        # per row, what a milestone's first-milestone costs need and which depends only
        # on the row (MilestonePools._costs): the flight steps as floats, the columns
        # that leave room for a goal connection and are not singular, and the count up
        # to the last such column
        self.steps_float = np.empty((capacity, width))
        self.first_ok = np.zeros((capacity, width), bool)
        self.first_count = np.zeros(capacity, int)
        # per column, |Phi12|_1 (s, the largest column sum of |Phi12|) and an upper bound
        # of its largest singular value, sqrt(|Phi12|_1 |Phi12|_inf): |Phi12^-1 a|_p >=
        # |a|_p / |Phi12|_p bounds a departure burn from below (.parent_bound)
        self.phi12_norm_1 = np.zeros((capacity, width))
        self.phi12_norm_2 = np.zeros((capacity, width))
        self.row_of_index = np.full(n_grid, -1)

    def grow(self, need: int) -> None:
        if need > len(self.phi12_inv):
            extra = max(need, 2 * len(self.phi12_inv)) - len(self.phi12_inv)
            for name in self._COLUMNS:
                arr = getattr(self, name)
                setattr(self, name, np.concatenate(
                    [arr, np.zeros((extra,) + arr.shape[1:], arr.dtype)]))

    def add(self, grid, departures: np.ndarray, steps: list, counts: np.ndarray) -> None:
        """Append rows for departure grid indices ``departures`` (R,) of ``grid`` (a
        PlanGrid) and flight steps (list of R arrays, <= width each; ``counts`` their
        lengths): ``[Phi12; Phi22] = G[m+p] G^-1[m] [0; I]`` (one stacked matrix product per
        block of rows), Phi12^-1 by 3x3 cofactors, vectorised; Phi12 with |det| < 1e-10
        (|Phi12|_F/sqrt 3)^3 is marked singular (Phi12^-1 = 0)."""
        width, p_min = self.width, self.min_steps
        n_new = len(departures)
        need = self.n_rows + n_new
        self.grow(need)
        filler = np.eye(6, 3)                                   # harmless (masked below)
        # rows in chunks of ROW_BLOCK, each over the flight columns its longest row has
        # (a late departure leaves few: the table is nearly triangular); beyond them
        # Phi12^-1 = 0, steps = p_min, singular (Phi22 there is never read)
        for c0 in range(0, n_new, ROW_BLOCK):
            c1 = min(n_new, c0 + ROW_BLOCK)
            block = slice(self.n_rows + c0, self.n_rows + c1)
            cols = max(len(s_) for s_ in steps[c0:c1])
            if cols < width:
                self.phi12_inv[block, :, :, cols:] = 0.0
                self.steps[block, cols:] = p_min
                self.singular[block, cols:] = True
            if cols == 0:
                continue
            block_steps = self.steps[block, :cols]              # (view: written below)
            block_steps[...] = p_min
            past_count = np.arange(cols) >= counts[c0:c1, None]  # (r, cols)
            for r, s_ in enumerate(steps[c0:c1]):
                block_steps[r, :len(s_)] = s_
            # [Phi12; Phi22] of every (row, flight time) of the block: one gather of the
            # grid table at m + p and one stacked product with G^-1[m] B (padding columns:
            # clipped indices, replaced by the filler)
            dep = departures[c0:c1]
            phi_b = np.matmul(grid.stm.take(dep[:, None] + block_steps, axis=0, mode="clip")
                              .reshape(-1, 6 * cols, 6),
                              grid.stm_inv_b.take(dep, axis=0)).reshape(-1, cols, 6, 3)
            phi_b[past_count] = filler
            by_component = phi_b.transpose(2, 3, 0, 1)         # (6,3,r,cols) view
            p12 = np.ascontiguousarray(by_component[:3])        # Phi12, component-major
            p12_inv, det = invert_3x3(p12)                      # (3,3,r,cols)
            scale = (np.sqrt(np.einsum("ijrq,ijrq->rq", p12, p12)) / np.sqrt(3.0)) ** 3
            magnitude = np.abs(p12)
            norm_1 = magnitude.sum(axis=0).max(axis=0)                  # column sums
            norm_2 = np.sqrt(norm_1 * magnitude.sum(axis=1).max(axis=0))
            singular = ~(np.abs(det) > 1e-10 * scale) | past_count
            np.copyto(p12_inv, 0.0, where=singular)
            self.phi12_inv[block, :, :, :cols] = p12_inv.transpose(2, 0, 1, 3)
            self.phi22[block, :cols] = phi_b[:, :, 3:]
            self.singular[block, :cols] = singular
            self.phi12_norm_1[block, :cols] = norm_1
            self.phi12_norm_2[block, :cols] = norm_2
        new = slice(self.n_rows, need)
        self.count[new] = counts
        # a flight of p steps from grid index m leaves room for the goal connection after
        # the new milestone when m + p <= n_steps - p_min (Table 3); columns past a row's
        # count are singular, hence excluded
        new_steps = self.steps[new]
        keep = (departures[:, None] + new_steps <= grid.n_steps - p_min) & ~self.singular[new]
        self.steps_float[new] = new_steps
        self.first_ok[new] = keep
        self.first_count[new] = np.where(keep.any(axis=1),
                                         width - np.argmax(keep[:, ::-1], axis=1), 0)
        self.n_rows = need
