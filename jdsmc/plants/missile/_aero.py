r"""The tail-controlled missile's pitch axis at Mach 2-4 (docs/missile.md): the classic
gain-scheduling benchmark (Reichert 1992; Nichols, Reichert & Rugh 1993; MATLAB's missile autopilot).

States ``alpha`` (rad inside), ``q`` (rad/s), Mach ``M``; fin ``delta``; the curve fits take
``alpha`` and ``delta`` in degrees:

.. math::

    \dot\alpha = K_a M C_n \cos\alpha + q, \qquad \dot q = K_q M^2 C_m, \qquad \dot M = K_a M^2 C_x,

    C_n = a_n a^3 + b_n a|a| + c_n (2 - M/3) a + d_n \delta, \quad
    C_m = a_m a^3 + b_m a|a| + c_m (-7 + 8M/3) a + d_m \delta,

with ``K_a = 0.7 P S / (m v_s)``, ``K_q = 0.7 P S d / I_y``; coasting, ``C_x = -0.3`` (no thrust,
no gravity). ``c_m (-7 + 8M/3)`` changes sign at ``M = 21/8 = 2.625``: statically unstable above.

Everything else comes from :func:`derivatives`: the trim (:func:`trim`, ``C_m = 0`` solved for the
fin in closed form), the design model (:func:`short_period`, ``jax.jacfwd`` of it with ``M`` held)
and the truth the simulator integrates (:mod:`jdsmc.plants.missile`).

Air data: the benchmark's ``P = 973.3 lbf/ft^2`` and ``v_s = 1036.4 ft/s`` at 20 000 ft; at other
altitudes both are scaled by the ICAO standard atmosphere's ratio to its own value at 20 000 ft
(``ambiance``), so that 20 000 ft gives the benchmark's numbers exactly and the constants stay
continuous in altitude. The uncertainty factors are leaves of :class:`Missile`: ``cma`` on the
alpha part of ``C_m``, ``cmd`` on ``d_m``, ``cn`` on ``C_n``, ``p`` on the pressure (an altitude error).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError

__all__ = ["Missile", "Trim", "NOMINAL", "derivatives", "trim", "short_period", "air_data", "coast_mach", "FACTORS",
           "at_altitude", "MACH_RANGE", "ALPHA_RANGE_DEG", "H_RANGE_FT", "MACH_STABILITY", "FIN_LIMIT_DEG", "FIN_RATE_DPS", "H_FT"]

#: The uncertainty factors of a true missile (fields of :class:`Missile`, nominal 1).
FACTORS = ("cma", "cmd", "cn", "p")
#: Where the fits hold: Mach, |alpha| (deg) and the altitudes of the scaled atmosphere (ft).
MACH_RANGE = (1.5, 5.0)
ALPHA_RANGE_DEG = 20.0
H_RANGE_FT = (0.0, 60000.0)
#: The static-stability boundary at small alpha: c_m (-7 + 8M/3) = 0.
MACH_STABILITY = 21.0 / 8.0
#: The fin: +-30 deg, 500 deg/s.
FIN_LIMIT_DEG, FIN_RATE_DPS = 30.0, 500.0
#: The benchmark's altitude.
H_FT = 20000.0
#: The envelope of jdsmc envelope / tune over flight conditions by default: altitude (ft) and Mach.
ENVELOPE_H_FT = (10000.0, 30000.0)
ENVELOPE_MACH = (2.0, 4.0)
#: Pascal per lbf/ft^2, metres per foot.
PSF_TO_PA = 47.88025898
FT = 0.3048
_P_REF, _VS_REF = 973.3, 1036.4  # lbf/ft^2, ft/s at 20 000 ft
_DEG, _RAD = 180.0 / math.pi, math.pi / 180.0


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Missile:
    """The airframe's constants, the air data at its altitude and the uncertainty factors: every
    number a leaf (vmap over factors). ``P`` lbf/ft^2, ``v_s`` ft/s, ``S`` ft^2, ``m`` slug, ``d``
    ft, ``Iy`` slug ft^2."""

    P: float = _P_REF
    v_s: float = _VS_REF
    S: float = 0.44
    m: float = 13.98
    d: float = 0.75
    Iy: float = 182.5
    a_n: float = 0.000103
    b_n: float = -0.00945
    c_n: float = -0.1696
    d_n: float = -0.034
    a_m: float = 0.000215
    b_m: float = -0.0195
    c_m: float = 0.051
    d_m: float = -0.206
    C_x: float = -0.3
    cma: float = 1.0
    cmd: float = 1.0
    cn: float = 1.0
    p: float = 1.0

    @property
    def K_a(self):
        return 0.7 * self.P * self.p * self.S / (self.m * self.v_s)

    @property
    def K_q(self):
        return 0.7 * self.P * self.p * self.S * self.d / self.Iy

    def replace(self, **changes) -> Missile:
        return dataclasses.replace(self, **changes)


NOMINAL = Missile()


def _check(name: str, v, lo: float, hi: float, unit: str, what: str) -> float:
    if isinstance(v, (np.ndarray, jax.Array)) and np.ndim(v) == 0:
        v = float(np.asarray(v))
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
        raise ConfigError(f"missile: {name} = {v!r}: must be a finite number in [{lo:g}, {hi:g}]{unit}")
    if not lo <= v <= hi:
        raise ConfigError(f"missile: {name} = {v:g}{unit}: outside [{lo:g}, {hi:g}]{unit}, {what}")
    return float(v)


def air_data(h_ft: float) -> tuple[float, float]:
    """``(P lbf/ft^2, v_s ft/s)`` at ``h_ft`` (module docstring: the benchmark's values scaled by
    the ICAO atmosphere's ratio to 20 000 ft)."""
    from ambiance import Atmosphere

    h = _check("plant.h_ft", h_ft, *H_RANGE_FT, " ft", "where the scaled standard atmosphere is used")
    atm = Atmosphere(np.array([h, H_FT]) * FT)
    p, a = np.asarray(atm.pressure, float), np.asarray(atm.speed_of_sound, float)
    return _P_REF * p[0] / p[1], _VS_REF * a[0] / a[1]


def at_altitude(h_ft: float, vehicle: Missile = NOMINAL) -> Missile:
    """The airframe with the air data of ``h_ft``."""
    P, v_s = air_data(h_ft)
    return vehicle.replace(P=P, v_s=v_s)


def _coefficients(a, delta, M, v: Missile):
    """``(C_n, C_m)`` at ``alpha = a`` deg, fin ``delta`` deg, Mach ``M``."""
    aa = a * jnp.abs(a)
    Cn = v.cn * (v.a_n * a**3 + v.b_n * aa + v.c_n * (2.0 - M / 3.0) * a + v.d_n * delta)
    Cm = v.cma * (v.a_m * a**3 + v.b_m * aa + v.c_m * (-7.0 + 8.0 * M / 3.0) * a) + v.cmd * v.d_m * delta
    return Cn, Cm


def derivatives(x, delta_deg, h_ft: float | None = None, vehicle: Missile = NOMINAL) -> jax.Array:
    """``(alphadot deg/s, qdot deg/s^2, machdot 1/s)`` of ``x = (alpha deg, q deg/s, mach)`` under
    the fin ``delta_deg``; ``h_ft`` (a Python number) replaces the vehicle's air data by that
    altitude's (:func:`air_data`); without it the vehicle's own ``P``, ``v_s`` hold.

    Args:
        x: the state, a sequence or array of three (traceable; float64-able).
        delta_deg: the fin deflection, deg.
        h_ft: the altitude, ft, or ``None``.
        vehicle: constants and factors (:class:`Missile`).

    Returns:
        The derivative, shape (3,).
    """
    v = vehicle if h_ft is None else at_altitude(h_ft, vehicle)
    a, q, M = x[0], x[1], x[2]
    Cn, Cm = _coefficients(a, delta_deg, M, v)
    alphadot = _DEG * v.K_a * M * Cn * jnp.cos(a * _RAD) + q
    qdot = _DEG * v.K_q * M * M * Cm
    machdot = v.K_a * M * M * v.C_x
    return jnp.stack([alphadot, qdot, machdot])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trim:
    """A trim at ``(alpha*, M)``: ``alpha`` deg, ``mach``, ``h`` ft, fin ``delta`` deg (``C_m = 0``)
    and ``q`` deg/s (``alphadot = 0``: the missile turns at constant incidence)."""

    alpha: float
    mach: float
    h: float
    delta: float
    q: float


def trim(alpha_deg: float = 0.0, mach: float = 3.0, h_ft: float = H_FT, vehicle: Missile = NOMINAL) -> Trim:
    """The trim at ``(alpha*, M, h)``: ``delta*`` solves ``C_m = 0`` (linear in the fin, closed form),
    ``q* = -K_a M C_n cos(alpha*)``. In float64.

    Args:
        alpha_deg: trim angle of attack, deg, within the fits' +-20 deg.
        mach: Mach number, in [1.5, 5].
        h_ft: altitude, ft.
        vehicle: the airframe (its factors apply).

    Returns:
        A :class:`Trim`.

    Raises:
        ConfigError: outside the fits, or a trim that needs more fin than its +-30 deg.
    """
    a = _check("alpha* (plant.alpha_trim_deg)", alpha_deg, -ALPHA_RANGE_DEG, ALPHA_RANGE_DEG, " deg", "the fits' range")
    M = _check("plant.mach", mach, *MACH_RANGE, "", "the fits' Mach range")
    v = at_altitude(h_ft, vehicle)
    with jax.enable_x64(True):
        v64 = jax.tree.map(lambda c: jnp.asarray(c, jnp.float64), v)
        a64, M64 = jnp.asarray(a, jnp.float64), jnp.asarray(M, jnp.float64)
        Cm_alpha, _ = _coefficients(a64, 0.0, M64, v64)[1], None
        delta = float(-Cm_alpha / (v64.cmd * v64.d_m))
        Cn, _ = _coefficients(a64, delta, M64, v64)
        q = float(-_DEG * v64.K_a * M64 * Cn * jnp.cos(a64 * _RAD))
    if abs(delta) > FIN_LIMIT_DEG:
        raise ConfigError(f"missile: the trim at alpha* = {a:g} deg, M = {M:g} needs a fin of {delta:.3g} deg, beyond its"
                          f" +-{FIN_LIMIT_DEG:g} deg limit; choose a smaller alpha*")
    return Trim(alpha=a, mach=M, h=float(h_ft), delta=delta, q=q)


def trims(alpha_deg, mach, h_ft) -> tuple[dict, dict]:
    """:func:`trim` and :func:`at_altitude` at many points at once (arrays (P,) of alpha*, Mach and
    altitude in ft), the same operations element by element: ``(trim fields, air data)`` as float64
    arrays, ``{"alpha", "mach", "h", "delta", "q"}`` and ``{"P", "v_s"}``. Every point must lie inside
    the fits (the caller checks; :func:`trim` says which is outside and why)."""
    from ambiance import Atmosphere

    a, M, h = (np.asarray(x, float) for x in (alpha_deg, mach, h_ft))
    v = NOMINAL
    # air_data's two-point ratio, per point: its own pair [h, H_FT], so each ratio is the scalar one's
    pairs = np.stack([h, np.full_like(h, H_FT)], axis=1).reshape(-1) * FT
    atm = Atmosphere(pairs)
    pr, sr = (np.asarray(x, float).reshape(-1, 2) for x in (atm.pressure, atm.speed_of_sound))
    P, v_s = _P_REF * pr[:, 0] / pr[:, 1], _VS_REF * sr[:, 0] / sr[:, 1]
    with jax.enable_x64(True):
        def one(a, M, P, v_s):
            v64 = jax.tree.map(lambda c: jnp.asarray(c, jnp.float64), v.replace(P=P, v_s=v_s))
            Cm_alpha = _coefficients(a, 0.0, M, v64)[1]
            delta = -Cm_alpha / (v64.cmd * v64.d_m)
            Cn, _ = _coefficients(a, delta, M, v64)
            return delta, -_DEG * v64.K_a * M * Cn * jnp.cos(a * _RAD)

        delta, q = jax.vmap(one)(*(jnp.asarray(x, jnp.float64) for x in (a, M, P, v_s)))
        delta, q = np.asarray(delta), np.asarray(q)
    return {"alpha": a, "mach": M, "h": h, "delta": delta, "q": q}, {"P": P, "v_s": v_s}


def short_period(tr: Trim, vehicle: Missile | None = None) -> tuple[jax.Array, jax.Array]:
    """The design model at the trim: ``A = d(alphadot, qdot)/d(alpha, q)`` (2, 2) and ``B =
    d(alphadot, qdot)/d delta`` (2,), Mach held, deg units, by ``jax.jacfwd`` of :func:`derivatives`.
    ``vehicle``: the airframe with its air data (traceable; :func:`at_altitude`); ``None``: the
    nominal one at the trim's altitude."""
    v = at_altitude(float(np.asarray(tr.h)), NOMINAL) if vehicle is None else vehicle
    # the precision of the trim and airframe (a float32 plant under jax.enable_x64, as the C export
    # builds its float32 model, stays float32); Python numbers take the default float
    dtype = jnp.result_type(*(c for c in jax.tree.leaves((tr, v)) if hasattr(c, "dtype")), float)
    x0 = jnp.asarray([tr.alpha, tr.q], dtype)
    M, d0 = jnp.asarray(tr.mach, dtype), jnp.asarray(tr.delta, dtype)
    f = lambda y, d: derivatives(jnp.stack([y[0], y[1], M]), d, None, v)[:2]  # noqa: E731
    return jax.jacfwd(f, 0)(x0, d0), jax.jacfwd(f, 1)(x0, d0)


def coast_mach(t, mach0: float, h_ft: float = H_FT, vehicle: Missile = NOMINAL):
    """The coasting Mach in closed form: ``1/M(t) = 1/M0 - K_a C_x t`` (``Mdot = K_a M^2 C_x``)."""
    v = at_altitude(h_ft, vehicle)
    return 1.0 / (1.0 / mach0 - v.K_a * v.C_x * np.asarray(t, float))
