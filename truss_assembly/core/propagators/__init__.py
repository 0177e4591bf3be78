"""Propagators of the robots' relative motion: one interface, three backends.

Frame and units everywhere: relative states ``[x, y, z, vx, vy, vz]`` (m, m/s) in the
target's LVLH frame (x radial out, y along-track, z orbit normal), t in s since the
target's periapsis, impulses in m/s (LVLH). See :mod:`.base` for the interface
(:class:`RelativePropagator`) and docs/execution.md for the models and their accuracy.

=============  ==========================================================================
``stm``        linear Yamanaka-Ankersen STM (the planners' model; exact for it)
``nonlinear``  two-body truth (scipy DOP853), target on its Keplerian orbit
``basilisk``   Basilisk spacecraft: point-mass Earth, optional J2 and differential drag
=============  ==========================================================================
"""

from __future__ import annotations

from truss_assembly.core.dynamics import Orbit
from truss_assembly.core.propagators.base import RelativePropagator
from truss_assembly.core.propagators.nonlinear import NonlinearPropagator
from truss_assembly.core.propagators.stm import StmPropagator

PROPAGATORS = ("stm", "nonlinear", "basilisk")
"""Backend names, as ``SimulationOptions.propagator`` and ``sim.propagator`` take them."""


def make_propagator(name: str, orbit: Orbit, t0: float = 0.0, *, rtol: float = 1e-11,
                    j2: bool = False, drag: bool = False, basilisk=None) -> RelativePropagator:
    """The backend ``name`` (one of :data:`PROPAGATORS`) for ``orbit``, starting at ``t0``
    (s since periapsis). ``rtol``: the nonlinear integration's relative tolerance;
    ``j2``, ``drag`` and ``basilisk`` (a
    :class:`~truss_assembly.core.propagators.basilisk.BasiliskOptions`): Basilisk only
    (ValueError for another backend with ``j2`` or ``drag`` set)."""
    if name not in PROPAGATORS:
        raise ValueError(f"propagator: expected one of {', '.join(PROPAGATORS)}, got {name!r}")
    if name != "basilisk" and (j2 or drag):
        raise ValueError(f"propagator {name!r}: j2 and drag need the basilisk propagator")
    if name == "stm":
        return StmPropagator(orbit)
    if name == "nonlinear":
        return NonlinearPropagator(orbit, rtol=rtol)
    from truss_assembly.core.propagators.basilisk import BasiliskPropagator

    return BasiliskPropagator(orbit, t0, j2=j2, drag=drag, options=basilisk)


__all__ = ["PROPAGATORS", "NonlinearPropagator", "RelativePropagator", "StmPropagator",
           "make_propagator"]
