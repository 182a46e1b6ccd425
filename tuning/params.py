r"""Smooth bijections between unconstrained reals ``z`` and a law's feasible parameters (docs/model.md §9).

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
import numpy as np

from jdsmc.laws import FLOOR, IMPROVED, Law

__all__ = ["from_unconstrained", "to_unconstrained", "tuning_bounds", "search_box", "restart_points", "FLOOR"]


def tuning_bounds(law: Law, g_max: float) -> dict[str, float]:
    """Upper bounds the tuner uses instead of the law's own: ``g < g_max`` where the law has a free ``g``."""
    return {"g": g_max} if "g" in law.free_names else {}


def from_unconstrained(z: jax.Array, T, g_max=1.0, *, law: Law = IMPROVED):
    """The tuner's bijection: unconstrained ``z`` to the law's parameters strictly inside the feasible
    set (e.g. ``0 < q < 1/T``, ``0 <= g < g_max``).

    Args:
        z: unconstrained values, shape (n_free,), one per free parameter of ``law``.
        T: sampling time [s].
        g_max: the upper bound on ``g`` where the law has one.
        law: the law (default the paper's improved law).

    Returns:
        The law's parameters (its parameter pytree).
    """
    return law.from_unconstrained(z, T, tuning_bounds(law, g_max))


def to_unconstrained(params, T, g_max=1.0, *, law: Law = IMPROVED) -> jax.Array:
    """The inverse of :func:`from_unconstrained` (values outside its range are clipped into it).

    Args:
        params: the law's parameters.
        T: sampling time [s].
        g_max: the upper bound on ``g``.
        law: the law (default the paper's improved law).

    Returns:
        ``z``, shape (n_free,).
    """
    return law.to_unconstrained(params, T, tuning_bounds(law, g_max))


def search_box(law, T: float, g_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Random search's log-uniform box over the law's free parameters, in parameter units.

    The SMC gains (by name, in any law): ``c1`` 0.5-50, ``c2`` 0.01-20, ``q`` 0.2-0.5/T, ``eps``
    0.01-10, ``g`` 1-99 % of ``g_max``. Any other parameter: 1-99 % of its interval when bounded, else its default / 10 to
    x 10 (0.01-10 for a zero default), shifted by its lower bound. ``T``: the sample time (``q``'s
    range is per ``T``); ``g_max``: ``[tuning] g_max``.
    """
    gm = g_max
    known = {"c1": (0.5, 50.0), "c2": (0.01, 100.0), "q": (0.02, 0.5 / T), "eps": (0.01, 10.0), "g": (0.01 * gm, 0.99 * gm)}
    lo, hi = [], []
    for p in law.specs:
        if p.name not in law.free_names:
            continue
        if p.name in known:  # the SMC laws' shared parameters, whatever the law
            a, b = known[p.name]
        elif p.upper is not None:
            top = p.upper / T if p.per_T else p.upper
            a, b = p.lower + 0.01 * (top - p.lower), p.lower + 0.99 * (top - p.lower)
        else:
            base = abs(p.default) if p.default else 1.0
            a, b = p.lower + base / 10 if p.default else p.lower + 0.01, p.lower + base * 10
        lo.append(a)
        hi.append(b)
    return np.asarray(lo), np.asarray(hi)


def restart_points(law, T: float, g_max: float, init, restarts: int, seed: int) -> np.ndarray:
    """``(restarts, n_free)`` starting points in ``z``: ``init`` first, then log-uniform samples of
    :func:`search_box` (a Latin hypercube: each parameter's log-range cut into ``restarts - 1``
    strata, one sample in each, the strata shuffled per parameter), so that even a few restarts
    cover every parameter's whole range."""
    upper = tuning_bounds(law, g_max)
    lo, hi = (np.log(b) for b in search_box(law, T, g_max))
    rng = np.random.default_rng(seed)
    n = restarts - 1
    strata = (np.stack([rng.permutation(n) for _ in lo], axis=1) + rng.uniform(size=(n, lo.size))) / max(n, 1)
    rows = np.exp(lo + strata * (hi - lo))
    full = lambda row: law.params(**dict(zip(law.free_names, row, strict=True)))  # noqa: E731
    z0 = np.asarray(law.to_unconstrained(init, T, upper))
    return np.stack([z0, *(np.asarray(law.to_unconstrained(full(r), T, upper)) for r in rows)]).reshape(restarts, z0.size)
