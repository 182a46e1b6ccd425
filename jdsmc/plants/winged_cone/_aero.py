r"""The NASA winged-cone generic hypersonic vehicle, longitudinal, as a nonlinear truth plant
(docs/model.md, "The winged-cone vehicle").

Shaughnessy et al. (NASA TM-102610, 1990) in the curve-fit form of Wang & Stengel (JGCD 2000),
frozen at Mach 15 as in Xu, Mirmirani & Ioannou (JGCD 27(5), 2004). US customary units inside,
angles in radians inside the fits; the public boundary of the loop is in degrees.

State ``X = (V ft/s, gamma rad, h ft, alpha rad, q rad/s)``, inputs elevator ``delta_e`` (rad) and
throttle ``beta``:

.. math::

    \dot V = (T\cos\alpha - D)/m - \mu \sin\gamma / r^2, \qquad
    \dot\gamma = (L + T\sin\alpha)/(m V) - (\mu - V^2 r)\cos\gamma / (V r^2),

    \dot h = V \sin\gamma, \qquad \dot\alpha = q - \dot\gamma, \qquad \dot q = M_{yy} / I_{yy}.

Everything the rest of the code knows about the vehicle comes from :func:`derivatives`: the trim
(:func:`trim`, Newton with ``jax.jacfwd`` of it), the design model (:func:`short_period`,
``jax.jacfwd`` of it) and the truth the simulator integrates (:mod:`jdsmc.plants`). There is no
second hand-written copy of the equations.

The uncertainty factors of a true vehicle are leaves of :class:`Vehicle` (so they vmap): ``cma``
on ``C_M(alpha)``, ``cmw`` on ``C_M(q)``, ``cmd`` on the 0.0292 of ``C_M(delta_e)``, ``cl``, ``cd``,
``rho`` and ``iyy`` on ``C_L``, ``C_D``, the density and ``I_yy``.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError

__all__ = ["Vehicle", "Trim", "NOMINAL", "derivatives", "trim", "short_period", "FACTORS", "V_FPS", "H_FT"]

#: The flight condition of the benchmark (Mach 15 at 110 000 ft).
V_FPS, H_FT = 15060.0, 110000.0
#: The uncertainty factors of a true vehicle (fields of :class:`Vehicle`, nominal 1).
FACTORS = ("cma", "cmw", "cmd", "cl", "cd", "rho", "iyy")
#: The trims the curve fits make sense for: |alpha*| below this [rad] (the fits were made for
#: small angles of attack; dC_M/dalpha changes sign near 0.17 rad).
ALPHA_TRIM_MAX = math.radians(10.0)
H_RANGE_FT = (0.0, 300_000.0)
#: The envelope of jdsmc envelope / tune over flight conditions by default: 100 000-120 000 ft and
#: Mach 12-16 (Mach from the ICAO speed of sound; the benchmark's 15 060 ft/s at 110 000 ft is Mach 15.02).
ENVELOPE_H_FT = (100_000.0, 120_000.0)
ENVELOPE_MACH = (12.0, 16.0)
#: Metres per foot, Pascal per lbf/ft^2.
FT, PSF_TO_PA = 0.3048, 47.88025898


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Vehicle:
    """The vehicle's constants and uncertainty factors: every number a leaf (vmap over factors).

    ``m`` slug, ``Iyy`` slug ft^2, ``S`` ft^2, ``cbar`` ft, ``R_E`` ft, ``mu`` ft^3/s^2, ``rho0``
    slug/ft^3 and ``h_scale`` ft of the exponential atmosphere ``rho = rho0 exp(-h / h_scale)``.
    """

    m: float = 9375.0
    Iyy: float = 7.0e6
    S: float = 3603.0
    cbar: float = 80.0
    R_E: float = 20_903_500.0
    mu: float = 1.39e16
    rho0: float = 0.00238
    h_scale: float = 24000.0
    cma: float = 1.0
    cmw: float = 1.0
    cmd: float = 1.0
    cl: float = 1.0
    cd: float = 1.0
    rho: float = 1.0
    iyy: float = 1.0

    def replace(self, **changes) -> Vehicle:
        return dataclasses.replace(self, **changes)


NOMINAL = Vehicle()


def derivatives(X, delta_e, beta, vehicle: Vehicle = NOMINAL) -> jax.Array:
    """``Xdot`` (5,) of ``X = (V, gamma, h, alpha, q)`` (ft/s, rad, ft, rad, rad/s) under elevator
    ``delta_e`` (rad) and throttle ``beta``, by the equations of the module docstring.
    jit/vmap/grad-compatible; float64 where ``X`` is."""
    v = vehicle
    V, gamma, h, alpha, q = (X[..., i] for i in range(5))
    r = h + v.R_E
    rho = v.rho * v.rho0 * jnp.exp(-h / v.h_scale)
    qbar = 0.5 * rho * V**2
    C_L = v.cl * 0.6203 * alpha
    C_D = v.cd * (0.6450 * alpha**2 + 0.0043378 * alpha + 0.003772)
    C_T = jnp.where(beta < 1.0, 0.02576 * beta, 0.0224 + 0.00336 * beta)
    C_Ma = v.cma * (-0.035 * alpha**2 + 0.036617 * alpha + 5.3261e-6)
    C_Mq = v.cmw * (v.cbar / (2.0 * V)) * q * (-6.796 * alpha**2 + 0.3015 * alpha - 0.2289)
    C_Md = v.cmd * 0.0292 * (delta_e - alpha)
    qS = qbar * v.S
    L, D, T = qS * C_L, qS * C_D, qS * C_T
    M = qS * v.cbar * (C_Ma + C_Mq + C_Md)
    Vdot = (T * jnp.cos(alpha) - D) / v.m - v.mu * jnp.sin(gamma) / r**2
    gammadot = (L + T * jnp.sin(alpha)) / (v.m * V) - (v.mu - V**2 * r) * jnp.cos(gamma) / (V * r**2)
    hdot = V * jnp.sin(gamma)
    alphadot = q - gammadot
    qdot = M / (v.iyy * v.Iyy)
    return jnp.stack([Vdot, gammadot, hdot, alphadot, qdot], axis=-1)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trim:
    """A trimmed level flight condition: ``V`` ft/s, ``h`` ft, ``gamma`` rad (0), and the trim
    ``alpha`` (rad), throttle ``beta`` and elevator ``delta_e`` (rad); ``residual`` is
    ``max |(Vdot, gammadot, qdot)|`` there (float64)."""

    V: float
    h: float
    gamma: float
    alpha: float
    beta: float
    delta_e: float
    residual: float = 0.0

    @property
    def X(self) -> jax.Array:
        """The trimmed state ``(V, gamma, h, alpha, q = 0)``."""
        return jnp.stack([jnp.asarray(v) for v in (self.V, self.gamma, self.h, self.alpha, 0.0 * self.alpha)])


def _check_condition(V_fps, h_ft) -> tuple[float, float]:
    for name, v in (("V_fps", V_fps), ("h_ft", h_ft)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
            raise ConfigError(f"winged-cone: plant.{name} = {v!r}: must be a finite number")
    if V_fps <= 0:
        raise ConfigError(f"winged-cone: plant.V_fps = {V_fps:g}: the airspeed must be > 0 ft/s (default {V_FPS:g}, Mach 15)")
    lo, hi = H_RANGE_FT
    if not lo <= h_ft <= hi:
        raise ConfigError(
            f"winged-cone: plant.h_ft = {h_ft:g}: outside [{lo:g}, {hi:g}] ft, where the exponential atmosphere"
            f" and the fits make sense (default {H_FT:g} ft)"
        )
    return float(V_fps), float(h_ft)


def speed_of_sound_fps(h_ft: float) -> float:
    """The ICAO standard atmosphere's speed of sound at ``h_ft``, ft/s: what turns a Mach number into
    this model's airspeed (its own atmosphere is an exponential density without temperature)."""
    from ambiance import Atmosphere

    _check_condition(1.0, h_ft)
    return float(np.asarray(Atmosphere(h_ft * FT).speed_of_sound, float).ravel()[0]) / FT


