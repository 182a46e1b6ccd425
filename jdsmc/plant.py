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
import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.errors import ConfigError, concrete
from jdsmc.schema import as_number, check_fields, key, number, positive, real_array

__all__ = ["PitchPlant", "LinearPlant", "DiscretePlant", "discretize", "zoh", "expm_small", "perturb"]


def _register(cls):
    return jax.tree_util.register_dataclass(dataclasses.dataclass(frozen=True)(cls))


@_register
class PitchPlant:
    """Lift-type aircraft pitch channel with the docs/model.md §2 defaults (35 km, 1950 m/s).

    ``cma`` [1/rad] static stability, ``cmw`` [-] pitch damping (normalised by ``l / 2V``),
    ``cmd`` [1/rad] elevator effectiveness, ``V`` [m/s], ``rho`` [kg/m^3], ``S`` [m^2], ``l`` [m],
    ``Jz`` [kg m^2]. The aero coefficients are assumptions of docs/model.md §2 (the paper gives none).
    """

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


@_register
class LinearPlant:
    """Any continuous 2-state plant ``xdot = A x + B (u + d)`` with ``x = [angle, rate]``.

    ``A`` has shape (2, 2); ``B`` shape (2,) or (2, 1) (stored as (2,)). Example, the textbook
    DC-motor-like plant ``133 / (s (s + 25))``: ``LinearPlant([[0, 1], [0, -25]], [0, 133])``.
    """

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
class DiscretePlant:
    """``x(k+1) = G x(k) + F (u(k) + d(k))`` with sampling time ``T`` [s].

    ``G`` has shape (n, n), ``F`` shape (n,); n = 2 for the plant of docs/model.md §2.
    """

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


#: Taylor degree and squaring budget of :func:`expm_small`: with ``||X||_1 <= 1/2`` the truncation
#: error of the degree-18 polynomial is below 1e-22 (relative to 1); 16 squarings cover
#: ``||M||_1`` up to ``2^15`` (:func:`zoh` refuses more). The squarings are unrolled: a
#: ``fori_loop`` was slower inside a Monte Carlo chunk (docs/design.md, "ZOH").
TAYLOR_DEGREE, MAX_SQUARINGS = 18, 16
EXPM_NORM_MAX = 0.5 * 2.0**MAX_SQUARINGS


def expm_small(M: jax.Array) -> jax.Array:
    """``exp(M)`` of a small square matrix by scaling and squaring a Taylor polynomial.

    Matrix products only, no linear solve. Why not ``jax.scipy.linalg.expm``: its Pade step solves
    with a batched LU, and jaxlib's CPU LU kernel parallelises a large batch over the intra-op
    thread pool and blocks on it; with several host devices each sampling thousands of plants at
    once, both blocked and the run hung (``monte_carlo`` with 8192 seeds per device on 2 forced
    CPU devices). This form has no custom call, is differentiable in every mode (fixed trip
    count), and compiles to less code.
    """
    n = M.shape[-1]
    eye = jnp.eye(n, dtype=M.dtype)
    norm = jnp.max(jnp.sum(jnp.abs(M), axis=-2))
    squarings = jax.lax.stop_gradient(jnp.clip(jnp.ceil(jnp.log2(jnp.maximum(norm, 1e-300) / 0.5)), 0, MAX_SQUARINGS))
    X = M * 2.0**-squarings
    E = eye
    for k in range(TAYLOR_DEGREE, 0, -1):  # Horner: I + X (I + X/2 (I + X/3 (...)))
        E = eye + (X @ E) / k
    for i in range(MAX_SQUARINGS):
        E = jnp.where(i < squarings, E @ E, E)
    return E


