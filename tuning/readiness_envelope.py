"""Readiness over the flight envelope (docs/readiness.md): for a scenario with an ``[envelope]``,
two claims about each requirement, each stated exactly.

- **Every point.** At each operating point (the ``[envelope]`` training grid and its held-out
  points) the scenario is flown there (:func:`jdsmc.analysis.scenario_at`: the true plant at the
  point, the controller's model there or the design point's, a schedule read at the point's Q) and
  judged by :func:`tuning.readiness` on its own seeds. The per-point confidence is
  ``1 - (1 - confidence) / K`` for ``K`` points (Bonferroni): if every point passes at that level,
  the claim "P(violation) < allowed at every one of the K points" holds jointly at ``confidence``,
  whatever the dependence between points (they share their seeds: common random numbers). It is a
  claim about those K points; between them the maps show the trend, not a bound.
- **The envelope as a distribution.** Seed ``i`` flies its own flight condition, drawn uniformly
  over the box (:func:`jdsmc.analysis.dispersed_points`), with its own disturbance, noise, sampled
  plant and actuator: one Bernoulli trial per requirement of "a flight somewhere in the envelope",
  so one probability per requirement at ``confidence``, and the flight condition ranks among the
  factors that drive a violation.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis import (
    at_q,
    check_monte_carlo,
    dispersed_metrics,
    dispersed_points,
    experiment,
    heldout_points,
    paired_margins,
    point_params,
    scenario_at,
    seed_indices,
    seed_keys,
    training_points,
)
from jdsmc.common import ConfigError, Interrupted, Result, check_level, map_chunks, seed_mesh, seeds_needed
from jdsmc.config import PLANT_METRICS, EnvelopeSpec, Requirement, Scenario
from jdsmc.laws import Law
from jdsmc.plants import discretize, flight_points
from jdsmc.sim import GainSchedule, plant_at
from tuning.readiness import (
    DEFAULT_ALLOWED,
    DEFAULT_CONFIDENCE,
    CandidateVerdicts,
    Readiness,
    Verdict,
    factor_draws,
    factor_values,
    join_seeds,
    judge,
    readiness,
)
from tuning.readiness_margins import MARGIN_CHUNK, chunked_margins, seed_lags
from tuning.report import candidate

__all__ = ["EnvelopeReadiness", "PointReadiness", "DispersedReadiness", "envelope_readiness", "point_confidence", "operating_points", "ADJUSTMENT", "CLAIMS"]

#: How the per-point confidence is adjusted for the number of points (valid under any dependence).
ADJUSTMENT = "bonferroni"
#: The claims over an envelope: at every point, and over the envelope as a distribution.
CLAIMS = ("points", "dispersed")


def point_confidence(confidence: float, points: int) -> float:
    """The per-point confidence whose K = ``points`` claims hold jointly at ``confidence``
    (Bonferroni): ``1 - (1 - confidence) / K``."""
    return 1.0 - (1.0 - check_level("confidence", confidence)) / points


@dataclasses.dataclass(frozen=True)
class PointReadiness:
    """One operating point: where (``h_km``, ``mach``, ``alpha_deg`` or None, ``Q`` Pa), whether a
    training-grid or a held-out point, and :func:`tuning.readiness`'s report of the scenario flown
    there (at the adjusted per-point confidence)."""

    h_km: float
    mach: float
    alpha_deg: float | None
    Q: float
    kind: str  # "grid" | "heldout"
    report: Readiness

    def at(self) -> str:
        """The point as ``jdsmc simulate --at``'s value (exact: each number's repr)."""
        return ",".join(repr(float(v)) for v in (self.h_km, self.mach) + (() if self.alpha_deg is None else (self.alpha_deg,)))

    def verdict(self, name: str, requirement: str) -> Verdict:
        """Candidate ``name``'s verdict on ``requirement`` at this point."""
        return next(v for v in self.report.candidate(name).verdicts if v.requirement == requirement)

    def checkpoint(self) -> dict:
        """What a resumed run needs of this point (:meth:`from_checkpoint`)."""
        return {"h_km": self.h_km, "mach": self.mach, "alpha_deg": self.alpha_deg, "Q": self.Q, "kind": self.kind, "report": self.report.to_json()}

    @classmethod
    def from_checkpoint(cls, d: dict, requirements) -> PointReadiness:
        return cls(d["h_km"], d["mach"], d["alpha_deg"], d["Q"], d["kind"], Readiness.from_json(d["report"], requirements))

    def to_json(self) -> dict:
        rep = self.report
        return {"h_km": self.h_km, "mach": self.mach, "alpha_deg": self.alpha_deg, "Q": self.Q, "kind": self.kind, "at": self.at(),
                "rows": {c.name: {v.requirement: v.to_json() for v in c.verdicts} for c in rep.candidates},
                "passes": {c.name: c.passes for c in rep.candidates}}


