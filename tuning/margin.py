"""The lag margin of a controller: how much unmodelled actuator lag it survives (issue 16).

Definition: the largest first-order lag time constant ``tau`` of the true actuator (with the
scenario's rate and position limits, the plant uncertainty and the disturbances as they are; a
lag range declared under ``[uncertainty]`` is replaced by the fixed ``tau``) at which

* at most ``max_diverged`` (1 %) of the seeds diverge, and
* the CVaR cost, exact ``sign`` switching, stays within ``cost_ratio`` (1.5x) of the lag-free one.

Found by bisection over ``tau`` in ``[0, tau_max]`` to ``tol``; each step is one vmapped Monte
Carlo over the seeds (the lag is a traced number, so all steps share one compiled program).
Bisection assumes the acceptable lags form an interval ``[0, margin]``; the result reports the
bracket it ended with. A margin of ``tau_max`` means "at least ``tau_max``".
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jdsmc.actuator import LAG_MIN
from jdsmc.laws import Law
from jdsmc.metrics import cvar
from jdsmc.scenario import Scenario
from tuning.objective import evaluate

__all__ = ["lag_margin", "with_lag"]


def with_lag(scn: Scenario, tau: float) -> Scenario:
    """``scn`` with a fixed true-actuator lag ``tau`` [s] instead of any declared lag range. ``tau``
    below :data:`jdsmc.actuator.LAG_MIN` is simulated as that (no lag, to float64 precision), so
    every ``tau`` shares one compiled program."""
    unc = dataclasses.replace(scn.uncertainty, lag_tau=None)
    return scn.replace(uncertainty=unc, actuator=dataclasses.replace(scn.actuator, lag_tau=max(float(tau), LAG_MIN)))


def lag_margin(
    scn: Scenario,
    law: Law,
    params,
    seeds: np.ndarray,
    *,
    key=None,
    tau_max: float = 0.2,
    tol: float = 1e-3,
    max_diverged: float = 0.01,
    cost_ratio: float = 1.5,
) -> dict:
    """The lag margin of ``(law, params)`` on ``scn`` over ``seeds`` (module docstring).

    Returns ``{"margin_s", "bracket_s", "lag_free_cvar", "limited_by", "evaluations", "at_margin"}``.
    """
    key = scn.key(scn.tuning.seed) if key is None else key
    law = law.replace(switching="sign")
    alpha = scn.tuning.cvar_alpha

    def measure(tau):
        per_seed, div = evaluate(with_lag(scn, tau), params, key, seeds, law=law)
        return {"tau_s": tau, "cvar": cvar(per_seed, alpha), "diverged_frac": float(np.mean(div))}

    free = measure(0.0)
    evaluations = 1

    def verdict(m) -> str | None:
        if m["diverged_frac"] > max_diverged:
            return "diverged"
        if not m["cvar"] <= cost_ratio * free["cvar"]:
            return "cost"
        return None

    if verdict(free) is not None:  # already unacceptable without any lag
        return {"margin_s": 0.0, "bracket_s": [0.0, 0.0], "lag_free_cvar": free["cvar"], "limited_by": verdict(free),
                "evaluations": evaluations, "at_margin": free}
    top = measure(tau_max)
    evaluations += 1
    if verdict(top) is None:
        return {"margin_s": tau_max, "bracket_s": [tau_max, None], "lag_free_cvar": free["cvar"], "limited_by": "tau_max",
                "evaluations": evaluations, "at_margin": top}
    lo, hi, good, why = 0.0, tau_max, free, verdict(top)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        m = measure(mid)
        evaluations += 1
        v = verdict(m)
        if v is None:
            lo, good = mid, m
        else:
            hi, why = mid, v
    return {"margin_s": lo, "bracket_s": [lo, hi], "lag_free_cvar": free["cvar"], "limited_by": why,
            "evaluations": evaluations, "at_margin": good}
