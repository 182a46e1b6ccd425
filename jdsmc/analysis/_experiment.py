"""A scenario as arrays (:class:`Experiment`) and one seed of it: its key, its draws of disturbance, plant,
sensor and actuator (sub-streams 0-3), its closed loop, and its in-scan sums and metrics."""

from __future__ import annotations

import dataclasses
import functools
import weakref

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.config._scenario import Scenario
from jdsmc.laws import Law
from jdsmc.plants._linear import DiscretePlant
from jdsmc.plants._protocol import Plant
from jdsmc.sim._actuator import Actuator, SensorNoise, actuator_at, sample_actuator
from jdsmc.sim._disturbance import (
    Disturbance,
    Uncertainty,
    disturbance_block,
    plant_at,
    sample_disturbance,
    sample_plant,
)
from jdsmc.sim._loop import Draw, LoopParams, Trajectory, loop_params, rollout, rollout_accumulate
from jdsmc.sim._metrics import rollout_sums, running_metrics
from jdsmc.sim._schedule import LOG_Q, GainSchedule
from jdsmc.sim._tabulated import Flight, ModelTable, alpha_coef, flight_coef, flight_of, model_coef, model_table_of

__all__ = ["Experiment", "experiment", "seed_keys", "seed_indices", "seed_loop", "point_loop", "seed_inputs", "seed_draw", "rollout_seed", "rollout_seed_sums", "rollout_seed_metrics", "MAX_SEED"]


DISTURBANCE, PLANT, SENSOR, ACTUATOR = 0, 1, 2, 3


#: Seed indices are folded into the key as uint32: every index must lie in [0, MAX_SEED).
MAX_SEED = 2**32


@functools.partial(jax.tree_util.register_dataclass, meta_fields=["uncertain"], data_fields=[
    "model", "plant", "disturbance", "uncertainty", "actuator", "sensor", "r", "rd", "x0", "div_limit", "steady_start", "u_limit", "flight",
    "models",
])
@dataclasses.dataclass(frozen=True)
class Experiment:
    """A scenario as arrays: everything a run needs except the law and its parameters.

    A pytree: the numbers are traced (changing them never recompiles); which components are on
    (disturbance terms, actuator features, sensor noise: ``None`` fields) and ``uncertain`` (sample
    a true plant per seed) are in its structure, so they are static without being passed as flags.
    """

    model: DiscretePlant  # the controller's model
    plant: Plant  # nominal true plant (any plant of jdsmc.plants)
    disturbance: Disturbance
    uncertainty: Uncertainty
    actuator: Actuator
    sensor: SensorNoise
    r: jax.Array  # (C, N)
    rd: jax.Array  # (C, N)
    x0: jax.Array  # (2,)
    div_limit: jax.Array
    steady_start: jax.Array  # s: start of the steady window of the metrics
    u_limit: jax.Array  # deg: the elevator limit of the metrics and the tuning penalty
    uncertain: bool = False
    flight: Flight | None = None  # the conditions the truth flies through by itself: where a schedule's table is read (jdsmc.sim)
    models: ModelTable | None = None  # the controller's design model scheduled on what it measures (Plant.model_schedule), or None: `model`

    def replace(self, **changes) -> Experiment:
        return dataclasses.replace(self, **changes)


#: Each scenario value's arrays, per float dtype (the scenario is frozen: converted once, however
#: many layers ask). Keyed by id, held weakly: an entry goes with its scenario.
_EXPERIMENTS: dict[int, tuple[weakref.ref, dict]] = {}


def experiment(scn: Scenario) -> Experiment:
    """The arrays of ``scn`` (:class:`Experiment`), converted once per scenario value and float
    precision (memoized; a conversion traced inside a transformation is not kept)."""
    dtype, key = jnp.result_type(float), id(scn)
    entry = _EXPERIMENTS.get(key)
    if entry is None or entry[0]() is not scn:
        entry = (weakref.ref(scn, lambda _: _EXPERIMENTS.pop(key, None)), {})
        _EXPERIMENTS[key] = entry
    exp = entry[1].get(dtype)
    if exp is None:
        exp = _experiment(scn)
        if not any(isinstance(v, jax.core.Tracer) for v in jax.tree_util.tree_leaves(exp)):
            entry[1][dtype] = exp
    return exp


