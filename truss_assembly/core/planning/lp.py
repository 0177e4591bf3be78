"""Small dense LPs with scipy's bundled HiGHS, called directly (no linprog overhead).

Used by the LP lower bound (:mod:`.lower_bound`) and the plan refinement
(:mod:`.refine`); unitless (the callers' rows are in m, m/s). See docs/planning.md.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

__all__ = ["LPSolution", "solve_lp"]


@dataclass(frozen=True)
class LPSolution:
    """ok: an optimum was found; x (n,), fun (objective), eq_duals (m_eq,): the equality
    rows' marginals (d fun / d b_eq, scipy's ``eqlin.marginals`` convention)."""

    ok: bool
    x: np.ndarray | None = None
    fun: float = math.inf
    eq_duals: np.ndarray | None = None


_SOLVERS = threading.local()
_HIGHS: list = []       # [module or None] once looked up


def _highs_core():
    """HiGHS as bundled with scipy, called directly (scipy.optimize.linprog's wrapper costs
    ~1.5 ms per call in Python bookkeeping, more than these small LPs take); ``None`` for
    other scipy layouts (linprog is used). Imported at the first LP, not with this module:
    scipy.optimize costs ~1 s of CPU to import, and every node process imports the planning
    package (for its options) while only the planners and the sequencer solve LPs."""
    if not _HIGHS:
        try:
            from scipy.optimize._highspy import _core
        except ImportError:  # pragma: no cover - other scipy layouts
            _core = None
        _HIGHS.append(_core)
    return _HIGHS[0]


def _solver(dual_simplex: bool, time_limit: float):
    """This thread's HiGHS instance (creating one costs ~0.1 ms, a tenth of a refinement
    LP), emptied of the previous model and solution (no warm start: every LP is solved
    from scratch, as by a new instance), with this call's options."""
    h = getattr(_SOLVERS, "highs", None)
    if h is None:
        h = _highs_core()._Highs()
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
    _highs = _highs_core()
    if _highs is None or use_linprog:
        from scipy.optimize import linprog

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