def dynamic_pressure_psf(V_fps, h_ft, vehicle: Vehicle = NOMINAL):
    """``0.5 rho(h) V^2`` in lbf/ft^2 with the model's own exponential atmosphere."""
    return 0.5 * vehicle.rho0 * np.exp(-h_ft / vehicle.h_scale) * V_fps**2


def _residual(p, V, h, vehicle):
    """``(Vdot, gammadot, qdot)`` in level flight at ``(V, h)`` with ``p = (alpha, beta, delta_e)``."""
    zero = jnp.zeros_like(V)
    f = derivatives(jnp.stack([V, zero, h, p[0], zero]), p[2], p[1], vehicle)
    return jnp.stack([f[0], f[1], f[4]])


_trim_residual = jax.jit(_residual)
_trim_jacobian = jax.jit(jax.jacfwd(_residual))


def trim(V_fps: float = V_FPS, h_ft: float = H_FT, vehicle: Vehicle = NOMINAL, *, tol: float = 1e-10) -> Trim:
    """Level trim (``gamma = q = 0``): ``Vdot = gammadot = qdot = 0`` solved for ``(alpha, beta,
    delta_e)`` by Newton's method in float64 (Jacobian by ``jax.jacfwd`` of :func:`derivatives`),
    to ``max |residual| < tol``. The throttle then stays at its trim value (no autothrottle, no
    engine dynamics). Raises :class:`ConfigError` where the condition makes no sense (``V <= 0``,
    ``h`` outside the atmosphere), Newton does not converge, or the trim leaves the fits' range
    (``|alpha*| > 10 deg``, a negative throttle).
    """
    V, h = _check_condition(V_fps, h_ft)
    with jax.enable_x64(True):
        veh = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), vehicle)
        V64, h64 = jnp.asarray(V, jnp.float64), jnp.asarray(h, jnp.float64)
        p = jnp.array([0.03, 0.2, 0.0])  # alpha, beta, delta_e: the benchmark's trim is near (1.8 deg, 0.18, -0.4 deg)
        r = np.asarray(_trim_residual(p, V64, h64, veh))
        for _ in range(50):
            if np.max(np.abs(r)) < tol:
                break
            J = np.asarray(_trim_jacobian(p, V64, h64, veh))
            try:
                step = np.linalg.solve(J, -r)
            except np.linalg.LinAlgError:
                raise ConfigError(f"winged-cone: no trim at V = {V:g} ft/s, h = {h:g} ft (singular Jacobian)") from None
            p = p + jnp.asarray(step)
            r = np.asarray(_trim_residual(p, V64, h64, veh))
            if not np.all(np.isfinite(r)):
                break
        alpha, beta, de = (float(x) for x in np.asarray(p))
        residual = float(np.max(np.abs(r)))
    if not (np.isfinite(residual) and residual < tol):
        raise ConfigError(
            f"winged-cone: no trim at V = {V:g} ft/s, h = {h:g} ft: Newton ended with residual {residual:.3g}"
            f" (> {tol:g}); choose a flight condition nearer the default ({V_FPS:g} ft/s, {H_FT:g} ft)"
        )
    if abs(alpha) > ALPHA_TRIM_MAX or beta < 0:
        why = f"alpha* = {math.degrees(alpha):.3g} deg" if abs(alpha) > ALPHA_TRIM_MAX else f"throttle beta* = {beta:.3g} < 0"
        raise ConfigError(
            f"winged-cone: the trim at V = {V:g} ft/s, h = {h:g} ft needs {why}, outside the curve fits' range"
            f" (|alpha*| <= 10 deg, beta* >= 0); choose a flight condition nearer the default ({V_FPS:g} ft/s, {H_FT:g} ft)"
        )
    return Trim(V=V, h=h, gamma=0.0, alpha=alpha, beta=beta, delta_e=de, residual=residual)


