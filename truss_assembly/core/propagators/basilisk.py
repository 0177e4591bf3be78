"""``basilisk`` backend: the target and every robot as Basilisk spacecraft.

Frame and units: relative states in the **target's Hill frame** = our LVLH (x radial out,
y along-track, z orbit normal), m, m/s; t in s since the target's periapsis; inertial
states in Basilisk's N frame (Earth-centred, equator = xy plane), m, m/s.

Model (`Basilisk <https://avslab.github.io/basilisk/>`_, package ``bsk``):

* one ``SimBaseClass`` simulation with one task holding the target and every robot as
  ``spacecraft.Spacecraft`` in point-mass translational mode
  (``pointMassTranslationalOnly``: 6 states each, no attitude), all integrated together
  by the target's integrator (``syncDynamicsIntegration``), fixed-step RK4 with steps of
  at most :attr:`BasiliskOptions.max_step_s`;
* Earth's gravity: point mass with ``mu`` = the orbit's; with ``j2`` the degree-2 zonal
  term from ``truss_assembly/data/earth_j2.csv`` (normalized C20 = -4.841653717360e-4,
  ``useSphericalHarmonicsGravityModel(file, 2)``; shipped, nothing is downloaded). Earth's
  rotation is not modelled (J2 is zonal, so it does not matter);
* with ``drag``: Basilisk's ``exponentialAtmosphere`` (rho = rho_ref exp(-(h - h_ref)/H),
  non-rotating) and one ``dragDynamicEffector`` (cannonball) per spacecraft, with the
  ballistic coefficient B = m / (C_D A) (kg/m^2) of :class:`BasiliskOptions` per robot and
  for the target (drag acceleration 0.5 rho v^2 / B); the density is sampled at the start
  of each integration step (Basilisk's zero-order hold of module inputs);
* the target starts on ``orbit`` (its Keplerian state at ``t0``), the orbit plane oriented
  by inclination, RAAN and argument of periapsis (these matter with J2 only). Under J2 or
  drag the target then leaves that Keplerian orbit: relative states are always read in
  the Hill frame of the *simulated* target (``orbitalMotion.rv2hill``'s frame, computed
  vectorised by ``dynamics.inertial_to_lvlh``).

Stepping: Basilisk's scheduler runs a task on a fixed time grid; the cell's events
(impulses at planned times) are not on one. So the propagator executes the task itself
(``SysModelTask.ExecuteTaskList(t_ns)``: every module's ``UpdateState`` in priority
order, exactly what the scheduler does at a task time) at the times asked for,
sub-stepped to at most ``max_step_s``; simulation time is integer ns since the
propagator's epoch. An impulse is a jump of the hub velocity state
(``dynManager.getStateObject(hub.nameOfHubVelocity).setState``).

Accuracy and cost (measured, docs/execution.md): without J2 and drag the relative states
agree with the ``nonlinear`` backend to < 1e-6 m over two orbits of the paper's orbit
(a = 7.2e6 m, e = 0.1); stepping 3 robots costs ~0.05 ms of CPU per 10 s tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import numpy as np

from truss_assembly.core.dynamics import Orbit, inertial_to_lvlh, lvlh_basis, lvlh_to_inertial
from truss_assembly.core.propagators.base import RelativePropagator, check_state

EARTH_RADIUS_M = 6378136.3
"""Equatorial radius of the Earth (m, EGM96), the J2 model's reference radius."""

_NS = 1_000_000_000


