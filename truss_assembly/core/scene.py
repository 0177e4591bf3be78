"""What a robot's on-board GNC keeps clear of: keep-outs and exhaust cones (eqs. 13, 14).

Frame and units: target LVLH (x radial out, y along-track, z orbit normal), m, m/s; times
in s since the target's periapsis.

The planners check every *planned* arc and burn against the keep-outs (paper eqs. 13 and
14). The burns the robots add on their own -- guidance corrections and station keeping
(:mod:`~truss_assembly.core.guidance`, :mod:`~truss_assembly.core.station_keeping`) --
must obey the same constraints, against what the simulator knows of the cell:

* the **static keep-outs** (spheres, their *body* radii, config ``keep_outs.*``);
* the **installed struts** (capsules of the strut radius around their axes; a strut
  becomes one when its installation ends);
* the **other robots**, as bodies of the robots' radius, along their predicted tracks
  (moving :class:`~truss_assembly.core.geometry.SphereKeepOut`: held robots where they are,
  transferring ones along their committed plans).

A :class:`Scene` holds the first two and the robots' spec
(:class:`~truss_assembly.core.spec.RobotSpec`: body radius, exhaust cone); its
:meth:`Scene.checker` binds the other robots' tracks and returns the compliance checks of
candidate arcs and burns (:class:`SceneCheck`):

* **eq. 14** -- every burn's exhaust sector (apex at the robot, axis ``-dv``, the spec's
  half-angle widened by a pointing margin and its slant length;
  :func:`~truss_assembly.core.geometry.plume_hits`) clears every body by
  ``plume_margin_m`` and a navigation margin;
* **eq. 13** -- along the sampled arc the robot's *body* (centre distance minus its
  radius and the navigation margin) stays outside every body, or, where it starts inside
  one already (pushed in by errors, or held at a point the planner put too close), never
  gets deeper than at the start: an added burn never makes things worse;
* a burn eq. 14 refuses may be **split** into two burns of the same sum, each tilted 30,
  45 or 60 deg off it (as a robot would fire two thruster sets instead of one; costs
  1/cos of the tilt more), both compliant (:meth:`SceneCheck.split`).

A zero plume length turns eq. 14 off, as for the planners.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from truss_assembly.core.geometry import KeepOuts, SphereKeepOut, plume_hits
from truss_assembly.core.spec import DEFAULT_ROBOT, RobotSpec

_ARC_SLACK_M = 1e-6                      # m, rounding allowed on the "never deeper" rule

# a burn that eq. 14 refuses as commanded may be fired as two burns of the same sum, each
# tilted this much (deg) either side of it, in one of _SPLIT_PLANES planes through it
_SPLIT_ANGLES_DEG = (30.0, 45.0, 60.0)
_SPLIT_PLANES = 8


class SceneCheck:
    """Compliance checks of a robot's own arcs and burns against a scene (module
    docstring), from :meth:`Scene.checker`; every method returns None when compliant,
    else why not (a sentence naming the equation and the body)."""

    def __init__(self, groups, robot: RobotSpec, plume_margin_m: float,
                 position_margin_m: float, cone_margin_rad: float):
        self._groups = groups
        self._length = robot.plume_length_m
        self._half = robot.plume_half_angle_rad
        self._cone_margin = cone_margin_rad
        self._plume_margin = plume_margin_m
        self._position_margin = position_margin_m
        self._radius = robot.radius_m + position_margin_m

    def arc(self, times, positions) -> str | None:
        """eq. 13 along an arc sampled at ``times`` (K,) (s), ``positions`` (K, 3) (m)."""
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        times = np.asarray(times, dtype=float).reshape(-1)
        for what, ko in self._groups:
            clearance = ko.clearance(positions, times) - self._radius
            floor = min(0.0, float(clearance[0]))
            worst = float(clearance.min())
            if worst < floor - _ARC_SLACK_M:
                return f"eq. 13: the arc would bring the body {-worst:.3f} m into a {what}"
        return None

    def burn(self, t: float, position, dv, margins: bool = True) -> str | None:
        """eq. 14 for burn ``dv`` (3,) (m/s) fired at ``position`` (3,) (m) at ``t`` (s);
        ``margins`` False: the bare constraint, as the planners check their burns."""
        half = min(self._half + (self._cone_margin if margins else 0.0), np.pi / 2)
        gap = self._plume_margin + (self._position_margin if margins else 0.0)
        for what, ko in self._groups:
            if plume_hits(position, dv, t, ko, half, self._length, gap):
                return (f"eq. 14: the exhaust of a {np.linalg.norm(dv):.4f} m/s burn at "
                        f"t = {t:.1f} s would reach a {what}")
        return None

    def split(self, t: float, position, dv) -> tuple[list[np.ndarray] | None, str]:
        """How to fire ``dv`` (3,) (m/s) at ``position`` at ``t``: ``([dv], "")`` when eq. 14
        allows it, else two burns summing to it, each tilted by 30, 45 or 60 deg either side
        (costing 1/cos of that more), both allowed: ``([dv_a, dv_b], "")``; ``(None, why)``
        when neither is."""
        dv = np.asarray(dv, dtype=float)
        why = self.burn(t, position, dv)
        if why is None:
            return [dv], ""
        norm = float(np.linalg.norm(dv))
        u = dv / norm
        e1 = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        for angle in np.radians(_SPLIT_ANGLES_DEG):
            for phi in np.arange(_SPLIT_PLANES) * np.pi / _SPLIT_PLANES:
                side = (np.cos(phi) * e1 + np.sin(phi) * e2) * np.tan(angle)
                parts = [0.5 * norm * (u + side), 0.5 * norm * (u - side)]
                if all(self.burn(t, position, part) is None for part in parts):
                    return parts, ""
        return None, why


#: the compliance checks station keeping and guidance take (None: no scene)
Compliance = SceneCheck


class Scene:
    """Static keep-outs, installed struts and the robots' spec (module docstring).

    ``spheres``: ``[(centre (3,), body radius)]`` (m, LVLH). Strut geometry comes from
    :meth:`set_struts` (every strut of the truss, by id); :meth:`mark_installed` makes one
    a keep-out. ``plume_margin_m`` (m): the planners' extra gap between a plume and a body.
    """

    def __init__(self, robot: RobotSpec = DEFAULT_ROBOT, spheres: Iterable = (),
                 plume_margin_m: float = 0.0):
        if not isinstance(robot, RobotSpec):
            raise ValueError(f"Scene: robot must be a RobotSpec, got {type(robot).__name__}")
        if not (np.isfinite(plume_margin_m) and plume_margin_m >= 0):
            raise ValueError(f"Scene: plume_margin_m must be >= 0, got {plume_margin_m!r}")
        self.robot = robot
        self.plume_margin_m = float(plume_margin_m)
        self.spheres = [(np.array(c, dtype=float).reshape(3), float(r)) for c, r in spheres]
        self.struts: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}
        self.installed: list[int] = []
        self._sphere_keep_outs = KeepOuts.build(spheres=self.spheres)
        self._strut_keep_outs = KeepOuts()

    def set_struts(self, struts: Mapping[int, tuple]) -> None:
        """The geometry of the truss's struts: id -> ``(a (3,), b (3,), radius)`` (m)."""
        self.struts = {int(k): (np.array(a, dtype=float).reshape(3),
                                np.array(b, dtype=float).reshape(3), float(r))
                       for k, (a, b, r) in struts.items()}
        self._rebuild()

    def mark_installed(self, strut_id: int) -> None:
        """Strut ``strut_id`` is in place from now on (a keep-out once its geometry is
        known)."""
        if int(strut_id) not in self.installed:
            self.installed.append(int(strut_id))
            self._rebuild()

    def unmark_installed(self, strut_id: int) -> None:
        """Strut ``strut_id`` is not in place after all (its installation was interrupted:
        the robot drifted off with it), so it stops being a keep-out."""
        if int(strut_id) in self.installed:
            self.installed.remove(int(strut_id))
            self._rebuild()

    def _rebuild(self) -> None:
        self._strut_keep_outs = KeepOuts.build(
            capsules=[self.struts[s] for s in self.installed if s in self.struts])

    def checker(self, others: Sequence[SphereKeepOut] = (), position_margin_m: float = 0.0,
                cone_margin_rad: float = 0.0) -> SceneCheck:
        """The compliance checks (:class:`SceneCheck`) against the scene and the other
        robots ``others`` (bodies of the robots' radius along their tracks; module
        docstring). Margins for what the robot does not know exactly (it checks burns as
        commanded, from its estimate): ``position_margin_m`` (m) is kept between the body
        and every keep-out along an arc and added to the plume gap (the navigation error),
        ``cone_margin_rad`` widens the exhaust cone (the pointing error)."""
        robots = KeepOuts(moving=tuple(others))
        groups = [(what, ko) for what, ko in (("keep-out sphere", self._sphere_keep_outs),
                                               ("installed strut", self._strut_keep_outs),
                                               ("robot", robots)) if not ko.empty]
        return SceneCheck(groups, self.robot, self.plume_margin_m, position_margin_m,
                          cone_margin_rad)

    def snapshot(self) -> dict:
        return {"struts": dict(self.struts), "installed": list(self.installed)}

    def restore(self, snap: dict) -> None:
        self.set_struts(snap.get("struts", {}))
        self.installed = [int(s) for s in snap.get("installed", [])]
        self._rebuild()


__all__ = ["Compliance", "Scene", "SceneCheck"]
