"""Relative motion on an elliptical orbit: Yamanaka–Ankersen state transition matrix.

Frame and units, used everywhere in this module:

* the **target's LVLH/Hill frame**: x radial outward (along the target's position vector),
  y along-track (completes the triad, along the velocity for a circular orbit), z along the
  target orbit's angular momentum;
* SI units (m, m/s, s, rad);
* time ``t`` in seconds since the target's periapsis passage;
* relative state ``[x, y, z, vx, vy, vz]`` with **time** derivatives (d/dt, not d/dnu),
  taken in the rotating LVLH frame.

The linearized relative motion about a Keplerian target orbit is the Tschauner–Hempel (TH)
system. With true anomaly nu as independent variable, rho = 1 + e cos(nu) and the
transformed coordinates ``x~ = rho x`` (same for y, z) it reads (' = d/dnu)::

    x~'' = 3 x~ / rho + 2 y~'
    y~'' = -2 x~'
    z~'' = -z~

Its fundamental solutions are those of Yamanaka & Ankersen, "New state transition matrix
for relative motion on an arbitrary elliptical orbit", J. Guidance Control Dyn. 25(1),
2002. Their frame has x along-track, y = -orbit normal and z radial *inward*; here they are
rewritten in our frame (x_YA = y, y_YA = -z, z_YA = -x). With s = rho sin(nu),
c = rho cos(nu) and J = k^2 (t - t0), k^2 = h / p^2 = sqrt(mu / p^3) (so dJ/dnu = 1/rho^2),
the four in-plane modes ``(x~, y~)`` are::

    (0, 1)                 constant along-track offset
    (s, c (1 + 1/rho))
    (c, -s (1 + 1/rho))
    (2 - 3 e s J, -3 rho^2 J)   the secular (drift) mode

and out of plane ``z~ = cos(nu - nu0) z~0 + sin(nu - nu0) z~0'``. The inverse at the initial
anomaly (YA's "pseudo-initial value" matrix, J = 0 there) is written in closed form
(:func:`_inplane_inverse`, uses the Wronskian ``-(1 - e^2)``), no ``np.linalg.inv``.
The physical state follows from ``x = x~ / rho`` and
``dx/dt = k^2 (e sin(nu) x~ + rho x~')`` (d/dt = nu_dot d/dnu, nu_dot = k^2 rho^2).

Paper mapping (Guo et al., eqs. 8–11): eq. 8 is :meth:`Orbit.stm` split in 3×3 blocks
``Phi11 = Phi[:3, :3]``, ``Phi12 = Phi[:3, 3:]``, ``Phi21 = Phi[3:, :3]``,
``Phi22 = Phi[3:, 3:]``. Eq. 9's ``Delta V_i^-`` is the velocity right *after* the departure
burn (:attr:`TwoImpulseArc.v_depart`); eq. 10's ``Delta V_i^+`` is the velocity on arrival,
*before* any burn (:attr:`TwoImpulseArc.v_arrive`); eq. 10 writes ``Phi21 r + Phi22 v`` with
``v(t_i) = Delta V_i^-``, i.e. the paper's "Delta V" symbols are velocities, not
increments. The velocity *increment* at a waypoint (eq. 11) is the next arc's departure
velocity minus the previous arc's arrival velocity; at the start of an arc it is
:attr:`TwoImpulseArc.dv_depart` = ``v_depart - v0``, at the goal it is
``v_goal - v_arrive`` (:meth:`TwoImpulseArc.dv_arrive_to`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

MU_EARTH = 3.986004418e14
"""Earth's gravitational parameter, m^3/s^2 (EGM96/WGS84 value)."""

_TWO_PI = 2.0 * math.pi