@dataclass(frozen=True)
class BasiliskOptions:
    """Options of :class:`BasiliskPropagator` (SI units).

    Attributes:
        inclination_rad, raan_rad, arg_periapsis_rad: orientation of the target orbit's
            plane in Earth's equatorial frame (rad); only J2 sees them. Default: 51.6 deg
            inclination (ISS-like), RAAN and argument of periapsis 0.
        max_step_s: longest RK4 step (s); an advance is cut into equal steps no longer.
        target_ballistic_coefficient_kgpm2: B = m / (C_D A) of the target (kg/m^2, drag).
        robot_ballistic_coefficients_kgpm2: B of robot 1, 2, ... (kg/m^2); robots beyond
            the list take its last value (an empty list: the target's, no differential drag).
        atmosphere_reference_density_kgpm3: rho_ref (kg/m^3) at the reference altitude.
        atmosphere_reference_altitude_m: h_ref (m above the equatorial radius).
        atmosphere_scale_height_m: H (m).
    """

    inclination_rad: float = math.radians(51.6)
    raan_rad: float = 0.0
    arg_periapsis_rad: float = 0.0
    max_step_s: float = 5.0
    target_ballistic_coefficient_kgpm2: float = 100.0
    robot_ballistic_coefficients_kgpm2: tuple[float, ...] = (50.0,)
    atmosphere_reference_density_kgpm3: float = 2.0e-12
    atmosphere_reference_altitude_m: float = 400.0e3
    atmosphere_scale_height_m: float = 60.0e3

    def __post_init__(self):
        for name in ("inclination_rad", "raan_rad", "arg_periapsis_rad",
                     "atmosphere_reference_altitude_m"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"BasiliskOptions.{name}: must be finite, got {value!r}")
        for name in ("max_step_s", "target_ballistic_coefficient_kgpm2",
                     "atmosphere_scale_height_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"BasiliskOptions.{name}: must be > 0, got {value!r}")
        if not (math.isfinite(self.atmosphere_reference_density_kgpm3)
                and self.atmosphere_reference_density_kgpm3 >= 0):
            raise ValueError("BasiliskOptions.atmosphere_reference_density_kgpm3: must be "
                             f">= 0, got {self.atmosphere_reference_density_kgpm3!r}")
        coeffs = tuple(float(b) for b in self.robot_ballistic_coefficients_kgpm2)
        if not all(math.isfinite(b) and b > 0 for b in coeffs):
            raise ValueError("BasiliskOptions.robot_ballistic_coefficients_kgpm2: each must "
                             f"be > 0 kg/m^2, got {coeffs!r}")
        object.__setattr__(self, "robot_ballistic_coefficients_kgpm2", coeffs)

    def ballistic_coefficient(self, robot_id: int) -> float:
        """B (kg/m^2) of robot ``robot_id`` (>= 1)."""
        coeffs = self.robot_ballistic_coefficients_kgpm2
        if not coeffs:
            return self.target_ballistic_coefficient_kgpm2
        return coeffs[min(robot_id, len(coeffs)) - 1]


def j2_gravity_file() -> str:
    """Path of the shipped degree-2 (J2 only) Earth gravity file (package data)."""
    return str(resources.files("truss_assembly").joinpath("data", "earth_j2.csv"))


def perifocal_to_inertial(options: BasiliskOptions) -> np.ndarray:
    """Rotation (3, 3) from the orbit's perifocal frame (``Orbit.target_state_eci``) to the
    equatorial inertial frame: R3(-RAAN) R1(-i) R3(-argp)."""
    def rot_z(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    c, s = math.cos(options.inclination_rad), math.sin(options.inclination_rad)
    rot_x = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return rot_z(options.raan_rad) @ rot_x @ rot_z(options.arg_periapsis_rad)


class BasiliskPropagator(RelativePropagator):
    """The target and N robots in one Basilisk simulation (module docstring).

    ``BasiliskPropagator(orbit, t0, j2=False, drag=False, options=None)``: the target
    starts at its Keplerian state of ``orbit`` at ``t0`` (s since periapsis). Robots are
    added by :meth:`set_state`; adding one rebuilds the simulation (at the current time,
    from the current inertial states), so add robots before flying for speed.
    """

    name = "basilisk"

    def __init__(self, orbit: Orbit, t0: float = 0.0, j2: bool = False, drag: bool = False,
                 options: BasiliskOptions | None = None):
        super().__init__(orbit)
        self.j2 = bool(j2)
        self.drag = bool(drag)
        self.options = options or BasiliskOptions()
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ValueError(f"BasiliskPropagator.t0: must be finite, got {t0!r}")
        rot = perifocal_to_inertial(self.options)
        r_t, v_t = orbit.target_state_eci(t0)
        self._build(t0, rot @ r_t, rot @ v_t, {})

    # ------------------------------------------------------------------ interface
    @property
    def robot_ids(self) -> list[int]:
        return sorted(self._robots)

    @property
    def t(self) -> float:
        """Current simulation time (s since periapsis)."""
        return self._epoch + self._t_ns / _NS

    def set_state(self, robot_id: int, t: float, state) -> None:
        x = check_state("state", state)
        self._step_to(t)
        r_t, v_t = self._inertial(self._target)
        rel = lvlh_to_inertial(x, r_t, v_t)
        robot_id = int(robot_id)
        if robot_id not in self._robots:
            robots = {r: self._inertial(sc) for r, sc in self._robots.items()}
            robots[robot_id] = (r_t + rel[:3], v_t + rel[3:])
            self._build(self.t, r_t, v_t, robots)
            return
        sc = self._robots[robot_id]
        self._pos_state(sc).setState((r_t + rel[:3]).reshape(3, 1).tolist())
        self._vel_state(sc).setState((v_t + rel[3:]).reshape(3, 1).tolist())

    def state(self, robot_id: int, t: float) -> np.ndarray:
        sc = self._robot(robot_id)
        self._step_to(t)
        r_t, v_t = self._inertial(self._target)
        r_c, v_c = self._inertial(sc)
        return inertial_to_lvlh(np.r_[r_c - r_t, v_c - v_t], r_t, v_t)

    def states(self, t: float) -> dict[int, np.ndarray]:
        self._step_to(t)
        ids = self.robot_ids
        if not ids:
            return {}
        r_t, v_t = self._inertial(self._target)
        rel = np.array([np.r_[(rv := self._inertial(self._robots[r]))[0] - r_t, rv[1] - v_t]
                        for r in ids])
        n = len(ids)
        out = inertial_to_lvlh(rel, np.broadcast_to(r_t, (n, 3)), np.broadcast_to(v_t, (n, 3)))
        return dict(zip(ids, out))

    def advance(self, robot_id: int, t: float) -> None:
        self._robot(robot_id)
        self._step_to(t)

    def advance_all(self, t: float) -> None:
        self._step_to(t)

    def epoch(self, robot_id: int) -> float:
        self._robot(robot_id)
        return self.t

    def apply_impulse(self, robot_id: int, t: float, dv) -> np.ndarray:
        sc = self._robot(robot_id)
        self._step_to(t)
        r_t, v_t = self._inertial(self._target)
        basis, _ = lvlh_basis(r_t, v_t)
        velocity = self._vel_state(sc)
        v_new = np.asarray(velocity.getState(), dtype=float).ravel() + basis @ np.asarray(dv)
        velocity.setState(v_new.reshape(3, 1).tolist())
        return self.state(robot_id, t)

    def target_state_inertial(self) -> tuple[np.ndarray, np.ndarray]:
        """The simulated target's position and velocity (m, m/s, inertial N frame) now."""
        return self._inertial(self._target)

    def snapshot(self) -> dict:
        return {"t": self.t, "target": self._inertial(self._target),
                "robots": {r: self._inertial(sc) for r, sc in self._robots.items()}}

    def restore(self, snap: dict) -> None:
        r_t, v_t = snap["target"]
        self._build(float(snap["t"]), np.asarray(r_t, dtype=float),
                    np.asarray(v_t, dtype=float),
                    {int(r): (np.asarray(p, dtype=float), np.asarray(v, dtype=float))
                     for r, (p, v) in snap["robots"].items()})

    # ------------------------------------------------------------------ internals
    def _robot(self, robot_id: int):
        try:
            return self._robots[int(robot_id)]
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"robot {robot_id!r}: unknown to the propagator "
                             f"(known: {self.robot_ids})") from None

    @staticmethod
    def _pos_state(sc):
        return sc.dynManager.getStateObject(sc.hub.nameOfHubPosition)

    @staticmethod
    def _vel_state(sc):
        return sc.dynManager.getStateObject(sc.hub.nameOfHubVelocity)

    def _inertial(self, sc) -> tuple[np.ndarray, np.ndarray]:
        return (np.asarray(self._pos_state(sc).getState(), dtype=float).ravel(),
                np.asarray(self._vel_state(sc).getState(), dtype=float).ravel())

    def _step_to(self, t: float) -> None:
        """Execute the task up to ``t`` (s) in equal steps of at most ``max_step_s``."""
        t = float(t)
        target_ns = int(round((t - self._epoch) * _NS))
        if target_ns < self._t_ns:
            raise ValueError(f"basilisk: t = {t} s is before the simulation time {self.t} s "
                             "(time only moves forward)")
        span = target_ns - self._t_ns
        if span == 0:
            return
        steps = max(1, math.ceil(span / (self.options.max_step_s * _NS)))
        for k in range(1, steps + 1):
            self._task.ExecuteTaskList(self._t_ns + (span * k) // steps)
        self._t_ns = target_ns

    def _spacecraft(self, tag: str, r, v, ballistic_kgpm2: float):
        from Basilisk.simulation import dragDynamicEffector, spacecraft

        sc = spacecraft.Spacecraft()
        sc.ModelTag = tag
        sc.pointMassTranslationalOnly = True
        # the mass is B itself with C_D A = 1 m^2: the drag acceleration is 0.5 rho v^2 / B
        sc.hub.mHub = float(ballistic_kgpm2)
        sc.hub.r_CN_NInit = np.asarray(r, dtype=float).reshape(3, 1).tolist()
        sc.hub.v_CN_NInit = np.asarray(v, dtype=float).reshape(3, 1).tolist()
        self._gravity.addBodiesTo(sc)
        if self.drag:
            effector = dragDynamicEffector.DragDynamicEffector()
            effector.ModelTag = f"drag_{tag}"
            effector.coreParams.projectedArea = 1.0
            effector.coreParams.dragCoeff = 1.0
            self._atmosphere.addSpacecraftToModel(sc.scStateOutMsg)
            effector.atmoDensInMsg.subscribeTo(self._atmosphere.envOutMsgs[-1])
            sc.addDynamicEffector(effector)
            self._keep.append(effector)
        return sc

    def _build(self, t_epoch: float, r_t, v_t, robots: dict) -> None:
        """A new simulation at ``t_epoch`` (s) with the target and ``robots`` (id ->
        inertial (r, v)); Basilisk time restarts at 0 ns (the dynamics are autonomous:
        no Earth rotation, a time-invariant atmosphere)."""
        from Basilisk.simulation import exponentialAtmosphere
        from Basilisk.utilities import SimulationBaseClass, simIncludeGravBody

        opts = self.options
        self._keep = []                  # Python references Basilisk needs alive
        sim = SimulationBaseClass.SimBaseClass()
        process = sim.CreateNewProcess("cell")
        process.addTask(sim.CreateNewTask("dynamics", int(opts.max_step_s * _NS)))
        gravity = simIncludeGravBody.gravBodyFactory()
        earth = gravity.createEarth()
        earth.isCentralBody = True
        earth.mu = self.orbit.mu
        if self.j2:
            earth.useSphericalHarmonicsGravityModel(j2_gravity_file(), 2)
            earth.spherHarm.muBody = self.orbit.mu
        self._gravity = gravity
        if self.drag:
            atmosphere = exponentialAtmosphere.ExponentialAtmosphere()
            atmosphere.ModelTag = "atmosphere"
            atmosphere.planetRadius = EARTH_RADIUS_M
            atmosphere.scaleHeight = opts.atmosphere_scale_height_m
            atmosphere.baseDensity = opts.atmosphere_reference_density_kgpm3 * math.exp(
                opts.atmosphere_reference_altitude_m / opts.atmosphere_scale_height_m)
            self._atmosphere = atmosphere
        target = self._spacecraft("target", r_t, v_t, opts.target_ballistic_coefficient_kgpm2)
        robot_scs = {rid: self._spacecraft(f"robot_{rid}", rv[0], rv[1],
                                           opts.ballistic_coefficient(rid))
                     for rid, rv in sorted(robots.items())}
        for sc in robot_scs.values():
            target.syncDynamicsIntegration(sc)
        if self.drag:                    # the density first, then the dynamics
            sim.AddModelToTask("dynamics", self._atmosphere, 20)
            for effector in self._keep:
                sim.AddModelToTask("dynamics", effector, 15)
        sim.AddModelToTask("dynamics", target, 10)
        for sc in robot_scs.values():
            sim.AddModelToTask("dynamics", sc, 10)
        sim.InitializeSimulation()
        self._sim = sim
        self._task = sim.TaskList[0].TaskData
        self._target = target
        self._robots = robot_scs
        self._epoch = float(t_epoch)
        self._t_ns = 0


__all__ = ["BasiliskOptions", "BasiliskPropagator", "EARTH_RADIUS_M", "j2_gravity_file",
           "perifocal_to_inertial"]
