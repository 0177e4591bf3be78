"""``nonlinear`` backend: two-body truth (``core.dynamics.propagate_nonlinear``).

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s; t in s
since the target's periapsis. The target and each robot follow Keplerian motion about a
point-mass Earth (no linearization, DOP853 at relative tolerance ``rtol``); the target is
at its Keplerian state of ``orbit`` at every epoch. :meth:`advance` integrates the robot's
anchor to ``t`` (the simulator does so every tick and at every event, so a long coast is
integrated piecewise exactly as before this interface existed).
"""

from __future__ import annotations

import math

import numpy as np

from truss_assembly.core.dynamics import Orbit, propagate_nonlinear
from truss_assembly.core.propagators.base import AnchoredPropagator


class NonlinearPropagator(AnchoredPropagator):
    """Two-body truth (module docstring); LVLH, SI units; ``rtol`` dimensionless."""

    name = "nonlinear"

    def __init__(self, orbit: Orbit, rtol: float = 1e-11):
        super().__init__(orbit)
        if not (math.isfinite(rtol) and 0 < rtol < 1e-3):
            raise ValueError(f"NonlinearPropagator.rtol: expected 0 < rtol < 1e-3, got {rtol!r}")
        self.rtol = float(rtol)

    def _propagate(self, anchor: np.ndarray, t_anchor: float, t: float) -> np.ndarray:
        return propagate_nonlinear(self.orbit, anchor, t_anchor, [t], rtol=self.rtol)[0]

    def advance(self, robot_id: int, t: float) -> None:
        t_anchor, _ = self._anchor(robot_id)
        if t != t_anchor:
            self._anchors[int(robot_id)] = (float(t), self.state(robot_id, t))
