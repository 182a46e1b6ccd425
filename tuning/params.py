r"""Smooth bijections between unconstrained reals ``z`` (5,) and feasible gains (SPEC §9).

.. math::

    c_1 = \delta + \mathrm{softplus}(z_0),\; c_2 = \mathrm{softplus}(z_1),\; qT = \tilde\sigma(z_2),\;
    \varepsilon = \mathrm{softplus}(z_3),\; g = g_{max}\, \tilde\sigma(z_4),\quad
    \tilde\sigma = \delta + (1 - 2\delta)\,\sigma

with ``delta = FLOOR = 1e-4``, so every ``z`` (even a saturated one, even in float32) gives
``c1 > 0, c2 >= 0, 0 < qT < 1, eps >= 0, 0 < g < g_max`` (``g_max`` is 1, the paper's proof, or
2, the observer's stability limit). Boundary values (``c2 = 0``, ``g = 0``) have no exact
preimage; :func:`to_unconstrained` clips them into the range so the traditional gains map too.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jdsmc.control import Gains

__all__ = ["from_unconstrained", "to_unconstrained", "FLOOR"]

FLOOR = 1e-4


def _softplus_inv(y):
    # log(expm1(y)) written to stay accurate for small and large y
    return y + jnp.log(-jnp.expm1(-y))


def _squash(z):
    # sigmoid mapped into [FLOOR, 1 - FLOOR], so saturation (|z| large, or float32) stays feasible
    return FLOOR + (1.0 - 2.0 * FLOOR) * jax.nn.sigmoid(z)


def _unsquash(y):
    p = (jnp.clip(y, FLOOR * (1 + 1e-6), 1 - FLOOR * (1 + 1e-6)) - FLOOR) / (1.0 - 2.0 * FLOOR)
    return jnp.log(p) - jnp.log1p(-p)


def from_unconstrained(z: jax.Array, T, g_max=1.0) -> Gains:
    """``z`` (5,) -> :class:`~jdsmc.control.Gains` strictly inside the feasible set."""
    sp = jax.nn.softplus
    return Gains(
        c1=FLOOR + sp(z[0]),
        c2=sp(z[1]),
        q=_squash(z[2]) / T,
        eps=sp(z[3]),
        g=g_max * _squash(z[4]),
    )


def to_unconstrained(gains: Gains, T, g_max=1.0) -> jax.Array:
    """Inverse of :func:`from_unconstrained` (values outside its range are clipped into it)."""
    f = lambda v: jnp.asarray(v, dtype=jnp.result_type(float))  # noqa: E731
    return jnp.stack(
        [
            _softplus_inv(jnp.maximum(f(gains.c1) - FLOOR, FLOOR)),
            _softplus_inv(jnp.maximum(f(gains.c2), FLOOR)),
            _unsquash(f(gains.q) * T),
            _softplus_inv(jnp.maximum(f(gains.eps), FLOOR)),
            _unsquash(f(gains.g) / g_max),
        ]
    )