@dataclasses.dataclass(frozen=True)
class DispersedReadiness:
    """The envelope as a distribution: ``n`` seeds from ``start``, each at its own flight condition,
    the verdicts per candidate (at the full confidence), and per candidate and requirement the
    flight condition of its worst seed (``jdsmc simulate --at`` value)."""

    n: int
    start: int
    seeds_needed: int
    distribution: str
    candidates: tuple[CandidateVerdicts, ...]
    worst_at: dict  # {candidate: {requirement: "h,M[,alpha]"}}

    def candidate(self, name: str) -> CandidateVerdicts:
        return next(c for c in self.candidates if c.name == name)

    def to_json(self) -> dict:
        return {"n_seeds": self.n, "start": self.start, "seeds_needed": self.seeds_needed, "distribution": self.distribution,
                "rows": {c.name: {v.requirement: v.to_json() for v in c.verdicts} for c in self.candidates},
                "passes": {c.name: c.passes for c in self.candidates}, "worst_at": self.worst_at}


@dataclasses.dataclass(frozen=True)
class EnvelopeReadiness(Result):
    """:func:`envelope_readiness`'s result; ``to_json()`` is ``readiness.json``'s ``envelope``."""

    scenario: str
    confidence: float
    allowed: float
    adjustment: str
    point_confidence: float
    point_seeds: int
    point_seeds_needed: int
    scheduled: bool
    candidates: tuple[str, ...]
    requirements: tuple[Requirement, ...]
    points: tuple[PointReadiness, ...]
    dispersed: DispersedReadiness | None
    wall_s: float

    def every_point(self, name: str) -> bool | None:
        """Whether candidate ``name`` passes every requirement at every point (None: no points judged)."""
        return all(p.report.candidate(name).passes for p in self.points) if self.points else None

    def worst_point(self, name: str, requirement: str) -> tuple[PointReadiness, Verdict]:
        """The point where ``requirement``'s upper bound is highest for ``name`` (the most violations
        among equals, then the first)."""
        rows = [(p, p.verdict(name, requirement)) for p in self.points]
        return max(rows, key=lambda pv: (pv[1].upper, pv[1].violations))

    def to_json(self) -> dict:
        return {
            "confidence": self.confidence, "allowed": self.allowed, "adjustment": self.adjustment,
            "point_confidence": self.point_confidence, "point_seeds": self.point_seeds, "point_seeds_needed": self.point_seeds_needed,
            "scheduled": self.scheduled, "candidates": list(self.candidates),
            "points": [p.to_json() for p in self.points],
            "every_point": {c: self.every_point(c) for c in self.candidates} if self.points else None,
            "dispersed": None if self.dispersed is None else self.dispersed.to_json(),
            "wall_s": self.wall_s,
        }


def _candidate(law: Law, cand, name: str) -> tuple:
    """``(law, params)``: a candidate as :func:`tuning.readiness` takes it, or a gain schedule (alone:
    ``law``, the scenario's) that each point reads at its Q."""
    law_c, params = cand if isinstance(cand, tuple) and len(cand) == 2 else (law, cand)
    if isinstance(params, GainSchedule):
        return law_c, params
    return tuple(candidate(law, cand, f"readiness: candidate {name!r}"))


