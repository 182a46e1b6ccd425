"""Gains scheduled on alpha (docs/missile.md): on the one design model, or where it is scheduled on alpha.

A :class:`jdsmc.sim.GainSchedule` in alpha, ``[tuning] schedule_knots`` knots equally spaced
over ``[tuning] schedule_alpha_deg``, read at every step at the measured alpha: on the scenario's
one design model (:func:`jdsmc.sim.alpha_coef`: the classic gain schedule, the same model
at every alpha), or, where the controller reads its design model at the measured (or commanded)
alpha (``[plant] design_model``), with that model at the same variable
(:func:`jdsmc.sim.model_coef`). It is tuned as the envelope tuner tunes a schedule in ``Q``
(:mod:`tuning.envelope`), on the scenario's own seeds:

1. **fixed gains**: the scenario's own tune (:func:`tuning.optimize.tune`: restarts, annealed
   width, the restart kept on the validation bank);
2. from the kept gains, at the final switching width, with the same budget each: **the fixed gains
   continued**, and **the schedule** started from the kept gains at every knot, on the same
   objective plus ``[tuning] schedule_smoothness`` x its roughness
   (:func:`jdsmc.sim.smoothness`). The reported fixed gains are the continued ones, so what
   the schedule buys over them is not just more steps of descent.

Both phase-2 objectives are the scenario's rollout cost of the schedule's (or the fixed gains')
runs on the training bank; margin goals and minimax are not built for a schedule and are refused.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jdsmc.analysis import linearize, stability_margins
from jdsmc.common import ConfigError, Result
from jdsmc.config import Scenario, TuningSpec
from jdsmc.plants import MEASURED_ALPHA, Plant, discretize
from jdsmc.sim import GainSchedule, alpha_knots, checked, schedule_at, schedule_json, smoothness
from tuning.checkpoint import checkpoint_meta, resumable
from tuning.envelope import describe_knots
from tuning.losses import margin_goal, scenario_loss
from tuning.objective import batch_cost, problem
from tuning.optimize import TuneResult, descend, tune
from tuning.params import tuning_bounds
from tuning.report import Cell, judge_cell
from tuning.step import make_step

__all__ = ["check_alpha_schedule", "AlphaScheduleResult", "AlphaReport", "AlphaRow", "KnotMargins", "tune_alpha_schedule", "alpha_schedule_report", "alpha_table",
           "schedule_variable", "schedule_loss", "knots_of"]


def schedule_variable(plant: Plant) -> str:
    """The variable a gain schedule on ``plant`` is read at: where its design model is read when that
    is scheduled (``alpha`` or ``alpha_command``), else the measured ``alpha``."""
    knots = plant.model_schedule()
    return MEASURED_ALPHA if knots is None else knots.column


def knots_of(spec: TuningSpec, K: int) -> np.ndarray:
    """``K`` knots (deg of alpha from the design point's trim) equally spaced over ``[tuning]
    schedule_alpha_deg`` (``spec``)."""
    lo, hi = spec.schedule_alpha_deg
    return alpha_knots(float(lo), float(hi), K)


def schedule_loss(variable: str, knots: np.ndarray, smooth_w: float, upper: dict):
    """``loss(z, law, exp, obj, key, seeds) -> (cost, terms)`` for :func:`tuning.step.make_step`:
    the rollout cost of the schedule whose flattened knots are ``z`` (K n_free,), plus
    ``smooth_w`` x its roughness (``terms["roughness"]``)."""
    K = len(knots)
    up = tuple(sorted(upper.items()))

    def loss(z, law, exp, obj, key, seeds):
        sched = GainSchedule(log_q=jnp.asarray(knots, z.dtype), z=z.reshape(K, -1), upper=up, variable=variable)
        cost, (_, terms, _) = batch_cost(exp, obj, law, sched, key, seeds)
        rough = smoothness(sched)
        return cost + smooth_w * rough, {**terms, "roughness": rough}

    return loss


@dataclasses.dataclass(frozen=True)
class AlphaScheduleResult(Result):
    """Phase 1's :class:`tuning.optimize.TuneResult` (``tuned``), the fixed gains continued
    (``fixed``), the schedule, each phase-2 history, and the cost (wall time, objective evaluations:
    phase 1's plus ``steps`` for each phase-2 row)."""

    tuned: TuneResult
    fixed: object
    schedule: GainSchedule
    continued_history: list[dict]
    schedule_history: list[dict]
    wall_s: float
    evaluations: int

    @property
    def fixed_history(self) -> list[dict]:
        """Phase 1's history (as :class:`tuning.envelope.EnvelopeTuneResult` names it)."""
        return self.tuned.history


def check_alpha_schedule(scn: Scenario) -> str:
    """Everything :func:`tune_alpha_schedule` checks before it compiles; the schedule's variable."""

    variable = schedule_variable(scn.plant)
    t = scn.tuning
    if scn.envelope is not None:
        raise ConfigError(f"tuning.schedule_knots = {t.schedule_knots}: {scn.name} tunes over its [envelope]; over the envelope, schedule on Q"
                          " with [envelope] knots")
    if t.aggregate == "worst":
        raise ConfigError("tuning.aggregate = 'worst' (minimax) is not built for a schedule in alpha; use 'mean' or 'cvar'")
    if margin_goal(scn.law, t) is not None:
        raise ConfigError("tuning.margin_gain_db / margin_phase_deg: a margin goal is not built for a schedule in alpha (its loop"
                          " changes with alpha); drop the goal, or tune fixed gains (schedule_knots = 1)")
    return variable


def tune_alpha_schedule(key, scn: Scenario, *, knots: int | None = None, steps: int | None = None, out: str | Path | None = None,
                        resume: bool = False, progress=None) -> AlphaScheduleResult:
    """Tune fixed gains, then the fixed gains continued and a ``knots``-knot schedule in the
    design model's alpha (default ``[tuning] schedule_knots``), on ``scn``'s training bank
    (module docstring). With ``out``, phase 1 checkpoints to ``checkpoint.npz``, phase 2 to
    ``checkpoint_<phase>.npz``; ``resume=True`` continues from them. ``progress(phase, step,
    steps, record)`` after each step, ``phase`` one of ``fixed``, ``fixed_continued``, ``schedule``."""
    variable = check_alpha_schedule(scn)
    t = scn.tuning
    K = t.schedule_knots if knots is None else knots
    if isinstance(K, bool) or not isinstance(K, int) or K < 2:
        raise ConfigError(f"schedule knots = {K!r}: a schedule in alpha needs >= 2 knots (1 is the fixed tune: tuning.tune)")
    steps = t.steps if steps is None else steps
    x = knots_of(scn.tuning, K)
    out = None if out is None else Path(out)
    t0 = time.perf_counter()
    report = (lambda name: None) if progress is None else (lambda name: lambda k, n, rec: progress(name, k, n, rec))
    res = tune(key, scn, steps=steps, out=out, resume=resume, progress=report("fixed"))

    final = problem(scn).replace(spec=dataclasses.replace(t, width_start=t.width_final, design_fraction=0.0))
    declared = scenario_loss(scn)
    law = scn.law
    upper = tuning_bounds(law, t.g_max)
    train = np.arange(t.train_seeds)

    def phase(name, xk, Z0):
        loss = schedule_loss(variable, xk, t.schedule_smoothness if len(xk) > 1 else 0.0, upper)
        ts = make_step(final, train, key, steps, loss=loss, describe=describe_knots(law, scn.T, xk, upper), objective=declared)
        meta = {**checkpoint_meta(key, scn, steps, t.train_seeds, scn.params), "phase": name, "knots": [float(v) for v in xk], "variable": variable,
                "smoothness": t.schedule_smoothness,
                "from": [float(v) for v in np.asarray(Z0).reshape(-1)]}
        ckpt = None if out is None else out / f"checkpoint_{name}.npz"
        again = resume and resumable(ckpt) is not None  # a phase an interruption never reached starts afresh
        Z, _, hist, _, _ = descend(ts, jnp.asarray(Z0), steps, final.spec, ckpt=ckpt, meta=meta, resume=again, progress=report(name))
        return np.asarray(Z[0]), list(hist)

    z0 = np.asarray(res.z)
    zc, hist_c = phase("fixed_continued", x[:1], z0[None])
    zs, hist_s = phase("schedule", x, np.tile(z0, K)[None])
    return AlphaScheduleResult(
        tuned=res,
        fixed=law.params_type(**law.as_dict(law.from_unconstrained(jnp.asarray(zc), scn.T, upper))),
        schedule=GainSchedule(log_q=jnp.asarray(x), z=jnp.asarray(zs).reshape(K, -1), upper=tuple(sorted(upper.items())), variable=variable),
        continued_history=hist_c,
        schedule_history=hist_s,
        wall_s=time.perf_counter() - t0,
        evaluations=res.evaluations + 2 * steps,
    )



@dataclasses.dataclass(frozen=True)
class KnotMargins(Result):
    """A candidate's margins at alpha knots (docs/model.md §14): at each, the loop frozen at that
    knot's trim: the plant's short period there, the controller's design model (read there where
    it is scheduled, else its one model) and the gains read there (fixed gains: the same ones).
    ``gain_db``: the smaller of the upward and downward gain margins; ``meets_mil``: 6 dB / 45 deg."""

    alpha_deg: list
    stable: list
    disk_alpha: list
    gain_db: list
    phase_deg: list
    meets_mil: list


@dataclasses.dataclass(frozen=True)
class AlphaRow(Result):
    """One candidate: its law, gains (a schedule: its file form, :func:`jdsmc.sim.schedule_json`),
    the held-out ``sign`` cell and the margins at the schedule's knots."""

    law: str
    gains: dict
    heldout_sign: Cell
    margins: KnotMargins


@dataclasses.dataclass(frozen=True)
class AlphaReport(Result):
    """:func:`alpha_schedule_report`'s result: the held-out bank ``[first, last]``, the variable,
    and ``rows`` ``{name: AlphaRow}``."""

    heldout: list
    variable: str
    rows: dict


def _trims(plant: Plant):
    """``plant`` trimmed along alpha (:class:`jdsmc.plants.ModelKnots`): the scheduled design
    model's knots, or for a fixed one the knots it would have (a plant with ``design_model``);
    ``None`` for a plant without trims in alpha."""
    knots = plant.model_schedule()
    if knots is None and hasattr(plant, "design_model"):
        knots = plant.replace(design_model=MEASURED_ALPHA).model_schedule()
    return knots


def _knot_margins(scn: Scenario, law, params, x) -> KnotMargins:
    """The frozen loops at the alpha knots ``x``: the plant's short period trimmed there, the
    controller's model there (a scheduled design model) or its one model, the gains read there."""

    trims = _trims(scn.plant)
    scheduled = scn.plant.model_schedule() is not None
    rows = {k: [] for k in ("alpha_deg", "stable", "disk_alpha", "gain_db", "phase_deg", "meets_mil")}
    for a in x:
        if trims is None:  # no trims in alpha: the design point's loop at every knot
            plant, v = scn.plant, float(a)
        else:
            vals = np.asarray(trims.values, float)
            i = int(np.argmin(np.abs(vals - a)))  # the trim at (or nearest) the knot
            plant, v = trims.plants[i], float(vals[i])
        model = discretize(plant, scn.T) if scheduled else scn.model()
        p = schedule_at(law, params, v, scn.T) if isinstance(params, GainSchedule) else params
        m = stability_margins(linearize(*checked(law, p, model), model, plant, width=scn.law.width))
        gm = [abs(g) for g in (m.gain_db_upper, m.gain_db_lower) if g is not None]
        rows["alpha_deg"].append(v + float(getattr(getattr(scn.plant, "trim", None), "alpha", 0.0)))
        rows["stable"].append(bool(m.stable))
        rows["disk_alpha"].append(float(m.disk_alpha) if m.stable else 0.0)
        rows["gain_db"].append((min(gm) if gm else None) if m.stable else None)
        rows["phase_deg"].append(None if (m.phase_deg is None or not m.stable) else float(m.phase_deg))
        rows["meets_mil"].append(bool(m.meets()))
    return KnotMargins(**rows)


def alpha_schedule_report(key, scn: Scenario, candidates: dict, *, knots=None) -> AlphaReport:
    """Each candidate (fixed parameters of the scenario's law, or a schedule in its design model's
    variable) judged with ``sign`` on the held-out bank (:func:`tuning.report.judge_cell`: the
    tuning cost, divergences, every metric per command), and its design-loop margins at the alpha
    ``knots`` (default: the first schedule's knots, else 5 over the model's range)."""
    variable = schedule_variable(scn.plant)
    t = scn.tuning
    seeds = t.heldout_start + np.arange(t.heldout_seeds)
    law = scn.law
    sign = law.replace(switching="sign", width=t.width_final)
    if knots is None:
        sched = next((c for c in candidates.values() if isinstance(c, GainSchedule)), None)
        knots = knots_of(scn.tuning, 5) if sched is None else np.asarray(sched.log_q, float)
    rows = {}
    for name, p in candidates.items():
        gains = schedule_json(law, p, scn.T) if isinstance(p, GainSchedule) else law.as_dict(p)
        rows[name] = AlphaRow(law=law.name, gains=gains, heldout_sign=judge_cell(key, scn, sign, p, seeds, heldout=True, wide_lag=False),
                              margins=_knot_margins(scn, law, p, knots))
    return AlphaReport(heldout=[int(seeds[0]), int(seeds[-1])], variable=variable, rows=rows)


def alpha_table(report: AlphaReport) -> str:
    """The report as a fixed-width text table: per candidate the held-out cost, IAE and TV(u)/s per
    command, divergences and the smallest disk margin over the knots."""
    rows = report.rows
    first = next(iter(rows.values()))
    cmds = list(first.heldout_sign.metrics)
    head = f"{'candidate':16s} {'cost sign':>9s} | " + " ".join(f"{'IAE ' + c:>10s}" for c in cmds) + " | " \
        + " ".join(f"{'TV/s ' + c:>11s}" for c in cmds) + f" | {'div':>4s} {'min disk':>8s}"
    lines = [head]
    for name, r in rows.items():
        c = r.heldout_sign
        disk = min(r.margins.disk_alpha) if all(r.margins.stable) else float("nan")
        lines.append(f"{name:16s} {c.cost:9.4f} | " + " ".join(f"{c.metrics[k]['iae']:10.4f}" for k in cmds) + " | "
                     + " ".join(f"{c.metrics[k]['tv_u_per_s']:11.2f}" for k in cmds) + f" | {c.n_diverged:4d} {disk:8.3f}")
    return "\n".join(lines)
