"""Batched robustness Monte Carlo: one scenario, many seeds, ``vmap`` over seeds and commands.

Seed ``i`` of base key ``key`` draws everything it needs from ``fold_in(key, i)``: its disturbance
(sub-stream 0), its true plant (1) and its sensor noise (2). Results therefore do not depend on
the batch size, the chunk size or the device count. Large batches run in fixed-size chunks (one
compilation, bounded memory); the last chunk is padded and the padding dropped. With several
local devices each chunk's seed axis is split over them (:mod:`jdsmc.common`).

This module sits after :mod:`jdsmc.sim` in the data flow (it returns metrics and summaries); one
seed of a scenario as arrays is :mod:`jdsmc.analysis._experiment`.
"""

from __future__ import annotations

import dataclasses
import operator
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis._experiment import (
    Experiment,
    experiment,
    rollout_seed,
    rollout_seed_sums,
    seed_indices,
    seed_keys,
)
from jdsmc.common._budget import require_memory, trajectory_bytes
from jdsmc.common._compile import hot
from jdsmc.common._errors import ConfigError, Interrupted
from jdsmc.common._results import Result
from jdsmc.common._sharding import map_chunks, per_device, seed_mesh
from jdsmc.config._arguments import check_key, law_and_params
from jdsmc.config._scenario import Scenario
from jdsmc.laws import Law
from jdsmc.sim._loop import Trajectory
from jdsmc.sim._metrics import METRICS, trajectory_metrics
from jdsmc.sim._summary import Summary, summarize

__all__ = ["batch_runs", "run_seed", "CommandRun", "seed_trajectories", "per_command", "monte_carlo", "check_monte_carlo", "check_trajectories", "MonteCarloResult"]


class CommandRun(NamedTuple):
    """One command of :func:`run_seed`: its label, its full :class:`Trajectory` of (N,) signals and
    docs/model.md §7's metrics. Unpacks as ``label, trajectory, metrics``."""

    label: str
    trajectory: Trajectory
    metrics: dict


def per_command(traj: Trajectory, scenario: Scenario):
    """Split one seed's trajectories (C, N) by command: one :class:`CommandRun` per command, its
    trajectory (N,) signals, its metrics Python floats."""
    out = []
    for c, label in enumerate(scenario.command_labels):
        tr = jax.tree_util.tree_map(operator.itemgetter(c), traj)
        m = trajectory_metrics(tr, scenario.T, steady_start=scenario.steady_start, u_limit=scenario.u_limit)
        out.append(CommandRun(label, tr, {k: float(v) for k, v in jax.device_get(m).items()}))
    return tuple(out)


_rollout_seed_jit = jax.jit(rollout_seed)


def run_seed(key: jax.Array, scenario: Scenario, params=None, seed: int = 0, *, law: Law | None = None,
             nominal: bool = True) -> tuple[CommandRun, ...]:
    """One seed of a scenario, every command, with its full trajectories.

    Args:
        key: the root PRNG key (``scenario.key()`` for the ``[montecarlo] seed``'s).
        scenario: the :class:`Scenario`.
        params: the law's parameters (default the scenario's).
        seed: the seed index; its key is ``fold_in(key, seed)``.
        law: the law (default the scenario's).
        nominal: keep the nominal true plant (no plant sample), as a single response plot shows.

    Returns:
        one :class:`CommandRun` per command, in the scenario's order.
    """
    check_key(key, "run_seed", scenario)
    law, params = law_and_params(scenario, law, params, "run_seed")
    check_trajectories(scenario, 1)
    exp = experiment(scenario)
    if nominal:
        exp = exp.replace(uncertain=False)
    idx = seed_indices([seed], "seed")
    traj = jax.device_get(_rollout_seed_jit(exp, law, params, jax.random.fold_in(key, idx[0])))
    return per_command(traj, scenario)


def _itemsize() -> int:
    return jnp.dtype(jnp.result_type(float)).itemsize


def _inputs_bytes(C: int, N: int) -> int:
    """The experiment's per-command inputs (r, rd, the slow disturbance, ...): a few (C, N) arrays."""
    return 4 * C * N * _itemsize()


