"""Gradient-free baselines on the same objective and seeds: random search and CMA-ES.

Budget accounting: the gradient tuner's ``steps`` steps each simulate the training bank once
(``steps x train_seeds x commands x N`` seed-steps; the reverse pass is not counted). A baseline
with the same budget gets ``steps`` objective evaluations on the same bank. Both baselines work
in the unconstrained ``z`` space of :mod:`tuning.params` and evaluate candidates in batches with
``vmap``. CMA-ES needs the optional ``cma`` package (``pip install jdsmc[cma]``).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.control import Gains
from jdsmc.errors import ConfigError
from jdsmc.montecarlo import world
from jdsmc.scenario import Scenario
from tuning.objective import batch_cost, cost_config, cvar_count
from tuning.params import from_unconstrained, to_unconstrained

__all__ = ["BaselineResult", "random_search", "cma_es", "batched_objective"]


@dataclasses.dataclass
class BaselineResult:
    gains: Gains
    cost: float  # best training cost
    evaluations: int
    history: list[float]  # best-so-far cost after each batch


def batched_objective(scn: Scenario, train_seeds: np.ndarray):
    """``f(Z) -> costs``: the tuner's training objective (smooth switching at ``width_final``)
    for a batch of unconstrained points ``Z`` (P, 5)."""
    t = scn.tuning
    w, cfg = world(scn), cost_config(scn)
    key = jax.random.key(t.seed)
    seeds = jnp.asarray(train_seeds, jnp.uint32)
    static = dict(
        switching=t.switching, uncertain=scn.has_uncertainty, tracking=t.tracking, how=t.aggregate,
        tail=cvar_count(len(train_seeds), t.cvar_alpha),
    )
    width = jnp.asarray(t.width_final, w.r.dtype)

    @jax.jit
    def f(Z):
        one = lambda z: batch_cost(w, cfg, from_unconstrained(z, scn.T, t.g_max), key, seeds, width, **static)[0]  # noqa: E731
        return jax.vmap(one)(Z)

    return f


def _box(scn: Scenario):
    """Sampling box of random search, in gains (log-uniform), mapped to z."""
    T, gm = scn.T, scn.tuning.g_max
    lo = Gains(c1=0.5, c2=0.01, q=0.2, eps=0.01, g=0.01 * gm)
    hi = Gains(c1=50.0, c2=20.0, q=0.5 / T, eps=10.0, g=0.99 * gm)
    return lo, hi


def random_search(scn: Scenario, budget: int, *, seed: int = 0, batch: int = 16, train_seeds: int | None = None) -> BaselineResult:
    """Best of ``budget`` log-uniform samples (the scenario's gains are the first sample)."""
    n_train = scn.tuning.train_seeds if train_seeds is None else train_seeds
    f = batched_objective(scn, np.arange(n_train))
    lo, hi = _box(scn)
    rng = np.random.default_rng(seed)
    names = ("c1", "c2", "q", "eps", "g")
    llo = np.log([getattr(lo, n) for n in names])
    lhi = np.log([getattr(hi, n) for n in names])
    samples = np.exp(rng.uniform(llo, lhi, size=(budget, 5)))
    samples[0] = [float(getattr(scn.gains, n)) for n in names]
    samples[0, 4] = min(samples[0, 4], 0.99 * scn.tuning.g_max)
    Z = np.stack([np.asarray(to_unconstrained(Gains(*row), scn.T, scn.tuning.g_max)) for row in samples])
    best, best_z, hist = np.inf, None, []
    for lo_i in range(0, budget, batch):
        zb = Z[lo_i : lo_i + batch]
        pad = np.concatenate([zb, np.repeat(zb[:1], batch - len(zb), 0)])
        costs = np.asarray(f(jnp.asarray(pad)))[: len(zb)]
        costs = np.where(np.isfinite(costs), costs, np.inf)
        i = int(np.argmin(costs))
        if costs[i] < best:
            best, best_z = float(costs[i]), zb[i]
        hist.append(best)
    g = from_unconstrained(jnp.asarray(best_z), scn.T, scn.tuning.g_max)
    return BaselineResult(Gains(**g.as_dict()), best, budget, hist)


def cma_es(scn: Scenario, budget: int, *, seed: int = 0, sigma0: float = 1.0, train_seeds: int | None = None) -> BaselineResult:
    """CMA-ES (``cma`` package) from the scenario's gains, ``budget`` evaluations in all."""
    try:
        import cma
    except ImportError:
        raise ConfigError("CMA-ES needs the optional package 'cma': pip install 'jdsmc[cma]'") from None
    n_train = scn.tuning.train_seeds if train_seeds is None else train_seeds
    f = batched_objective(scn, np.arange(n_train))
    z0 = np.asarray(to_unconstrained(scn.gains, scn.T, scn.tuning.g_max), dtype=float)
    es = cma.CMAEvolutionStrategy(z0, sigma0, {"seed": seed + 1, "verbose": -9, "maxfevals": budget, "popsize": 8})
    used, hist, best, best_z = 0, [], np.inf, z0
    pop = es.popsize
    while used + pop <= budget and not es.stop():
        Z = np.asarray(es.ask())
        costs = np.asarray(f(jnp.asarray(Z, jnp.result_type(float))), dtype=float)
        costs = np.where(np.isfinite(costs), costs, 1e6)
        es.tell(list(Z), costs.tolist())
        used += len(Z)
        i = int(np.argmin(costs))
        if costs[i] < best:
            best, best_z = float(costs[i]), Z[i]
        hist.append(best)
    g = from_unconstrained(jnp.asarray(best_z, jnp.result_type(float)), scn.T, scn.tuning.g_max)
    return BaselineResult(Gains(**g.as_dict()), best, used, hist)


