r"""Smooth bijections between unconstrained reals ``z`` and a law's feasible parameters (SPEC §9).

The bijection of each parameter comes from its declared interval (:class:`jdsmc.laws.Param`); for
the SMC laws' gains it is

.. math::

    c_1 = \delta + \mathrm{softplus}(z_0),\; c_2 = \mathrm{softplus}(z_1),\; qT = \tilde\sigma(z_2),\;
    \varepsilon = \mathrm{softplus}(z_3),\; g = g_{max}\, \tilde\sigma(z_4),\quad
    \tilde\sigma = \delta + (1 - 2\delta)\,\sigma

with ``delta = FLOOR = 1e-4``, so every ``z`` (even a saturated one, even in float32) gives
``c1 > 0, c2 >= 0, 0 < qT < 1, eps >= 0, 0 < g < g_max`` (``g_max`` is 1, the paper's proof, or
2, the observer's stability limit). Boundary values (``c2 = 0``, ``g = 0``) have no exact
preimage; :func:`to_unconstrained` clips them into the range so the traditional gains map too.
Pinned parameters (the traditional law's ``c2 = g = 0``) are not in ``z``.
"""

from __future__ import annotations

import jax

from jdsmc.laws import FLOOR, IMPROVED, Law

__all__ = ["from_unconstrained", "to_unconstrained", "tuning_bounds", "FLOOR"]


def tuning_bounds(law: Law, g_max: float) -> dict[str, float]:
    """Upper bounds the tuner uses instead of the law's own: ``g < g_max`` where the law has a free ``g``."""
    return {"g": g_max} if "g" in law.free_names else {}


def from_unconstrained(z: jax.Array, T, g_max=1.0, *, law: Law = IMPROVED):
    """``z`` (n_free,) -> the law's parameters strictly inside the feasible set."""
    return law.from_unconstrained(z, T, tuning_bounds(law, g_max))


def to_unconstrained(params, T, g_max=1.0, *, law: Law = IMPROVED) -> jax.Array:
    """Inverse of :func:`from_unconstrained` (values outside its range are clipped into it)."""
    return law.to_unconstrained(params, T, tuning_bounds(law, g_max))
