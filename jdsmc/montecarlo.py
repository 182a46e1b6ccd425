"""Batched robustness Monte Carlo: one scenario, many seeds, ``vmap`` over seeds and commands.

Seed ``i`` of base key ``key`` draws everything it needs from ``fold_in(key, i)``: its disturbance
(sub-stream 0), its true plant (1) and its sensor noise (2). Results therefore do not depend on
the batch size, the chunk size or the device count. Large batches run in fixed-size chunks (one
compilation, bounded memory); the last chunk is padded and the padding dropped. With several
local devices each chunk's seed axis is split over them (:mod:`jdsmc.sharding`).

This module sits after :mod:`jdsmc.metrics` in the data flow (it returns metrics), which is why
it is not part of :mod:`jdsmc.simulate`.
"""

from __future__ import annotations

import dataclasses
import functools
import operator
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.actuator import Actuator, SensorNoise
from jdsmc.control import SWITCHING, Gains, check_feasible
from jdsmc.disturbance import Disturbance, Uncertainty, disturbance_block, sample_disturbance, sample_plant
from jdsmc.errors import ConfigError
from jdsmc.metrics import running_metrics, summarize, trajectory_metrics
from jdsmc.plant import DiscretePlant, LinearPlant, PitchPlant
from jdsmc.scenario import Scenario
from jdsmc.sharding import per_device, round_up, seed_mesh, shard_seeds
from jdsmc.simulate import Draw, RunningSums, Trajectory, loop_params, rollout, rollout_accumulate, rollout_sums

__all__ = [
    "World",
    "world",
    "seed_keys",
    "seed_setup",
    "seed_draw",
    "rollout_seed",
    "rollout_seed_sums",
    "rollout_seed_metrics",
    "seed_trajectories",
    "per_command",
    "monte_carlo",
    "MonteCarloResult",
]

DISTURBANCE, PLANT, SENSOR = 0, 1, 2


class World(NamedTuple):
    """The traced numbers of a scenario (changing them never recompiles)."""

    model: DiscretePlant
    plant: PitchPlant | LinearPlant  # nominal true plant (continuous)
    disturbance: Disturbance
    uncertainty: Uncertainty
    actuator: Actuator
    sensor: SensorNoise
    r: jax.Array  # (C, N)
    rd: jax.Array  # (C, N)
    x0: jax.Array  # (2,)
    div_limit: jax.Array


def world(scn: Scenario) -> World:
    ref = scn.references()
    return World(
        model=scn.model(),
        plant=scn.plant,
        disturbance=scn.disturbance,
        uncertainty=scn.uncertainty,
        actuator=scn.actuator,
        sensor=scn.sensor,
        r=ref.r,
        rd=ref.rd,
        x0=jnp.asarray(scn.x0, ref.r.dtype),
        div_limit=jnp.asarray(scn.div_limit, ref.r.dtype),
    )


def seed_keys(key: jax.Array, seeds: jax.Array) -> jax.Array:
    """Per-seed keys ``fold_in(key, i)``: independent of how seeds are batched."""
    return jax.vmap(jax.random.fold_in, (None, 0))(key, seeds)


def _seed_params(w: World, gains: Gains, key: jax.Array, width, *, uncertain: bool):
    truth = sample_plant(jax.random.fold_in(key, PLANT), w.plant, w.uncertainty) if uncertain else w.plant
    return loop_params(w.model, gains, truth, width=width, actuator=w.actuator, div_limit=w.div_limit)


def seed_setup(w: World, gains: Gains, key: jax.Array, width, *, uncertain: bool):
    """One seed's loop parameters, disturbance (N,) and sensor noise (N, 2) or ``None`` (ideal sensor)."""
    N = w.r.shape[-1]
    dtype = w.r.dtype
    d = sample_disturbance(jax.random.fold_in(key, DISTURBANCE), w.disturbance, N, w.model.T, dtype)
    noise = w.sensor.sample(jax.random.fold_in(key, SENSOR), N, dtype) if w.sensor.enabled else None
    return _seed_params(w, gains, key, width, uncertain=uncertain), d, noise