def _finite_array(name: str, value, last: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if last is not None and (arr.ndim == 0 or arr.shape[-1] != last):
        raise ValueError(f"{name}: expected shape (..., {last}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite (got NaN or inf)")
    return arr


class Orbit:
    """A Keplerian target orbit and the linear relative motion about it.

    Parameters: semi-major axis ``a`` (m, > 0), eccentricity ``e`` (0 <= e < 1),
    gravitational parameter ``mu`` (m^3/s^2, > 0, default Earth). Time ``t`` is in s since
    the target's periapsis passage; relative states are ``[x, y, z, vx, vy, vz]`` (m, m/s)
    in the target LVLH frame (x radial out, y along-track, z orbit normal).

    Attributes: ``a``, ``e``, ``mu``, ``n`` (mean motion, rad/s), ``period`` (s),
    ``p`` (semi-latus rectum, m), ``h`` (specific angular momentum, m^2/s),
    ``k2`` (= h / p^2 = sqrt(mu/p^3), 1/s). Instances are immutable.
    """

    __slots__ = ("a", "e", "mu", "n", "period", "p", "h", "k2", "_eta")

    def __init__(self, a: float, e: float, mu: float = MU_EARTH):
        for name, v in (("a", a), ("e", e), ("mu", mu)):
            if not isinstance(v, (int, float, np.floating, np.integer)) or isinstance(v, bool):
                raise ValueError(f"Orbit.{name}: expected a real number, got {v!r}")
            if not math.isfinite(float(v)):
                raise ValueError(f"Orbit.{name}: must be finite, got {v!r}")
        a, e, mu = float(a), float(e), float(mu)
        if a <= 0.0:
            raise ValueError(f"Orbit.a: semi-major axis must be > 0 m, got {a!r}")
        if not 0.0 <= e < 1.0:
            raise ValueError(f"Orbit.e: eccentricity must satisfy 0 <= e < 1, got {e!r}")
        if mu <= 0.0:
            raise ValueError(f"Orbit.mu: must be > 0 m^3/s^2, got {mu!r}")
        s = object.__setattr__
        s(self, "a", a)
        s(self, "e", e)
        s(self, "mu", mu)
        s(self, "n", math.sqrt(mu / a**3))
        s(self, "period", _TWO_PI / self.n)
        s(self, "p", a * (1.0 - e * e))
        s(self, "h", math.sqrt(mu * self.p))
        s(self, "k2", self.h / self.p**2)
        s(self, "_eta", math.sqrt(1.0 - e * e))

    def __setattr__(self, name, value):
        raise AttributeError("Orbit is immutable")

    def __repr__(self) -> str:
        return f"Orbit(a={self.a!r}, e={self.e!r}, mu={self.mu!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Orbit) and (self.a, self.e, self.mu) == (
            other.a, other.e, other.mu)

    def __hash__(self) -> int:
        return hash((self.a, self.e, self.mu))

    # ------------------------------------------------------------------ Kepler
    def eccentric_anomaly(self, t) -> np.ndarray:
        """Eccentric anomaly E (rad, in (-pi, pi]) at times ``t`` (s since periapsis).

        Vectorized Newton iteration on Kepler's equation ``E - e sin E = M`` with the mean
        anomaly reduced to (-pi, pi] (so any number of revolutions is handled) and Danby's
        starter ``E0 = M + 0.85 e sign(sin M)``; iterates until every |dE| < 1e-15 rad
        (typically 3–6 iterations for e <= 0.9).
        """
        t = _finite_array("t", t)
        m = math.pi - np.mod(math.pi - self.n * t, _TWO_PI)
        e = self.e
        if e == 0.0:
            return m
        if m.ndim == 0:                            # scalar fast path, same iteration
            mf = float(m)
            E = mf + 0.85 * e * math.copysign(1.0, math.sin(mf)) if mf != 0.0 else 0.0
            for _ in range(50):
                dE = (E - e * math.sin(E) - mf) / (1.0 - e * math.cos(E))
                E -= dE
                if abs(dE) < 1e-15:
                    break
            return np.asarray(E)
        E = m + 0.85 * e * np.sign(np.sin(m))
        for _ in range(50):
            f = E - e * np.sin(E) - m
            dE = f / (1.0 - e * np.cos(E))
            E = E - dE
            if np.all(np.abs(dE) < 1e-15):
                break
        return E

    def true_anomaly(self, t) -> np.ndarray:
        """True anomaly nu (rad, in (-pi, pi]) of the target at ``t`` (s since periapsis).

        Broadcasts over any shape of ``t``; accurate to ~1e-13 rad for e <= 0.9.
        """
        E = self.eccentric_anomaly(t)
        e = self.e
        return 2.0 * np.arctan2(math.sqrt(1.0 + e) * np.sin(0.5 * E),
                                math.sqrt(1.0 - e) * np.cos(0.5 * E))

    def time_from_true_anomaly(self, nu, revolution=0) -> np.ndarray:
        """Time (s since periapsis) at which the target reaches true anomaly ``nu`` (rad).

        ``nu`` is taken modulo 2 pi; the result lies in
        ``[revolution * period, (revolution + 1) * period)`` (``revolution`` may be an
        integer array broadcasting with ``nu``). Inverse of :meth:`true_anomaly`.
        """
        nu = _finite_array("nu", nu)
        rev = np.asarray(revolution)
        if not np.issubdtype(rev.dtype, np.integer):
            raise ValueError(f"revolution: expected integer(s), got {revolution!r}")
        e = self.e
        E = 2.0 * np.arctan2(math.sqrt(1.0 - e) * np.sin(0.5 * nu),
                             math.sqrt(1.0 + e) * np.cos(0.5 * nu))
        m = np.mod(E - e * np.sin(E), _TWO_PI)
        m = np.where(m >= _TWO_PI, m - _TWO_PI, m)   # np.mod(-tiny, 2 pi) can round to 2 pi
        return (m + _TWO_PI * rev) / self.n

    def radius(self, t) -> np.ndarray:
        """Target orbit radius r (m) at ``t`` (s since periapsis)."""
        return self.p / (1.0 + self.e * np.cos(self.true_anomaly(t)))

    def anomaly_rate(self, t) -> np.ndarray:
        """d nu/dt (rad/s) at ``t`` = LVLH frame rotation rate about z."""
        rho = 1.0 + self.e * np.cos(self.true_anomaly(t))
        return self.k2 * rho * rho

    def target_state_eci(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Target position and velocity (m, m/s), shape ``t.shape + (3,)``, in the
        perifocal inertial frame (X to periapsis, Z along the angular momentum)."""
        nu = self.true_anomaly(t)
        r = self.p / (1.0 + self.e * np.cos(nu))
        cn, sn = np.cos(nu), np.sin(nu)
        z = np.zeros_like(nu)
        pos = np.stack([r * cn, r * sn, z], axis=-1)
        g = math.sqrt(self.mu / self.p)
        vel = np.stack([-g * sn, g * (self.e + cn), z], axis=-1)
        return pos, vel

    # --------------------------------------------------------------------- STM
    def stm(self, t0, t) -> np.ndarray:
        """State transition matrix Phi(t, t0) of the linearized relative motion (eq. 8).

        ``x(t) = Phi(t, t0) x(t0)`` for relative states ``[x, y, z, vx, vy, vz]`` (m, m/s,
        target LVLH, d/dt derivatives); ``t0``, ``t`` in s since periapsis, broadcast
        against each other; returns shape ``broadcast(t0, t).shape + (6, 6)``.
        Yamanaka–Ankersen solution of the Tschauner–Hempel equations (module docstring);
        equals Clohessy–Wiltshire for e = 0. Valid for any t (t < t0 too, many revolutions).
        Pure numpy, no Python loop over times.
        """
        t0 = _finite_array("t0", t0)
        t = _finite_array("t", t)
        # anomalies on each argument's own shape (t0 is often a scalar), J on the broadcast
        F = _fundamental(self.e, self.k2, self.true_anomaly(t), self.k2 * (t - t0))
        if t0.ndim == 0:                        # cached: simulators reuse the epoch
            Minv = _fundamental_inverse_cached(self.e, self.k2, float(self.true_anomaly(t0)))
        else:
            Minv = _fundamental_inverse(self.e, self.k2, self.true_anomaly(t0))
        if Minv.ndim == 2:                      # common epoch: one GEMM
            return (F.reshape(-1, 6) @ Minv).reshape(F.shape)
        return np.matmul(F, Minv)

    def propagate(self, x0, t0, t) -> np.ndarray:
        """Relative state(s) at ``t`` from state(s) ``x0`` at ``t0`` (linear, via :meth:`stm`).

        ``x0`` has shape ``(..., 6)`` (m, m/s, LVLH); ``t0``, ``t`` (s since periapsis)
        broadcast with ``x0.shape[:-1]`` by numpy rules; result shape
        ``broadcast(x0.shape[:-1], t0.shape, t.shape) + (6,)``. E.g. one state ``(6,)`` over
        times ``(M,)`` gives ``(M, 6)``; states ``(N, 1, 6)`` over ``(M,)`` give
        ``(N, M, 6)`` (computed as one matrix product when t0 is common).
        See :meth:`propagate_grid` for the states × times outer product.
        """
        x0 = _finite_array("x0", x0, last=6)
        t0 = _finite_array("t0", t0)
        t = _finite_array("t", t)
        phi = self.stm(t0, t)
        bshape = np.broadcast_shapes(x0.shape[:-1], phi.shape[:-2])
        # fast path: the STM batch and the state batch broadcast as an outer product
        return _apply(phi, x0, bshape)

    def propagate_grid(self, x0, t0, t) -> np.ndarray:
        """States ``x0`` (N, 6) at common epoch ``t0`` (scalar, s) propagated to every time
        of ``t`` (M,): returns (N, M, 6). One STM per time, then a single matrix product."""
        x0 = _finite_array("x0", x0, last=6).reshape(-1, 6)
        t = _finite_array("t", t).reshape(-1)
        phi = self.stm(float(t0), t)  # (M, 6, 6)
        return apply_stm_grid(phi, x0)

    def mode_amplitudes(self, x0, t0) -> np.ndarray:
        """Amplitudes of the linear relative-motion modes of state(s) ``x0`` at ``t0``.

        ``x0`` (..., 6) (m, m/s, LVLH) at ``t0`` (s since periapsis), returns (..., 6):
        ``[a1, a2, a3, a4, z~0, z~0']`` with the in-plane modes of the module docstring
        taken with J = 0 at ``t0``; ``a4`` is the secular (along-track drift) amplitude.
        """
        x0 = _finite_array("x0", x0, last=6)
        t0 = _finite_array("t0", t0)
        nu0 = self.true_anomaly(t0)
        shape = np.broadcast_shapes(x0.shape[:-1], nu0.shape)
        x0 = np.broadcast_to(x0, shape + (6,))
        nu0 = np.broadcast_to(nu0, shape)
        e, k2 = self.e, self.k2
        rho0 = 1.0 + e * np.cos(nu0)
        es0 = e * np.sin(nu0)
        x, y, z, vx, vy, vz = np.moveaxis(x0, -1, 0)
        tilde = np.stack([rho0 * x, rho0 * y, vx / (k2 * rho0) - es0 * x,
                          vy / (k2 * rho0) - es0 * y], axis=-1)
        amp = np.einsum("...ij,...j->...i", _inplane_inverse(e, nu0), tilde)
        return np.concatenate([amp, (rho0 * z)[..., None],
                               (vz / (k2 * rho0) - es0 * z)[..., None]], axis=-1)

    def drift_free(self, x0, t0) -> np.ndarray:
        """State(s) ``x0`` (..., 6) at ``t0`` with ``vy`` changed so that the linear motion
        is periodic (secular amplitude a4 = 0): a closed relative orbit, repeating every
        target period. Same frame and units as :meth:`propagate`."""
        x0 = np.array(_finite_array("x0", x0, last=6), dtype=float)
        t0 = _finite_array("t0", t0)
        x0, t0 = np.broadcast_arrays(x0, t0[..., None])
        x0 = x0.copy()
        t0 = t0[..., 0]
        base = x0.copy()
        base[..., 4] = 0.0
        a_base = self.mode_amplitudes(base, t0)[..., 3]
        unit = np.zeros_like(x0)
        unit[..., 4] = 1.0
        a_unit = self.mode_amplitudes(unit, t0)[..., 3]   # linear in vy: d a4 / d vy
        x0[..., 4] = -a_base / a_unit
        return x0

    # ------------------------------------------------------------- two impulse
    def two_impulse(self, r0, v0, r1, t0, dt, rcond: float = 1e-10) -> TwoImpulseArc:
        """Coasting arc from position ``r0`` at ``t0`` to ``r1`` at ``t0 + dt`` (eqs. 9–11).

        ``r0``, ``v0`` (velocity before the departure burn), ``r1``: shape ``(..., 3)`` in m,
        m/s (LVLH); ``t0`` (s since periapsis) and ``dt`` (s) broadcast with them.
        ``v_depart = Phi12^-1 (r1 - Phi11 r0)`` (eq. 9, batched ``np.linalg.solve``),
        ``v_arrive = Phi21 r0 + Phi22 v_depart`` (eq. 10), ``dv_depart = v_depart - v0``.
        An arc is ``singular`` (its velocities NaN, a ``reason`` given) when ``dt == 0`` or
        Phi12 is ill-conditioned: ``sigma_min / sigma_max < rcond`` (e.g. full-period
        transfers on a circular orbit, or out-of-plane half periods).
        """
        r0 = _finite_array("r0", r0, last=3)
        v0 = _finite_array("v0", v0, last=3)
        r1 = _finite_array("r1", r1, last=3)
        t0 = _finite_array("t0", t0)
        dt = _finite_array("dt", dt)
        phi = self.stm(t0, t0 + dt)
        shape = np.broadcast_shapes(r0.shape[:-1], v0.shape[:-1], r1.shape[:-1],
                                    phi.shape[:-2])
        phi = np.broadcast_to(phi, shape + (6, 6))
        r0 = np.broadcast_to(r0, shape + (3,))
        v0 = np.broadcast_to(v0, shape + (3,))
        r1 = np.broadcast_to(r1, shape + (3,))
        dt_b = np.broadcast_to(dt, shape)
        p11, p12 = phi[..., :3, :3], phi[..., :3, 3:]
        p21, p22 = phi[..., 3:, :3], phi[..., 3:, 3:]
        sv = np.linalg.svd(p12, compute_uv=False)
        ratio = np.divide(sv[..., -1], sv[..., 0], out=np.zeros(shape),
                          where=sv[..., 0] > 0)
        singular = (ratio < rcond) | (dt_b == 0)
        reason = np.full(shape, "", dtype=object)
        reason[ratio < rcond] = "Phi12 singular (sigma_min/sigma_max < rcond): the " \
            "position at t0+dt does not depend on v_depart in some direction " \
            "(e.g. a full-period transfer); choose another flight time"
        reason[dt_b == 0] = "dt == 0: no coasting arc"
        rhs = r1 - np.einsum("...ij,...j->...i", p11, r0)
        safe = np.where(singular[..., None, None], np.eye(3), p12)
        vd = np.linalg.solve(safe, rhs[..., None])[..., 0]
        va = (np.einsum("...ij,...j->...i", p21, r0) + np.einsum("...ij,...j->...i", p22, vd))
        vd = np.where(singular[..., None], np.nan, vd)
        va = np.where(singular[..., None], np.nan, va)
        return TwoImpulseArc(v_depart=vd, v_arrive=va, dv_depart=vd - v0,
                             singular=singular, cond_ratio=ratio, reason=reason)


@dataclass(frozen=True)
class TwoImpulseArc:
    """Result of :meth:`Orbit.two_impulse` (m/s, target LVLH; shapes ``(..., 3)``).

    Attributes:
        v_depart: velocity right after the departure burn (paper's Delta V^-, eq. 9).
        v_arrive: velocity on arrival at r1, before any burn (paper's Delta V^+, eq. 10).
        dv_depart: ``v_depart - v0``, the departure impulse (eq. 11 at the start point).
        singular: ``(...,)`` bool, Phi12 (near-)singular or dt == 0; v_* are NaN there.
        cond_ratio: ``(...,)`` sigma_min / sigma_max of Phi12 (0 = exactly singular).
        reason: ``(...,)`` object array of str, why an arc is singular ("" when not).
    """

    v_depart: np.ndarray
    v_arrive: np.ndarray
    dv_depart: np.ndarray
    singular: np.ndarray
    cond_ratio: np.ndarray
    reason: np.ndarray

    def dv_arrive_to(self, v_goal) -> np.ndarray:
        """Arrival impulse (m/s, LVLH) that matches velocity ``v_goal`` at r1 (eq. 11):
        ``v_goal - v_arrive``; ``v_goal = 0`` stops the robot at r1."""
        return np.asarray(v_goal, dtype=float) - self.v_arrive


# ---------------------------------------------------------------------------- internals
def _inplane_inverse(e: float, nu0: np.ndarray) -> np.ndarray:
    """Closed-form inverse of the in-plane fundamental matrix at J = 0.

    Maps the transformed initial state ``[x~, y~, x~', y~']`` (d/dnu) to the mode
    amplitudes ``[a1, a2, a3, a4]`` of the modes listed in the module docstring.
    Derivation: ``C = y~' + 2 x~`` is a constant of the motion equal to
    ``e a3 + a4``; with it, ``x~`` and ``x~'`` at nu0 give a 2×2 system for (a2, a3) whose
    determinant is the constant ``-(1 - e^2)``; ``a1`` follows from ``y~``.
    Returns shape ``nu0.shape + (4, 4)``.
    """
    sn, cn = np.sin(nu0), np.cos(nu0)
    rho = 1.0 + e * cn
    s, c = rho * sn, rho * cn
    ds = cn + e * (cn * cn - sn * sn)          # s' = cos nu + e cos 2nu
    dc = -(sn + 2.0 * e * sn * cn)             # c' = -(sin nu + e sin 2nu)
    es_r2 = e * s / (rho * rho)
    q = dc + 3.0 * e * es_r2                   # c' + 3 e^2 s / rho^2
    m = c - 2.0 * e
    det = -(1.0 - e * e)
    z = np.zeros_like(nu0)
    one = np.ones_like(nu0)
    # rows over the initial state [x~, y~, x~', y~']
    C = np.stack([2 * one, z, z, one], axis=-1)
    R1 = np.stack([-3 * one, z, z, -2 * one], axis=-1)
    R2 = np.stack([6 * es_r2, z, one, 3 * es_r2], axis=-1)
    a2 = (q[..., None] * R1 - m[..., None] * R2) / det
    a3 = (s[..., None] * R2 - ds[..., None] * R1) / det
    a4 = C - e * a3
    f = 1.0 + 1.0 / rho
    ey = np.stack([z, one, z, z], axis=-1)
    a1 = ey - (c * f)[..., None] * a2 + (s * f)[..., None] * a3
    return np.stack([a1, a2, a3, a4], axis=-2)


def _fundamental(e: float, k2: float, nu: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Physical fundamental matrix at anomaly ``nu`` and ``J = k^2 (t - t0)``.

    Columns: amplitudes ``[a1, a2, a3, a4, a5, a6]`` (in-plane modes of the module
    docstring, out-of-plane ``z~ = a5 cos nu + a6 sin nu``); rows: the physical state
    ``[x, y, z, vx, vy, vz]`` (m, m/s) via ``x = x~/rho``, ``vx = k2 (e sin nu x~ + rho x~')``.
    Shape ``broadcast(nu, J).shape + (6, 6)``.
    """
    nu, J = np.broadcast_arrays(nu, J)
    sn, cn = np.sin(nu), np.cos(nu)
    rho = 1.0 + e * cn
    s, c = rho * sn, rho * cn
    ds = cn + e * (cn * cn - sn * sn)           # s' = cos nu + e cos 2nu
    dc = -(sn + 2.0 * e * sn * cn)              # c' = -(sin nu + e sin 2nu)
    f = 1.0 + 1.0 / rho
    ir = 1.0 / rho
    es = e * sn
    x4 = 2.0 - 3.0 * e * s * J
    dx4 = -3.0 * e * (ds * J + s * ir * ir)
    y4 = -3.0 * rho * rho * J
    kr = k2 * rho
    ke = k2 * es
    z = 0.0
    # tilde columns of each mode
    xt = (z, s, c, x4)
    yt = (1.0, c * f, -s * f, y4)
    dxt = (z, ds, dc, dx4)
    dyt = (z, -2.0 * s, e - 2.0 * c, 1.0 - 2.0 * x4)
    out = np.zeros((6, 6) + rho.shape)         # filled entry-wise (contiguous writes)
    for j in range(4):
        out[0, j] = xt[j] * ir
        out[1, j] = yt[j] * ir
        out[3, j] = ke * xt[j] + kr * dxt[j]
        out[4, j] = ke * yt[j] + kr * dyt[j]
    out[2, 4] = cn * ir
    out[2, 5] = sn * ir
    out[5, 4] = ke * cn - kr * sn
    out[5, 5] = ke * sn + kr * cn
    return np.ascontiguousarray(np.moveaxis(out, (0, 1), (-2, -1)))


def _fundamental_inverse(e: float, k2: float, nu0: np.ndarray) -> np.ndarray:
    """Closed-form inverse of :func:`_fundamental` at ``nu0`` with J = 0 (YA's
    "pseudo-initial value" matrix): physical state -> mode amplitudes, ``nu0.shape + (6, 6)``.
    Uses the tilde transform ``x~ = rho0 x``, ``x~' = vx / (k2 rho0) - e sin nu0 x``."""
    sn, cn = np.sin(nu0), np.cos(nu0)
    rho = 1.0 + e * cn
    es = e * sn
    Mt = _inplane_inverse(e, nu0)               # (..., 4, 4) over [x~, y~, x~', y~']
    ikr = 1.0 / (k2 * rho)
    out = np.zeros(nu0.shape + (6, 6))
    out[..., :4, 0] = Mt[..., :, 0] * rho[..., None] - Mt[..., :, 2] * es[..., None]
    out[..., :4, 1] = Mt[..., :, 1] * rho[..., None] - Mt[..., :, 3] * es[..., None]
    out[..., :4, 3] = Mt[..., :, 2] * ikr[..., None]
    out[..., :4, 4] = Mt[..., :, 3] * ikr[..., None]
    out[..., 4, 2] = cn * rho + sn * es
    out[..., 4, 5] = -sn * ikr
    out[..., 5, 2] = sn * rho - cn * es
    out[..., 5, 5] = cn * ikr
    return out


@functools.lru_cache(maxsize=256)
def _fundamental_inverse_cached(e: float, k2: float, nu0: float) -> np.ndarray:
    out = _fundamental_inverse(e, k2, np.asarray(nu0))
    out.setflags(write=False)
    return out


def apply_stm_grid(phi: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Outer product propagation: ``phi`` (M, 6, 6), ``x0`` (N, 6) -> (N, M, 6).

    One BLAS matrix product ``(M*6, 6) @ (6, N)``; ``out[n, m] = phi[m] @ x0[n]``.
    """
    M = phi.shape[0]
    y = phi.reshape(M * 6, 6) @ x0.T            # (M*6, N)
    return y.reshape(M, 6, -1).transpose(2, 0, 1)


def _apply(phi: np.ndarray, x0: np.ndarray, bshape: tuple) -> np.ndarray:
    """``phi @ x0`` over broadcast batch ``bshape``; GEMM when it is an outer product."""
    pb, xb = phi.shape[:-2], x0.shape[:-1]
    # outer-product fast path: phi varies only over trailing axes where x0 has size 1 and
    # x0 varies only over leading axes where phi has size 1 (e.g. x0 (N,1,6), phi (M,6,6))
    nd = len(bshape)
    pb_f = (1,) * (nd - len(pb)) + tuple(pb)
    xb_f = (1,) * (nd - len(xb)) + tuple(xb)
    split = None
    for k in range(nd + 1):
        if all(d == 1 for d in pb_f[:k]) and all(d == 1 for d in xb_f[k:]):
            split = k
            break
    if split is not None:
        phi2 = phi.reshape(-1, 6, 6)
        x2 = x0.reshape(-1, 6)
        out = apply_stm_grid(phi2, x2)              # (N, M, 6)
        return out.reshape(bshape + (6,))
    return np.einsum("...ij,...j->...i", phi, x0)


def cw_stm(n: float, dt) -> np.ndarray:
    """Clohessy–Wiltshire STM for a circular target orbit of mean motion ``n`` (rad/s).

    Same frame and state as :meth:`Orbit.stm` (LVLH, x radial out, y along-track,
    z normal; m, m/s); ``dt`` (s) any shape; returns ``dt.shape + (6, 6)``. A
    reference for tests: :meth:`Orbit.stm` with e = 0 must equal it.
    """
    dt = _finite_array("dt", dt)
    nt = n * dt
    s, c = np.sin(nt), np.cos(nt)
    out = np.zeros(dt.shape + (6, 6))
    out[..., 0, 0] = 4 - 3 * c
    out[..., 0, 3] = s / n
    out[..., 0, 4] = 2 * (1 - c) / n
    out[..., 1, 0] = 6 * (s - nt)
    out[..., 1, 1] = 1.0
    out[..., 1, 3] = -2 * (1 - c) / n
    out[..., 1, 4] = (4 * s - 3 * nt) / n
    out[..., 2, 2] = c
    out[..., 2, 5] = s / n
    out[..., 3, 0] = 3 * n * s
    out[..., 3, 3] = c
    out[..., 3, 4] = 2 * s
    out[..., 4, 0] = -6 * n * (1 - c)
    out[..., 4, 3] = -2 * s
    out[..., 4, 4] = 4 * c - 3
    out[..., 5, 2] = -n * s
    out[..., 5, 5] = c
    return out


# ------------------------------------------------------------------ nonlinear truth
def lvlh_basis(r_t: np.ndarray, v_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LVLH axes and rotation rate from the target's inertial state.

    ``r_t``, ``v_t`` (m, m/s, shape (..., 3), any inertial frame). Returns ``R`` (..., 3, 3)
    whose columns are the LVLH unit vectors x (radial out), y (along-track), z (angular
    momentum) in inertial coordinates, and ``w`` (...,) = |r × v| / |r|^2 (rad/s), the
    frame's rotation rate about its z axis (exact for Keplerian motion).
    """
    h = np.cross(r_t, v_t)
    rn = np.linalg.norm(r_t, axis=-1)
    hn = np.linalg.norm(h, axis=-1)
    ex = r_t / rn[..., None]
    ez = h / hn[..., None]
    ey = np.cross(ez, ex)
    return np.stack([ex, ey, ez], axis=-1), hn / rn**2


def lvlh_to_inertial(rel: np.ndarray, r_t: np.ndarray, v_t: np.ndarray) -> np.ndarray:
    """Relative LVLH state(s) ``[x y z vx vy vz]`` -> inertial relative state
    ``[dr, dv]`` (chaser minus target, m, m/s), including the ``w × r`` transport term."""
    R, w = lvlh_basis(r_t, v_t)
    pos, vel = rel[..., :3], rel[..., 3:]
    wxr = np.stack([-w * pos[..., 1], w * pos[..., 0], np.zeros_like(w)], axis=-1)
    dr = np.einsum("...ij,...j->...i", R, pos)
    dv = np.einsum("...ij,...j->...i", R, vel + wxr)
    return np.concatenate([dr, dv], axis=-1)


def inertial_to_lvlh(drdv: np.ndarray, r_t: np.ndarray, v_t: np.ndarray) -> np.ndarray:
    """Inverse of :func:`lvlh_to_inertial`: inertial ``[dr, dv]`` -> LVLH ``[x..vz]``."""
    R, w = lvlh_basis(r_t, v_t)
    pos = np.einsum("...ji,...j->...i", R, drdv[..., :3])
    vel = np.einsum("...ji,...j->...i", R, drdv[..., 3:])
    wxr = np.stack([-w * pos[..., 1], w * pos[..., 0], np.zeros_like(w)], axis=-1)
    return np.concatenate([pos, vel - wxr], axis=-1)


def _two_body_pair_rhs(mu: float):
    """RHS of [r_t, v_t, dr, dv] (inertial): target two-body plus the exact differential
    gravity of the chaser r_c = r_t + dr in Battin's cancellation-free form."""
    def rhs(_t, X):
        r = X[0:3]
        d = X[6:9]
        rr = r @ r
        rn3 = rr * math.sqrt(rr)
        rc = r + d
        rcc = rc @ rc
        q = (d @ (d + 2.0 * r)) / rr           # |rc|^2/|r|^2 - 1
        fq = -q * (3.0 + 3.0 * q + q * q) / (1.0 + (1.0 + q) ** 1.5)  # 1 - (1+q)^1.5
        rcn3 = rcc * math.sqrt(rcc)
        out = np.empty(12)
        out[0:3] = X[3:6]
        out[3:6] = -mu * r / rn3
        out[6:9] = X[9:12]
        out[9:12] = -mu * (d + fq * r) / rcn3
        return out
    return rhs


def propagate_nonlinear(orbit: Orbit, x0, t0: float, t_eval, impulses=(), rtol: float = 1e-11,
                        atol=None) -> np.ndarray:
    """Reference ("truth") relative motion: two-body target and chaser, no linearization.

    Integrates the target's and the chaser's absolute Keplerian motion in an inertial
    (perifocal) frame with scipy ``solve_ivp`` (DOP853); the chaser is carried as its
    offset from the target with the exact differential gravity (Battin's form, no
    cancellation), so millimetre separations keep full precision. Results are mapped back
    to the target LVLH frame (x radial out, y along-track, z orbit normal) including the
    ``w × r`` term of the rotating frame's velocity.

    Args:
        orbit: the target orbit; the target is at its Keplerian state at ``t0``.
        x0: relative state ``[x y z vx vy vz]`` (m, m/s, LVLH) at ``t0`` (s since periapsis).
        t_eval: times (s, ascending, all >= t0) at which to return states; scalar allowed.
        impulses: iterable of ``(t_s, dv_lvlh)``: instantaneous velocity changes (m/s,
            LVLH) at ``t_s`` with ``t0 <= t_s``; those after ``t_eval[-1]`` are ignored.
            States are right-continuous: a state reported at an impulse's time includes it.
        rtol: relative tolerance; ``atol``: absolute tolerance, scalar or 12-vector for
            ``[r_t, v_t, dr, dv]``; default scales ``rtol`` by the orbit (target part)
            and by the relative motion's size (chaser part).

    Returns: ``(len(t_eval), 6)`` LVLH states.
    """
    from scipy.integrate import solve_ivp

    x0 = _finite_array("x0", x0, last=6)
    if x0.shape != (6,):
        raise ValueError(f"x0: expected shape (6,), got {x0.shape}")
    t0 = float(_finite_array("t0", t0))
    te = np.atleast_1d(_finite_array("t_eval", t_eval)).astype(float)
    if te.ndim != 1:
        raise ValueError(f"t_eval: expected a 1-D array, got shape {te.shape}")
    if te.size and (np.any(np.diff(te) < 0) or te[0] < t0):
        raise ValueError("t_eval: must be ascending and >= t0")
    imp = []
    for k, item in enumerate(impulses):
        try:
            ti, dv = item
        except (TypeError, ValueError):
            raise ValueError(f"impulses[{k}]: expected (t_s, dv[3]), got {item!r}") from None
        ti = float(_finite_array(f"impulses[{k}].t_s", ti))
        dv = _finite_array(f"impulses[{k}].dv", dv)
        if dv.shape != (3,):
            raise ValueError(f"impulses[{k}].dv: expected shape (3,), got {dv.shape}")
        if ti < t0:
            raise ValueError(f"impulses[{k}]: time {ti} s is before t0 = {t0} s")
        imp.append((ti, dv))
    imp.sort(key=lambda it: it[0])
    out = np.empty((te.size, 6))
    if te.size == 0:
        return out
    t_end = te[-1]
    imp = [it for it in imp if it[0] <= t_end]

    rt, vt = orbit.target_state_eci(t0)
    rel = lvlh_to_inertial(x0, rt, vt)
    X = np.concatenate([rt, vt, rel])
    if atol is None:
        dv_sum = sum(float(np.linalg.norm(dv)) for _, dv in imp)
        scale_r = max(float(np.linalg.norm(x0[:3])),
                      (float(np.linalg.norm(x0[3:])) + dv_sum) / orbit.n, 1e-3)
        atol = np.concatenate([np.full(3, orbit.a), np.full(3, orbit.a * orbit.n),
                               np.full(3, scale_r), np.full(3, scale_r * orbit.n)]) * rtol
    rhs = _two_body_pair_rhs(orbit.mu)

    # segments between impulse times; right-continuous reporting
    breaks = sorted({ti for ti, _ in imp})
    starts = [t0] + breaks
    ends = breaks + [t_end]
    k_imp = 0
    for ta, tb in zip(starts, ends):
        while k_imp < len(imp) and imp[k_imp][0] <= ta:
            R, _w = lvlh_basis(X[0:3], X[3:6])
            X[9:12] += R @ imp[k_imp][1]
            k_imp += 1
        last = tb == t_end and ta == starts[-1]
        mask = (te >= ta) & ((te <= tb) if last else (te < tb))
        if tb > ta:
            times = te[mask]
            if times.size == 0 or times[-1] != tb:
                times = np.append(times, tb)
            sol = solve_ivp(rhs, (ta, tb), X, method="DOP853", rtol=rtol, atol=atol,
                            t_eval=times)
            if not sol.success:
                raise RuntimeError(f"propagate_nonlinear: integration failed: {sol.message}")
            Y = sol.y.T
            if mask.any():
                Ym = Y[: int(mask.sum())]
                out[mask] = inertial_to_lvlh(Ym[:, 6:12], Ym[:, 0:3], Ym[:, 3:6])
            X = np.array(Y[-1], dtype=float)
        elif mask.any():
            out[mask] = inertial_to_lvlh(X[6:12], X[0:3], X[3:6])
    return out
