"""A flight's Monte Carlo cut into time segments (docs/readiness.md, along the flight): each seed
flown along the ``[glide]`` line, or on a vehicle's own flight (the missile coasting), with the
whole run's metrics and each segment's (:mod:`jdsmc.sim._segments`) from one scan.

Seed ``i`` draws from ``fold_in(key, i)`` as :func:`jdsmc.analysis.glide_monte_carlo`'s does: the
same runs, so the whole run's metrics are its (and, on a vehicle's own flight, those of
:func:`jdsmc.analysis.monte_carlo`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis._experiment import Experiment, _fold_commands, seed_indices, seed_keys
from jdsmc.analysis._glide import (
    GlidePath,
    _flight_setup,
    _setup,
    flies,
    glide_control,
    glide_loop,
    glide_path,
    zoh_bound,
)
from jdsmc.common._compile import hot
from jdsmc.common._errors import ConfigError
from jdsmc.common._results import Result
from jdsmc.common._sharding import map_chunks
from jdsmc.config._arguments import check_count, check_key
from jdsmc.config._scenario import Scenario
from jdsmc.laws import Law
from jdsmc.sim._loop import rollout_accumulate
from jdsmc.sim._metrics import running_metrics
from jdsmc.sim._segments import segment_metrics, segment_starts

__all__ = ["moves", "SegmentRuns", "segment_runs", "rollout_seed_segments"]


def moves(scn: Scenario) -> bool:
    """Whether the scenario's plant moves through flight conditions during a run: a ``[glide]``
    line, or a truth that flies by itself (:func:`jdsmc.analysis.flies`)."""
    return scn.glide is not None or flies(scn)


def rollout_seed_segments(exp: Experiment, law: Law, params, key: jax.Array, segments: int, lp=None):
    """One seed, every command: ``(metrics, diverged, segment metrics)``, the whole run's in-scan
    metrics (each (C,)), its divergence flags (C,) and each segment's (each (C, K)), one scan."""
    N = exp.r.shape[-1]
    m0, m_update, m_finish = running_metrics(N, exp.model.T, steady_start=exp.steady_start, u_limit=exp.u_limit)
    s0, s_update, s_finish = segment_metrics(N, exp.model.T, segments, steady_start=exp.steady_start)

    def run(lp, r, rd, draw, state0):
        both = lambda a, k, out, inputs: (m_update(a[0], k, out, inputs), s_update(a[1], k, out, inputs))  # noqa: E731
        acc, seg = rollout_accumulate(law, lp, exp.x0, r, rd, draw, state0, (m0(exp.r.dtype, r[-1]), s0(exp.r.dtype)), both)
        return m_finish(acc), acc.diverged, s_finish(seg)

    return _fold_commands(exp, law, params, key, run, lp)


@hot(static_argnames=("segments", "glide", "scheduled", "bound"))
def _batch(exp, law, params, arrays, key, seeds, q_noise, segments, glide, scheduled, bound):
    shared = None
    if glide and q_noise is None:  # the path alone sets the model and the gains: once for every seed
        shared = glide_control(exp, law, params, *arrays, arrays[2], scheduled)

    def one(k):
        lp = None
        if glide:
            lp = glide_loop(exp, law, params, k, arrays, 0.0 if q_noise is None else q_noise, scheduled, coef=shared, norm_bound=bound)
        return rollout_seed_segments(exp, law, params, k, segments, lp=lp)

    return jax.vmap(one)(seed_keys(key, seeds))


@dataclasses.dataclass(frozen=True)
class SegmentRuns(Result):
    """:func:`segment_runs`' result: per seed and command (S, C) the whole run's ``metrics``
    (:data:`jdsmc.sim.METRICS`) and ``diverged``; per seed, command and segment (S, C, K) the
    ``segments``' metrics (:data:`jdsmc.sim.SEGMENT_METRICS` and ``diverged``: by the segment's end);
    ``t`` (K + 1,) the segments' limits in s, the ``path`` flown. Frozen; reads as its dictionary."""

    seeds: np.ndarray
    metrics: dict
    diverged: np.ndarray
    segments: dict
    t: np.ndarray
    path: GlidePath


def segment_runs(key: jax.Array, scn: Scenario, params=None, seeds: int = 64, *, law: Law | None = None, segments: int = 3, start: int = 0,
                 chunk: int = 64, progress=None) -> SegmentRuns:
    """Seeds ``start .. start + seeds - 1`` of the scenario's flight (module docstring), the run
    cut into ``segments`` equal time segments.

    Args:
        key: the root PRNG key (``scn.key()``: the ``[montecarlo] seed``'s); seed ``i`` uses ``fold_in(key, i)``.
        scn: a scenario whose plant moves (:func:`moves`).
        params: the law's parameters, or a :class:`jdsmc.sim.GainSchedule` (default the scenario's).
        seeds, start: how many seeds, and the first.
        law: the law (default the scenario's).
        segments: how many segments, ``1 .. N``.
        chunk: seeds per compiled batch (memory).
        progress: ``progress(done, total)`` after each chunk.

    Returns:
        A :class:`SegmentRuns`.

    Raises:
        ConfigError: a scenario whose plant does not move, or bad arguments (named).
    """
    check_key(key, "segment_runs", scn)
    if not moves(scn):
        raise ConfigError(f"segments: scenario {scn.name!r} flies one flight condition (no [glide] line, and its truth does not fly by itself);"
                          " a segment would differ from the run only in its time window: judge the run (segments = 0), or add [glide] start/end")
    if isinstance(segments, bool) or not isinstance(segments, int) or not 1 <= segments <= scn.N:
        raise ConfigError(f"segments = {segments!r}: must be an integer in 1 .. {scn.N} (the run's samples)")
    idx = seed_indices(start + np.arange(check_count(seeds, "seeds", "segment_runs")), "segment seeds")
    glide = scn.glide is not None
    if glide:
        law, params, path, exp, arrays = _setup(scn, law, params, 1.0, "segment_runs")
        q_noise = None if scn.glide.q_noise == 0 else jnp.asarray(scn.glide.q_noise, exp.r.dtype)
        scheduled = True if scn.envelope is None else scn.envelope.scheduled_model
        bound = zoh_bound(scn, path)
    else:
        law, params, exp = _flight_setup(scn, law, params, 1.0, "segment_runs")
        path, arrays, q_noise, scheduled, bound = glide_path(scn), (), None, False, None
    run = lambda s: _batch(exp, law, params, arrays, key, s, q_noise, segments=segments, glide=glide, scheduled=scheduled, bound=bound)  # noqa: E731
    metrics, diverged, segs = map_chunks(run, idx, chunk, mesh=None, progress=progress)
    return SegmentRuns(seeds=np.asarray(idx), metrics={k: np.asarray(v) for k, v in metrics.items()}, diverged=np.asarray(diverged, bool),
                       segments={k: np.asarray(v) for k, v in segs.items()}, t=segment_starts(scn.N, segments) * scn.T, path=path)
