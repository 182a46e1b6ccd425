r"""The tuning cost (docs/model.md §9): pure, jittable, aggregated over seeds by mean or CVaR.

Per run (one seed, one command of amplitude ``A``, horizon ``H = N T``, elevator limit ``L``):

.. math::

    J = w_{track} \frac{\mathrm{ISE}}{A^2 H} \;(\text{or } w_{track}\frac{\mathrm{IAE}}{A H})
      + w_{chat} \frac{\mathrm{TV}(u)/H}{\mathrm{chat\_ref}}
      + w_{effort} \frac{\sum u^2 T}{L^2 H}
      + w_{limit} \,\mathrm{mean}_k \frac{\max(|u_k| - L, 0)^2}{L^2}

so a tracking error as large as the command over the whole horizon costs ``w_track``, and a
total variation of ``chat_ref`` deg/s (default 100) costs ``w_chat``. A diverged run costs
:data:`DIVERGED_COST` (bounded, with zero gradient: the simulator freezes the state at divergence,
so the discarded branch is finite and ``where`` cannot leak NaN into the gradient). A seed's cost
is the mean over the scenario's commands; the batch cost is the mean or the CVaR_alpha (mean of
the worst ``1 - alpha`` fraction) over seeds.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis import Experiment, batch_runs, experiment, rollout_seed_sums, seed_indices, seed_keys
from jdsmc.common import TRACER_ERRORS, ConfigError, first_line, hot, map_chunks, per_device, seed_mesh
from jdsmc.config import Scenario, TuningSpec
from jdsmc.laws import Law
from jdsmc.sim import tail_count
from tuning.chance import ChanceTerm, chance_of
from tuning.params import tuning_bounds
from tuning.terms import CostTerm, Rollouts

__all__ = [
    "Objective",
    "objective",
    "Problem",
    "problem",
    "design_scenario",
    "seed_costs",
    "run_costs",
    "aggregate",
    "aggregate_np",
    "aggregate_rule",
    "batch_cost",
    "evaluate",
    "evaluate_cost",
    "judging_chunk",
    "BATCH",
    "DIVERGED_COST",
    "tuning_law",
    "batched_objective",
    "batched_terms",
    "seed_sums",
    "run_terms",
    "weighted_cost",
]

DIVERGED_COST = 100.0


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["amplitude", "w_track", "w_chat", "w_effort", "w_limit", "chat_ref", "terms"],
    meta_fields=["tracking", "aggregate", "tail"],
)
@dataclasses.dataclass(frozen=True)
class Objective:
    """The cost of the module docstring as one pytree: weights are traced (changing them never
    recompiles); the tracking measure, the aggregation and the CVaR tail count (a shape) are static."""

    amplitude: jax.Array  # (C,) command amplitudes, deg
    w_track: jax.Array
    w_chat: jax.Array
    w_effort: jax.Array
    w_limit: jax.Array
    chat_ref: jax.Array
    terms: tuple[CostTerm, ...] = ()  # more terms (tuning/terms.py); () is the graph of the built-in cost alone
    tracking: str = "ise"  # "ise" or "iae"
    aggregate: str = "cvar"  # "mean", "cvar" or "worst" (over seeds: the maximum)
    tail: int | None = None  # seeds in the CVaR tail (cvar only)

    def replace(self, **changes) -> Objective:
        return dataclasses.replace(self, **changes)


def cvar_tail(spec: TuningSpec, n_seeds: int) -> int | None:
    """The seeds in the CVaR tail of ``n_seeds`` under ``[tuning]`` (``spec``); ``None`` unless it aggregates by CVaR."""
    return tail_count(n_seeds, spec.cvar_alpha) if spec.aggregate == "cvar" else None


def objective(scn: Scenario, n_seeds: int | None = None) -> Objective:
    """The scenario's ``[tuning]`` cost, aggregated over ``n_seeds`` seeds (default the training bank)."""
    t = scn.tuning
    n = t.train_seeds if n_seeds is None else n_seeds
    f = lambda v: jnp.asarray(v, dtype=jnp.result_type(float))  # noqa: E731
    amps = [abs(c.amplitude) if c.amplitude != 0 else 1.0 for c in scn.commands]
    return Objective(
        amplitude=f(amps),
        w_track=f(t.w_track),
        w_chat=f(t.w_chat),
        w_effort=f(t.w_effort),
        w_limit=f(t.w_limit),
        chat_ref=f(t.chat_ref),
        terms=((ChanceTerm(f(t.w_chance), chance_of(scn.requirements, scn.command_labels, t)),) if t.w_chance > 0 else ()) + tuple(t.terms),
        tracking=t.tracking,
        aggregate=t.aggregate,
        tail=cvar_tail(t, n),
    )


