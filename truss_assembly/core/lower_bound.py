"""Compatibility module: the LP lower bound, the LP solver and the plan refinement now
live in :mod:`truss_assembly.core.planning` (``lower_bound``, ``lp`` and ``refine``);
this module re-exports their public names."""

from truss_assembly.core.planning.lower_bound import (
    LowerBound,
    delta_v_lower_bound,
    lower_bound_convergence,
    lower_bound_from_w,
    reachable_within,
)
from truss_assembly.core.planning.lp import LPSolution, solve_lp
from truss_assembly.core.planning.refine import refine_plan

__all__ = ["LPSolution", "solve_lp", "LowerBound", "delta_v_lower_bound", "lower_bound_from_w",
           "lower_bound_convergence", "reachable_within", "refine_plan"]
