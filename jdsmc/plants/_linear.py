r"""The pitch-channel plant and its exact zero-order-hold discretisation (docs/model.md §2).

Continuous model (paper eq. 1-2), state ``x = [alpha, omega]`` in deg and deg/s:

.. math::

    \dot x = A x + B (u + d), \quad
    A = \begin{bmatrix} 0 & 1 \\ C_{m\alpha} Q S l / J_z & C_{m\omega} Q S l^2 / (2 V J_z)\end{bmatrix},\quad
    B = \begin{bmatrix} 0 \\ C_{m\delta} Q S l / J_z \end{bmatrix},\quad Q = \rho V^2 / 2.

The linear plant maps degrees to degrees, so it is unit-agnostic. All numbers are pytree leaves so
that one can ``vmap`` over plant samples and differentiate with respect to aerodynamic coefficients.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError, concrete
from jdsmc.common._schema import as_number, check_fields, key, number, positive, real_array
from jdsmc.common._zoh import expm_small, zoh
from jdsmc.plants._atmosphere import operating_point
from jdsmc.plants._protocol import Factor, FlightCondition, Plant, TruePlant
from jdsmc.plants._registry import register

__all__ = ["PitchPlant", "LinearPlant", "DiscretePlant", "discretize", "zoh", "expm_small", "perturb", "LINEAR_FACTORS", "operating_plant"]

#: The uncertainty factors of a linear 2-state plant, in the order of a plant point.
LINEAR_FACTORS = (
    Factor("cma", "A[1,0], the static stability (C_m_alpha of the pitch plant)"),
    Factor("cmw", "A[1,1], the pitch damping (C_m_omega)"),
    Factor("cmd", "B[1], the control effectiveness (C_m_delta)"),
)


class _LinearTwoState(Plant):
    """What the pitch and the linear plant share: the three factors of :data:`LINEAR_FACTORS`."""

    FACTORS = LINEAR_FACTORS

    def linearization(self):
        return jnp.asarray(self.A), jnp.asarray(self.B)

    def perturbed(self, factors):
        return perturb(self, a21=factors["cma"], a22=factors["cmw"], b2=factors["cmd"])


def _register(cls):
    return jax.tree_util.register_dataclass(dataclasses.dataclass(frozen=True)(cls))


@register
@_register
class PitchPlant(_LinearTwoState):
    """Lift-type aircraft pitch channel with the docs/model.md §2 defaults (35 km, 1950 m/s).

    ``cma`` [1/rad] static stability, ``cmw`` [-] pitch damping (normalised by ``l / 2V``),
    ``cmd`` [1/rad] elevator effectiveness, ``V`` [m/s], ``rho`` [kg/m^3], ``S`` [m^2], ``l`` [m],
    ``Jz`` [kg m^2]. The aero coefficients are assumptions of docs/model.md §2 (the paper gives none).
    """

    kind = "pitch"
    SCHEDULING = ("Q",)  # an operating point (h, M) of the envelope sets rho and V (jdsmc.plants)
    ENVELOPE = ((30.0, 45.0), (5.0, 8.0))  # docs/model.md §11's box, km and Mach

    cma: jax.Array = number(-0.20, " (1/rad)")
    cmw: jax.Array = number(-2.0)
    cmd: jax.Array = number(-0.15, " (1/rad)")
    V: jax.Array = positive(1950.0, " m/s")
    rho: jax.Array = positive(8.4634e-3, " kg/m^3")
    S: jax.Array = positive(0.4, " m^2")
    l: jax.Array = positive(5.0, " m")  # noqa: E741 -- the paper's symbol for the reference length
    Jz: jax.Array = positive(1200.0, " kg m^2")

    def __post_init__(self):
        check_fields(self)

    def flown_at(self, h_km, mach):
        """These coefficients at the ICAO atmosphere's ``V = M a(h)`` and ``rho(h)`` (:mod:`jdsmc.plants`)."""
        op = operating_point(h_km, mach)
        plant = dataclasses.replace(self, V=float(op.V), rho=float(op.rho))
        return FlightCondition(plant=plant, Q=float(op.Q), V=float(op.V))

    @property
    def Q(self) -> jax.Array:
        """Dynamic pressure [Pa]."""
        return 0.5 * self.rho * self.V**2

    @property
    def A(self) -> jax.Array:
        """State matrix, shape (2, 2) (or (..., 2, 2) for batched coefficients)."""
        qsl = self.Q * self.S * self.l / self.Jz
        a21 = self.cma * qsl
        a22 = self.cmw * qsl * self.l / (2.0 * self.V)
        zero, one = jnp.zeros_like(a21), jnp.ones_like(a21)
        return jnp.stack([jnp.stack([zero, one], -1), jnp.stack([a21, a22], -1)], -2)

    @property
    def B(self) -> jax.Array:
        """Input matrix, shape (2,)."""
        b2 = self.cmd * self.Q * self.S * self.l / self.Jz
        return jnp.stack([jnp.zeros_like(b2), b2], -1)


