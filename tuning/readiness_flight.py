"""Readiness along the flight (docs/readiness.md): for a scenario whose plant moves through its
flight conditions during a run (a ``[glide]`` line, or the missile coasting in ``missile-flight``),
each requirement judged over the whole flight and in each of ``K`` equal time segments of it.

Every seed flies the moving plant (:func:`jdsmc.analysis.segment_runs`: its own disturbance, noise,
sampled plant and actuator) and is one Bernoulli trial per requirement and segment, judged with the
same statistics as the design point (:func:`tuning.readiness.judge`). Per segment, the requirements
whose metric has a windowed form (:data:`PER_SEGMENT`): the peak and the rate of ``u``, its total
variation per second, the steady rms error (in the segments that reach the steady window), and
divergence (diverged by the segment's end). The step-response requirements (overshoot, settling)
are judged over the whole flight only; the margins of the sampled plants are the design point's
(a frozen-plant property; they are not recomputed along the flight).
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

from jdsmc.analysis import glide_path, moves, seed_indices, seed_keys, segment_runs
from jdsmc.common import ConfigError, Interrupted, Result, check_level, seeds_needed
from jdsmc.config import PLANT_METRICS, Requirement, Scenario
from jdsmc.sim import segment_starts, steady_counts
from tuning.readiness import DEFAULT_ALLOWED, DEFAULT_CONFIDENCE, CandidateVerdicts, factor_draws, factor_values, judge
from tuning.readiness_envelope import _candidate, _params_row

__all__ = ["FlightReadiness", "SegmentReadiness", "flight_readiness", "check_segments", "PER_SEGMENT", "DEFAULT_SEGMENTS"]

#: The requirement metrics judged in each segment (the others over the whole flight, or at the design point).
PER_SEGMENT = ("peak_u", "peak_rate", "tv_u_per_s", "steady_rms_error", "divergence")
#: Segments of a flight by default (``jdsmc readiness --segments``).
DEFAULT_SEGMENTS = 3


def check_segments(scn: Scenario, segments: int) -> int:
    """``segments`` checked for ``scn`` (named error): ``1 .. N`` on a scenario whose plant moves."""
    if not moves(scn):
        raise ConfigError(f"--segments: scenario {scn.name!r} flies one flight condition (no [glide] line, and its truth does not fly by itself):"
                          " a segment would differ from the run only in its time window; drop --segments (or give 0), or add [glide] start/end")
    if isinstance(segments, bool) or not isinstance(segments, int) or not 1 <= segments <= scn.N:
        raise ConfigError(f"--segments {segments!r}: must be an integer in 1 .. {scn.N} (the run's samples), or 0 for none")
    return segments


@dataclasses.dataclass(frozen=True)
class SegmentReadiness:
    """One time segment ``[t0, t1)`` s of the flight, where the nominal flight is at its ends
    (``h_km``, ``mach``: first and last sample), the requirements judged there, and each candidate's
    verdicts on them."""

    t: tuple[float, float]
    h_km: tuple[float, float]
    mach: tuple[float, float]
    requirements: tuple[str, ...]
    candidates: tuple[CandidateVerdicts, ...]

    def candidate(self, name: str) -> CandidateVerdicts:
        return next(c for c in self.candidates if c.name == name)

    def to_json(self) -> dict:
        return {"t": list(self.t), "h_km": list(self.h_km), "mach": list(self.mach), "requirements": list(self.requirements),
                "rows": {c.name: {v.requirement: v.to_json() for v in c.verdicts} for c in self.candidates},
                "passes": {c.name: c.passes for c in self.candidates}}


@dataclasses.dataclass(frozen=True)
class FlightReadiness(Result):
    """:func:`flight_readiness`'s result; ``to_json()`` is ``readiness.json``'s ``flight``."""

    scenario: str
    flight: str  # "glide": the [glide] line; "own": the truth's own flight
    confidence: float
    allowed: float
    n_seeds: int
    start: int
    seeds_needed: int
    candidates: tuple[str, ...]
    whole: tuple[CandidateVerdicts, ...]  # over the whole flight: every requirement but the margins
    segments: tuple[SegmentReadiness, ...]
    design_point_only: tuple[str, ...]  # the margins' requirements: judged at the design point
    wall_s: float

    def candidate(self, name: str) -> CandidateVerdicts:
        """Candidate ``name``'s verdicts over the whole flight."""
        return next(c for c in self.whole if c.name == name)

    def failing_segments(self, name: str) -> list[int]:
        """The segments (indices) where candidate ``name`` fails a requirement."""
        return [j for j, s in enumerate(self.segments) if not s.candidate(name).passes]

    def to_json(self) -> dict:
        return {"flight": self.flight, "confidence": self.confidence, "allowed": self.allowed, "n_seeds": self.n_seeds, "start": self.start,
                "seeds_needed": self.seeds_needed, "candidates": list(self.candidates),
                "rows": {c.name: {v.requirement: v.to_json() for v in c.verdicts} for c in self.whole},
                "passes": {c.name: c.passes for c in self.whole}, "segments": [s.to_json() for s in self.segments],
                "design_point_only": list(self.design_point_only), "wall_s": self.wall_s}