def expm_bounded(M: jax.Array, norm_bound: float) -> jax.Array:
    """``exp(M)`` for any ``M`` with ``||M||_1 <= norm_bound`` (a Python float known before
    tracing): the scaling-and-squaring Taylor method of :func:`expm_small` with its squarings and
    degree fixed from the bound (truncation below 1e-18 relative), so nothing is computed and then
    discarded. What the glide uses for its N plants per seed (:mod:`jdsmc.glide`)."""
    if not (np.isfinite(norm_bound) and 0 <= norm_bound <= EXPM_NORM_MAX):
        raise ConfigError(f"expm_bounded: norm bound {norm_bound:g} must be finite and <= {EXPM_NORM_MAX:g}")
    squarings = max(0, math.ceil(math.log2(max(norm_bound, 1e-300) / 0.5)))
    x = norm_bound * 2.0**-squarings
    degree, term = 1, x
    while term > 1e-18 and degree < TAYLOR_DEGREE:  # x^(d+1)/(d+1)! bounds the remainder for x <= 1/2
        degree += 1
        term *= x / degree
    eye = jnp.eye(M.shape[-1], dtype=M.dtype)
    X = M * 2.0**-squarings
    E = eye
    for k in range(degree, 0, -1):
        E = eye + (X @ E) / k
    for _ in range(squarings):
        E = E @ E
    return E


def zoh(A: jax.Array, Bs: jax.Array, T, *, norm_bound: float | None = None) -> tuple[jax.Array, jax.Array]:
    r"""Exact ZOH of ``xdot = A x + Bs w``: ``expm([[A, Bs], [0, 0]] T) = [[G, Fs], [0, I]]``.

    ``A`` (n, n), ``Bs`` (n, m); returns ``G`` (n, n) and ``Fs`` (n, m). Differentiable in ``A``,
    ``Bs`` and ``T`` (:func:`expm_small`), so gradients reach plant parameters. ``norm_bound``: a
    known bound on ``||[A Bs]||_1 T`` (:func:`expm_bounded`: the same method, sized statically).
    """
    n, m = Bs.shape
    vals = concrete(A, Bs, T)
    if vals is not None:
        a, b, t = (np.asarray(v, dtype=float) for v in vals)
        norm = np.max(np.sum(np.abs(np.concatenate([a, b], axis=-1)), axis=-2)) * np.max(t)
        if not norm <= EXPM_NORM_MAX:
            raise ConfigError(
                f"ZOH: ||[A B]||_1 T = {norm:g} exceeds {EXPM_NORM_MAX:g}: the sampling time T = {np.max(t):g} s is far"
                " too long for this plant (or A, B hold inf/NaN); use a smaller T"
            )
    M = jnp.zeros((n + m, n + m), dtype=jnp.result_type(A, Bs, T))
    M = M.at[:n, :n].set(A).at[:n, n:].set(Bs)
    E = expm_small(M * T) if norm_bound is None else expm_bounded(M * T, norm_bound)
    return E[:n, :n], E[:n, n:]


def discretize(plant: PitchPlant | LinearPlant, T) -> DiscretePlant:
    """Exact zero-order-hold discretisation of a continuous 2-state plant (docs/model.md §2).

    Args:
        plant: a :class:`PitchPlant` or :class:`LinearPlant`.
        T: sampling time [s], > 0.

    Returns:
        A :class:`DiscretePlant` with ``G`` (2, 2), ``F`` (2,) and ``T``; differentiable in the plant's
        coefficients and in ``T``.
    """
    T = as_number("discretize: T", T, "the sampling time, a finite scalar > 0 s")
    vals = concrete(T)
    if vals is not None and vals[0].ndim:
        raise ConfigError(f"discretize: T has shape {vals[0].shape}: must be a scalar (the sampling time, > 0 s)")
    if vals is not None and not np.all(np.isfinite(vals[0]) & (vals[0] > 0)):
        raise ConfigError(f"discretize: T = {vals[0]}: the sampling time must be a finite scalar > 0 s")
    G, F = zoh(jnp.asarray(plant.A), jnp.asarray(plant.B)[:, None], T)
    return DiscretePlant(G=G, F=F[:, 0], T=T)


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