def _experiment(scn: Scenario) -> Experiment:
    ref = scn.references()
    f = lambda v: jnp.asarray(v, ref.r.dtype)  # noqa: E731
    return Experiment(
        model=scn.model(),
        plant=scn.plant,
        disturbance=scn.disturbance,
        uncertainty=scn.uncertainty,
        actuator=scn.actuator,
        sensor=scn.sensor,
        r=ref.r,
        rd=ref.rd,
        x0=f(scn.x0),
        div_limit=f(scn.div_limit),
        steady_start=f(scn.steady_start),
        u_limit=f(scn.u_limit),
        uncertain=scn.has_uncertainty,
        flight=flight_of(scn.plant, ref.r.dtype),
        models=model_table_of(scn.plant, scn.T, ref.r.dtype),
    )


def seed_keys(key: jax.Array, seeds: jax.Array) -> jax.Array:
    """Per-seed keys ``fold_in(key, i)``: independent of how seeds are batched."""
    return jax.vmap(jax.random.fold_in, (None, 0))(key, seeds)


def seed_indices(seeds, what: str = "seeds") -> np.ndarray:
    """Seed indices as uint32, refusing any outside ``[0, 2^32)`` (they would wrap onto other seeds)."""
    a = np.asarray(seeds)
    if a.size == 0:
        raise ConfigError(f"{what}: give one or more seed indices")
    if not np.issubdtype(a.dtype, np.integer):
        raise ConfigError(f"{what} = {a.tolist()[:4]}...: seed indices must be integers")
    if a.min() < 0 or a.max() >= MAX_SEED:
        raise ConfigError(
            f"{what} span {int(a.min())} .. {int(a.max())}: seed indices must lie in [0, 2^32)"
            " (they are folded into the key as uint32 and would wrap onto other seeds)"
        )
    return a.astype(np.uint32).reshape(-1)


def seed_loop(exp: Experiment, law: Law, params, key: jax.Array) -> LoopParams:
    """One seed's loop parameters: its true plant and actuator (sampled when ``exp.uncertain``).
    ``params`` a :class:`GainSchedule` on a flight (``exp.flight``): the schedule and its scheduled
    model as a table read at the truth's flight condition in the run (:mod:`jdsmc.sim`); in
    alpha, on a design model scheduled on alpha (``exp.models``): read with it at every step."""
    truth, act = exp.plant, exp.actuator
    if exp.uncertain:
        truth = sample_plant(jax.random.fold_in(key, PLANT), exp.plant, exp.uncertainty)
        if exp.uncertainty.actuator:
            act = sample_actuator(jax.random.fold_in(key, ACTUATOR), act, exp.uncertainty)
    return loop_params(law, params, exp.model, truth, actuator=act, div_limit=exp.div_limit, coef=loop_coef(exp, law, params))


def loop_coef(exp: Experiment, law: Law, params):
    """The law's coefficients as a table where the controller reads them in the run
    (:mod:`jdsmc.sim`): a :class:`GainSchedule` in ``Q`` along the truth's flight, fixed
    gains or a schedule over the same variable on a design model scheduled on what the controller
    measures (``exp.models``), a schedule in alpha on the one design model; ``None`` otherwise
    (the law prepared on ``exp.model``)."""
    if isinstance(params, GainSchedule):
        if exp.models is not None:
            if params.variable != exp.models.column:
                raise ConfigError(f"a gain schedule in {params.variable!r} on a design model scheduled on {exp.models.column!r}"
                                  f" ([plant] design_model): give a schedule in {exp.models.column!r} (tuning.alpha_schedule), or fixed gains")
            return model_coef(exp.models, law, params, exp.model.T)
        if params.variable != LOG_Q:  # on the one design model, read at the alpha it is scheduled on
            return alpha_coef(exp.model, law, params, exp.model.T)
        if exp.flight is None:
            raise ConfigError(f"a gain schedule runs along a flight, and this {type(exp.plant).__name__} has none (Plant.flight() is None:"
                              " its truth stays at its operating point; the missile flies with mach_dynamics = true at alpha_trim_deg = 0),"
                              " or over the envelope (jdsmc.analysis._envelope, jdsmc.analysis._glide); at one operating point, read it there (jdsmc.sim._schedule.schedule_params)")
        return flight_coef(exp.flight, law, params, exp.model.T)
    return None if exp.models is None else model_coef(exp.models, law, params)


def point_loop(exp: Experiment, law: Law, params, u_plant: jax.Array, u_act: jax.Array) -> LoopParams:
    """The loop parameters at a given point of the uncertainty set: plant factors at ``u_plant``
    (3,) in ``[-1, 1]``, actuator ranges at ``u_act`` (2,) in ``[0, 1]`` (what :func:`seed_loop`
    samples; see :func:`jdsmc.sim.plant_at`, :func:`jdsmc.sim.actuator_at`)."""
    truth = plant_at(exp.plant, exp.uncertainty, u_plant)
    act = actuator_at(exp.actuator, exp.uncertainty, u_act) if exp.uncertainty.actuator else exp.actuator
    return loop_params(law, params, exp.model, truth, actuator=act, div_limit=exp.div_limit, coef=loop_coef(exp, law, params))