def flight_readiness(
    key: jax.Array,
    scn: Scenario,
    candidates: dict | None = None,
    *,
    segments: int = DEFAULT_SEGMENTS,
    n_seeds: int | None = None,
    start: int | None = None,
    confidence: float = DEFAULT_CONFIDENCE,
    allowed: float = DEFAULT_ALLOWED,
    requirements: tuple[Requirement, ...] | None = None,
    chunk: int | None = None,
    bins: int = 4,
    progress=None,
    done: dict | None = None,
    on_unit=None,
) -> FlightReadiness:
    """Each candidate judged against each requirement along the scenario's flight (module docstring).

    Args:
        key: the root PRNG key (``jdsmc readiness`` passes ``scn.key()``); seed ``i`` uses ``fold_in(key, i)``.
        scn: a scenario whose plant moves (:func:`jdsmc.analysis.moves`).
        candidates: as :func:`tuning.readiness`; a :class:`jdsmc.sim.GainSchedule` is read along the flight.
        segments: equal time segments of the run, ``1 .. N``.
        n_seeds, start, confidence, allowed, requirements, chunk, bins, progress: as :func:`tuning.readiness`.
        done: ``{"flight/<name>": ...}`` as ``on_unit`` was given them (a resumed run's): kept, not run again.
        on_unit: ``on_unit(key, value)`` after each candidate (a checkpoint; ``value`` is JSON).

    Returns:
        A :class:`FlightReadiness`.

    Raises:
        ConfigError: a scenario whose plant does not move, or bad arguments (named). Interrupted: on
        Ctrl-C, with the finished candidates in ``partial``.
    """
    t0 = time.perf_counter()
    segments = check_segments(scn, segments)
    confidence, allowed = check_level("confidence", confidence), check_level("allowed", allowed)
    candidates = {"scenario": (scn.law, scn.params)} if candidates is None else candidates
    if not isinstance(candidates, dict) or not candidates:
        raise ConfigError("readiness: candidates must be a non-empty dict {name: params or (law, params)}")
    cands = {name: _candidate(scn, c, name) for name, c in candidates.items()}
    reqs = scn.requirements if requirements is None else tuple(requirements)
    run_reqs = tuple(r for r in reqs if r.metric not in PLANT_METRICS)
    need = seeds_needed(allowed, confidence)
    n = need if n_seeds is None else n_seeds
    start = scn.tuning.heldout_start if start is None else start
    chunk = scn.montecarlo.chunk if chunk is None else chunk
    seeds = seed_indices(start + np.arange(n, dtype=np.int64), f"seeds {start} .. {start + n - 1}")
    factors = factor_values(scn.plant, scn.uncertainty, *factor_draws(scn.plant, scn.uncertainty, seed_keys(key, jax.numpy.asarray(seeds))))
    cuts = segment_starts(scn.N, segments)
    steady = np.asarray(steady_counts(scn.N, segments, scn.T, scn.steady_start))
    per_seg = [tuple(r for r in run_reqs if r.metric in PER_SEGMENT and (r.metric != "steady_rms_error" or steady[j] > 0)) for j in range(segments)]
    done, on_unit = done or {}, on_unit or (lambda key, value: None)
    whole, seg_rows = [], [[] for _ in range(segments)]
    for name, (law, params) in cands.items():
        unit = done.get(f"flight/{name}")
        if unit is None:
            try:
                runs = segment_runs(key, scn, params, n, law=law, segments=segments, start=start, chunk=chunk, progress=progress)
            except (Interrupted, KeyboardInterrupt) as err:
                raise Interrupted(f"readiness along the flight interrupted in candidate {name!r} ({str(err) or 'Ctrl-C'});"
                                  f" {len(whole)} candidate(s) finished", partial={"finished": [c.name for c in whole]}) from None
            row = lambda vs, name=name, law=law, params=params: CandidateVerdicts(name, law.name, _params_row(law, params), vs)  # noqa: E731
            verdicts = [row(judge(run_reqs, scn.command_labels, scn.horizon, runs.metrics, runs.diverged, None, seeds, factors, confidence, allowed, bins))]
            for j in range(segments):
                per_seed = {k: v[:, :, j] for k, v in runs.segments.items() if k != "diverged"}
                verdicts.append(row(judge(per_seg[j], scn.command_labels, scn.horizon, per_seed, runs.segments["diverged"][:, :, j], None, seeds, factors, confidence,
                                          allowed, bins)))
            unit = {"whole": verdicts[0].to_json(), "segments": [v.to_json() for v in verdicts[1:]]}
            on_unit(f"flight/{name}", unit)
        whole.append(CandidateVerdicts.from_json(name, unit["whole"]))
        for j, d in enumerate(unit["segments"]):
            seg_rows[j].append(CandidateVerdicts.from_json(name, d))
    path = glide_path(scn)  # the nominal flight (the path every seed's flight condition follows, or the open-loop coast)
    ends = lambda v, j: (float(v[cuts[j]]), float(v[cuts[j + 1] - 1]))  # noqa: E731
    segs = tuple(SegmentReadiness((float(cuts[j] * scn.T), float(cuts[j + 1] * scn.T)), ends(path.h, j), ends(path.M, j),
                                  tuple(r.name for r in per_seg[j]), tuple(seg_rows[j])) for j in range(segments))
    return FlightReadiness(scn.name, "glide" if scn.glide is not None else "own", confidence, allowed, n, int(start), need, tuple(cands),
                           tuple(whole), segs, tuple(r.name for r in reqs if r.metric in PLANT_METRICS), time.perf_counter() - t0)