@dataclasses.dataclass(frozen=True)
class Problem:
    """What the tuner descends on and its judges score by, converted once from a scenario
    (:func:`problem`): below the public functions the tuner passes this, not the scenario."""

    law: Law  # the scenario's law (its switching and controller options)
    exp: Experiment  # the scenario's arrays: the truth the runs fly
    obj: Objective  # the [tuning] cost, its CVaR tail over the training bank
    spec: TuningSpec  # [tuning]
    T: float  # the sampling time [s]
    design: Experiment | None = None  # the arrays with the design model as the truth, where asked for

    def replace(self, **changes) -> Problem:
        return dataclasses.replace(self, **changes)

    def objective(self, n_seeds: int) -> Objective:
        """:attr:`obj` aggregated over ``n_seeds`` seeds (its CVaR tail count)."""
        return self.obj.replace(tail=cvar_tail(self.spec, n_seeds))

    def on_design(self) -> Problem:
        """The same banks, draws and cost with the design model as the truth (``[tuning] design_fraction``)."""
        if self.design is None:
            raise ValueError("Problem.on_design: this problem was converted without its design model: problem(scn, design=True)")
        return self.replace(exp=self.design, design=None)


def design_scenario(scn: Scenario) -> Scenario:
    """``scn`` with its design model as the truth (``[tuning] design_fraction``): the plant's linear
    stand-in (:meth:`jdsmc.plants.Plant.linear`), its uncertainty, disturbances and banks as they are."""
    return scn.replace(plant=scn.plant.linear())


def problem(scn: Scenario, *, design: bool = False) -> Problem:
    """``scn`` as the tuner's :class:`Problem` (its arrays memoized per scenario, :func:`experiment`);
    with ``design``, also the arrays of :func:`design_scenario`."""
    return Problem(law=scn.law, exp=experiment(scn), obj=objective(scn), spec=scn.tuning, T=scn.T,
                   design=experiment(design_scenario(scn)) if design else None)


def seed_sums(exp: Experiment, law: Law, params, keys: jax.Array, *, metrics: bool = False):
    """The running sums of every seed and command (each (B, C)), split over the local devices;
    with ``metrics``, ``(sums, in-scan metrics)`` (:func:`jdsmc.analysis.rollout_seed_sums`)."""

    # remat: a reverse-mode gradient stores one carry per block, not every step's residuals (it
    # is also faster here: less memory traffic); the primal and forward mode are unaffected.
    def sums(keys, exp, law, params):
        return jax.vmap(lambda k: rollout_seed_sums(exp, law, params, k, remat=True, metrics=metrics))(keys)

    return per_device(sums, seed_mesh())(keys, exp, law, params)


def seed_costs(exp: Experiment, obj: Objective, law: Law, params, keys: jax.Array):
    """Cost per seed (B,), the mean cost terms (for logging), and whether any command of a seed
    diverged (B,). Each of ``obj.terms`` (:class:`tuning.CostTerm`) adds its per-seed value, and its
    mean to the terms under its name; the in-scan metrics are folded only when a term needs them."""
    need = any(t.needs_metrics for t in obj.terms)
    out = seed_sums(exp, law, params, keys, metrics=need)  # each (B, C)
    acc, mets = out if need else (out, None)
    return costs_of_sums(acc, mets, exp, obj)


def costs_of_sums(acc, mets, exp: Experiment, obj: Objective):
    """:func:`seed_costs` from the runs' running sums ``acc`` (each (B, C)) and in-scan metrics
    ``mets`` (``None`` when no term needs them): the cost per seed (B,), the mean terms, and whether
    any command of a seed diverged (B,)."""
    run, terms = run_costs(acc, exp, obj)
    per_seed = jnp.mean(run, axis=-1)
    batch = Rollouts(acc, mets, exp)
    for term in obj.terms:
        v = _term_value(term, batch, per_seed.shape)
        per_seed, terms = per_seed + v, {**terms, term.name: jnp.mean(v)}
    return per_seed, terms, jnp.any(acc.diverged, axis=-1)