def operating_points(env: EnvelopeSpec) -> list[tuple[str, float, float, float | None]]:
    """The points judged at every point: ``(kind, h_km, mach, alpha_deg or None)``, the ``[envelope]``
    (``env``) training grid (``"grid"``) then its held-out points (``"heldout"``)."""
    out = []
    for kind, pts in (("grid", training_points(env)), ("heldout", heldout_points(env))):
        for i in range(pts[0].size):
            out.append((kind, float(pts[0][i]), float(pts[1][i]), float(pts[2][i]) if len(pts) > 2 else None))
    return out


def _dispersed(key, scn: Scenario, cands: dict, reqs, n: int, start: int, confidence: float, allowed: float, chunk: int, margin_chunk: int,
               bins: int, scheduled: bool, progress, done: dict, on_unit, seeds_done: dict) -> DispersedReadiness:
    env = scn.envelope
    seeds = seed_indices(start + np.arange(n, dtype=np.int64), f"seeds {start} .. {start + n - 1}")
    rows, worst_at, todo = [], {}, [name for name in cands if f"dispersed/{name}" not in done]
    if todo:
        where = dispersed_points(env, key, seeds)
        fp = flight_points(scn.plant, *where, at_once=True)
        exp = experiment(scn)
        plants, Q = fp.arrays(exp.r.dtype)
        up, ua = factor_draws(scn.plant, scn.uncertainty, seed_keys(key, jnp.asarray(seeds)))
        factors = {"h_km": where[0], "mach": where[1], **({"alpha_deg": where[2]} if len(where) > 2 else {}), **factor_values(scn.plant, scn.uncertainty, up, ua)}
        at = [",".join(repr(float(c[i])) for c in where) for i in range(n)]
    for name, (law, params) in cands.items():
        if name not in todo:
            unit = done[f"dispersed/{name}"]
            rows.append(CandidateVerdicts.from_json(name, unit["verdicts"]))
            worst_at[name] = unit["worst_at"]
            continue
        ran, margins = seeds_done.get(f"dispersed/{name}"), None  # (k, per_seed, diverged): an interrupted run's first k seeds
        k = ran[0] if ran else 0
        try:
            if k < n:
                ran = join_seeds(ran, map_chunks(lambda pos, law=law, params=params: dispersed_metrics(
                    exp, law, params, plants, Q, key, jnp.asarray(seeds), pos, scheduled=scheduled), np.arange(k, n), chunk, mesh=seed_mesh(),
                    progress=None if progress is None else lambda d, t, k=k: progress(k + d, n)), n - k)
            if any(r.metric in PLANT_METRICS for r in reqs):
                margins = chunked_margins(n, n, lambda lo, hi, law=law, params=params: _paired(scn, law, params, fp, up, ua, lo, hi, scheduled),
                                          margin_chunk)
        except (Interrupted, KeyboardInterrupt) as err:  # the seeds finished so far go with it
            part = getattr(err, "partial", None)
            if isinstance(part, tuple) and part[1] is not None:  # map_chunks': (seeds done, their outputs)
                ran = join_seeds(ran, part[1], part[0])
            raise Interrupted(str(err) or "Ctrl-C", arrays={f"dispersed/{name}": ran} if ran and ran[0] else None) from None
        verdicts = judge(reqs, scn.command_labels, scn.horizon, ran[1], ran[2], margins, seeds, factors, confidence, allowed, bins)
        rows.append(CandidateVerdicts(name, law.name, _params_row(law, params), verdicts))
        worst_at[name] = {v.requirement: at[v.worst_seed - start] for v in verdicts}
        on_unit(f"dispersed/{name}", {"verdicts": rows[-1].to_json(), "worst_at": worst_at[name]})
    axes = [("h_km", env.h_km), ("mach", env.mach)] + ([("alpha_deg", env.alpha_deg)] if env.alpha_deg else [])
    box = ", ".join(f"{a} in [{lo:g}, {hi:g}]" for a, (lo, hi) in axes)
    return DispersedReadiness(n, int(start), seeds_needed(allowed, confidence), f"uniform over {box}", tuple(rows), worst_at)


