"""The metrics of a run's time segments, inside the scan (docs/readiness.md, along the flight).

A run of ``N`` samples is cut into ``K`` consecutive segments of (nearly) equal length: sample
``k`` is in segment ``k K // N``, so segment ``j`` holds samples ``ceil(j N / K) .. ceil((j + 1) N / K) - 1``
(:func:`segment_starts`). In each, the windowed forms of the step-free metrics of
:func:`jdsmc.sim.trajectory_metrics`:

- ``max_u``: ``max |u|`` over the segment's samples;
- ``max_rate``: ``max |u(k) - u(k-1)| / T`` over its samples ``k >= 1``;
- ``tv_u_per_s``: ``sum |u(k) - u(k-1)|`` over its samples ``k >= 1``, per second of the segment
  (its sample count times ``T``; the whole run divides by the horizon, ``N T``);
- ``rms_e_steady``: the rms of ``e`` over its samples in the steady window ``t >= steady_start``
  (NaN where it has none: no segment value there);

and ``diverged``, whether the run has diverged by the segment's last sample. The step-response
metrics (overshoot, settling) are properties of the whole run and have no segment form.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.sim._metrics import tv_term

__all__ = ["SEGMENT_METRICS", "SegmentSums", "segment_starts", "steady_counts", "segment_metrics"]

#: The metrics of :func:`segment_metrics`, by their :data:`jdsmc.sim.METRICS` names.
SEGMENT_METRICS = ("max_u", "max_rate", "tv_u_per_s", "rms_e_steady")


class SegmentSums(NamedTuple):
    """What :func:`segment_metrics` carries through the scan: one (K,) array per segment sum."""

    max_u: jax.Array
    max_du: jax.Array
    tv_u: jax.Array
    e2_steady: jax.Array
    diverged: jax.Array  # (K,) bool
    u_prev: jax.Array  # ()


def segment_starts(N: int, K: int) -> np.ndarray:
    """The first sample of each segment and ``N`` after the last: (K + 1,) ints, ``ceil(j N / K)``."""
    return -(-np.arange(K + 1) * N // K)


def steady_counts(N: int, K: int, T, steady_start) -> jax.Array:
    """Each segment's samples in the steady window (:func:`jdsmc.sim.trajectory_metrics`' mask), (K,)."""
    T = jnp.asarray(T)
    steady = jnp.arange(N, dtype=T.dtype) * T >= steady_start - 0.5 * T
    return jax.ops.segment_sum(steady.astype(jnp.int32), jnp.asarray((np.arange(N) * K) // N), num_segments=K)


def segment_metrics(N: int, T, K: int, *, steady_start=5.0):
    """``(acc0, update, finish)`` for :func:`jdsmc.sim.rollout_accumulate`: ``finish(acc)`` gives
    ``{name: (K,)}`` for each of :data:`SEGMENT_METRICS` and ``"diverged"`` (module docstring)."""
    if not (isinstance(K, int) and 1 <= K <= N):
        raise ValueError(f"segments = {K!r}: must be an integer in 1 .. N = {N}")
    samples = np.diff(segment_starts(N, K))

    def acc0(dtype) -> SegmentSums:
        z = jnp.zeros((K,), dtype)
        return SegmentSums(max_u=z, max_du=z, tv_u=z, e2_steady=z, diverged=jnp.zeros((K,), bool), u_prev=jnp.zeros((), dtype))

    def update(a: SegmentSums, k, out, inputs) -> SegmentSums:
        dtype = out.e.dtype
        j = (k * K) // N
        adu = jnp.where(k > 0, tv_term(out.u, a.u_prev), 0.0)
        steady = k.astype(dtype) * T >= steady_start - 0.5 * T
        return SegmentSums(
            max_u=a.max_u.at[j].max(jnp.abs(out.u)),
            max_du=a.max_du.at[j].max(adu),
            tv_u=a.tv_u.at[j].add(adu),
            e2_steady=a.e2_steady.at[j].add(jnp.where(steady, out.e**2, 0.0)),
            diverged=a.diverged.at[j].set(a.diverged[j] | out.diverged),
            u_prev=out.u,
        )

    def finish(a: SegmentSums) -> dict[str, jax.Array]:
        dtype = a.max_u.dtype
        n_steady = steady_counts(N, K, T, steady_start)
        rms = jnp.sqrt(a.e2_steady / jnp.maximum(n_steady, 1).astype(dtype))
        return {
            "max_u": a.max_u,
            "max_rate": a.max_du / T,
            "tv_u_per_s": a.tv_u / (jnp.asarray(samples, dtype) * T),
            "rms_e_steady": jnp.where(n_steady > 0, rms, jnp.nan),
            "diverged": jnp.cumsum(a.diverged.astype(jnp.int32)) > 0,  # diverged by the segment's end (sticky)
        }

    return acc0, update, finish