@register
@_register
class LinearPlant(_LinearTwoState):
    """Any continuous 2-state plant ``xdot = A x + B (u + d)`` with ``x = [angle, rate]``.

    ``A`` has shape (2, 2); ``B`` shape (2,) or (2, 1) (stored as (2,)). Example, the textbook
    DC-motor-like plant ``133 / (s (s + 25))``: ``LinearPlant([[0, 1], [0, -25]], [0, 133])``.
    """

    kind = "linear"

    @classmethod
    def from_table(cls, values):
        if "A" not in values or "B" not in values:
            raise ConfigError("plant.kind = 'linear' needs plant.A (2x2) and plant.B (2 numbers)")
        return cls(A=values["A"], B=values["B"])

    A: jax.Array = key(kind="matrix", allowed="a 2x2 list of lists", ok=lambda v: len(v) == 2 and all(len(r) == 2 for r in v))
    B: jax.Array = key(kind="floats", allowed="a list of 2 numbers", ok=lambda v: len(v) == 2)

    def __post_init__(self):
        A = real_array("LinearPlant.A", self.A, "a 2x2 array of real numbers")
        B = real_array("LinearPlant.B", self.B, "an array of 2 real numbers")
        shape = getattr(B, "shape", None)
        if shape is not None and len(shape) >= 2 and shape[-2:] == (2, 1):
            B = B.reshape(shape[:-1])
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        vals = concrete(A, B)
        if vals is None:
            return
        a, b = vals
        # Leading axes are batch axes (vmap re-builds the dataclass with batched leaves).
        if a.shape[-2:] != (2, 2):
            raise ConfigError(f"LinearPlant.A has shape {a.shape}: must be (2, 2) for x = [angle, rate]")
        if b.shape[-1:] != (2,):
            raise ConfigError(f"LinearPlant.B has shape {b.shape}: must be (2,) or (2, 1)")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ConfigError("LinearPlant.A and .B must be finite (found NaN or inf)")


@_register
class DiscretePlant(Plant):
    """``x(k+1) = G x(k) + F (u(k) + d(k))`` with sampling time ``T`` [s].

    ``G`` has shape (n, n), ``F`` shape (n,); n = 2 for the plant of docs/model.md §2. A plant of
    the protocol whose design model is its own ``(G, F)`` and whose truth is that recursion (no
    scenario names it: it has no ``kind``).
    """

    def design(self, T):
        vals = concrete(self.T, T)
        if vals is not None and not np.allclose(vals[0], vals[1], rtol=1e-12, atol=0.0):
            raise ConfigError(f"DiscretePlant sampled at T = {float(vals[0]):g} s used at T = {float(vals[1]):g} s: discretize the continuous plant at that T")
        return self.G, self.F

    def truth_at(self, T, lag_tau=None, *, norm_bound=None):
        if lag_tau is not None:
            raise ConfigError(
                "actuator lag needs the continuous true plant: pass plant=PitchPlant(...) or LinearPlant(...),"
                " not a DiscretePlant"
            )
        return TruePlant(G=self.G, Fu=self.F, Fd=self.F)

    G: jax.Array
    F: jax.Array
    T: jax.Array

    def __post_init__(self):
        object.__setattr__(self, "G", real_array("DiscretePlant.G", self.G, "an (n, n) array of real numbers"))
        object.__setattr__(self, "F", real_array("DiscretePlant.F", self.F, "an (n,) array of real numbers"))
        object.__setattr__(self, "T", as_number("DiscretePlant.T", self.T, "the sampling time, > 0 s"))
        vals = concrete(self.G, self.F, self.T)
        if vals is None:
            return
        G, F, T = vals
        n = G.shape[-1] if G.ndim >= 2 else -1
        if G.ndim < 2 or G.shape[-2] != n or F.shape[-1:] != (n,):
            raise ConfigError(f"DiscretePlant: G {G.shape} and F {F.shape} must be (n, n) and (n,)")
        if not (np.all(np.isfinite(G)) and np.all(np.isfinite(F))):
            raise ConfigError("DiscretePlant.G and .F must be finite (found NaN or inf)")
        if not np.all(np.isfinite(T) & (T > 0)):
            raise ConfigError(f"DiscretePlant.T = {T}: the sampling time must be a finite scalar > 0 s")



