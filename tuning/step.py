"""One tuning step (docs/model.md §9): the loss of a batch of restarts on the training seeds, its gradient
in forward or reverse mode and the optax update, compiled once per scenario; the switching width's
annealing and the default optimizer."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jdsmc.common import ConfigError, hot, round_up, seed_mesh, shard_seeds
from jdsmc.laws import Law
from tuning.losses import Context, Loss, check_loss, declared_loss
from tuning.objective import Problem, tuning_law
from tuning.params import tuning_bounds

__all__ = ["anneal_width", "make_step", "TuningStep", "default_optimizer"]


ANNEAL_FRACTION = 0.7


def anneal_width(step, steps: int, start: float, final: float):
    """Geometric schedule ``start -> final`` over the first 70 % of ``steps``, then ``final``."""
    frac = jnp.minimum(1.0, step / max(1.0, ANNEAL_FRACTION * steps))
    return start * (final / start) ** frac


def default_optimizer(spec, steps: int) -> optax.GradientTransformation:
    """Adam on a cosine-decayed step size (``[tuning] lr`` down to 10 %), the gradient clipped to
    ``clip_norm``, non-finite updates skipped (up to 10 in a row)."""
    sched = optax.cosine_decay_schedule(spec.lr, decay_steps=max(1, steps), alpha=0.1)
    return optax.apply_if_finite(
        optax.chain(optax.clip_by_global_norm(spec.clip_norm), optax.adam(sched)), max_consecutive_errors=10
    )


class TuningStep(NamedTuple):
    """``init(Z) -> opt_state`` and ``step(Z, opt_state, width) -> (Z, opt_state, info)`` for a
    batch ``Z`` (restarts, n_free) of points tuned at once (vmapped; ``info``'s values are per row).

    ``update`` is the jitted function behind ``step`` (``update(Z, opt_state, law, *args)``) and
    ``args`` its bound arguments (experiment, objective, key, seeds): exposed so that tests can
    check it compiles once and benchmarks can time it.
    """

    init: Callable
    update: Callable
    args: tuple
    law: Law
    upper: dict
    refresh: Callable | None = None  # minimax: (Z, V, width) -> V, the worst points re-ascended
    population: np.ndarray | None = None  # minimax: the worst points to start from (P, dim)
    describe: Callable | None = None  # z -> {name: value} for the history (default: the law's parameters at z)
    design_args: tuple | None = None  # ``args`` with the design model as the truth, for steps < design_steps
    design_steps: int = 0

    def step(self, z, opt_state, width, V=None, k: int | None = None):
        """One update; step ``k`` (0-based) below ``design_steps`` descends on the design model."""
        args = self.design_args if k is not None and k < self.design_steps else self.args
        return self.update(z, opt_state, self.law.replace(width=width), *args, V)

    def params(self, z):
        """The law's parameters at one point ``z`` (n_free,)."""
        return self.law.from_unconstrained(z, self.args[0].model.T, self.upper)

    def as_dict(self, z) -> dict:
        """What the history records of the point ``z``."""
        return self.law.as_dict(self.params(z)) if self.describe is None else self.describe(z)


def design_steps(spec, steps: int) -> int:
    """The steps descended on the design model first: ``floor(design_fraction x steps)``, < ``steps``."""
    return int(spec.design_fraction * steps)


def make_step(prob: Problem, train_seeds: np.ndarray, key, steps: int, obj=None, loss=None, describe=None,
              optimizer: optax.GradientTransformation | None = None, objective: Loss | None = None) -> TuningStep:
    """Build the tuning step for ``prob`` (:func:`tuning.objective.problem`; converted with its design
    model where ``[tuning] design_fraction`` gives design steps) on the training seeds, jitted once.
    ``objective`` (a :class:`tuning.losses.Loss`; default :func:`tuning.losses.declared_loss`; a
    minimax tune passes :func:`tuning.losses.scenario_loss`, which holds its uncertainty set) is
    what it minimises of the law's parameters. ``obj`` (default the problem's rollout cost weights)
    may carry one set of weights per row (leaves with a leading axis, as :func:`tuning.pareto.pareto`
    uses): then row ``i`` descends on objective ``i``. ``loss(z, law, exp, obj, key, seeds) -> (cost,
    terms)`` replaces the objective of the law's parameters at ``z`` (the envelope tuner's
    schedules, :mod:`tuning.envelope`); ``describe`` then names ``z``. ``optimizer`` replaces the
    default (:func:`default_optimizer`)."""
    spec, exp, T = prob.spec, prob.exp, prob.T
    obj = prob.objective(len(train_seeds)) if obj is None else obj
    law = tuning_law(prob.law, spec)
    upper = tuning_bounds(law, spec.g_max)
    opt = default_optimizer(spec, steps) if optimizer is None else optimizer
    mesh = seed_mesh()
    seeds = jnp.asarray(train_seeds, jnp.uint32)
    if round_up(len(train_seeds), mesh, lanes=1) == len(train_seeds):  # split the bank over devices when it divides evenly
        seeds = shard_seeds(seeds, mesh)

    objective = declared_loss(prob.law, spec) if objective is None else check_loss(objective)
    minimax = objective.minimax
    if minimax is not None and not 1 <= minimax.seeds <= len(train_seeds):
        raise ConfigError(f"minimax: seeds = {minimax.seeds}: must be in [1, {len(train_seeds)}] (it uses the first training seeds)")
    if minimax is not None and obj.terms:
        raise ConfigError(f"tuning.aggregate = 'worst' (minimax) scores the built-in cost only; its terms {', '.join(t.name for t in obj.terms)}"
                          " (w_chance, tuning.with_terms) need 'mean' or 'cvar'")
    custom = loss

    def loss(z, law, exp, obj, key, seeds, V):
        if custom is not None:
            return custom(z, law, exp, obj, key, seeds)
        return objective(law.from_unconstrained(z, T, upper), Context(law, exp, obj, key, seeds, V))

    def value_and_grad(z, *args):
        if spec.grad_mode == "fwd":
            # n tangents pushed through the scan: no per-step residuals, memory flat in N
            grad, (cost, terms) = jax.jacfwd(lambda z: (lambda c, t: (c, (c, t)))(*loss(z, *args)), has_aux=True)(z)
            return (cost, terms), grad
        return jax.value_and_grad(loss, has_aux=True)(z, *args)

    def one(z, opt_state, law, exp, obj, key, seeds, V):
        (cost, terms), grad = value_and_grad(z, law, exp, obj, key, seeds, V)
        # optax mixes int step counts with floats internally; our own code runs (and is tested)
        # under strict promotion, optax's update under the standard rules.
        with jax.numpy_dtype_promotion("standard"):
            updates, opt_new = opt.update(grad, opt_state, z)
            z_new = optax.apply_updates(z, updates)
        # apply_if_finite lets a non-finite update through after 10 in a row (a restart started
        # where the loop diverges); such a restart stays where it was instead of turning NaN
        ok = jnp.all(jnp.isfinite(z_new))
        keep = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
        info = {"cost": cost, "grad_norm": jnp.linalg.norm(grad), "finite": jnp.all(jnp.isfinite(grad)), **terms}
        return keep(z_new, z), jax.tree.map(keep, opt_new, opt_state), info

    # the restarts share the law, the experiment and the training bank (common random numbers)
    per_row = jnp.ndim(obj.w_chat) == 1
    worst = minimax is not None
    if custom is not None and worst:
        raise ConfigError("tuning.aggregate = 'worst' (minimax over the uncertainty set) is not built for envelope tuning; use 'mean' or 'cvar'")
    if per_row and worst:
        raise ConfigError("tuning.aggregate = 'worst' takes one objective; per-weight rows (jdsmc pareto) need 'mean' or 'cvar'")
    update = hot(jax.vmap(one, in_axes=(0, 0, None, None, 0 if per_row else None, None, None, 0 if worst else None)))
    design = {}
    if design_steps(spec, steps):  # the same banks, draws and objective; only the truth is the design model (one more compile)
        design = {"design_args": (prob.on_design().exp, obj, key, seeds), "design_steps": design_steps(spec, steps)}
    if not worst:
        return TuningStep(init=jax.vmap(opt.init), update=update, args=(exp, obj, key, seeds), law=law, upper=upper, describe=describe,
                          **design)
    V0, moving = minimax.start()

    def refresh_one(z, V, law, exp, obj, key, seeds):
        return minimax.refresh(law.from_unconstrained(z, T, upper), V, moving, Context(law, exp, obj, key, seeds))

    refresh_rows = hot(jax.vmap(refresh_one, in_axes=(0, 0, None, None, None, None, None)))

    def refresh(Z, V, width):
        return refresh_rows(Z, V, law.replace(width=width), exp, obj, key, seeds)

    return TuningStep(init=jax.vmap(opt.init), update=update, args=(exp, obj, key, seeds), law=law, upper=upper,
                      refresh=refresh, population=V0, **design)
