"""The lag margin of a controller: how much unmodelled actuator lag it survives.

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

from jdsmc.analysis import monte_carlo
from jdsmc.common import Result
from jdsmc.config import Scenario, check_key
from jdsmc.laws import Law
from jdsmc.sim import LAG_MIN, cvar
from tuning.objective import evaluate, problem

__all__ = ["lag_margin", "LagMargin", "LagPoint", "with_lag", "time_domain_margins"]


@dataclasses.dataclass(frozen=True)
class LagPoint(Result):
    """One lag tried: ``tau_s``, the CVaR cost there and the fraction of seeds that diverged."""

    tau_s: float
    cvar: float
    diverged_frac: float


@dataclasses.dataclass(frozen=True)
class LagMargin(Result):
    """:func:`lag_margin`'s result: the margin [s], the bisection's final bracket (``[margin, None]``
    when even ``tau_max`` is survived), the lag-free CVaR, what limited it (``"diverged"``,
    ``"cost"`` or ``"tau_max"``), the Monte Carlo runs it took and the last acceptable lag's point."""

    margin_s: float
    bracket_s: list
    lag_free_cvar: float
    limited_by: str
    evaluations: int
    at_margin: LagPoint


def with_lag(scn: Scenario, tau: float) -> Scenario:
    """``scn`` with a fixed true-actuator lag ``tau`` [s] instead of any declared lag range. ``tau``
    below :data:`jdsmc.sim.LAG_MIN` is simulated as that (no lag, to float64 precision), so
    every ``tau`` shares one compiled program."""
    unc = dataclasses.replace(scn.uncertainty, lag_tau=None)
    return scn.replace(uncertainty=unc, actuator=dataclasses.replace(scn.actuator, lag_tau=max(float(tau), LAG_MIN)))


def lag_margin(
    key,
    scn: Scenario,
    law: Law,
    params,
    seeds: np.ndarray,
    *,
    tau_max: float = 0.2,
    tol: float = 1e-3,
    max_diverged: float = 0.01,
    cost_ratio: float = 1.5,
) -> LagMargin:
    """The lag margin: the largest first-order actuator lag [s] that ``(law, params)`` survives on
    ``scn`` (no seed diverges and the CVaR cost stays within ``cost_ratio`` of the lag-free one).

    Args:
        key: the PRNG key of the seeds' draws (the reports pass ``scn.key([tuning] seed)``).
        scn: the scenario.
        law: the law.
        params: its parameters.
        seeds: the seed indices to judge on.
        tau_max: the largest lag tried [s].
        tol: the bisection's tolerance [s].
        max_diverged: the fraction of diverged seeds allowed.
        cost_ratio: the cost allowed, relative to the lag-free cost.

    Returns:
        A :class:`LagMargin` (its JSON: ``{"margin_s", "bracket_s", "lag_free_cvar", "limited_by",
        "evaluations", "at_margin"}``).
    """
    check_key(key, "margins")
    law = law.replace(switching="sign")
    alpha = scn.tuning.cvar_alpha
    # every lag is the same experiment but for the one traced number: its arrays are built once
    # (for a vehicle that is the trims and linearisations of its design model, seconds of eager
    # work) and only the lag changes, to the very value with_lag(scn, tau) would give
    base = problem(with_lag(scn, LAG_MIN))

    def measure(tau):
        at = base.replace(exp=base.exp.replace(actuator=with_lag(scn, tau).actuator))
        per_seed, div = evaluate(at, params, key, seeds, law=law)
        return LagPoint(tau_s=tau, cvar=cvar(per_seed, alpha), diverged_frac=float(np.mean(div)))

    free = measure(0.0)
    evaluations = 1

    def verdict(m) -> str | None:
        if m.diverged_frac > max_diverged:
            return "diverged"
        if not m.cvar <= cost_ratio * free.cvar:
            return "cost"
        return None

    if verdict(free) is not None:  # already unacceptable without any lag
        return LagMargin(margin_s=0.0, bracket_s=[0.0, 0.0], lag_free_cvar=free.cvar, limited_by=verdict(free),
                         evaluations=evaluations, at_margin=free)
    top = measure(tau_max)
    evaluations += 1
    if verdict(top) is None:
        return LagMargin(margin_s=tau_max, bracket_s=[tau_max, None], lag_free_cvar=free.cvar, limited_by="tau_max",
                         evaluations=evaluations, at_margin=top)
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
    return LagMargin(margin_s=lo, bracket_s=[lo, hi], lag_free_cvar=free.cvar, limited_by=why,
                     evaluations=evaluations, at_margin=good)


# --- time-domain margins of the deployed law (docs/model.md §14) ------------------------------------


#: A loop "tracks" when, on every command, the mean steady rms error is below this fraction of the
#: command's amplitude and the peak |u| below this multiple of the scenario's u_limit.
TRACK_ERROR, TRACK_EFFORT = 0.5, 10.0


