r"""Exact binomial confidence bounds for a probability of violation (docs/readiness.md).

``k`` violations in ``n`` independent seeds. The Clopper-Pearson bounds invert the binomial tail
exactly (never the normal approximation, which fails at ``k = 0``, where a flight-readiness claim
lives): at confidence ``c``,

.. math::

    p_{up} = B^{-1}(c;\ k + 1,\ n - k) \quad (1 \text{ when } k = n), \qquad
    [p_{lo}, p_{hi}] = [B^{-1}(\tfrac{1-c}{2};\ k,\ n - k + 1),\ B^{-1}(\tfrac{1+c}{2};\ k + 1,\ n - k)]

(``p_lo = 0`` at ``k = 0``, ``p_hi = 1`` at ``k = n``), with ``B^{-1}`` the quantile of the beta
distribution. A requirement *passes* at ``(c, p_allowed)`` only when ``p_up < p_allowed``. With no
violation, ``p_up = 1 - (1 - c)^{1/n}``, so a claim needs ``n >= ln(1 - c) / ln(1 - p_allowed)``
seeds (:func:`seeds_needed`: 299 for 1 % at 95 %).

The beta quantile is found by bisection on the regularised incomplete beta function
(``jax.scipy.special.betainc``, float64; 200 halvings of ``[0, 1]`` reach the last bit), so the
package needs no statistics library; the tests check it against ``scipy.stats.beta``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError

__all__ = ["percent", "beta_quantile", "clopper_pearson", "upper_bound", "seeds_needed", "check_level"]


def check_level(name: str, v) -> float:
    """A confidence or an allowed probability: a number strictly inside (0, 1)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not 0.0 < float(v) < 1.0:
        raise ConfigError(f"{name} = {v!r}: must be a probability strictly between 0 and 1 (e.g. 0.95 confidence, 0.01 allowed)")
    return float(v)


@jax.jit
def _bisect(q, a, b):
    def body(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        below = jax.scipy.special.betainc(a, b, mid) < q
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, 200, body, (jnp.zeros_like(q), jnp.ones_like(q)))
    return 0.5 * (lo + hi)


def beta_quantile(q, a, b) -> np.ndarray:
    """The ``q`` quantile of ``Beta(a, b)`` (arrays broadcast; ``a, b > 0``), in float64."""
    with jax.enable_x64(True):
        q, a, b = (jnp.asarray(np.broadcast_arrays(*map(np.asarray, (q, a, b)))[i], jnp.float64) for i in range(3))
        return np.asarray(_bisect(q, a, b))


def _counts(k, n):
    k, n = np.broadcast_arrays(np.asarray(k), np.asarray(n))
    if not (np.issubdtype(k.dtype, np.integer) and np.issubdtype(n.dtype, np.integer)) or np.any(n < 1) or np.any(k < 0) or np.any(k > n):
        raise ConfigError(f"violations k = {k.tolist()} of n = {n.tolist()} seeds: need integers with 0 <= k <= n and n >= 1")
    return k.astype(np.int64), n.astype(np.int64)


def clopper_pearson(k, n, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """The exact two-sided interval ``(lo, hi)`` for ``k`` violations of ``n`` (module docstring)."""
    c = check_level("confidence", confidence)
    k, n = _counts(k, n)
    tail = (1.0 - c) / 2.0
    lo = np.where(k == 0, 0.0, beta_quantile(tail, np.maximum(k, 1), n - k + 1))
    hi = np.where(k == n, 1.0, beta_quantile(1.0 - tail, k + 1, np.maximum(n - k, 1)))
    return lo, hi


def upper_bound(k, n, confidence: float = 0.95) -> np.ndarray:
    """The exact one-sided upper bound ``Beta^-1(confidence; k + 1, n - k)`` (1 when ``k = n``)."""
    c = check_level("confidence", confidence)
    k, n = _counts(k, n)
    return np.where(k == n, 1.0, beta_quantile(c, k + 1, np.maximum(n - k, 1)))


def seeds_needed(allowed: float = 0.01, confidence: float = 0.95) -> int:
    """The fewest seeds whose zero violations show ``p < allowed`` at ``confidence``:
    ``ceil(ln(1 - confidence) / ln(1 - allowed))`` (the "rule of three" in exact form)."""
    p, c = check_level("allowed", allowed), check_level("confidence", confidence)
    n = max(1, math.ceil(math.log1p(-c) / math.log1p(-p) - 1e-12))  # at least one seed (a confidence near 0 rounds to none)
    # the bound is strict (p_up < allowed): one more seed where n lands on equality
    return n if 1.0 - (1.0 - c) ** (1.0 / n) < p else n + 1


def percent(p: float, digits: int = 3) -> str:
    """``p`` as a percentage with ``digits`` significant digits, never rounded to ``100 %`` or
    ``0 %`` unless it is exactly 1 or 0 (a bound of 0.999999999999 is not certainty): such a value
    gets the digits that show how far from it it is (``%g`` never rounds a positive value to 0).

    Args:
        p: a probability.
        digits: significant digits (at least).

    Returns:
        The text, e.g. ``"0.997 %"``, ``"99.9999999999 %"``.
    """
    x = 100.0 * float(p)
    text = f"{x:.{digits}g}"
    while 0.0 < p < 1.0 and float(text) >= 100.0 and digits < 17:  # one more digit until it is not 100
        digits += 1
        text = f"{x:.{digits}g}"
    return f"{text} %"

