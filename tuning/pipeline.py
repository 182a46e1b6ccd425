"""The tune pipeline behind ``jdsmc tune``, callable from a script: tune, run the baselines at the
same budget, judge every candidate on the held-out seeds (with margins), and for minimax the
searched worst case; :meth:`TuneRun.gains_json` is what ``jdsmc tune`` writes as ``gains.json``."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import tuning.alpha_schedule as ta
import tuning.envelope as te
from jdsmc.common import ConfigError, Result, beside
from jdsmc.config import Scenario, gains_header
from jdsmc.plants import has_lag_model
from jdsmc.sim import schedule_json
from tuning.baselines import cma_es, random_search
from tuning.optimize import TuneInterrupted, TuneResult, tune
from tuning.report import candidate, heldout_report, reference_candidates
from tuning.worst import worst_case

__all__ = ["EnvelopeTuneRun", "tune_envelope_and_judge", "AlphaTuneRun", "tune_alpha_and_judge", "TuneRun", "tune_and_judge"]


@dataclasses.dataclass(frozen=True)
class TuneRun(Result):
    """One run of the pipeline; it reads as its ``gains.json`` (:meth:`gains_json`, :meth:`to_json`).

    Attributes:
        scenario: the scenario tuned (its ``params`` the start).
        result: the tuner's :class:`tuning.TuneResult`.
        candidates: ``{name: params or (law, params)}``: ``tuned``, ``paper``, ``traditional`` and
            the baselines run (``random_search``, ``cma_es``).
        report: :func:`tuning.heldout_report`'s dictionary (``worst_case`` added per candidate for minimax).
        tune_s: seconds spent in :func:`tuning.tune`; ``wall_s``: the whole pipeline.
        notes: what was skipped and why (e.g. CMA-ES without its package).
    """

    scenario: Scenario
    result: TuneResult
    candidates: dict
    report: dict
    tune_s: float
    wall_s: float
    notes: tuple[str, ...] = ()

    def _items(self):
        return iter(self.gains_json().items())

    def gains_json(self) -> dict:
        """The ``gains.json`` of ``jdsmc tune`` (keys of docs/design.md)."""
        scn, res, law = self.scenario, self.result, self.scenario.law

        def as_dict(cand) -> dict:
            law_c, params = candidate(scn.law, cand)
            return law_c.as_dict(params)

        return {
            **gains_header(scn, law, res.params),
            "paper": as_dict(self.candidates["paper"]),
            "traditional": as_dict(self.candidates["traditional"]),
            "baselines": {k: as_dict(v) for k, v in self.candidates.items() if k in ("random_search", "cma_es")},
            "budget_evaluations": res.evaluations,
            "steps": res.steps,
            "restarts": res.restarts,
            "screened_candidates": res.screened,
            "tune_wall_s": self.tune_s,
            "compile_s": res.compile_s,
            "wall_s": self.wall_s,
            "report": self.report,
        }


def tune_and_judge(
    key,
    scn: Scenario,
    *,
    steps: int | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    progress: Callable | None = None,
    baselines: bool = True,
    lag_margin: bool = True,
) -> TuneRun:
    """Tune ``scn`` (:func:`tuning.tune`, checkpointing into ``out``), then judge the result.

    The paper's rows (:func:`tuning.reference_candidates`) do not depend on the tune: they are judged
    on a second thread while it runs (:func:`jdsmc.common.beside`), with a sequential run's numbers.

    Args:
        key: the PRNG key of every draw (the CLI passes ``scn.key([tuning] seed)``).
        scn: the scenario; its ``params`` are the start, its ``[tuning]`` the problem.
        steps: optimiser steps (default ``[tuning] steps``).
        out: directory for ``checkpoint.npz`` (``None``: no checkpoint); ``resume`` continues from it.
        progress: ``progress(step, steps, record)`` after each step.
        baselines: also run random search and CMA-ES at the tuner's evaluation budget.
        lag_margin: the lag margin of each candidate in the held-out report.

    Returns:
        A :class:`TuneRun`; for a scenario with an ``[envelope]`` table, the
        :class:`EnvelopeTuneRun` of :func:`tune_envelope_and_judge` (fixed gains and a schedule,
        judged on held-out points; ``baselines`` and ``lag_margin`` do not apply there); with
        ``[tuning] schedule_knots > 1``, the :class:`AlphaTuneRun` of :func:`tune_alpha_and_judge`.
    """
    if scn.envelope is not None:
        return tune_envelope_and_judge(key, scn, steps=steps, out=out, resume=resume, progress=progress)
    if scn.tuning.schedule_knots > 1:
        return tune_alpha_and_judge(key, scn, steps=steps, out=out, resume=resume, progress=progress)
    t0 = time.perf_counter()
    refs = reference_candidates(scn)
    # the paper's rows do not depend on the tune: judged on a second core while it runs (the same bits)
    with beside(lambda check: heldout_report(key, scn, refs, lag_margin=lag_margin, between=check)) as judging_refs:
        res = tune(key, scn, steps=steps, out=out, resume=resume, progress=progress)
        tune_s = time.perf_counter() - t0
        cands = {"tuned": res.params, **refs}
        notes = []
        if baselines:  # they get what the restarts (and their scoring) used
            split = {"design_budget": res.design_evaluations}  # the tuner's split of its budget (tuning.baselines)
            cands["random_search"] = random_search(key, scn, res.evaluations, **split).params
            try:
                cands["cma_es"] = cma_es(key, scn, res.evaluations, **split).params
            except ConfigError as err:
                notes.append(f"{err}; CMA-ES skipped")
        if lag_margin and not has_lag_model(scn.plant, scn.T):
            notes.append(f"plant kind {type(scn.plant).kind!r} has no actuator lag model (its truth refuses lag_tau): the report has no lag margin")
        own = heldout_report(key, scn, {k: v for k, v in cands.items() if k not in refs}, lag_margin=lag_margin)
        rows = {**own.candidates, **judging_refs.result().candidates}
    report = own.replace(candidates={name: rows[name] for name in cands})
    if scn.tuning.aggregate == "worst":  # minimax: judge by the searched worst case too, beside the held-out mean
        judged = dict(report.candidates)
        for name in ("tuned", "paper"):
            law_c, params_c = candidate(scn.law, cands[name])
            w = worst_case(key, scn, params_c, law=law_c)
            judged[name] = judged[name].replace(worst_case={k: w[k] for k in ("worst", "uncertainty_set", "random_parts", "evaluations")})
        report = report.replace(candidates=judged)
    return TuneRun(scn, res, cands, report, tune_s, time.perf_counter() - t0, tuple(notes))


@dataclasses.dataclass(frozen=True)
class EnvelopeTuneRun(Result):
    """What :func:`tune_envelope_and_judge` produced: the envelope tune (fixed gains and a
    schedule), the candidates judged, the envelope report and the time it took.

    Attributes:
        scenario: the scenario tuned (with an ``[envelope]`` table).
        result: :func:`tuning.envelope.tune_envelope`'s :class:`~tuning.envelope.EnvelopeTuneResult`.
        candidates: ``{"paper", "fixed", "schedule"}``.
        report: :func:`tuning.envelope.envelope_report`'s result.
        tune_s: seconds spent tuning; ``wall_s``: the whole pipeline.
    """

    scenario: Scenario
    result: object
    candidates: dict
    report: object
    tune_s: float
    wall_s: float

    def history(self) -> list[dict]:
        """One row per step of every phase (``phase``: fixed, fixed_continued, schedule)."""
        res = self.result
        return [{"phase": name, **h} for name, hs in (("fixed", res.fixed_history), ("fixed_continued", res.continued_history),
                                                      ("schedule", res.schedule_history)) for h in hs]

    def _items(self):
        return iter(self.gains_json().items())

    def gains_json(self) -> dict:
        """The ``gains.json`` of an envelope tune (keys of docs/design.md): ``tuned`` holds the fixed
        gains, ``schedule`` the schedule (:func:`jdsmc.sim.schedule_json`)."""

        scn, res, law = self.scenario, self.result, self.scenario.law
        env = scn.envelope
        return {
            **gains_header(scn, law, res.fixed), "schedule": schedule_json(law, res.schedule, scn.T),
            "paper": law.as_dict(scn.params), "envelope": {"h_km": list(env.h_km), "mach": list(env.mach), "grid": list(env.grid),
                                                           "scheduled_model": env.scheduled_model, "knots": res.schedule.knots,
                                                           "smoothness": env.smoothness,
                                                           **({} if env.alpha_deg is None else {"alpha_deg": list(env.alpha_deg)})},
            "restarts": res.restarts, "evaluations": res.evaluations, "tune_wall_s": self.tune_s, "compile_s": res.compile_s,
            "wall_s": self.wall_s, "report": self.report,
        }


def tune_envelope_and_judge(key, scn: Scenario, *, steps: int | None = None, out: str | Path | None = None, resume: bool = False,
                            progress: Callable | None = None) -> EnvelopeTuneRun:
    """Tune fixed gains and a schedule over ``scn``'s envelope (:func:`tuning.envelope.tune_envelope`,
    checkpointing each phase into ``out``), then judge them and the paper's gains on the held-out
    points (:func:`tuning.envelope.envelope_report`): what ``jdsmc tune`` runs for a scenario with
    an ``[envelope]`` table (:func:`tune_and_judge` otherwise).

    ``progress(step, steps, record)`` after each step of each phase, ``record["phase"]`` naming it.

    Raises:
        TuneInterrupted: on Ctrl-C while tuning (checkpointed) or while judging (the phases are done
            and checkpointed, so a resume goes straight to the judging).
    """

    return EnvelopeTuneRun(scn, *_phases_and_judge(key, scn, te.tune_envelope, te.envelope_report, "the held-out points", steps=steps, out=out,
                                                   resume=resume, progress=progress))


def _phases_and_judge(key, scn: Scenario, tuner, judge, where: str, *, steps, out, resume, progress):
    """A phased tune (``tuner``: fixed gains, then the fixed gains continued and a schedule) and
    its judging of the paper's gains, the fixed gains and the schedule (``judge``):
    ``(result, candidates, report, tune_s, wall_s)``."""

    t0 = time.perf_counter()
    each = None if progress is None else (lambda phase, k, n, rec: progress(k, n, {**rec, "phase": phase}))
    res = tuner(key, scn, steps=steps, out=out, resume=resume, progress=each)
    tune_s = time.perf_counter() - t0
    cands = {"paper": scn.params, "fixed": res.fixed, "schedule": res.schedule}
    try:
        report = judge(key, scn, cands)
    except KeyboardInterrupt as err:
        raise TuneInterrupted(f"interrupted while judging on {where} ({str(err) or 'Ctrl-C'}); the tune's phases are done and checkpointed") from None
    return res, cands, report, tune_s, time.perf_counter() - t0


@dataclasses.dataclass(frozen=True)
class AlphaTuneRun(EnvelopeTuneRun):
    """A tune of gains scheduled on alpha (:func:`tuning.alpha_schedule.tune_alpha_schedule`) and
    its judging (:func:`tuning.alpha_schedule.alpha_schedule_report`), with the fields and history
    of :class:`EnvelopeTuneRun`: ``candidates`` ``paper``, ``fixed`` (the fixed gains continued) and
    ``schedule``."""

    def gains_json(self) -> dict:
        """``gains.json``: ``tuned`` holds the fixed gains (continued), ``schedule`` the schedule in
        alpha (:func:`jdsmc.sim.schedule_json`), ``alpha_schedule`` how it was made."""

        scn, res, law = self.scenario, self.result, self.scenario.law
        return {
            **gains_header(scn, law, res.fixed), "schedule": schedule_json(law, res.schedule, scn.T), "paper": law.as_dict(scn.params),
            "alpha_schedule": {"variable": res.schedule.variable, "knots": res.schedule.knots, "smoothness": scn.tuning.schedule_smoothness,
                               "phase1_gains": law.as_dict(res.tuned.params)},
            "restarts": res.tuned.restarts, "evaluations": res.evaluations, "tune_wall_s": self.tune_s, "compile_s": res.tuned.compile_s,
            "wall_s": self.wall_s, "report": self.report,
        }


def tune_alpha_and_judge(key, scn: Scenario, *, steps: int | None = None, out: str | Path | None = None, resume: bool = False,
                         progress: Callable | None = None) -> AlphaTuneRun:
    """Tune fixed gains, the fixed gains continued and a schedule in the design model's alpha
    (``[tuning] schedule_knots`` knots; checkpointing each phase into ``out``), then judge them and
    the paper's gains on the held-out seeds with ``sign``: what ``jdsmc tune`` runs for such a
    scenario. ``progress(step, steps, record)`` after each step, ``record["phase"]`` naming it.

    Raises:
        TuneInterrupted: on Ctrl-C while tuning (checkpointed) or while judging.
    """

    return AlphaTuneRun(scn, *_phases_and_judge(key, scn, ta.tune_alpha_schedule, ta.alpha_schedule_report, "the held-out seeds", steps=steps,
                                                out=out, resume=resume, progress=progress))