def _iae_and_divergence(scn: Scenario, law: Law, params, seeds: np.ndarray, key) -> tuple[float, bool, str | None]:
    """Mean IAE over the seeds and commands, whether any seed diverged, and why the loop does not
    track (``None`` when it does): a loop whose error never settles or whose input explodes is a
    failure, not a baseline to measure margins against."""

    mc = monte_carlo(key, scn, params, len(seeds), law=law, start=int(seeds[0]))
    all_ = mc.summary["all"]
    iae = all_.metrics["iae"].mean
    why = None
    for spec, lab in zip(scn.commands, mc.commands, strict=True):
        m = mc.summary[lab].metrics
        amp = abs(spec.amplitude) if spec.amplitude else 1.0
        e, u = m["rms_e_steady"].mean, m["max_u"].max
        if e is None or not np.isfinite(e) or e > TRACK_ERROR * amp:
            why = f"command {lab}: steady rms error {e if e is None else f'{e:.3g}'} deg, more than {TRACK_ERROR:g} x its amplitude {amp:g} deg"
            break
        if u is None or not np.isfinite(u) or u > TRACK_EFFORT * scn.u_limit:
            why = f"command {lab}: peak |u| {u if u is None else f'{u:.3g}'} deg, more than {TRACK_EFFORT:g} x u_limit {scn.u_limit:g} deg"
            break
    return (float("inf") if iae is None else float(iae)), bool(all_.n_diverged > 0), why


def time_domain_margins(
    key,
    scn: Scenario,
    law: Law,
    params,
    seeds: np.ndarray,
    *,
    gain_max: float = 10.0,
    gain_min: float = 0.05,
    delay_max: int = 64,
    iae_ratio: float = 2.0,
    tol: float = 0.01,
) -> dict:
    """The deployed law's margins by simulation (``sign`` switching, the scenario's actuator,
    disturbances and plants): the largest factor ``k > 1`` and the smallest ``k < 1`` on the
    elevator's effectiveness (``u_in = k u``), and the largest extra transport delay in whole samples,
    for which no seed diverges and the mean IAE stays within ``iae_ratio`` of nominal. Bisection in
    ``log k`` (over integers for the delay) assumes the acceptable values form an interval around
    nominal; a value at a bound means "at least that".

    Args:
        key: the PRNG key of the seeds' draws (the reports pass ``scn.key([tuning] seed)``).
        scn: the scenario.
        law: the law.
        params: its parameters.
        seeds: the seed indices.
        gain_max, gain_min: the factors' bounds.
        delay_max: the largest delay tried [samples].
        iae_ratio: the IAE allowed, relative to nominal.
        tol: the bisection's relative tolerance.

    Returns:
        ``{"gain_upper", "gain_lower", "delay_samples", "nominal_iae", "brackets", "evaluations"}``.
    """
    check_key(key, "margins")
    law = law.replace(switching="sign")
    seeds = np.asarray(seeds)
    act = scn.actuator
    nominal, div, why = _iae_and_divergence(scn, law, params, seeds, key)
    count = [1]

    def ok(**changes) -> bool:
        count[0] += 1
        iae, div, why = _iae_and_divergence(scn.replace(actuator=dataclasses.replace(act, **changes)), law, params, seeds, key)
        return not div and why is None and iae <= iae_ratio * nominal

    if div or why is not None or not np.isfinite(nominal):
        note = "the nominal loop already diverges on these seeds" if div or not np.isfinite(nominal) else f"the nominal loop does not track ({why})"
        return {"gain_upper": 1.0, "gain_lower": 1.0, "delay_samples": 0, "delay_ms": 0.0, "nominal_iae": nominal,
                "brackets": {}, "evaluations": count[0], "note": note + ": no time-domain margins"}

    def bisect_gain(far: float) -> tuple[float, list]:
        if ok(effectiveness=far):
            return far, [far, None]
        good, bad = 0.0, float(np.log(far))  # in log k, from nominal (0) toward far
        while abs(bad - good) > np.log1p(tol):
            mid = 0.5 * (good + bad)
            if ok(effectiveness=float(np.exp(mid))):
                good = mid
            else:
                bad = mid
        return float(np.exp(good)), [float(np.exp(good)), float(np.exp(bad))]

    k_up, b_up = bisect_gain(gain_max)
    k_down, b_down = bisect_gain(gain_min)
    if ok(delay_samples=delay_max):
        n_ok, b_delay = delay_max, [delay_max, None]
    else:
        good, bad = 0, delay_max
        while bad - good > 1:
            mid = (good + bad) // 2
            if ok(delay_samples=mid):
                good = mid
            else:
                bad = mid
        n_ok, b_delay = good, [good, bad]
    return {
        "gain_upper": k_up,
        "gain_lower": k_down,
        "delay_samples": int(n_ok),
        "delay_ms": float(n_ok * scn.T * 1e3),
        "nominal_iae": nominal,
        "brackets": {"gain_upper": b_up, "gain_lower": b_down, "delay_samples": b_delay},
        "evaluations": count[0],
    }
