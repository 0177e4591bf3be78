"""The cell's physical description, with every default defined once.

Frame and units: the target's LVLH/Hill frame (x radial outward, y along-track, z orbit
normal), SI units (m, m/s, rad, m^3/s^2).

Three small frozen specs describe what every node of a cell must agree on:

* :class:`OrbitSpec` -- the target orbit (``orbit.*`` of ``config/cell.yaml``);
* :class:`RobotSpec` -- the robots' body, margin, exhaust cone and per-impulse Delta-V
  limit (``robots.*``);
* :class:`CellSpec` -- the cell: both of the above plus the truss file, robot count,
  depots, static keep-outs and crews (``cell.*``, ``robots.depot_positions_m``,
  ``keep_outs.*``, ``crew.*``).

The defaults of these dataclasses are *the* defaults: option classes
(``PlannerOptions``, ``CoordinationOptions``, ``AccessOptions``, ``VerifierOptions``) take
theirs from :data:`DEFAULT_ORBIT` and :data:`DEFAULT_ROBOT`, and every ROS node declares the
shared parameters with them (:func:`spec_parameters`). So a cell config that leaves a shared
value out -- the orbit, say -- is completed from the same default by every node alike,
and ``truss-cell run`` says which values it completed (:func:`missing_shared_parameters`).
Reading a cell file into these specs lives beside the config reader, in
:mod:`truss_assembly.core.cell_config`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from truss_assembly.core.dynamics import MU_EARTH, Orbit


def _doc(text: str) -> dict:
    return {"doc": text}


def _require_positive(spec, *names: str) -> None:
    for name in names:
        value = getattr(spec, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{type(spec).__name__}.{name} must be a finite number > 0, "
                             f"got {value!r}")


def _require_non_negative(spec, *names: str) -> None:
    for name in names:
        value = getattr(spec, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{type(spec).__name__}.{name} must be a finite number >= 0, "
                             f"got {value!r}")


def _read_only(array: np.ndarray) -> np.ndarray:
    array = np.array(array, float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class OrbitSpec:
    """The target's orbit: ``semi_major_axis_m`` (m), ``eccentricity`` (in [0, 1)),
    ``mu_m3ps2`` (m^3/s^2, Earth by default). The paper gives no orbit; the cell's is a
    7,200 km, e = 0.1 orbit (an elliptical one, the case eqs. 8-11 are written for)."""

    PREFIX: ClassVar[str] = "orbit"

    semi_major_axis_m: float = field(default=7.2e6, metadata=_doc("m, target orbit "
                                                                  "semi-major axis"))
    eccentricity: float = field(default=0.1, metadata=_doc("target orbit eccentricity"))
    mu_m3ps2: float = field(default=MU_EARTH, metadata=_doc("m^3/s^2, gravitational "
                                                            "parameter"))

    def __post_init__(self):
        _require_positive(self, "semi_major_axis_m", "mu_m3ps2")
        if not 0.0 <= self.eccentricity < 0.99:
            raise ValueError(f"OrbitSpec.eccentricity must be in [0, 0.99), got "
                             f"{self.eccentricity!r}")

    def orbit(self) -> Orbit:
        """The :class:`~truss_assembly.core.dynamics.Orbit` of this spec."""
        return Orbit(self.semi_major_axis_m, self.eccentricity, self.mu_m3ps2)


@dataclass(frozen=True)
class RobotSpec:
    """Every robot's body and thrusters (all robots alike).

    radius_m: body radius (m); planners, coordinator, markers and the run's checks use it.
    safety_margin_m: the planners keep the body this much farther from every keep-out (m;
        it absorbs the linearised-versus-true motion difference).
    plume_half_angle_rad / plume_length_m: eq. 14 exhaust cone along ``-dv`` (rad, m
        slant length; length 0 turns plume checks off).
    delta_v_max_mps: eq. 12 limit of one impulse, ``|dv|_2`` (m/s).
    """

    PREFIX: ClassVar[str] = "robots"

    radius_m: float = field(default=0.5, metadata=_doc("m, robot body radius"))
    safety_margin_m: float = field(default=0.2, metadata=_doc(
        "m, extra keep-out margin of the planners"))
    plume_half_angle_rad: float = field(default=0.2618, metadata=_doc(
        "rad, eq. 14 exhaust cone half-angle (15 deg)"))
    plume_length_m: float = field(default=8.0, metadata=_doc(
        "m, eq. 14 exhaust cone slant length (0 = no plume check)"))
    delta_v_max_mps: float = field(default=0.5, metadata=_doc(
        "m/s, eq. 12 per-impulse limit |dv|_2"))

    def __post_init__(self):
        _require_non_negative(self, "radius_m", "safety_margin_m", "plume_length_m")
        _require_positive(self, "delta_v_max_mps")
        if not 0.0 < self.plume_half_angle_rad <= math.pi / 2:
            raise ValueError(f"RobotSpec.plume_half_angle_rad must be in (0, pi/2], got "
                             f"{self.plume_half_angle_rad!r}")


DEFAULT_ORBIT = OrbitSpec()
DEFAULT_ROBOT = RobotSpec()


@dataclass(frozen=True)
class CellSpec:
    """A cell: orbit, robots, truss placement, depots, static keep-outs and crews.

    truss_file: the truss YAML (absolute, or relative to the config file's folder).
    num_robots: robots in the cell (ids 1..num_robots).
    truss_origin_m: (3,) m, LVLH position of the truss file's origin (axes parallel).
    depots_m: (num_robots, 3) m, LVLH rest position of each robot at the start.
    keep_out_centers_m: (K, 3) m, static spheres' centres; keep_out_radii_m: (K,) m,
        their *body* radii (a planner adds its own radius and margin).
    crew: robots each SVE type needs, as sorted ``(type, count)`` pairs.
    """

    name: str = "cell"
    truss_file: str = "trusses/paper_case.yaml"
    num_robots: int = 3
    truss_origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orbit: OrbitSpec = DEFAULT_ORBIT
    robot: RobotSpec = DEFAULT_ROBOT
    depots_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    keep_out_centers_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    keep_out_radii_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    crew: tuple[tuple[str, int], ...] = (("pyramid", 3), ("tetrahedron", 2))

    def __post_init__(self):
        if self.num_robots < 1:
            raise ValueError(f"CellSpec.num_robots must be >= 1, got {self.num_robots}")
        depots = np.asarray(self.depots_m, float).reshape(-1, 3)
        if len(depots) < self.num_robots:
            raise ValueError(f"{len(depots)} depots for {self.num_robots} robots")
        centres = np.asarray(self.keep_out_centers_m, float).reshape(-1, 3)
        radii = np.asarray(self.keep_out_radii_m, float).reshape(-1)
        if len(centres) != len(radii):
            raise ValueError(f"{len(centres)} keep-out centres but {len(radii)} radii")
        if not (np.isfinite(depots).all() and np.isfinite(centres).all()
                and np.isfinite(radii).all() and (radii >= 0).all()):
            raise ValueError("depots and keep-outs must be finite, radii >= 0")
        crew = tuple(sorted((str(k), int(v)) for k, v in dict(self.crew).items()))
        for kind, count in crew:
            if count < 1:
                raise ValueError(f"crew.{kind} must be >= 1, got {count}")
        object.__setattr__(self, "depots_m", _read_only(depots[:self.num_robots]))
        object.__setattr__(self, "keep_out_centers_m", _read_only(centres))
        object.__setattr__(self, "keep_out_radii_m", _read_only(radii))
        object.__setattr__(self, "truss_origin_m",
                           tuple(float(x) for x in self.truss_origin_m))
        object.__setattr__(self, "crew", crew)

    @property
    def robot_ids(self) -> list[int]:
        return list(range(1, self.num_robots + 1))

    def depots(self) -> dict[int, np.ndarray]:
        """Robot id -> depot position (m, LVLH)."""
        return {r: self.depots_m[r - 1].copy() for r in self.robot_ids}


# ----------------------------------------------------------------- shared parameters
@dataclass(frozen=True)
class SpecParameter:
    """One ROS parameter every node that needs it declares alike: ``name`` (dotted, in
    ``/**``), its ``default`` (from the spec dataclass) and ``description``."""

    name: str
    default: Any
    description: str


def spec_parameters(spec_class) -> Iterator[SpecParameter]:
    """The parameters of :class:`OrbitSpec` or :class:`RobotSpec` (``PREFIX.field``)."""
    for f in fields(spec_class):
        yield SpecParameter(f"{spec_class.PREFIX}.{f.name}", f.default, f.metadata["doc"])


def spec_from_parameters(spec_class, value_of: Callable[[str], Any]):
    """``spec_class`` built from ``value_of(parameter name)`` for each of its
    :func:`spec_parameters`; ValueError (the spec's) for values it refuses."""
    return spec_class(**{f.name: value_of(f"{spec_class.PREFIX}.{f.name}")
                         for f in fields(spec_class)})


def missing_shared_parameters(shared: dict[str, Any]) -> list[SpecParameter]:
    """Of the orbit and robot parameters, those absent from the ``/**`` parameters
    ``shared`` (flattened names): every node completes them from the same default."""
    return [p for cls in (OrbitSpec, RobotSpec) for p in spec_parameters(cls)
            if p.name not in shared]
