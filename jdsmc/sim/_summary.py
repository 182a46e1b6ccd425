"""Statistics over runs: the tail of a batch (CVaR and its count) and the per-command summary of a
Monte Carlo (means, quantiles, divergences), as typed results: ``summary.metrics["iae"].mean`` (and,
as before, ``summary["metrics"]["iae"]["mean"]``: a :class:`~jdsmc.common.Result` reads as its JSON)."""

from __future__ import annotations

import dataclasses

import numpy as np

from jdsmc.common._results import Result, optional

__all__ = ["summarize", "Summary", "MetricStats", "cvar", "tail_count"]

_STATS = ("mean", "std", "q05", "q50", "q95", "cvar90", "min", "max")


@dataclasses.dataclass(frozen=True)
class MetricStats(Result):
    """One metric over the runs that did not diverge: mean, sample std, 5/50/95 % quantiles, CVaR90,
    min and max; all ``None`` when no finite value is left. ``n_nonfinite`` counts the NaN or
    infinite values left out (absent when there were none)."""

    mean: float | None
    std: float | None
    q05: float | None
    q50: float | None
    q95: float | None
    cvar90: float | None
    min: float | None
    max: float | None
    n_nonfinite: int | None = optional()


@dataclasses.dataclass(frozen=True)
class Summary(Result):
    """A batch of runs: ``n`` runs, ``n_diverged`` of them diverged, ``n_outside`` left the truth's
    validity range (only for a truth that has one), and :class:`MetricStats` per metric name."""

    n: int
    n_diverged: int
    n_outside: int | None = optional()
    metrics: dict[str, MetricStats] = dataclasses.field(default_factory=dict)


def tail_count(n: int, alpha: float) -> int:
    """Number of runs in the CVaR_alpha tail of ``n`` runs: ``ceil((1 - alpha) n)``, at least 1."""
    return max(1, int(np.ceil((1.0 - alpha) * n - 1e-9)))


def cvar(x: np.ndarray, alpha: float = 0.9) -> float:
    """Conditional value at risk: the mean of the worst ``1 - alpha`` fraction (upper tail)."""
    x = np.sort(np.asarray(x, dtype=float))
    if x.size == 0:
        return float("nan")
    return float(np.mean(x[-tail_count(x.size, alpha) :]))


def summarize(per_run: dict[str, np.ndarray], diverged: np.ndarray) -> Summary:
    """Batch statistics over runs (axis 0), divergent runs excluded and counted.

    Args:
        per_run: ``{metric: (n, ...)}`` values per run.
        diverged: (n, ...) whether each run diverged.

    Returns:
        A :class:`Summary`: ``n``, ``n_diverged``, ``n_outside`` (the runs with ``frac_outside > 0``,
        outside the truth's validity range, where that metric exists) and :class:`MetricStats` per
        metric (``None`` statistics for a metric with no finite value left).
    """
    diverged = np.asarray(diverged, dtype=bool).reshape(-1)
    ok = ~diverged
    n_outside = None
    if "frac_outside" in per_run:  # runs that left the truth's validity range (diverged ones included)
        n_outside = int(np.sum(np.asarray(per_run["frac_outside"], dtype=float).reshape(-1) > 0))
    metrics = {}
    for name, values in per_run.items():
        v = np.asarray(values, dtype=float).reshape(-1)[ok]
        n_nonfinite = int(np.sum(~np.isfinite(v)))
        v = v[np.isfinite(v)]
        if v.size == 0:
            stats = dict.fromkeys(_STATS)
        else:
            q05, q50, q95 = np.quantile(v, [0.05, 0.5, 0.95])
            stats = {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0, "q05": float(q05), "q50": float(q50),
                     "q95": float(q95), "cvar90": cvar(v, 0.9), "min": float(v.min()), "max": float(v.max())}
        metrics[name] = MetricStats(**stats, n_nonfinite=n_nonfinite or None)
    return Summary(n=int(diverged.size), n_diverged=int(diverged.sum()), n_outside=n_outside, metrics=metrics)
