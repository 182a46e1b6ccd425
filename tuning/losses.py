"""What one tuning step minimises, as a value: parts chained like ``optax.chain``.

A :class:`Loss` is a tuple of parts applied in order to ``(cost, terms)``, starting from
``(None, {})``; each part is a callable ``part(cost, terms, params, ctx) -> (cost, terms)`` of the
law's parameters and the step's :class:`Context` (the law at the annealed width, the experiment,
the rollout cost's weights, the key and the training seeds). The first part makes the cost
(:class:`RolloutCost`: the scenario's cost of a batch of rollouts, or :class:`MinimaxCost`: the
largest cost over the uncertainty set's worst points); the parts after it add to it
(:class:`MarginGoal`, or a user's own, e.g. a penalty on a gain). ``terms`` is what the tuner's
history logs. :func:`scenario_loss` builds what a scenario's ``[tuning]`` table declares, and
``tuning.tune(key, scn, objective=chain(...))`` takes any other::

    from tuning.losses import RolloutCost, chain

    def small_c1(cost, terms, params, ctx):          # a part of one's own
        pen = 1e-3 * params.c1 ** 2
        return cost + pen, {**terms, "c1_penalty": pen}

    res = tuning.tune(key, scn, objective=chain(RolloutCost(), small_c1))

A cost of the rollouts themselves (a term a held-out report and Pareto should score too) is a
:class:`tuning.CostTerm` instead: it travels with the scenario to every judge; a part of a Loss
is seen by the tuner only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import types
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jdsmc.analysis import Experiment, alpha_for, design_loop, seed_keys, soft_disk_margin
from jdsmc.common import ConfigError
from jdsmc.config import Scenario, TuningSpec
from jdsmc.laws import Law
from tuning.objective import Objective, batch_cost
from tuning.worst import UncertaintySet, ascend, point_cost, point_cost_terms, population, uncertainty_set

__all__ = ["Context", "Loss", "chain", "check_loss", "RolloutCost", "MinimaxCost", "MarginGoal", "declared_loss", "scenario_loss", "MARGIN_GRID", "WORST_LR"]

#: theta = omega T of the margin goal's soft maximum (log-spaced to Nyquist): coarse enough for the
#: tuning step, fine enough that its soft disk margin is within 1 % of the dense one on robust's gains.
MARGIN_GRID = 256
WORST_LR = 0.2  # minimax: the ascent's step size in the normalised box, as tuning.worst_case


class Context(NamedTuple):
    """What a part sees besides the parameters (all traced: the step compiles once)."""

    law: Law  # the tuning law at this step's switching width
    exp: Experiment
    obj: Objective  # the rollout cost's weights (tuning.objective)
    key: jax.Array
    seeds: jax.Array  # the training bank's seed indices
    V: jax.Array | None = None  # minimax: the worst points (P, dim)


@dataclasses.dataclass(frozen=True)
class Loss:
    """The parts, applied in order (module docstring)."""

    parts: tuple[Callable, ...]

    def __call__(self, params, ctx: Context):
        cost, terms = None, {}
        for part in self.parts:
            out = part(cost, terms, params, ctx)
            name = getattr(part, "__qualname__", type(part).__name__)
            if not (isinstance(out, tuple) and len(out) == 2 and isinstance(out[1], dict)):
                raise ConfigError(f"tuning objective: part {name} returned {type(out).__name__}: it must return (cost, terms), terms a dict")
            cost, terms = out
            if cost is not None and jnp.shape(cost) != ():
                raise ConfigError(f"tuning objective: part {name} made a cost of shape {jnp.shape(cost)}: the cost is one number"
                                  " (aggregate over seeds first, e.g. jnp.mean)")
        if cost is None:
            raise ConfigError("tuning objective: no part made a cost; start the chain with RolloutCost() or MinimaxCost(...)")
        return cost, terms

    @property
    def minimax(self) -> MinimaxCost | None:
        """The part that needs the worst points (and their re-ascent), if any."""
        return next((p for p in self.parts if isinstance(p, MinimaxCost)), None)

    def signature(self) -> list[str]:
        """What a checkpoint records: each part's ``repr`` (a resume with another objective is refused);
        a part from outside this package also by a hash of its code and what its closure holds, so a
        changed body under the same name is another objective."""
        out = []
        for p in self.parts:
            text = repr(p) if dataclasses.is_dataclass(p) else getattr(p, "__qualname__", type(p).__name__)
            own = (getattr(p, "__module__", None) or type(p).__module__ or "").split(".")[0] in ("tuning", "jdsmc")
            out.append(text if own else f"{text} #{code_hash(p)}")
        return out


def code_hash(part) -> str:
    """A short hash of a user part's code: a function's bytecode, constants, names and closure values, or
    a class's methods' (what decides what it computes; its source text is not needed, so a part
    defined in a notebook or ``-c`` has one too)."""
    h = hashlib.sha256()

    def add_code(code):
        h.update(code.co_code)
        h.update(repr(code.co_names).encode())
        for c in code.co_consts:
            if isinstance(c, types.CodeType):
                add_code(c)
            else:
                h.update(repr(c).encode())

    fns = [part] if isinstance(part, types.FunctionType) else [v for _, v in sorted(vars(type(part)).items()) if isinstance(v, types.FunctionType)]
    for fn in fns:
        add_code(fn.__code__)
        for cell in fn.__closure__ or ():
            try:
                v = cell.cell_contents
            except ValueError:  # an empty cell
                continue
            h.update((v.__qualname__ if callable(v) and hasattr(v, "__qualname__") else repr(v)).encode())
    return h.hexdigest()[:12]


def check_loss(objective) -> Loss:
    """``objective`` as a :class:`Loss` (one part alone is chained), else one :class:`ConfigError`."""
    if isinstance(objective, Loss):
        return objective
    if callable(objective):
        return chain(objective)
    raise ConfigError(f"tune: objective is a {type(objective).__name__}: give a tuning.losses.Loss, e.g."
                      " tuning.losses.chain(tuning.losses.RolloutCost(), my_part)")


def chain(*parts: Callable) -> Loss:
    """A :class:`Loss` of ``parts`` in order (module docstring); a Loss among them is spliced in."""
    flat = []
    for p in parts:
        if isinstance(p, Loss):
            flat += p.parts
        elif callable(p):
            flat.append(p)
        else:
            raise ConfigError(f"tuning.losses.chain: {p!r} is not a part: give callables part(cost, terms, params, ctx) -> (cost, terms)")
    if sum(isinstance(p, MinimaxCost) for p in flat) > 1:
        raise ConfigError("tuning.losses.chain: more than one MinimaxCost: one set of worst points per tune")
    return Loss(tuple(flat))


def _add(cost, c):
    return c if cost is None else cost + c


@dataclasses.dataclass(frozen=True)
class RolloutCost:
    """The scenario's cost of the training bank's rollouts (:func:`tuning.objective.batch_cost`:
    its mean or CVaR over seeds, its CostTerms included); ``terms`` gets its mean terms."""

    def __call__(self, cost, terms, params, ctx: Context):
        c, (_, t, _) = batch_cost(ctx.exp, ctx.obj, ctx.law, params, ctx.key, ctx.seeds)
        return _add(cost, c), {**terms, **t}


@dataclasses.dataclass(frozen=True)
class MinimaxCost:
    """The largest cost over the worst points ``ctx.V`` of the uncertainty set (the gradient is
    that point's), on the first ``seeds`` training seeds; the tuner re-ascends the points every
    ``[tuning] worst_every`` steps (:meth:`refresh`) from :meth:`start`."""

    uset: UncertaintySet = dataclasses.field(repr=False)
    seeds: int
    points: int
    ascent_steps: int
    seed: int

    def _keys(self, ctx: Context):
        return seed_keys(ctx.key, ctx.seeds[: self.seeds])

    def __call__(self, cost, terms, params, ctx: Context):
        if ctx.V is None:
            raise ConfigError("MinimaxCost needs the worst points: the tuner passes them (tuning.tune)")
        keys = self._keys(ctx)
        costs, t = jax.vmap(lambda v: point_cost_terms(ctx.exp.replace(uncertain=False), ctx.obj, ctx.law, params, self.uset, v, keys))(ctx.V)
        i = jnp.argmax(costs)
        return _add(cost, costs[i]), {**terms, **jax.tree.map(lambda x: x[i], t)}

    def start(self):
        """``(V0, moving)``: the points to start from, the first ``moving`` of which ascend."""
        return population(self.uset, self.points, self.seed)

    def refresh(self, params, V, moving: int, ctx: Context):
        """The moving points re-ascended for ``params``; the rest (the box's vertices) kept."""
        keys = self._keys(ctx)
        cost = lambda v: point_cost(ctx.exp.replace(uncertain=False), ctx.obj, ctx.law, params, self.uset, v, keys)  # noqa: E731
        paths, _ = ascend(cost, V[:moving], self.ascent_steps, WORST_LR)
        return jnp.concatenate([paths[-1], V[moving:]])


@dataclasses.dataclass(frozen=True)
class MarginGoal:
    """``weight`` times the squared shortfall ``max(0, 1 - alpha / goal)^2`` of the soft disk
    margin ``alpha`` of the design-model loop (``law``, smooth at its width) against ``goal``, the
    disk margin that guarantees the scenario's margin goals (:func:`jdsmc.analysis.alpha_for`);
    ``terms["margin"]`` is the shortfall."""

    goal: float
    weight: float
    law: Law = dataclasses.field(repr=False)

    def penalty(self, params, model):
        theta = jnp.geomspace(1e-3, jnp.pi, MARGIN_GRID, dtype=jnp.asarray(model.G).dtype)
        a = soft_disk_margin(design_loop(self.law, params, model, jnp.asarray(self.law.width, theta.dtype)), theta)
        return jnp.maximum(0.0, 1.0 - a / self.goal) ** 2

    def __call__(self, cost, terms, params, ctx: Context):
        pen = self.penalty(params, ctx.exp.model)
        return cost + self.weight * pen, {**terms, "margin": pen}


def margin_goal(law: Law, spec: TuningSpec) -> MarginGoal | None:
    """The margin goal of ``[tuning]`` (``spec``) for ``law`` as a part, or ``None`` without one."""
    goal = alpha_for(spec.margin_gain_db, spec.margin_phase_deg)
    if goal <= 0:
        return None
    return MarginGoal(goal=goal, weight=spec.margin_weight, law=law)


def declared_loss(law: Law, spec: TuningSpec, uset: UncertaintySet | None = None) -> Loss:
    """What ``[tuning]`` (``spec``) declares for ``law``: the rollout cost (``aggregate = 'worst'``:
    minimax over ``uset``), then its margin goal, if it has one."""
    if spec.aggregate == "worst":
        if uset is None:
            raise ConfigError("tuning.aggregate = 'worst' (minimax) descends on the scenario's uncertainty set: build its loss with"
                              " tuning.losses.scenario_loss(scn)")
        base = MinimaxCost(uset, seeds=spec.worst_seeds, points=spec.worst_points, ascent_steps=spec.worst_ascent_steps, seed=spec.seed)
    else:
        base = RolloutCost()
    goal = margin_goal(law, spec)
    return chain(base, *([goal] if goal is not None else []))


def scenario_loss(scn: Scenario) -> Loss:
    """What ``scn``'s ``[tuning]`` declares (:func:`declared_loss`, minimax over its uncertainty set)."""
    return declared_loss(scn.law, scn.tuning, uncertainty_set(scn) if scn.tuning.aggregate == "worst" else None)