def _paired(scn: Scenario, law, params, fp, up, ua, lo: int, hi: int, scheduled: bool) -> dict:
    """The margins of seeds ``lo .. hi - 1``, each its sampled plant at its own point closed with
    the controller designed there (the model there, a schedule read there)."""
    pts = jax.tree.map(lambda a: jnp.asarray(a[lo:hi]), fp.plants)
    plants = pts if up is None else jax.vmap(lambda p, u: plant_at(p, scn.uncertainty, u))(pts, jnp.asarray(up[lo:hi]))
    T, fixed = scn.T, scn.model()
    # vmap broadcasts what does not vary: the design point's model, fixed gains
    G, F = jax.vmap(lambda p: (lambda d: (d.G, d.F))(discretize(p, T) if scheduled else fixed))(pts)
    batched = jax.vmap(lambda q: point_params(law, params, q, T))(jnp.asarray(fp.Q[lo:hi]))
    return paired_margins(law, batched, G, F, T, plants, seed_lags(scn.actuator, scn.uncertainty, ua, lo, hi), width=law.width)


def _params_row(law, params) -> tuple:
    """A candidate's parameters as :class:`CandidateVerdicts` keeps them (none for a schedule: it has
    its own at each point)."""
    return () if isinstance(params, GainSchedule) else tuple((k, float(v)) for k, v in law.as_dict(params).items())


