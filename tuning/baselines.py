"""Gradient-free baselines on the same objective and seeds: random search and CMA-ES.

Budget accounting: the gradient tuner's ``steps`` steps each simulate the training bank once
(``steps x train_seeds x commands x N`` seed-steps; the reverse pass is not counted). A baseline
with the same budget gets ``steps`` objective evaluations on the same bank. Where the tuner spent
part of its budget on the design model (``[tuning] design_fraction``: its linear stand-in, a cheaper
simulation), a baseline gets the same split, ``design_budget`` of its evaluations there: random
search scores every sample on the design model and re-scores the best ``budget - design_budget``
on the truth; CMA-ES runs ``design_budget`` evaluations on the design model and continues on the
truth. Either way the parameters returned are the best on the truth. Both baselines work
in the unconstrained ``z`` space of :mod:`tuning.params` and evaluate candidates in batches with
``vmap``. CMA-ES needs the optional ``cma`` package (``pip install jdsmc[cma]``).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from jdsmc.common import ConfigError, Result, map_chunks
from jdsmc.config import Scenario, check_count, check_key
from tuning.objective import BATCH, batched_objective, problem
from tuning.params import search_box, tuning_bounds

__all__ = ["BaselineResult", "random_search", "cma_es", "batched_objective", "search_box", "BATCH"]  # batched_objective, search_box re-exported

@dataclasses.dataclass(frozen=True)
class BaselineResult(Result):
    """The best parameters a baseline found, their training cost, the evaluations spent and the
    best-so-far cost after each batch (frozen, :class:`jdsmc.common.Result`)."""

    params: object
    cost: float  # best training cost
    evaluations: int
    history: list[float]  # best-so-far cost after each batch


def _split(budget: int, design_budget: int, what: str) -> int:
    design_budget = int(check_count(design_budget, "design_budget", what, minimum=0))
    if design_budget >= budget:
        raise ConfigError(f"{what}: design_budget = {design_budget}: must be < budget = {budget} (the rest is spent on the truth)")
    return design_budget


def random_search(key, scn: Scenario, budget: int, *, seed: int = 0, batch: int = BATCH, train_seeds: int | None = None,
                  design_budget: int = 0) -> BaselineResult:
    """The best of ``budget`` log-uniform samples of the search box, the scenario's parameters first
    (with ``design_budget``: every sample scored on the design model, the best ``budget -
    design_budget`` of them on the truth; module docstring).

    Args:
        key: the PRNG key of the training bank's draws (the CLI passes ``scn.key([tuning] seed)``).
        scn: the scenario.
        budget: objective evaluations in all.
        seed: the sampler's seed.
        batch: samples evaluated per compiled call.
        train_seeds: the training bank's size (default ``[tuning] train_seeds``).
        design_budget: evaluations on the design model (the tuner's, for a fair comparison).

    Returns:
        A :class:`BaselineResult` (its ``history``: the best truth cost after each batch).
    """
    check_key(key, "random_search", scn)
    budget = check_count(budget, "budget", "random_search")
    design_budget = _split(budget, design_budget, "random_search")
    law = scn.law
    n_train = scn.tuning.train_seeds if train_seeds is None else check_count(train_seeds, "train_seeds", "random_search")
    prob = problem(scn, design=bool(design_budget))
    f = batched_objective(key, prob, np.arange(n_train))
    lo, hi = search_box(law, scn.T, scn.tuning.g_max)
    rng = np.random.default_rng(seed)
    n = budget if not design_budget else design_budget
    samples = np.exp(rng.uniform(np.log(lo), np.log(hi), size=(n, lo.size)))
    samples[0] = np.minimum([law.as_dict(scn.params)[n] for n in law.free_names], hi)
    upper = tuning_bounds(law, scn.tuning.g_max)
    full = lambda row: law.params(**dict(zip(law.free_names, row, strict=True)))  # noqa: E731
    Z = np.stack([np.asarray(law.to_unconstrained(full(row), scn.T, upper)) for row in samples])
    if design_budget:  # screened on the design model; the best budget - design_budget go on to the truth
        fd = batched_objective(key, prob.on_design(), np.arange(n_train))
        screen = np.asarray(map_chunks(lambda zb: fd(zb), Z, batch, mesh=None, lanes=1, unit="candidate gains"))
        Z = Z[np.argsort(np.where(np.isfinite(screen), screen, np.inf), kind="stable")[: budget - design_budget]]
    costs = map_chunks(lambda zb: f(zb), Z, batch, mesh=None, lanes=1, unit="candidate gains")
    costs = np.where(np.isfinite(costs), costs, np.inf)
    hist = list(np.minimum.accumulate([costs[i : i + batch].min() for i in range(0, len(costs), batch)]))
    i = int(np.argmin(costs))
    p = law.from_unconstrained(jnp.asarray(Z[i]), scn.T, upper)
    return BaselineResult(law.params_type(**law.as_dict(p)), float(costs[i]), budget, [float(h) for h in hist])


def cma_es(key, scn: Scenario, budget: int, *, seed: int = 0, sigma0: float = 1.0, train_seeds: int | None = None,
           design_budget: int = 0) -> BaselineResult:
    """CMA-ES (the ``cma`` package) on the tuner's training objective, from the scenario's parameters
    (with ``design_budget``: its first evaluations on the design model, then on; module docstring).

    Args:
        key: the PRNG key of the training bank's draws.
        scn: the scenario (its law, parameters and ``[tuning]``).
        budget: objective evaluations in all (the tuner's, for a fair comparison).
        seed: CMA-ES's own seed.
        sigma0: the initial step size in the unconstrained parameters.
        train_seeds: the training bank's size (default ``[tuning] train_seeds``).
        design_budget: evaluations on the design model (the tuner's, for a fair comparison).

    Returns:
        A :class:`BaselineResult`: ``params``, ``cost`` (best training cost on the truth),
        ``evaluations``, ``history``.

    Raises:
        ConfigError: the ``cma`` package is not installed (``pip install -e ".[cma]"``).
    """
    check_key(key, "cma_es", scn)
    budget = check_count(budget, "budget", "cma_es")
    design_budget = _split(budget, design_budget, "cma_es")
    try:
        import cma
    except ImportError:
        raise ConfigError("CMA-ES needs the optional package 'cma': pip install 'jdsmc[cma]'") from None
    law = scn.law
    n_train = scn.tuning.train_seeds if train_seeds is None else check_count(train_seeds, "train_seeds", "cma_es")
    prob = problem(scn, design=bool(design_budget))
    f = batched_objective(key, prob, np.arange(n_train))
    fd = batched_objective(key, prob.on_design(), np.arange(n_train)) if design_budget else None
    upper = tuning_bounds(law, scn.tuning.g_max)
    z0 = np.asarray(law.to_unconstrained(scn.params, scn.T, upper), dtype=float)
    es = cma.CMAEvolutionStrategy(z0, sigma0, {"seed": seed + 1, "verbose": -9, "maxfevals": budget, "popsize": BATCH})
    used, hist, best, best_z = 0, [], np.inf, z0
    pop = es.popsize
    while used + pop <= budget and not es.stop():
        Z = np.asarray(es.ask())
        on_design = used + pop <= design_budget  # the design model's share first, then the truth
        costs = np.asarray((fd if on_design else f)(jnp.asarray(Z, jnp.result_type(float))), dtype=float)
        costs = np.where(np.isfinite(costs), costs, 1e6)
        es.tell(list(Z), costs.tolist())
        used += len(Z)
        i = int(np.argmin(costs))
        if not on_design and costs[i] < best:  # the best is the best on the truth
            best, best_z = float(costs[i]), Z[i]
        hist.append(best)
    p = law.from_unconstrained(jnp.asarray(best_z, jnp.result_type(float)), scn.T, upper)
    return BaselineResult(law.params_type(**law.as_dict(p)), best, used, hist)