def seed_draw(w: World, key: jax.Array) -> tuple[Draw, jax.Array]:
    """One seed's random inputs as a block-at-a-time :data:`jdsmc.simulate.Draw` (the same numbers
    as :func:`seed_setup`'s), and its initial state (the Gauss-Markov sample carried between blocks)."""
    dkey, skey = jax.random.fold_in(key, DISTURBANCE), jax.random.fold_in(key, SENSOR)
    dtype = w.r.dtype

    def draw(b, gm):
        d, gm = disturbance_block(dkey, w.disturbance, b, w.model.T, gm, dtype)
        return d, (w.sensor.block(skey, b, dtype) if w.sensor.enabled else None), gm

    return draw, jnp.zeros((), dtype)


def rollout_seed(
    w: World, gains: Gains, key: jax.Array, width, *, switching: str, uncertain: bool
) -> Trajectory:
    """All commands of one seed: signals of shape (C, N), ``diverged`` of shape (C,)."""
    params, d, noise = seed_setup(w, gains, key, width, uncertain=uncertain)
    run = lambda r, rd: rollout(params, w.x0, r, rd, d, noise, switching=switching)  # noqa: E731
    return jax.vmap(run)(w.r, w.rd)


def _fold_commands(w: World, gains: Gains, key: jax.Array, width, run, *, uncertain: bool):
    """``run(params, r, rd, draw, state0)`` for every command of one seed (vmapped), the random
    inputs drawn inside the scan (:func:`seed_draw`)."""
    params = _seed_params(w, gains, key, width, uncertain=uncertain)
    draw, state0 = seed_draw(w, key)
    return jax.vmap(lambda r, rd: run(params, r, rd, draw, state0))(w.r, w.rd)


def rollout_seed_sums(
    w: World, gains: Gains, key: jax.Array, width, u_limit, *, switching: str, uncertain: bool, remat: bool = False
) -> RunningSums:
    """All commands of one seed as running sums (each of shape (C,)): memory independent of the horizon."""

    def run(params, r, rd, draw, state0):
        return rollout_sums(params, w.x0, r, rd, draw, state0, u_limit, switching=switching, remat=remat)

    return _fold_commands(w, gains, key, width, run, uncertain=uncertain)


def rollout_seed_metrics(
    w: World, gains: Gains, key: jax.Array, width, steady_start, u_limit, *, switching: str, uncertain: bool
):
    """All commands of one seed as SPEC §7 metrics computed inside the scan (each of shape (C,)),
    and the divergence flags (C,): what :func:`monte_carlo` runs. Nothing of size N is stored."""
    acc0, update, finish = running_metrics(w.r.shape[-1], w.model.T, steady_start=steady_start, u_limit=u_limit)

    def run(params, r, rd, draw, state0):
        acc = rollout_accumulate(params, w.x0, r, rd, draw, state0, acc0(w.r.dtype), update, switching=switching)
        return finish(acc), acc.diverged

    return _fold_commands(w, gains, key, width, run, uncertain=uncertain)


def per_command(traj: Trajectory, scenario: Scenario):
    """Split one seed's trajectories (C, N) by command: ``[(label, trajectory (N,), metrics)]``
    with the metrics as Python floats."""
    out = []
    for c, label in enumerate(scenario.command_labels):
        tr = jax.tree_util.tree_map(operator.itemgetter(c), traj)
        m = trajectory_metrics(tr, scenario.T, steady_start=scenario.steady_start, u_limit=scenario.u_limit)
        out.append((label, tr, {k: float(v) for k, v in jax.device_get(m).items()}))
    return out


@functools.partial(jax.jit, static_argnames=("switching", "uncertain"))
def _trajectories(w: World, gains: Gains, key, seeds, width, *, switching: str, uncertain: bool):
    keys = seed_keys(key, seeds)
    return jax.vmap(lambda k: rollout_seed(w, gains, k, width, switching=switching, uncertain=uncertain))(keys)


def seed_trajectories(
    key: jax.Array, scenario: Scenario, gains: Gains | None = None, seeds=(0,), *, switching=None, width=None
) -> Trajectory:
    """Full trajectories of the given seed indices: signals (S, C, N), ``diverged`` (S, C).

    The batch is padded (:data:`jdsmc.sharding.LANES`) so a seed's trajectory is bit-identical
    whatever other seeds are asked for with it.
    """
    gains = scenario.gains if gains is None else gains
    switching = scenario.switching if switching is None else switching
    width = scenario.width if width is None else width
    seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
    if seeds.size == 0 or np.any(seeds < 0):
        raise ConfigError(f"seeds = {seeds.tolist()}: give one or more seed indices >= 0")
    w = world(scenario)
    check_feasible(w.model, gains)
    mesh = seed_mesh()
    n = round_up(seeds.size, mesh)
    idx = np.concatenate([seeds, np.full(n - seeds.size, seeds[0])]).astype(np.uint32)
    tr = _trajectories(
        w, gains, key, shard_seeds(jnp.asarray(idx), mesh), jnp.asarray(width, w.r.dtype),
        switching=switching, uncertain=scenario.has_uncertainty,
    )
    return jax.tree_util.tree_map(lambda a: a[: seeds.size], tr)


