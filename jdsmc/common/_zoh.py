r"""The exact zero-order hold (docs/model.md §2): ``expm([[A, B], [0, 0]] T) = [[G, F], [0, I]]``.

One concept: the matrix exponential of a small augmented matrix, by matrix products only (no
linear solve), differentiable in every mode. Every linear truth and design model goes through
:func:`zoh` (:mod:`jdsmc.plants`, :mod:`jdsmc.plants`).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError, concrete

__all__ = ["dot", "matvec", "zoh", "expm_small", "expm_bounded", "TAYLOR_DEGREE", "MAX_SQUARINGS", "EXPM_NORM_MAX"]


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
    discarded. What the glide uses for its N plants per seed (:mod:`jdsmc.analysis`)."""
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


def dot(a, b):
    """``sum_j a[j] b[j]`` for short vectors given as arrays or tuples of scalars.

    Why: the simulator keeps each state component as its own scalar (a tuple, not a (2,) array),
    so that under ``vmap`` every component is a contiguous (B,) array; a per-seed ``@`` on a (2,)
    array would become strided access and tiny batched matrix products on CPU. The unrolled sum
    stays elementwise over the seed axis and fuses with the rest of the step.
    """
    out = a[0] * b[0]
    for j in range(1, len(b)):
        out = out + a[j] * b[j]
    return out


def matvec(G, z) -> tuple:
    """``G @ z`` for a small square ``G`` ((n, n) array or nested tuple) and a tuple ``z``."""
    return tuple(dot(G[i], z) for i in range(len(z)))
