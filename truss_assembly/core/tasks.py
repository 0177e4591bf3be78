"""The one task type: :class:`Task`, a strut installation of a mission sequence.

Frame and units: ``site`` in m in the frame of the truss it was sequenced on (the cell's
sequencer places the truss at ``cell.truss_origin_m`` in LVLH -- x radial outward, y
along-track, z orbit normal -- so the sequences it publishes carry LVLH sites); times in s.

The sequencer produces tasks (with the time model's plan), the sequence message carries
them (``AssemblyTask.msg``), the coordinator and the in-process executor commit them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from truss_assembly.core.geometry.keepouts import CapsuleKeepOut

__all__ = ["Task", "CLOCKWISE", "COUNTER_CLOCKWISE", "installs_conflict"]

CLOCKWISE = 1          #: paper's "+" assembly direction (``AssemblyTask.DIRECTION_CLOCKWISE``)
COUNTER_CLOCKWISE = -1  #: paper's "-" assembly direction


def installs_conflict(site_a, site_b, ends_a, ends_b, separation_m: float) -> np.ndarray:
    """Whether two installations may *not* be in progress at the same time under the
    concurrent strategy: their sites are closer than ``separation_m`` (m) or their struts
    share a node. The one rule of the coordinator (``CellScheduler._install_start``) and
    the sequencer's concurrent time model.

    site_a, site_b: (..., 3) m, the installing robots' sites (any common frame, LVLH axes);
    ends_a, ends_b: (..., 2, 3) m, each strut's end points (None: not known, no node test);
    the leading axes broadcast. Two ends are one node when they agree within
    ``np.isclose(atol=1e-9)`` per coordinate. Returns a bool array of the broadcast shape.
    """
    site_a, site_b = np.asarray(site_a, float), np.asarray(site_b, float)
    near = np.linalg.norm(site_a - site_b, axis=-1) < separation_m
    if ends_a is None or ends_b is None:
        return near
    a = np.asarray(ends_a, float)[..., :, None, :]        # (..., 2, 1, 3)
    b = np.asarray(ends_b, float)[..., None, :, :]        # (..., 1, 2, 3)
    same = np.isclose(a, b, rtol=1e-5, atol=1e-9).all(axis=-1).any(axis=(-1, -2))
    return near | same


@dataclass(frozen=True)
class Task:
    """One strut installation (a Table 5 entry).

    index: position in the mission's execution order (a sequence planned with assembled
        struts starts at their count, so indices never repeat across a replan).
    strut_id / robot_id (from 1) / sve_id: what is installed, by whom, in which SVE.
    site: (3,) m, where the robot holds while installing (module docstring for the frame).
    install_s: s the installation takes (the serial resource).
    direction: CLOCKWISE or COUNTER_CLOCKWISE about the SVE's axis (0: not given).
    planned_start_s / planned_transfer_start_s / planned_transfer_s: the sequencer's time
        model, s from the sequence's start (NaN when not planned by a time model).
    strut: the strut as a capsule keep-out once it is in place (set by the executor).
    """

    index: int
    strut_id: int
    robot_id: int
    site: tuple[float, float, float]
    install_s: float
    sve_id: str = ""
    direction: int = 0
    planned_start_s: float = math.nan
    planned_transfer_start_s: float = math.nan
    planned_transfer_s: float = math.nan
    strut: CapsuleKeepOut | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        site = tuple(float(c) for c in np.asarray(self.site, dtype=float).reshape(3))
        object.__setattr__(self, "site", site)
        for name in ("index", "strut_id", "robot_id", "direction"):
            object.__setattr__(self, name, int(getattr(self, name)))
        object.__setattr__(self, "install_s", float(self.install_s))
        object.__setattr__(self, "sve_id", str(self.sve_id))

    @property
    def planned_end_s(self) -> float:
        """s from the sequence's start: the planned end of the installation."""
        return self.planned_start_s + self.install_s

    def placed(self, origin_m=(0.0, 0.0, 0.0), strut: CapsuleKeepOut | None = None) -> Task:
        """This task with its site moved by ``origin_m`` (m: structure frame -> LVLH) and
        its strut capsule ``strut`` attached (None: as it is)."""
        site = np.asarray(self.site, float) + np.asarray(origin_m, float).reshape(3)
        return replace(self, site=site, strut=self.strut if strut is None else strut)