def check_trajectories(scenario: Scenario, n_seeds: int) -> None:
    """Refuse (with the estimate) full trajectories of ``n_seeds`` seeds that would not fit in memory."""
    C, N = len(scenario.commands), scenario.N
    require_memory(
        f"storing {n_seeds} seed(s) x {C} command(s) x N = {N} samples of trajectories",
        trajectory_bytes(N, n_seeds * C, _itemsize()) + _inputs_bytes(C, N),
        "shorten the horizon or ask for fewer seeds; monte_carlo and the tuner compute their metrics inside"
        " the scan, with memory flat in N",
    )


def check_monte_carlo(scenario: Scenario, n_seeds: int, *, start: int = 0, chunk: int = 1,
                      fewer: str = "run fewer seeds per call: disjoint ranges (start=, n_seeds=) are independent and can be combined") -> None:
    """Everything :func:`monte_carlo` checks before it allocates: the counts, the seed range
    (uint32), and the memory of the per-seed results. The CLI's ``--dry-run`` calls it too.
    ``fewer``: the advice when the per-seed results do not fit (the caller's own way to ask for less)."""
    for name, v in (("seeds", n_seeds), ("chunk", chunk), ("start", start)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if name == "start" else 1):
            raise ConfigError(f"{name} = {v!r}: must be an integer >= {0 if name == 'start' else 1}")
    seed_indices([start, start + n_seeds - 1], f"seeds {start} .. {start + n_seeds - 1}")
    C = len(scenario.commands)
    require_memory(  # the commands alone (r, rd, the slow disturbance): the horizon, not the seeds, is the fix
        f"the {C} command(s) of N = {scenario.N} samples", _inputs_bytes(C, scenario.N),
        f"shorten the horizon (now {scenario.horizon:g} s); the seeds are not the problem",
    )
    require_memory(
        f"monte_carlo over {n_seeds} seeds x {C} command(s)",
        # per-seed metrics and flags (device output, host copy, summary work), the indices, the inputs
        3 * 8 * n_seeds * C * (len(METRICS) + 1) + 16 * n_seeds + _inputs_bytes(C, scenario.N),
        fewer,
    )


@hot
def _trajectories(exp: Experiment, law: Law, params, key, seeds):
    return jax.vmap(lambda k: rollout_seed(exp, law, params, k))(seed_keys(key, seeds))


def seed_trajectories(key: jax.Array, scenario: Scenario, params=None, seeds=(0,), *, law: Law | None = None) -> Trajectory:
    """Full trajectories of the given seeds (every signal stored), for plots and checks.

    Args:
        key: the root PRNG key; seed ``i`` uses ``fold_in(key, i)``.
        scenario: the :class:`Scenario`.
        params: the law's parameters (default the scenario's).
        seeds: the seed indices (S of them).
        law: the law (default the scenario's).

    Returns:
        A :class:`Trajectory` whose signals have shape (S, C, N) (C commands) and ``diverged`` (S, C).
        The batch is padded to whole SIMD lanes, so a seed's trajectory is bit-identical whatever other
        seeds are asked for with it.
    """
    law, params = law_and_params(scenario, law, params, "seed_trajectories")
    check_key(key, "seed_trajectories")
    idx = seed_indices(list(seeds) if not isinstance(seeds, np.ndarray) else seeds)
    check_trajectories(scenario, idx.size)
    exp = experiment(scenario)
    return map_chunks(lambda s: _trajectories(exp, law, params, key, s), idx, idx.size, mesh=seed_mesh())


@dataclasses.dataclass(frozen=True)
class MonteCarloResult(Result):
    """Per-seed metrics ``{name: (n_seeds, n_commands)}``, divergence flags, and statistics.

    ``summary`` maps each command label (and ``"all"``) to a :class:`jdsmc.sim.Summary`
    (``mc.summary["all"].metrics["iae"].mean``). The arrays are read-only copies.
    """

    seeds: np.ndarray
    commands: tuple[str, ...]
    per_seed: dict[str, np.ndarray]
    diverged: np.ndarray
    summary: dict[str, Summary]


