"""``stm`` backend: the linear Yamanaka-Ankersen relative motion of ``core.dynamics``.

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s; t in s
since the target's periapsis. A robot's state at ``t`` is ``Orbit.propagate(anchor,
t_anchor, t)`` from its last impulse (or set state): exact for the linear model the
planners plan on, so a plan flown here lands on its goal to rounding. :meth:`advance` keeps
the anchor (propagating from the last impulse is exact; re-anchoring every tick would only
add rounding).
"""

from __future__ import annotations

import numpy as np

from truss_assembly.core.propagators.base import AnchoredPropagator


class StmPropagator(AnchoredPropagator):
    """Linear STM propagation (module docstring); LVLH, SI units."""

    name = "stm"

    def _propagate(self, anchor: np.ndarray, t_anchor: float, t: float) -> np.ndarray:
        return self.orbit.propagate(anchor, t_anchor, t)

    def advance(self, robot_id: int, t: float) -> None:
        self._anchor(robot_id)          # unknown robot: ValueError; the anchor stays exact