def discretize(plant: Plant, T) -> DiscretePlant:
    """Exact zero-order-hold discretisation of a continuous 2-state plant (docs/model.md §2): the
    plant's design model at ``T`` (:meth:`jdsmc.plants.Plant.design`).

    Args:
        plant: any plant of the protocol (:class:`PitchPlant`, :class:`LinearPlant`, a vehicle, ...).
        T: sampling time [s], > 0.

    Returns:
        A :class:`DiscretePlant` with ``G`` (2, 2), ``F`` (2,) and ``T``; differentiable in the plant's
        coefficients and in ``T``. For a nonlinear vehicle (one that overrides ``linear()``) it is the
        linearisation's model, and :func:`jdsmc.simulate` then asks for the truth to fly (``plant=``).
    """
    T = as_number("discretize: T", T, "the sampling time, a finite scalar > 0 s")
    vals = concrete(T)
    if vals is not None and vals[0].ndim:
        raise ConfigError(f"discretize: T has shape {vals[0].shape}: must be a scalar (the sampling time, > 0 s)")
    if vals is not None and not np.all(np.isfinite(vals[0]) & (vals[0] > 0)):
        raise ConfigError(f"discretize: T = {vals[0]}: the sampling time must be a finite scalar > 0 s")
    if not isinstance(plant, Plant):
        raise ConfigError(f"discretize: a {type(plant).__name__} is not a plant; give a jdsmc.plants.Plant (PitchPlant, LinearPlant, ...)")
    G, F = plant.design(T)
    dp = DiscretePlant(G=G, F=F, T=T)
    if type(plant).linear is not Plant.linear:  # a nonlinear vehicle: its truth is not this model (jdsmc.simulate asks for it)
        object.__setattr__(dp, "_linearized_from", type(plant).__name__)
    return dp


def perturb(plant: PitchPlant | LinearPlant, a21=1.0, a22=1.0, b2=1.0) -> LinearPlant:
    """A plant with its stiffness ``A[1,0]``, damping ``A[1,1]`` and control ``B[1]`` entries scaled.
    For a :class:`PitchPlant` these are exactly the factors on ``cma``, ``cmw`` and ``cmd`` (each entry
    is linear in its coefficient), so one mechanism serves every 2-state plant.

    Args:
        plant: a :class:`PitchPlant` or :class:`LinearPlant`.
        a21, a22, b2: the factors (scalars, traceable).

    Returns:
        A :class:`LinearPlant`.
    """
    A = jnp.asarray(plant.A)
    B = jnp.asarray(plant.B)
    A = A.at[1, 0].multiply(a21).at[1, 1].multiply(a22)
    B = B.at[1].multiply(b2)
    return LinearPlant(A=A, B=B)


def operating_plant(h_km: float, mach: float, plant: PitchPlant | None = None) -> PitchPlant:
    """The pitch plant flown at ``(h_km, mach)``: ``plant``'s coefficients with the operating point's
    ``V`` and ``rho``.

    Args:
        h_km: altitude [km] (scalar).
        mach: Mach number (scalar).
        plant: the coefficients to fly (default: docs/model.md §2's :class:`PitchPlant`).

    Returns:
        A :class:`PitchPlant`.
    """
    if np.ndim(h_km) or np.ndim(mach):
        raise ConfigError(f"operating_plant: one point at a time (got shape {np.broadcast(h_km, mach).shape}); vmap over the plants instead")
    return (PitchPlant() if plant is None else plant).flown_at(h_km, mach).plant