def envelope_readiness(
    key: jax.Array,
    scn: Scenario,
    candidates: dict | None = None,
    *,
    point_seeds: int | None = None,
    dispersed_seeds: int | None = None,
    start: int | None = None,
    confidence: float = DEFAULT_CONFIDENCE,
    allowed: float = DEFAULT_ALLOWED,
    claims: tuple[str, ...] = CLAIMS,
    requirements: tuple[Requirement, ...] | None = None,
    chunk: int | None = None,
    margin_chunk: int = MARGIN_CHUNK,
    bins: int = 4,
    progress=None,
    done: dict | None = None,
    on_unit=None,
    seeds_done: dict | None = None,
) -> EnvelopeReadiness:
    """Each candidate judged against each requirement over the scenario's ``[envelope]`` (module
    docstring: the two claims).

    Args:
        key: the root PRNG key (``jdsmc readiness`` passes ``scn.key()``); seed ``i`` uses ``fold_in(key, i)``.
        scn: a scenario with an ``[envelope]``.
        candidates: as :func:`tuning.readiness`; a :class:`jdsmc.sim.GainSchedule` is read at each
            point's (each seed's) Q.
        point_seeds: seeds per point (default: the fewest that can make the per-point claim at the
            adjusted confidence, :func:`point_confidence`).
        dispersed_seeds: seeds of the envelope as a distribution (default the fewest that can make
            that claim: 299 for 1 % at 95 %).
        start: the first seed (default ``[tuning] heldout_start``).
        confidence, allowed: the claims' confidence and allowed probability of violation.
        claims: which of :data:`CLAIMS` to make.
        requirements, chunk, margin_chunk, bins, progress: as :func:`tuning.readiness`.
        done: the units a resumed run finished with these settings, ``{"point/<i>": ..., "dispersed/<name>": ...}``
            as ``on_unit`` was given them: kept, not run again.
        on_unit: ``on_unit(key, value)`` after each point and each candidate's dispersed claim (a checkpoint;
            ``value`` is JSON).
        seeds_done: ``{"dispersed/<name>": (k, per_seed, diverged)}``: a dispersed claim's first ``k`` seeds, as an
            interrupted run's ``Interrupted.arrays`` gave them: only its other seeds are run.

    Returns:
        An :class:`EnvelopeReadiness`.

    Raises:
        ConfigError: no ``[envelope]``, or bad arguments (named). Interrupted: on Ctrl-C, with the
        finished points in ``partial`` and the interrupted dispersed claim's finished seeds in ``arrays``.
    """
    t0 = time.perf_counter()
    if scn.envelope is None:
        raise ConfigError(f"readiness over the envelope: scenario {scn.name!r} has no [envelope] table; add one (docs/readiness.md) or judge its"
                          " design point only")
    confidence, allowed = check_level("confidence", confidence), check_level("allowed", allowed)
    if not claims or any(c not in CLAIMS for c in claims):
        raise ConfigError(f"readiness over the envelope: claims = {list(claims)}: give one or both of {', '.join(CLAIMS)}")
    candidates = {"scenario": (scn.law, scn.params)} if candidates is None else candidates
    if not isinstance(candidates, dict) or not candidates:
        raise ConfigError("readiness: candidates must be a non-empty dict {name: params or (law, params)}")
    cands = {name: _candidate(scn.law, c, name) for name, c in candidates.items()}
    reqs = scn.requirements if requirements is None else tuple(requirements)
    start = scn.tuning.heldout_start if start is None else start
    chunk = scn.montecarlo.chunk if chunk is None else chunk
    scheduled = scn.envelope.scheduled_model
    grid = operating_points(scn.envelope) if "points" in claims else []
    conf_p = point_confidence(confidence, max(len(grid), 1))
    need_p = seeds_needed(allowed, conf_p)
    n_p = need_p if point_seeds is None else point_seeds
    n_d = seeds_needed(allowed, confidence) if dispersed_seeds is None else dispersed_seeds
    if "dispersed" in claims:
        check_monte_carlo(scn, n_d, start=start, chunk=chunk)
    done, on_unit = done or {}, on_unit or (lambda key, value: None)
    points: list[PointReadiness] = []
    try:
        for i, (kind, h, m, a) in enumerate(grid):
            if f"point/{i}" in done:
                points.append(PointReadiness.from_checkpoint(done[f"point/{i}"], reqs))
                continue
            at, Q = scenario_at(scn, h, m, a)
            cp = {name: (law, at_q(law, params, Q, scn.T)) for name, (law, params) in cands.items()}
            rep = readiness(key, at, cp, n_seeds=n_p, start=start, confidence=conf_p, allowed=allowed, requirements=reqs, chunk=chunk,
                            margin_chunk=margin_chunk, bins=bins, progress=progress)
            points.append(PointReadiness(h, m, a, Q, kind, rep))
            on_unit(f"point/{i}", points[-1].checkpoint())
        dispersed = None
        if "dispersed" in claims:
            dispersed = _dispersed(key, scn, cands, reqs, n_d, start, confidence, allowed, chunk, margin_chunk, bins, scheduled, progress, done,
                                   on_unit, seeds_done or {})
    except (Interrupted, KeyboardInterrupt) as err:
        # the seeds the interrupted dispersed claim had finished (a point is resumed whole: not its seeds)
        arrays = {k: v for k, v in (getattr(err, "arrays", None) or {}).items() if k.startswith("dispersed/")} or None
        kept = "".join(f"; its first {ran[0]} of {n_d} seeds kept" for ran in (arrays or {}).values())
        raise Interrupted(f"readiness over the envelope interrupted after {len(points)} of {len(grid)} point(s) ({str(err) or 'Ctrl-C'}){kept}",
                          partial={"points": [p.to_json() for p in points]}, arrays=arrays) from None
    return EnvelopeReadiness(scn.name, confidence, allowed, ADJUSTMENT, conf_p, n_p, need_p, bool(scheduled), tuple(cands), tuple(reqs),
                             tuple(points), dispersed, time.perf_counter() - t0)
