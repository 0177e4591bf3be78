"""Randomized impulsive motion planner of the paper's §4 (Tables 1-4), vectorised.

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); states
``[x, y, z, vx, vy, vz]`` in m and m/s; times in s since the target's periapsis passage;
impulses in m/s (LVLH), applied instantaneously. ``Planner(options[, orbit]).plan(start,
goal, t0, keepouts=..., rng=...)`` returns a :class:`PlanResult`. One algorithm per
module:

* :mod:`.options` -- :class:`PlannerOptions` (frozen, validated), :func:`paper_search`
  (the paper's search settings);
* :mod:`.result` -- :class:`PlanResult`, :class:`Verification`, :data:`REASONS`;
* :mod:`.grid` -- :class:`PlanGrid`: STM tables on the time grid, the explicit equation
  (eqs. 9-11), arc states and pads, plume tests, the exact plan check (eqs. 12-14);
  :mod:`.arc_screen` -- its adaptive keep-out screen of arcs;
* :mod:`.tree`, :mod:`.rows`, :mod:`.pools` -- the milestone tree, the explicit-equation
  rows and the RandomTime pools;
* :mod:`.pick` -- the lazy least-J selection of feasible candidate arcs;
  :mod:`.parent_bound` -- lower bounds of a candidate parent's J (lazy First_Milestone
  evaluation);
* :mod:`.search` -- Build_Tree, First_Milestone, Second_Milestone, goal connection
  (Tables 2-4);
* :mod:`.lower_bound`, :mod:`.lp`, :mod:`.refine` -- the certified LP floor on Delta V,
  the HiGHS wrapper and the refinement of plans toward the floor (not in the paper);
* :mod:`.planner` -- :class:`Planner` (Table 1).

See docs/planning.md for the paper-to-code map.
"""

from truss_assembly.core.planning.grid import PlanGrid
from truss_assembly.core.planning.options import (
    CELL_PARAMETERS,
    PlannerOptions,
    paper_search,
)
from truss_assembly.core.planning.planner import Planner
from truss_assembly.core.planning.result import REASONS, PlanResult, Verification

__all__ = ["PlannerOptions", "PlanResult", "Planner", "PlanGrid", "Verification",
           "REASONS", "CELL_PARAMETERS", "paper_search"]