@dataclasses.dataclass(frozen=True)
class MonteCarloResult:
    """Per-seed metrics ``{name: (n_seeds, n_commands)}``, divergence flags, and statistics.

    ``summary`` maps each command label (and ``"all"``) to :func:`jdsmc.metrics.summarize`.
    """

    seeds: np.ndarray
    commands: tuple[str, ...]
    per_seed: dict[str, np.ndarray]
    diverged: np.ndarray
    summary: dict


@functools.partial(jax.jit, static_argnames=("switching", "uncertain"))
def _batch(w: World, gains: Gains, key, seeds, width, steady_start, u_limit, *, switching: str, uncertain: bool):
    def run(seeds, w, gains, key, width, steady_start, u_limit):
        one = lambda k: rollout_seed_metrics(w, gains, k, width, steady_start, u_limit, switching=switching, uncertain=uncertain)  # noqa: E731
        return jax.vmap(one)(seed_keys(key, seeds))

    return per_device(run, seed_mesh())(seeds, w, gains, key, width, steady_start, u_limit)


def monte_carlo(
    key: jax.Array,
    scenario: Scenario,
    gains: Gains | None = None,
    n_seeds: int | None = None,
    *,
    start: int = 0,
    chunk: int | None = None,
    switching: str | None = None,
    width=None,
    progress: Callable[[int, int], None] | None = None,
) -> MonteCarloResult:
    """Run seeds ``start .. start + n_seeds - 1`` of ``scenario`` with ``gains``.

    Defaults come from the scenario (its gains, ``[montecarlo] seeds``/``chunk``, switching and
    width). ``progress(done, total)`` is called after each chunk.
    """
    gains = scenario.gains if gains is None else gains
    n_seeds = scenario.seeds if n_seeds is None else n_seeds
    chunk = scenario.chunk if chunk is None else chunk
    switching = scenario.switching if switching is None else switching
    width = scenario.width if width is None else width
    if not isinstance(n_seeds, int) or isinstance(n_seeds, bool) or n_seeds < 1:
        raise ConfigError(f"seeds = {n_seeds!r}: must be an integer >= 1")
    if not isinstance(chunk, int) or chunk < 1:
        raise ConfigError(f"chunk = {chunk!r}: must be an integer >= 1")
    if switching not in SWITCHING:
        raise ConfigError(f"switching = {switching!r}: must be one of {', '.join(SWITCHING)}")
    w = world(scenario)
    check_feasible(w.model, gains)
    mesh = seed_mesh()
    chunk = round_up(min(chunk, n_seeds), mesh)
    width = jnp.asarray(width, w.r.dtype)
    parts, divs = [], []
    for lo in range(0, n_seeds, chunk):
        n = min(chunk, n_seeds - lo)
        idx = start + lo + np.arange(chunk)
        idx[n:] = idx[0]  # padding, dropped below
        m, dv = _batch(
            w, gains, key, shard_seeds(jnp.asarray(idx, jnp.uint32), mesh), width, scenario.steady_start, scenario.u_limit,
            switching=switching, uncertain=scenario.has_uncertainty,
        )
        m, dv = jax.device_get((m, dv))
        parts.append({k: v[:n] for k, v in m.items()})
        divs.append(dv[:n])
        if progress is not None:
            progress(lo + n, n_seeds)
    per_seed = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    diverged = np.concatenate(divs)
    labels = scenario.command_labels
    summary = {lab: summarize({k: v[:, c] for k, v in per_seed.items()}, diverged[:, c]) for c, lab in enumerate(labels)}
    summary["all"] = summarize(per_seed, diverged)
    return MonteCarloResult(
        seeds=start + np.arange(n_seeds), commands=labels, per_seed=per_seed, diverged=diverged, summary=summary
    )