def seed_inputs(exp: Experiment, key: jax.Array):
    """One seed's disturbance (N,) and sensor noise (N, 2) or ``None`` (ideal sensor)."""
    N = exp.r.shape[-1]
    dtype = exp.r.dtype
    d = sample_disturbance(jax.random.fold_in(key, DISTURBANCE), exp.disturbance, N, exp.model.T, dtype)
    noise = exp.sensor.sample(jax.random.fold_in(key, SENSOR), N, dtype) if exp.sensor.enabled else None
    return d, noise


def seed_draw(exp: Experiment, key: jax.Array) -> tuple[Draw, jax.Array]:
    """One seed's random inputs as a block-at-a-time :data:`jdsmc.sim.Draw` (the same numbers
    as :func:`seed_inputs`), and its initial state (the Gauss-Markov sample carried between blocks)."""
    dkey, skey = jax.random.fold_in(key, DISTURBANCE), jax.random.fold_in(key, SENSOR)
    dtype = exp.r.dtype

    def draw(b, gm):
        d, gm = disturbance_block(dkey, exp.disturbance, b, exp.model.T, gm, dtype)
        return d, (exp.sensor.block(skey, b, dtype) if exp.sensor.enabled else None), gm

    return draw, jnp.zeros((), dtype)


def rollout_seed(exp: Experiment, law: Law, params, key: jax.Array, lp: LoopParams | None = None) -> Trajectory:
    """All commands of one seed: signals of shape (C, N), ``diverged`` of shape (C,); ``lp``
    replaces the seed's sampled plant and actuator (as in :func:`rollout_seed_sums`)."""
    lp = seed_loop(exp, law, params, key) if lp is None else lp
    d, noise = seed_inputs(exp, key)
    return jax.vmap(lambda r, rd: rollout(law, lp, exp.x0, r, rd, d, noise))(exp.r, exp.rd)


def _fold_commands(exp: Experiment, law: Law, params, key: jax.Array, run, lp: LoopParams | None = None):
    """``run(loop_params, r, rd, draw, state0)`` for every command of one seed (vmapped), the
    random inputs drawn inside the scan (:func:`seed_draw`); the seed's own loop unless ``lp``."""
    lp = seed_loop(exp, law, params, key) if lp is None else lp
    draw, state0 = seed_draw(exp, key)
    return jax.vmap(lambda r, rd: run(lp, r, rd, draw, state0))(exp.r, exp.rd)


def rollout_seed_sums(exp: Experiment, law: Law, params, key: jax.Array, *, remat: bool = False, lp: LoopParams | None = None,
                      metrics: bool = False):
    """All commands of one seed as running sums (each of shape (C,)): memory independent of the
    horizon. ``lp`` replaces the seed's sampled plant and actuator (e.g. :func:`point_loop`).
    ``metrics``: also docs/model.md §7's metrics of each command from the same scan (each (C,)),
    returned as ``(sums, metrics)`` (what the tuner's chance term reads)."""
    N = exp.r.shape[-1]

    def run(lp, r, rd, draw, state0):
        if not metrics:
            return rollout_sums(law, lp, exp.x0, r, rd, draw, state0, exp.u_limit, remat=remat)
        acc0, update, finish = running_metrics(N, exp.model.T, steady_start=exp.steady_start, u_limit=exp.u_limit)
        sums, acc = rollout_sums(law, lp, exp.x0, r, rd, draw, state0, exp.u_limit, remat=remat, also=(acc0(exp.r.dtype, r[-1]), update))
        return sums, finish(acc)

    return _fold_commands(exp, law, params, key, run, lp)


def rollout_seed_metrics(exp: Experiment, law: Law, params, key: jax.Array, lp: LoopParams | None = None):
    """All commands of one seed as docs/model.md §7 metrics computed inside the scan (each of shape (C,)),
    and the divergence flags (C,): what :func:`monte_carlo` runs. Nothing of size N is stored."""
    acc0, update, finish = running_metrics(exp.r.shape[-1], exp.model.T, steady_start=exp.steady_start, u_limit=exp.u_limit)

    def run(lp, r, rd, draw, state0):
        acc = rollout_accumulate(law, lp, exp.x0, r, rd, draw, state0, acc0(exp.r.dtype, r[-1]), update)
        return finish(acc), acc.diverged

    return _fold_commands(exp, law, params, key, run, lp)
