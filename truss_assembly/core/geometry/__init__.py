"""Keep-out geometry and plume impingement for the impulsive motion planner (paper §4,
eqs. 13-14).

Frame and units: target LVLH (x radial outward, y along-track, z orbit normal); m, m/s;
times in s since the target's periapsis passage. One algorithm per module:

* :mod:`.distance` -- point-segment and segment-segment distances (the one copy of the
  core; :mod:`truss_assembly.core.verify` keeps its own on purpose);
* :mod:`.keepouts` -- the keep-out family every module and node shares
  (:class:`SphereKeepOut` static or moving, :class:`CapsuleKeepOut`) and :class:`KeepOuts`,
  the planner's compiled set (a keep-out's radius is the radius of the body to avoid);
* :mod:`.plume` -- the exhaust sector's distance, hits and clearance (eq. 14);
* :mod:`.padding` -- the conservative sampling pad and the relative-acceleration bound;
* :mod:`.grid` -- :class:`KeepOutGrid`, the keep-outs on the planner's time grid.

See docs/planning.md for the paper mapping.
"""

from truss_assembly.core.geometry.distance import (
    pairwise_segment_distance,
    point_segment_distance,
    segment_point_distance,
    segment_segment_distance,
)
from truss_assembly.core.geometry.grid import KeepOutGrid
from truss_assembly.core.geometry.keepouts import (
    CapsuleKeepOut,
    KeepOuts,
    SphereKeepOut,
    sphere_keep_outs,
)
from truss_assembly.core.geometry.padding import conservative_pad, relative_accel_bound
from truss_assembly.core.geometry.plume import (
    plume_clearance,
    plume_distance,
    plume_hits,
    sector_distance,
)

__all__ = [
    "SphereKeepOut",
    "CapsuleKeepOut",
    "sphere_keep_outs",
    "KeepOuts",
    "KeepOutGrid",
    "point_segment_distance",
    "segment_point_distance",
    "segment_segment_distance",
    "pairwise_segment_distance",
    "plume_distance",
    "plume_hits",
    "plume_clearance",
    "sector_distance",
    "conservative_pad",
    "relative_accel_bound",
]
