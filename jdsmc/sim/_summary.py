"""Statistics over runs: the tail of a batch (CVaR and its count) and the per-command summary of a
Monte Carlo (means, quantiles, divergences)."""

from __future__ import annotations

import numpy as np

__all__ = ["summarize", "cvar", "tail_count"]


def tail_count(n: int, alpha: float) -> int:
    """Number of runs in the CVaR_alpha tail of ``n`` runs: ``ceil((1 - alpha) n)``, at least 1."""
    return max(1, int(np.ceil((1.0 - alpha) * n - 1e-9)))


def cvar(x: np.ndarray, alpha: float = 0.9) -> float:
    """Conditional value at risk: the mean of the worst ``1 - alpha`` fraction (upper tail)."""
    x = np.sort(np.asarray(x, dtype=float))
    if x.size == 0:
        return float("nan")
    return float(np.mean(x[-tail_count(x.size, alpha) :]))


def summarize(per_run: dict[str, np.ndarray], diverged: np.ndarray) -> dict:
    """Batch statistics over runs (axis 0), divergent runs excluded and counted.

    Returns ``{"n": ..., "n_diverged": ..., "n_outside": ..., "metrics": {name: {mean, std, q05, q50,
    q95, cvar90, min, max}}}``; a metric with no finite value left has ``None`` statistics;
    ``n_outside`` counts the runs with ``frac_outside > 0`` (outside the truth's validity range).
    """
    diverged = np.asarray(diverged, dtype=bool).reshape(-1)
    ok = ~diverged
    out = {"n": int(diverged.size), "n_diverged": int(diverged.sum()), "metrics": {}}
    if "frac_outside" in per_run:  # runs that left the truth's validity range (diverged ones included)
        out["n_outside"] = int(np.sum(np.asarray(per_run["frac_outside"], dtype=float).reshape(-1) > 0))
    for name, values in per_run.items():
        v = np.asarray(values, dtype=float).reshape(-1)[ok]
        n_nonfinite = int(np.sum(~np.isfinite(v)))
        v = v[np.isfinite(v)]
        if v.size == 0:
            stats = dict.fromkeys(("mean", "std", "q05", "q50", "q95", "cvar90", "min", "max"))
        else:
            q05, q50, q95 = np.quantile(v, [0.05, 0.5, 0.95])
            stats = {
                "mean": float(v.mean()),
                "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
                "q05": float(q05),
                "q50": float(q50),
                "q95": float(q95),
                "cvar90": cvar(v, 0.9),
                "min": float(v.min()),
                "max": float(v.max()),
            }
        if n_nonfinite:
            stats["n_nonfinite"] = n_nonfinite
        out["metrics"][name] = stats
    return out