def _term_value(term: CostTerm, batch: Rollouts, shape: tuple) -> jax.Array:
    """A user's cost term on ``batch``, its value per seed (``shape``) or one for all; anything else,
    or a term that cannot be traced, is one :class:`ConfigError` naming the term and the fix."""
    try:
        v = term(batch)
    except TRACER_ERRORS as err:
        raise ConfigError(f"cost term {term.name!r}: cannot run on JAX's traced arrays ({type(err).__name__}: {first_line(err)}); write"
                          " it with jax.numpy, and a branch on a value as jnp.where(...) or jax.lax.cond, not a Python if: it is"
                          " differentiated inside the tuner's program") from None
    if jnp.shape(v) not in (shape, ()):
        raise ConfigError(f"cost term {term.name!r} returned shape {jnp.shape(v)}: it must return one value per seed, shape {shape}"
                          " (reduce over the commands with jnp.max(..., axis=-1) or jnp.mean(..., axis=-1))")
    return v


@hot
def _judged(acc, mets, exp: Experiment, obj: Objective):
    per_seed, _, diverged = costs_of_sums(acc, mets, exp, obj)
    return per_seed, diverged


def run_terms(acc, exp: Experiment, obj: Objective) -> dict:
    """The unweighted cost terms of each run from its running sums (any shape ending in commands,
    C): ``tracking``, ``chattering``, ``effort``, ``limit``, and ``diverged``."""
    H = acc.steps * exp.model.T
    A = obj.amplitude.reshape((1,) * (acc.iae.ndim - 1) + (-1,))  # (C,) against sums of shape (..., C)
    L = exp.u_limit
    return {
        "tracking": acc.ise / (A**2 * H) if obj.tracking == "ise" else acc.iae / (A * H),
        "chattering": acc.tv_u / H / obj.chat_ref,
        "effort": acc.effort / (L**2 * H),
        "limit": acc.over2 / acc.steps / L**2,
        "diverged": acc.diverged,
    }


def weighted_cost(terms: dict, obj: Objective):
    """The cost of each run from its terms and ``obj``'s weights (a diverged run costs
    :data:`DIVERGED_COST`)."""
    run = obj.w_track * terms["tracking"] + obj.w_chat * terms["chattering"] + obj.w_effort * terms["effort"] + obj.w_limit * terms["limit"]
    return jnp.where(terms["diverged"], DIVERGED_COST, run)


def run_costs(acc, exp: Experiment, obj: Objective):
    """The cost of each run from its running sums (any shape ending in commands, C), and the mean
    terms (for logging)."""
    t = run_terms(acc, exp, obj)
    div = t["diverged"]
    terms = {k: jnp.mean(jnp.where(div, 0.0, t[k])) for k in ("tracking", "chattering", "effort", "limit")}
    return weighted_cost(t, obj), {**terms, "diverged": jnp.sum(div)}


def aggregate_rule(per_seed, how: str, tail: int | None, xp=jnp):
    """The one aggregation rule over seeds, for JAX (``xp=jnp``, traceable) and NumPy (``xp=np``):
    ``mean``, ``worst`` (the maximum) or ``cvar`` (the mean of the ``tail`` worst seeds)."""
    if how == "mean":
        return xp.mean(per_seed)
    if how == "worst":
        return xp.max(per_seed)
    worst = jax.lax.top_k(per_seed, tail)[0] if xp is jnp else np.sort(per_seed)[-tail:]
    return xp.mean(worst)


def aggregate(per_seed: jax.Array, obj: Objective) -> jax.Array:
    """:func:`aggregate_rule` with the objective's aggregate and CVaR tail count."""
    return aggregate_rule(per_seed, obj.aggregate, obj.tail)


@hot
def batch_cost(exp: Experiment, obj: Objective, law: Law, params, key, seeds):
    """Aggregated cost of ``params`` over the seed indices ``seeds`` (B,), and ``(per-seed costs,
    mean terms, per-seed divergence)``."""
    per_seed, terms, diverged = seed_costs(exp, obj, law, params, seed_keys(key, seeds))
    return aggregate(per_seed, obj), (per_seed, terms, diverged)