def short_period(tr: Trim, vehicle: Vehicle = NOMINAL) -> tuple[jax.Array, jax.Array]:
    """The design model at the trim ``tr``: ``A = d(alphadot, qdot)/d(alpha, q)`` (2, 2) and
    ``B = d(alphadot, qdot)/d delta_e`` (2,), with ``V``, ``gamma``, ``h`` and the throttle held,
    by ``jax.jacfwd`` of :func:`derivatives`. Both are the same in degrees as in radians (each maps
    an angle to an angle rate), so they are the loop's ``(A, B)`` in deg units. One compiled
    program (op by op, the three calls of a scenario's parse took 5.0 s; a tune makes about 50)."""
    return _short_period(tr, vehicle)


@jax.jit
def _short_period(tr: Trim, vehicle: Vehicle) -> tuple[jax.Array, jax.Array]:
    X0 = tr.X

    def f(y, de):
        X = X0.at[3].set(X0[3] + y[0]).at[4].set(y[1])
        xd = derivatives(X, tr.delta_e + de, tr.beta, vehicle)
        return jnp.stack([xd[3], xd[4]])

    zero = jnp.zeros((), X0.dtype)
    y0 = jnp.stack([zero, zero])
    A = jax.jacfwd(f, 0)(y0, zero)
    B = jax.jacfwd(f, 1)(y0, zero)
    return A, B
