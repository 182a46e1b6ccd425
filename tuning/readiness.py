"""The flight-readiness report (docs/readiness.md): for each candidate and each requirement of the
scenario, how many held-out seeds violate it, the exact Clopper-Pearson interval of the probability
of violation, and a verdict that passes only when the exact one-sided upper bound at the chosen
confidence is below the allowed probability; which uncertain factor drives each violation; the worst
seed of each, replayable by ``jdsmc simulate --seed N --sampled``.

The seeds are Monte Carlo seeds of :func:`jdsmc.monte_carlo` (its chunks, its devices, its Ctrl-C),
by default the held-out bank's indices (``[tuning] heldout_start ..``), so a tuned candidate is
never judged on a seed it trained on. Each seed is one Bernoulli trial per requirement: its
disturbance, noise, sampled plant and actuator are independent of every other seed's.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import numpy as np

from jdsmc.analysis import (
    Experiment,
    check_monte_carlo,
    experiment,
    monte_carlo,
    sampled_margins,
    seed_indices,
    seed_keys,
)
from jdsmc.analysis._experiment import ACTUATOR, PLANT
from jdsmc.common import (
    ConfigError,
    Interrupted,
    Result,
    check_level,
    clopper_pearson,
    percent,
    seeds_needed,
    upper_bound,
)
from jdsmc.config import PLANT_METRICS, Requirement, Scenario, check_key, exceedance, values
from jdsmc.plants import Plant
from jdsmc.sim import Uncertainty, actuator_point, plant_at, plant_axes, plant_point
from tuning.objective import judging_chunk
from tuning.readiness_margins import MARGIN_CHUNK, chunked_margins, seed_lags
from tuning.report import candidate

__all__ = ["Readiness", "CandidateVerdicts", "Verdict", "Driver", "readiness", "pass_lines", "DEFAULT_CONFIDENCE", "DEFAULT_ALLOWED"]

DEFAULT_CONFIDENCE, DEFAULT_ALLOWED = 0.95, 0.01


@dataclasses.dataclass(frozen=True)
class Driver:
    """One uncertain factor's share in a requirement's violations: the violation rate in each of
    ``bins`` equal-count bins of the factor's sampled values (``edges``: the bins' limits), and
    ``spread``, the largest rate less the smallest (the ranking's key). A bin no sample fell in has
    no rate (NaN; ``null`` in the JSON) and takes no part in the spread."""

    factor: str
    spread: float
    rates: tuple[float, ...]
    edges: tuple[float, ...]

    def to_json(self) -> dict:
        return {"factor": self.factor, "spread": self.spread, "rates": [None if math.isnan(r) else r for r in self.rates],
                "edges": list(self.edges)}

    @classmethod
    def from_json(cls, d: dict) -> Driver:
        return cls(d["factor"], d["spread"], tuple(math.nan if r is None else r for r in d["rates"]), tuple(d["edges"]))


@dataclasses.dataclass(frozen=True)
class Verdict:
    """One candidate against one requirement (``readiness.json``'s cell)."""

    requirement: str
    violations: int
    n: int
    p_hat: float
    ci: tuple[float, float]
    upper: float
    passes: bool
    worst_seed: int  # the seed furthest past the bound (or nearest to it, where none is past)
    worst_value: float | None  # the metric there (None for a diverged run)
    drivers: tuple[Driver, ...]

    def to_json(self) -> dict:
        return {"violations": self.violations, "n": self.n, "p_hat": self.p_hat, "ci": list(self.ci), "upper": self.upper, "passes": self.passes,
                "worst_seed": self.worst_seed, "worst_value": self.worst_value, "drivers": [d.to_json() for d in self.drivers]}

    @classmethod
    def from_json(cls, requirement: str, d: dict) -> Verdict:
        """The verdict of :meth:`to_json` (a checkpoint's, resumed)."""
        return cls(requirement, d["violations"], d["n"], d["p_hat"], tuple(d["ci"]), d["upper"], d["passes"], d["worst_seed"], d["worst_value"],
                   tuple(Driver.from_json(x) for x in d["drivers"]))


@dataclasses.dataclass(frozen=True)
class CandidateVerdicts:
    """A candidate's verdicts, one per requirement, in the scenario's order."""

    name: str
    law: str
    params: tuple[tuple[str, float], ...]
    verdicts: tuple[Verdict, ...]

    @property
    def passes(self) -> bool:
        """Every requirement passes."""
        return all(v.passes for v in self.verdicts)

    def to_json(self) -> dict:
        return {"law": self.law, "params": dict(self.params), "rows": {v.requirement: v.to_json() for v in self.verdicts}}

    @classmethod
    def from_json(cls, name: str, d: dict) -> CandidateVerdicts:
        """The verdicts of :meth:`to_json`, in their requirements' order."""
        return cls(name, d["law"], tuple(d["params"].items()), tuple(Verdict.from_json(r, v) for r, v in d["rows"].items()))

    def failing(self) -> tuple[str, ...]:
        return tuple(v.requirement for v in self.verdicts if not v.passes)

    def line(self, confidence: float, allowed: float) -> str:
        """The one pass/fail line ``tune`` and ``compare`` print."""
        n = self.verdicts[0].n if self.verdicts else 0
        return (f"readiness of {self.name}: {len(self.verdicts) - len(self.failing())}/{len(self.verdicts)} requirements pass ({n} seeds,"
                f" P(violation) < {allowed:g} at {percent(confidence, 6)} confidence)" + ("" if self.passes else f"; fails: {', '.join(self.failing())}"))


@dataclasses.dataclass(frozen=True)
class Readiness(Result):
    """:func:`readiness`'s result; ``to_json()`` is ``readiness.json`` (docs/design.md)."""

    scenario: str
    confidence: float
    allowed: float
    n_seeds: int
    start: int
    seeds_needed: int
    requirements: tuple[Requirement, ...]
    candidates: tuple[CandidateVerdicts, ...]
    factors: tuple[str, ...]
    wall_s: float

    @classmethod
    def from_json(cls, d: dict, requirements: tuple[Requirement, ...]) -> Readiness:
        """The report of :meth:`to_json` (``requirements``: the scenario's, which it names)."""
        cands = tuple(CandidateVerdicts.from_json(c, {**d["candidates"][c], "rows": d["rows"][c]}) for c in d["rows"])
        return cls(d["scenario"], d["confidence"], d["allowed"], d["n_seeds"], d["start"], d["seeds_needed"], tuple(requirements), cands,
                   tuple(d["factors"]), d["wall_s"])

    def candidate(self, name: str) -> CandidateVerdicts:
        for c in self.candidates:
            if c.name == name:
                return c
        raise KeyError(name)

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario,
            "confidence": self.confidence,
            "allowed": self.allowed,
            "n_seeds": self.n_seeds,
            "start": self.start,
            "seeds_needed": self.seeds_needed,
            "rows": {c.name: {v.requirement: v.to_json() for v in c.verdicts} for c in self.candidates},
            "passes": {c.name: c.passes for c in self.candidates},
            "candidates": {c.name: {"law": c.law, "params": dict(c.params)} for c in self.candidates},
            "requirements": {r.name: r.to_json() for r in self.requirements},
            "factors": list(self.factors),
            "wall_s": self.wall_s,
        }


def factor_draws(plant: Plant, uncertainty: Uncertainty, keys: jax.Array) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Each seed's points of the uncertainty set, as :func:`jdsmc.analysis.seed_loop` draws them:
    the plant's ``u`` (B, n) in ``[-1, 1]`` and the actuator's (B, 2) in ``[0, 1]`` (``None`` where the
    scenario samples none: ``uncertainty`` off)."""
    if not uncertainty.samples(plant):
        return None, None
    n = len(plant_axes(plant))
    up = np.asarray(jax.vmap(lambda k: plant_point(jax.random.fold_in(k, PLANT), n))(keys)) if n else None
    ua = np.asarray(jax.vmap(lambda k: actuator_point(jax.random.fold_in(k, ACTUATOR)))(keys)) if uncertainty.actuator else None
    return up, ua


def factor_values(plant: Plant, uncertainty: Uncertainty, up, ua) -> dict[str, np.ndarray]:
    """Each seed's value of every factor that varies (draws ``up``, ``ua`` of :func:`factor_draws`): the
    plant's ``1 + p u``, the actuator's lag and rate limit."""
    unc, out = uncertainty, {}
    if up is not None:
        for i, a in enumerate(plant_axes(plant)):
            p = float(unc.half_width(a))
            if p > 0:
                out[a] = 1.0 + p * up[:, i]
    if ua is not None:
        for i, name in enumerate(("lag_tau", "rate_limit")):
            rng = getattr(unc, name)
            if rng is not None and rng[1] > rng[0]:
                out[name] = rng[0] + (rng[1] - rng[0]) * ua[:, i]
    return out


def _plant_margins(exp: Experiment, law, params, up, ua, n: int, chunk: int) -> dict[str, np.ndarray]:
    """The margins of the candidate's loop (on ``exp``'s design model) on each of the ``n`` seeds'
    sampled plant and actuator lag (one plant for all where ``exp`` samples none), ``chunk`` plants
    at a time at most."""
    unc = exp.uncertainty
    B = n if up is not None or ua is not None else 1

    def part(lo, hi):
        if up is not None:
            plants = jax.vmap(lambda u: plant_at(exp.plant, unc, u))(jax.numpy.asarray(up[lo:hi]))
        else:
            plants = jax.tree.map(lambda v, m=hi - lo: np.broadcast_to(np.asarray(v), (m, *np.shape(v))), exp.plant)
        return sampled_margins(law, params, exp.model, plants, seed_lags(exp.actuator, unc, ua, lo, hi), width=law.width)

    return chunked_margins(B, n, part, chunk)


def _drivers(violated: np.ndarray, factors: dict[str, np.ndarray], bins: int) -> tuple[Driver, ...]:
    """The factors ranked by the spread of the violation rate over equal-count bins of each (every
    rate 0, spread 0, where nothing is violated: the figure still has the bins). A factor that does
    not vary over the seeds is no driver and is left out; a bin without samples (ties, or fewer seeds
    than bins) has no rate, so it can neither make nor hide a spread."""
    out = []
    for name, v in factors.items():
        if np.ptp(v) == 0:
            continue
        edges = np.quantile(v, np.linspace(0.0, 1.0, bins + 1))
        which = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, bins - 1)
        rates = np.array([float(violated[which == b].mean()) if np.any(which == b) else np.nan for b in range(bins)])
        seen = rates[np.isfinite(rates)]
        spread = float(seen.max() - seen.min()) if seen.size >= 2 else 0.0
        out.append(Driver(name, spread, tuple(float(r) for r in rates), tuple(float(e) for e in edges)))
    return tuple(sorted(out, key=lambda d: -d.spread))


def verdict(req: Requirement, ex: np.ndarray, vals: np.ndarray, seeds: np.ndarray, factors: dict, confidence: float, allowed: float,
             bins: int) -> Verdict:
    violated = ex > 0
    k, n = int(violated.sum()), int(violated.size)
    lo, hi = clopper_pearson(k, n, confidence)
    up = float(upper_bound(k, n, confidence))
    i = int(np.argmax(ex))  # the first of equals: the lowest seed index
    row = vals[i]
    # None: the run diverged there (or its value could not be computed)
    worst = None if not np.isfinite(ex[i]) else float(np.max(row) if req.spec.sense == "max" else np.min(row))
    return Verdict(req.name, k, n, k / n, (float(lo), float(hi)), up, bool(up < allowed), int(seeds[i]), worst, _drivers(violated, factors, bins))


def judge(reqs, labels: tuple[str, ...], horizon: float, per_seed: dict, diverged: np.ndarray, plant: dict | None, seeds: np.ndarray,
          factors: dict, confidence: float, allowed: float, bins: int) -> tuple[Verdict, ...]:
    """Each requirement's :class:`Verdict` on the seeds' in-scan metrics, divergences and margins
    (``labels``: the scenario's commands; ``horizon``: its run length, s)."""
    return tuple(verdict(r, exceedance(r, per_seed, diverged, plant, labels, horizon=horizon), values(r, per_seed, diverged, plant, labels),
                         seeds, factors, confidence, allowed, bins) for r in reqs)


def readiness(
    key: jax.Array,
    scn: Scenario,
    candidates: dict | None = None,
    *,
    n_seeds: int | None = None,
    start: int | None = None,
    confidence: float = DEFAULT_CONFIDENCE,
    allowed: float = DEFAULT_ALLOWED,
    requirements: tuple[Requirement, ...] | None = None,
    chunk: int | None = None,
    margin_chunk: int = MARGIN_CHUNK,
    bins: int = 4,
    progress=None,
    done: dict | None = None,
    on_candidate=None,
    seeds_done: dict | None = None,
) -> Readiness:
    """Each candidate judged against each requirement on ``n_seeds`` Monte Carlo seeds.

    Args:
        key: the root PRNG key; seed ``i`` uses ``fold_in(key, i)``. ``jdsmc readiness`` passes
            ``scn.key()`` (``[montecarlo] seed``), the key ``jdsmc simulate --seed i --sampled``
            replays.
        scn: the scenario; its ``requirements`` (``[[requirements]]`` or the defaults).
        candidates: ``{name: params}`` (the scenario's law) or ``{name: (law, params)}``; default the
            scenario's own, ``{"scenario": (scn.law, scn.params)}``.
        n_seeds: seeds (default :func:`jdsmc.common.seeds_needed` of ``allowed`` and
            ``confidence``: the fewest that can make the claim, 299 for 1 % at 95 %).
        start: the first seed (default ``[tuning] heldout_start``: the held-out bank).
        confidence: of the intervals and the one-sided bound, in (0, 1).
        allowed: the allowed probability of violation, in (0, 1).
        requirements: instead of the scenario's.
        chunk: seeds per compiled batch (default ``[montecarlo] chunk``).
        margin_chunk: sampled plants per batch of their margins, at most (and by default) :data:`MARGIN_CHUNK`.
        bins: equal-count bins of each factor in the drivers' ranking.
        progress: ``progress(done, total)`` after each chunk of each candidate.
        done: ``{name: CandidateVerdicts}`` already judged with these settings (a resumed run's):
            kept, not run again.
        on_candidate: ``on_candidate(verdicts)`` after each candidate is judged (a checkpoint).
        seeds_done: ``{name: (k, per_seed, diverged)}``: a candidate's first ``k`` seeds' in-scan metrics,
            as an interrupted run's ``Interrupted.arrays`` gave them: only its other seeds are run.

    Returns:
        A :class:`Readiness`; ``to_json()`` is ``readiness.json``.

    Raises:
        ConfigError: bad arguments (named). Interrupted: on Ctrl-C, with the finished candidates'
        verdicts in ``partial`` and, in ``arrays``, the seeds the interrupted one had finished (``seeds_done``).
    """
    t0 = time.perf_counter()
    check_key(key, "readiness", scn)
    confidence, allowed = check_level("confidence", confidence), check_level("allowed", allowed)
    if isinstance(bins, bool) or not isinstance(bins, int) or not 1 <= bins <= 20:
        raise ConfigError(f"readiness: bins = {bins!r}: must be an integer in 1 .. 20")
    candidates = {"scenario": (scn.law, scn.params)} if candidates is None else candidates
    if not isinstance(candidates, dict) or not candidates:
        raise ConfigError("readiness: candidates must be a non-empty dict {name: params or (law, params)}")
    reqs = scn.requirements if requirements is None else tuple(requirements)
    if not reqs or not all(isinstance(r, Requirement) for r in reqs):
        raise ConfigError("readiness: give one or more jdsmc.config.Requirement (a scenario's [[requirements]])")
    need = seeds_needed(allowed, confidence)
    n = need if n_seeds is None else n_seeds
    start = scn.tuning.heldout_start if start is None else start
    check_monte_carlo(scn, n, start=start, chunk=scn.montecarlo.chunk if chunk is None else chunk,
                      fewer=f"ask for fewer seeds (a claim P(violation) < {allowed:g} at {percent(confidence, 6)} needs {need}), or free memory:"
                            " a readiness report judges its seeds in one run")
    seeds = seed_indices(start + np.arange(n, dtype=np.int64), f"seeds {start} .. {start + n - 1}")
    keys = seed_keys(key, jax.numpy.asarray(seeds))
    up, ua = factor_draws(scn.plant, scn.uncertainty, keys)
    factors = factor_values(scn.plant, scn.uncertainty, up, ua)
    exp = experiment(scn)  # the sampled plants' margins are taken on its design model
    rows: list[CandidateVerdicts] = []
    for name, cand in candidates.items():
        law, params = candidate(scn.law, cand, f"readiness: candidate {name!r}")
        if done and name in done:
            rows.append(done[name])
            continue
        ran = (seeds_done or {}).get(name)  # (k, per_seed, diverged): its first k seeds, an interrupted run's
        try:  # Ctrl-C anywhere in a candidate (its Monte Carlo, its plants' margins, its verdicts) keeps the finished ones
            ran = _seed_metrics(key, scn, law, params, n, start, chunk, progress, ran)
            plant = _plant_margins(exp, law, params, up, ua, n, margin_chunk) if any(r.metric in PLANT_METRICS for r in reqs) else None
            verdicts = judge(reqs, scn.command_labels, scn.horizon, ran[1], ran[2], plant, seeds, factors, confidence, allowed, bins)
        except (Interrupted, KeyboardInterrupt) as err:
            done = {c.name: {v.requirement: v.to_json() for v in c.verdicts} for c in rows}
            ran = getattr(err, "arrays", None) or ran  # the seeds its Monte Carlo finished, or all of them
            kept = f"; its first {ran[0]} of {n} seeds kept" if ran and ran[0] else ""
            raise Interrupted(f"readiness interrupted in candidate {name!r} ({str(err) or 'Ctrl-C'}); {len(rows)} candidate(s) finished{kept}",
                              partial={"finished": done, "interrupted_in": name}, arrays={name: ran} if ran and ran[0] else None) from None
        rows.append(CandidateVerdicts(name, law.name, tuple((k, float(v)) for k, v in law.as_dict(params).items()), tuple(verdicts)))
        if on_candidate is not None:
            on_candidate(rows[-1])
    return Readiness(scn.name, confidence, allowed, n, int(start), need, reqs, tuple(rows), tuple(factors), time.perf_counter() - t0)


def _seed_metrics(key, scn: Scenario, law, params, n: int, start: int, chunk, progress, ran):
    """A candidate's in-scan metrics and divergences on seeds ``start .. start + n - 1`` as
    ``(n, per_seed, diverged)``; of an interrupted run's ``ran = (k, per_seed, diverged)``, only seeds
    ``start + k ..`` are run (a seed's result does not depend on its batch: the same arrays). On
    Ctrl-C, :class:`jdsmc.common.Interrupted`'s ``arrays`` are the seeds finished so far, those kept included."""
    k = ran[0] if ran else 0
    if k >= n:
        return ran
    try:
        mc = monte_carlo(key, scn, params, n - k, law=law, start=start + k, chunk=chunk,
                         progress=None if progress is None else lambda d, t: progress(k + d, n))
    except Interrupted as err:
        raise Interrupted(str(err), arrays=ran if err.arrays is None else join_seeds(ran, err.arrays[1:], err.arrays[0])) from None
    return join_seeds(ran, (mc.per_seed, mc.diverged), n - k)


def join_seeds(ran, more, m: int):
    """``ran = (k, per_seed, diverged)`` (or ``None``: no seed) followed by the first ``m`` seeds of
    ``more = (per_seed, diverged)``: ``(k + m, per_seed, diverged)``."""
    if not ran or not ran[0]:
        return m, {s: v[:m] for s, v in more[0].items()}, more[1][:m]
    k, per_seed, diverged = ran
    return k + m, {s: np.concatenate([per_seed[s][:k], v[:m]]) for s, v in more[0].items()}, np.concatenate([diverged[:k], more[1][:m]])


def pass_lines(key: jax.Array, scn: Scenario, candidates: dict) -> list[str]:
    """The one pass/fail line per candidate that ``jdsmc tune`` and ``jdsmc compare`` print: the
    default claim (:data:`DEFAULT_ALLOWED` at :data:`DEFAULT_CONFIDENCE`) on its seed count from the
    held-out bank, each candidate's law deployed with the scenario's switching, its seeds in chunks of
    :func:`tuning.objective.judging_chunk` (the held-out report's metrics program, compiled once).

    Args:
        key: the root key (the CLI passes ``scn.key()``, the key ``jdsmc readiness`` uses).
        scn: the scenario.
        candidates: ``{name: params}`` or ``{name: (law, params)}``.

    Returns:
        One line per candidate (:meth:`CandidateVerdicts.line`).
    """
    deployed = {name: candidate(scn.law, cand) for name, cand in candidates.items()}
    deployed = {name: (law.replace(switching=scn.law.switching, width=scn.law.width), params) for name, (law, params) in deployed.items()}
    rep = readiness(key, scn, deployed, chunk=judging_chunk(scn.tuning))
    return [c.line(rep.confidence, rep.allowed) for c in rep.candidates]