def evaluate(prob: Problem, params, key, seeds: np.ndarray, *, law: Law | None = None, chunk: int = 256):
    """Per-seed costs of ``params`` (of ``law``, default the problem's) on any number of seeds,
    and per-seed divergence flags (chunked and padded to whole lanes, so a seed's cost does not
    depend on the chunk size)."""
    law, params = (prob.law if law is None else law).runtime(params)
    exp = prob.exp
    obj = prob.obj.replace(aggregate="mean", tail=None)

    def run(s):  # the Monte Carlo's program (its metrics and sums), then the cost from the sums
        mets, _, acc = batch_runs(exp, law, params, key, s)
        return _judged(acc, mets, exp, obj)

    return map_chunks(run, seed_indices(seeds), chunk, mesh=seed_mesh())


#: Candidates per compiled call of :func:`batched_objective` wherever a batch of candidates is scored
#: (the restarts' random pool, random search's batch, CMA-ES's population): one size, so that they
#: share one program per model (on a vehicle a compile costs seconds; a candidate's cost does not
#: depend on the batch it runs in).
BATCH = 8


def judging_chunk(spec: TuningSpec) -> int:
    """The chunk every bank the tuner and its reports judge on runs in (the restarts' validation,
    the held-out report's cells): the training bank's size, so that banks of any size share one
    compiled program per law (a vehicle's costs about 4 s a compile; a seed's cost does not depend
    on the chunk, :func:`evaluate`). ``spec``: the scenario's ``[tuning]``."""
    return spec.train_seeds


def evaluate_cost(prob: Problem, params, key, seeds: np.ndarray, *, law: Law | None = None, chunk: int = 256):
    """The aggregated cost (``[tuning]``'s rule) and the per-seed costs of :func:`evaluate`."""
    per_seed, _ = evaluate(prob, params, key, seeds, law=law, chunk=chunk)
    t = prob.spec
    return aggregate_np(per_seed, t.aggregate, t.cvar_alpha), per_seed


def aggregate_np(per_seed: np.ndarray, how: str, alpha: float) -> float:
    """:func:`aggregate_rule` for concrete per-seed costs (NumPy), the CVaR tail from ``alpha``
    (the mean and the maximum in the costs' own dtype, the CVaR in float64, as :func:`jdsmc.sim.cvar`)."""
    x = np.asarray(per_seed).reshape(-1)
    return float(aggregate_rule(x.astype(float) if how == "cvar" else x, how, tail_count(x.size, alpha), np))


def tuning_law(law: Law, spec: TuningSpec) -> Law:
    """``law`` with the tuner's smooth switching (``spec``: ``[tuning]``; its width is set per step)."""
    return law.replace(switching=spec.switching, width=spec.width_start)


def _batched(key, prob: Problem, train_seeds: np.ndarray, fn):
    """``f(Z)``: ``fn(exp, obj, law, params, keys)`` for each row of ``Z`` (P, n_free), the law with
    the tuner's smooth switching at ``width_final``, on the training seeds."""
    t = prob.spec
    exp, obj = prob.exp, prob.objective(len(train_seeds))
    law = tuning_law(prob.law, t).replace(width=jnp.asarray(t.width_final, exp.r.dtype))
    upper = tuple(sorted(tuning_bounds(law, t.g_max).items()))
    keys = seed_keys(key, jnp.asarray(train_seeds, jnp.uint32))
    return lambda Z: _batch(Z, exp, obj, law, keys, fn=fn, T=prob.T, upper=upper)


@hot(static_argnames=("fn", "T", "upper"))
def _batch(Z, exp, obj, law, keys, *, fn, T, upper):
    """One program per ``fn`` and shape: the restarts' pool and both baselines share it (the seeds'
    keys an argument, not a constant of the program)."""
    return jax.vmap(lambda z: fn(exp, obj, law, law.from_unconstrained(z, T, dict(upper)), keys))(Z)


def _objective_of(exp, obj, law, params, keys):
    return aggregate(seed_costs(exp, obj, law, params, keys)[0], obj)


def _terms_of(exp, obj, law, params, keys):
    return run_terms(seed_sums(exp, law, params, keys), exp, obj)


def batched_objective(key, prob: Problem, train_seeds: np.ndarray):
    """``f(Z) -> costs``: the tuner's training objective (smooth switching at ``width_final``)
    for a batch of unconstrained points ``Z`` (P, n_free)."""
    return _batched(key, prob, train_seeds, _objective_of)


def batched_terms(key, prob: Problem, train_seeds: np.ndarray):
    """``f(Z) -> terms``: :func:`run_terms` of every point, seed and command (each (P, B, C)),
    so that the cost under other weights is :func:`weighted_cost` without simulating again."""
    return _batched(key, prob, train_seeds, _terms_of)
