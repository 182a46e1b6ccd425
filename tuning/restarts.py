"""The restarts: where tuning starts (the restarts of :func:`tuning.tune` and the envelope tuner, the
per-weight starts of :func:`tuning.pareto`, each the best of ``[tuning] restart_pool`` random
candidates of :func:`tuning.params.restart_points` on the training objective), which of them go on
descending on the truth (``[tuning] refine_restarts``), and which one wins (the validation bank)."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common import map_chunks
from tuning.objective import (
    BATCH,
    Problem,
    aggregate,
    batched_objective,
    batched_terms,
    evaluate_cost,
    judging_chunk,
    weighted_cost,
)
from tuning.params import restart_points

__all__ = ["restart_starts", "weight_starts"]


def restart_starts(key, prob: Problem, init, train: np.ndarray, f=None) -> tuple[np.ndarray, int]:
    """The restarts' starting points ``(restarts, n_free)``: ``init``, then the best ``restarts - 1``
    of ``restart_pool`` random candidates on the training objective (``f(Z) -> costs``, default
    :func:`batched_objective`; or, with no pool, that many candidates as drawn), and the number of
    objective evaluations the scoring used."""
    t = prob.spec
    M, pool = t.restarts, t.restart_pool
    if M == 1 or pool <= M - 1:
        return restart_points(prob.law, prob.T, t.g_max, init, M, t.seed), 0
    Z = restart_points(prob.law, prob.T, t.g_max, init, pool + 1, t.seed)
    f = batched_objective(key, prob, train) if f is None else f
    costs = map_chunks(f, jnp.asarray(Z[1:], jnp.result_type(float)), BATCH, mesh=None, lanes=1, unit="restart candidates")
    best = np.argsort(np.where(np.isfinite(costs), costs, np.inf), kind="stable")[: M - 1]
    return np.concatenate([Z[:1], Z[1:][best]]), pool


def weight_starts(key, prob: Problem, init, weights, train, pool: int) -> np.ndarray:
    """Per weight, the best of ``init`` and ``pool`` random candidates."""
    Z = restart_points(prob.law, prob.T, prob.spec.g_max, init, pool + 1, prob.spec.seed)
    if pool == 0:
        return np.repeat(Z[:1], len(weights), axis=0)
    terms = map_chunks(batched_terms(key, prob, train), jnp.asarray(Z, jnp.result_type(float)), 16, mesh=None, lanes=1, unit="restart candidates")
    base = prob.objective(len(train))
    best = []
    for w in weights:
        o = base.replace(w_chat=jnp.asarray(w, base.w_chat.dtype))
        per_seed = jnp.mean(weighted_cost(terms, o), axis=-1)  # (P, B)
        cost = np.asarray(jax.vmap(lambda c, o=o: aggregate(c, o))(per_seed))
        best.append(int(np.argmin(np.where(np.isfinite(cost), cost, np.inf))))
    return Z[best]


def per_restart(rec: dict, name: str, restarts: int) -> list[float]:
    return [rec[name]] if restarts == 1 else [rec[f"{name}_r{i}"] for i in range(restarts)]


def validation_costs(prob: Problem, key, points: list) -> list[float]:
    """Each point's cost with ``sign`` switching on the validation bank (``[tuning]``'s aggregate;
    ``inf`` where it is not finite): what the restarts are chosen by."""
    t = prob.spec
    bank = t.validation_start + np.arange(t.validation_seeds)
    sign = prob.law.replace(switching="sign")
    costs = [evaluate_cost(prob, p, key, bank, law=sign, chunk=judging_chunk(t))[0] for p in points]
    return [c if np.isfinite(c) else float("inf") for c in costs]


def choose(prob: Problem, key, finals: list, inits: list, last: dict, known: dict | None = None) -> tuple[list[dict], int]:
    """With restarts, score each final point with ``sign`` switching on the validation bank (the
    ``[tuning]``'s aggregate) and keep the lowest; one record per restart. ``known``: ``{restart:
    validation cost}`` of restarts already scored where they stopped (those not refined on the
    truth: their records say ``refined: False``)."""
    M = len(finals)
    if M == 1:
        return [], 0
    known = {} if known is None else known
    law = prob.law
    todo = [i for i in range(M) if i not in known]
    scored = {**known, **dict(zip(todo, validation_costs(prob, key, [finals[i] for i in todo]), strict=True))}
    records = []
    for i, (p0, p) in enumerate(zip(inits, finals, strict=True)):
        records.append({
            "restart": i, "init": law.as_dict(p0), "params": law.as_dict(p),
            "train_cost": last.get(f"cost_r{i}", float("nan")), "validation_cost": scored[i],
            **({"refined": i not in known} if known else {}),
        })
    chosen = int(np.argmin([r["validation_cost"] for r in records]))
    records[chosen]["chosen"] = True
    return records, chosen


def refined_rows(history, design_steps: int, M: int, R: int) -> np.ndarray:
    """The ``R`` restarts with the lowest validation cost at the switch (recorded in the last
    design-model step's history row), in restart order."""
    switch = history[design_steps - 1]
    return np.sort(np.argsort([switch[f"validation_r{i}"] for i in range(M)], kind="stable")[:R])


def refine(prob: Problem, key, ts, M: int) -> Callable:
    """``[tuning] refine_restarts``: at the switch from the design model to the truth, score every
    restart on the validation bank on the truth (sign switching, as the final choice is made) and
    let only the best ``refine_restarts`` descend on; the scores go into the switch's history row,
    so that a resumed tune refines the same restarts."""
    at = ts.design_steps - 1

    def refine(Z, history):
        if "validation_r0" not in history[at]:
            v = validation_costs(prob, key, [ts.params(z) for z in Z])
            history = (*history[:at], {**history[at], **{f"validation_r{i}": c for i, c in enumerate(v)}}, *history[at + 1:])
        return refined_rows(history, ts.design_steps, M, prob.spec.refine_restarts), history

    return refine
