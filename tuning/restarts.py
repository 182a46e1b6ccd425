"""Where tuning starts: the restarts of :func:`tuning.tune` (and the envelope tuner) and the
per-weight starts of :func:`tuning.pareto`, both the best of ``[tuning] restart_pool`` random
candidates (:func:`tuning.params.restart_points`) scored on the training objective."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common import map_chunks
from jdsmc.config import Scenario
from tuning.objective import BATCH, aggregate, batched_objective, batched_terms, objective, weighted_cost
from tuning.params import restart_points

__all__ = ["restart_starts", "weight_starts"]


def restart_starts(key, scn: Scenario, init, train: np.ndarray, f=None) -> tuple[np.ndarray, int]:
    """The restarts' starting points ``(restarts, n_free)``: ``init``, then the best ``restarts - 1``
    of ``restart_pool`` random candidates on the training objective (``f(Z) -> costs``, default
    :func:`batched_objective`; or, with no pool, that many candidates as drawn), and the number of
    objective evaluations the scoring used."""
    t = scn.tuning
    M, pool = t.restarts, t.restart_pool
    if M == 1 or pool <= M - 1:
        return restart_points(scn, init, M, t.seed), 0
    Z = restart_points(scn, init, pool + 1, t.seed)
    f = batched_objective(key, scn, train) if f is None else f
    costs = map_chunks(f, jnp.asarray(Z[1:], jnp.result_type(float)), BATCH, mesh=None, lanes=1, unit="restart candidates")
    best = np.argsort(np.where(np.isfinite(costs), costs, np.inf), kind="stable")[: M - 1]
    return np.concatenate([Z[:1], Z[1:][best]]), pool


def weight_starts(key, scn: Scenario, weights, train, pool: int) -> np.ndarray:
    """Per weight, the best of the scenario's parameters and ``pool`` random candidates."""
    Z = restart_points(scn, scn.params, pool + 1, scn.tuning.seed)
    if pool == 0:
        return np.repeat(Z[:1], len(weights), axis=0)
    terms = map_chunks(batched_terms(key, scn, train), jnp.asarray(Z, jnp.result_type(float)), 16, mesh=None, lanes=1, unit="restart candidates")
    base = objective(scn)
    best = []
    for w in weights:
        o = base.replace(w_chat=jnp.asarray(w, base.w_chat.dtype))
        per_seed = jnp.mean(weighted_cost(terms, o), axis=-1)  # (P, B)
        cost = np.asarray(jax.vmap(lambda c, o=o: aggregate(c, o))(per_seed))
        best.append(int(np.argmin(np.where(np.isfinite(cost), cost, np.inf))))
    return Z[best]