@hot
def batch_runs(exp: Experiment, law: Law, params, key, seeds):
    """The in-scan metrics ``{name: (B, C)}``, the divergence flags (B, C) and the running sums the
    tuning cost reads (:class:`jdsmc.sim.RunningSums`, each (B, C)) of the seed indices ``seeds``
    (B,), from one scan split over the local devices: what :func:`monte_carlo` (and a vehicle's
    flight, :mod:`jdsmc.analysis`) runs per chunk, and what a held-out cell's cost is computed from
    (:func:`tuning.objective.evaluate`), so that one compiled program serves both."""

    def run(seeds, exp, law, params, key):
        sums, mets = jax.vmap(lambda k: rollout_seed_sums(exp, law, params, k, metrics=True))(seed_keys(key, seeds))
        return mets, sums.diverged, sums

    return per_device(run, seed_mesh())(seeds, exp, law, params, key)


def batch_metrics(exp: Experiment, law: Law, params, key, seeds):
    """The metrics and divergence flags of :func:`batch_runs` (the same compiled program)."""
    mets, diverged, _ = batch_runs(exp, law, params, key, seeds)
    return mets, diverged


def monte_carlo(
    key: jax.Array,
    scenario: Scenario,
    params=None,
    n_seeds: int | None = None,
    *,
    law: Law | None = None,
    start: int = 0,
    chunk: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> MonteCarloResult:
    """Monte Carlo over seeds ``start .. start + n_seeds - 1``: every command of the scenario, with
    fresh disturbance, noise and plant samples per seed, metrics computed inside the scan.

    Args:
        key: the root PRNG key (``jax.random.key(0)`` or ``scenario.key()``); seed ``i`` uses
            ``fold_in(key, i)``, so a seed's result does not depend on the batch, chunk or devices.
        scenario: the :class:`Scenario`.
        params: the law's parameters (default the scenario's).
        n_seeds: number of seeds (default ``[montecarlo] seeds``).
        law: the law (default the scenario's, with its switching and width); for the deployed law pass
            ``scenario.law.replace(switching="sign")``.
        start: the first seed index.
        chunk: seeds per compiled batch (default ``[montecarlo] chunk``; bounds the memory).
        progress: ``progress(done, total)``, called after each chunk.

    Returns:
        A :class:`MonteCarloResult`: ``per_seed`` metrics ``{name: (n_seeds, n_commands)}``,
        ``diverged`` (n_seeds, n_commands) and ``summary`` per command and ``"all"``.

    Raises:
        ConfigError: bad arguments (named). Interrupted: on Ctrl-C, with the finished chunks' summary
        (``partial``) and their ``(seeds done, per_seed, diverged)`` (``arrays``).
    """
    check_key(key, "monte_carlo", scenario)
    law, params = law_and_params(scenario, law, params, "monte_carlo", schedules=True)  # a schedule: loop_coef says where it runs
    n_seeds = scenario.montecarlo.seeds if n_seeds is None else n_seeds
    chunk = scenario.montecarlo.chunk if chunk is None else chunk
    check_monte_carlo(scenario, n_seeds, start=start, chunk=chunk)
    idx = seed_indices(start + np.arange(n_seeds, dtype=np.int64), f"seeds {start} .. {start + n_seeds - 1}")
    exp = experiment(scenario)
    try:
        per_seed, diverged = map_chunks(
            lambda s: batch_metrics(exp, law, params, key, s), idx, chunk, mesh=seed_mesh(), progress=progress
        )
    except Interrupted as err:  # the finished chunks, summarised as a result of their own
        done, out = err.partial
        partial = None
        if out is not None:
            res = _result(scenario.command_labels, start, done, *out)
            partial = {"seeds_done": done, "seeds_asked": n_seeds, "start": start, "summary": res.summary}
        raise Interrupted(f"interrupted after {done} of {n_seeds} seeds", partial=partial, arrays=None if out is None else (done, *out)) from None
    return _result(scenario.command_labels, start, n_seeds, per_seed, diverged)


def _result(labels: tuple[str, ...], start: int, n: int, per_seed: dict, diverged: np.ndarray) -> MonteCarloResult:
    summary = {lab: summarize({k: v[:, c] for k, v in per_seed.items()}, diverged[:, c]) for c, lab in enumerate(labels)}
    summary["all"] = summarize(per_seed, diverged)
    return MonteCarloResult(seeds=start + np.arange(n), commands=labels, per_seed=per_seed, diverged=diverged, summary=summary)
