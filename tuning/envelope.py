r"""Tuning over the flight envelope (docs/model.md §11): fixed gains, then a gain schedule in ``log Q``.

The training objective is the scenario's docs/model.md §9 cost of every (training point, training seed)
pair, aggregated over all of them by the scenario's rule (CVaR by default): the training points
are the ``[envelope]`` grid, every point sees the same seeds (common random numbers), and the
controller's model at a point is the nominal plant there (or the scenario's, ``scheduled_model =
false``). Two phases share the optimiser loop of :mod:`tuning.optimize` (checkpointed, resumable):

1. **fixed gains** (one set everywhere): the scenario's parameters plus ``restarts - 1`` random
   starts (the best of ``restart_pool`` scored candidates), all tuned at once; the one kept is the
   best with ``sign`` on the validation seeds at the training points;
2. from the kept fixed gains, at the final switching width (phase 1 annealed it), with the same
   budget each: **the fixed gains continued** (``K = 1``), and **the schedule**: ``K`` knots
   (:mod:`jdsmc.sim`) started from the kept gains at every knot, tuned on the same objective
   plus ``smoothness`` x the schedule's roughness. The reported fixed gains are the continued ones,
   so the schedule's advantage is not just more steps of descent.

Whether the schedule's training advantage carries to points it never saw is what
:func:`envelope_report` measures: every candidate (the paper's gains, the fixed gains, the
schedule) on the held-out points x held-out seeds with ``sign``, under the scheduled and the fixed model.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis import (
    experiment,
    heldout_points,
    point_params,
    point_plants,
    seed_indices,
    seed_keys,
    training_points,
)
from jdsmc.common import ConfigError, Result, hot, map_chunks, optional
from jdsmc.config import EnvelopeSpec, Scenario
from jdsmc.laws import Law
from jdsmc.plants import FlightPoints, Plant, flight_points
from jdsmc.sim import GainSchedule, log_q_knots, schedule_json, smoothness
from tuning.checkpoint import checkpoint_meta, resumable
from tuning.losses import scenario_loss
from tuning.margins import envelope_margins
from tuning.objective import aggregate, aggregate_np, objective, problem, seed_costs, tuning_law
from tuning.optimize import NoBoundedRunError, check_tune, descend
from tuning.params import tuning_bounds
from tuning.restarts import restart_starts
from tuning.step import make_step

__all__ = ["EnvelopeReport", "EnvelopeRow", "EnvelopeMargins", "WorstOperatingPoint", "HeldoutPoints", "envelope_table", "EnvelopeTuneResult", "tune_envelope", "envelope_costs", "envelope_report", "q_range", "Points"]


#: The operating points of an envelope tune (:class:`jdsmc.plants.FlightPoints`).
Points = FlightPoints


def q_range(env: EnvelopeSpec, plant: Plant) -> tuple[float, float]:
    """The dynamic pressure of ``plant`` over the ``[envelope]`` box ``env``: its extremes over the
    box's corners (Q grows with M and falls with h, for every plant's air data)."""
    alpha = None if env.alpha_deg is None else [env.alpha_deg[0]] * 4  # Q does not depend on alpha*
    corners = flight_points(plant, [env.h_km[0], env.h_km[0], env.h_km[1], env.h_km[1]], [env.mach[0], env.mach[1], env.mach[0], env.mach[1]], alpha)
    return float(corners.Q.min()), float(corners.Q.max())


def _require_envelope(scn: Scenario) -> None:
    if scn.envelope is None:
        raise ConfigError(f"scenario {scn.name} has no [envelope] table; use --scenario envelope, or add [envelope] to it")


def envelope_loss(T: float, pts: Points, log_q: np.ndarray, scheduled: bool, smooth_w: float, upper: dict):
    """``loss(z, law, exp, obj, key, seeds) -> (cost, terms)`` over the points x seeds, for
    :func:`tuning.step.make_step`; ``z`` is the schedule's knots flattened (K n_free,)."""
    K = len(log_q)
    up = tuple(sorted(upper.items()))

    def loss(z, law, exp, obj, key, seeds):
        sched = GainSchedule(log_q=jnp.asarray(log_q, z.dtype), z=z.reshape(K, -1), upper=up)
        keys = seed_keys(key, seeds)

        def point(plant, Q):
            e = point_plants(exp, plant, scheduled)
            per_seed, terms, _ = seed_costs(e, obj, law, point_params(law, sched, Q, T), keys)
            return per_seed, terms

        per, terms = jax.vmap(point)(*pts.arrays(z.dtype))  # (P, S), each term (P,)
        cost = aggregate(per.reshape(-1), obj) + smooth_w * smoothness(sched)
        return cost, {k: (jnp.sum(v) if k == "diverged" else jnp.mean(v)) for k, v in terms.items()}

    return loss


@hot
def _costs(exp, obj, law: Law, params, pts, seeds, key, scheduled):  # scheduled traced: one program for both models
    keys = seed_keys(key, seeds)

    def point(plant, Q):
        e = point_plants(exp, plant, scheduled)
        per_seed, _, div = seed_costs(e, obj, law, point_params(law, params, Q, exp.model.T), keys)
        return per_seed, div

    per, div = jax.vmap(point)(*pts)
    return per.T, div.T  # (S, P): seeds lead, for map_chunks


def envelope_costs(key, scn: Scenario, params, pts: Points, seeds, *, law: Law | None = None, scheduled: bool | None = None,
                   chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Per (seed, point) costs ``(S, P)`` of ``params`` (a law's parameters or a
    :class:`GainSchedule`) with the scenario's weights, and the divergence flags, on the seed
    indices ``seeds`` of ``key``, at the points ``pts`` (chunked over seeds)."""
    _require_envelope(scn)
    law = scn.law if law is None else law
    scheduled = scn.envelope.scheduled_model if scheduled is None else scheduled
    exp, obj = experiment(scn), objective(scn).replace(aggregate="mean", tail=None)
    dtype = exp.r.dtype
    run = lambda s: _costs(exp, obj, law, params, pts.arrays(dtype), s, key, jnp.asarray(bool(scheduled)))  # noqa: E731
    return map_chunks(run, seed_indices(seeds), chunk, mesh=None, unit="seeds at every point")


@dataclasses.dataclass(frozen=True)
class EnvelopeTuneResult(Result):
    """The fixed gains (continued), the schedule, each phase's history (phase 1 ``fixed``, then
    ``continued`` and ``schedule``), the restarts of phase 1, and the cost (wall time, objective
    evaluations). Frozen (:class:`jdsmc.common.Result`)."""

    fixed: object
    schedule: GainSchedule
    fixed_history: list[dict]
    continued_history: list[dict]
    schedule_history: list[dict]
    restarts: list[dict]
    chosen: int
    wall_s: float
    compile_s: float
    evaluations: int
    training: Points


def describe_knots(law: Law, T, log_q, upper):
    """Names for a schedule's flattened ``z`` in the tuner's history: the gains themselves at one
    knot, ``<name>_k<i>`` at each of several."""
    K = len(log_q)

    def describe(z):
        z = np.asarray(z).reshape(K, -1)
        rows = [law.as_dict(law.from_unconstrained(jnp.asarray(r), T, upper)) for r in z]
        return rows[0] if K == 1 else {f"{n}_k{i}": v for i, r in enumerate(rows) for n, v in r.items()}

    return describe


def tune_envelope(key, scn: Scenario, *, steps: int | None = None, train_seeds: int | None = None, knots: int | None = None,
                  out: str | Path | None = None, resume: bool = False, progress=None) -> EnvelopeTuneResult:
    """Tune fixed gains, then a ``knots``-knot schedule (default ``[envelope] knots``), over the
    scenario's envelope (module docstring). With ``out``, each phase checkpoints to its own file
    and ``resume=True`` continues from them. ``key``: the PRNG key of the training draws (the CLI
    passes ``scn.key([tuning] seed)``)."""
    _require_envelope(scn)
    env, t = scn.envelope, scn.tuning
    steps = t.steps if steps is None else steps
    n_train = t.train_seeds if train_seeds is None else train_seeds
    K = env.knots if knots is None else knots
    init = scn.params
    check_tune(scn, steps, n_train, init)
    log_q = log_q_knots(*q_range(env, scn.plant), K)
    pts = flight_points(scn.plant, *training_points(env))
    train = np.arange(n_train)
    law = tuning_law(scn.law, scn.tuning)
    upper = tuning_bounds(law, t.g_max)
    prob, declared = problem(scn), scenario_loss(scn)
    obj = prob.objective(n_train * len(pts.Q))
    out = None if out is None else Path(out)
    t0 = time.perf_counter()

    def phase(name, lq, smooth_w, Z0, restarts, spec):
        loss = envelope_loss(scn.T, pts, lq, env.scheduled_model, smooth_w, upper)
        ts = make_step(prob, train, key, steps, obj=obj, loss=loss, describe=describe_knots(scn.law, scn.T, lq, upper), objective=declared)
        meta = {**checkpoint_meta(key, scn, steps, n_train, init), "phase": name, "knots": len(lq), "envelope": dataclasses.asdict(env)}
        ckpt = None if out is None else out / f"checkpoint_{name}.npz"
        report = None if progress is None else (lambda k, n, rec: progress(name, k, n, rec))
        # resumed: a later phase an interruption never reached starts afresh from the phase before it
        again = resume and (name == "fixed" or resumable(ckpt) is not None)
        Z, k, hist, compile_s, _ = descend(ts, jnp.asarray(Z0), steps, spec, ckpt=ckpt, meta=meta, resume=again, progress=report)
        runs = n_train * len(pts.Q) * len(scn.commands)
        last = hist[-1] if hist else {}
        div = [last.get(f"diverged_r{i}", last.get("diverged", 0)) for i in range(restarts)] if restarts > 1 else [last.get("diverged", 0)]
        if hist and all(d >= runs for d in div):
            raise NoBoundedRunError(f"envelope tuning ({name}): every training run diverged ({runs} of {runs}) at the final gains; start from gains that keep the loop bounded")
        return np.asarray(Z), list(hist), compile_s

    # phase 1: fixed gains, with restarts
    fixed_loss = envelope_loss(scn.T, pts, log_q[:1], env.scheduled_model, 0.0, upper)
    final_law = law.replace(width=jnp.asarray(t.width_final, jnp.result_type(float)))
    seeds = jnp.asarray(train, jnp.uint32)
    pool_cost = hot(jax.vmap(lambda z: fixed_loss(z, final_law, prob.exp, obj, key, seeds)[0]))
    Z0, screened = restart_starts(key, prob, init, train, f=lambda Z: pool_cost(Z))
    M = Z0.shape[0]
    Zf, hist_f, compile_s = phase("fixed", log_q[:1], 0.0, Z0, M, t)
    finals = [scn.law.from_unconstrained(jnp.asarray(z), scn.T, upper) for z in Zf]
    bank = t.validation_start + np.arange(t.validation_seeds)
    sign = scn.law.replace(switching="sign")
    records = []
    for i, p in enumerate(finals):
        per, _ = envelope_costs(key, scn, p, pts, bank, law=sign) if M > 1 else (np.zeros(1), None)
        v = aggregate_np(per.reshape(-1), t.aggregate, t.cvar_alpha)
        records.append({"restart": i, "init": scn.law.as_dict(scn.law.from_unconstrained(jnp.asarray(Z0[i]), scn.T, upper)),
                        "params": scn.law.as_dict(p), "train_cost": hist_f[-1].get(f"cost_r{i}", hist_f[-1]["cost"]) if hist_f else float("nan"),
                        "validation_cost": v if np.isfinite(v) else float("inf")})
    chosen = int(np.argmin([r["validation_cost"] for r in records]))
    records[chosen]["chosen"] = True

    # phase 2, from the kept fixed gains, at the already annealed width_final and with the same
    # budget each: the fixed gains continued (K = 1), and the schedule (the kept gains at every knot).
    # Comparing the two separates what the schedule buys from what more descent buys.
    final = dataclasses.replace(t, width_start=t.width_final)
    Zc, hist_c, _ = phase("fixed_continued", log_q[:1], 0.0, Zf[chosen][None], 1, final)
    if K == 1:
        Zs, hist_s = Zc, []
    else:
        Zs, hist_s, _ = phase("schedule", log_q, env.smoothness, np.tile(Zf[chosen], K)[None], 1, final)
    sched = GainSchedule(log_q=jnp.asarray(log_q), z=jnp.asarray(Zs[0]).reshape(K, -1), upper=tuple(sorted(upper.items())))
    fixed = scn.law.from_unconstrained(jnp.asarray(Zc[0]), scn.T, upper)
    return EnvelopeTuneResult(
        fixed=scn.law.params_type(**scn.law.as_dict(fixed)),
        schedule=sched,
        fixed_history=hist_f,
        continued_history=hist_c,
        schedule_history=hist_s,
        restarts=records if M > 1 else [],
        chosen=chosen,
        wall_s=time.perf_counter() - t0,
        compile_s=compile_s,
        evaluations=steps * (M + 1 + (K > 1)) + screened,
        training=pts,
    )


@dataclasses.dataclass(frozen=True)
class EnvelopeMargins(Result):
    """The design loop's margins over the held-out points: the smallest disk margin and gain margin
    (over the stable points), the unstable points, the points that meet MIL-F-9490D, and each
    point's disk margin."""

    min_disk_alpha: float
    min_gain_db: float | None
    n_unstable: int
    n_meet_mil: int
    points: int
    per_point_disk_alpha: list


def _margins_summary(m: dict) -> EnvelopeMargins:
    return EnvelopeMargins(min_disk_alpha=float(m["disk_alpha"].min()),
                           min_gain_db=float(np.nanmin(np.where(m["stable"], m["gain_db_min"], np.nan))) if m["stable"].any() else None,
                           n_unstable=int((~m["stable"]).sum()), n_meet_mil=int(m["meets_mil"].sum()), points=int(m["stable"].size),
                           per_point_disk_alpha=m["disk_alpha"].tolist())


@dataclasses.dataclass(frozen=True)
class WorstOperatingPoint(Result):
    """The held-out point with the highest mean cost over the seeds (``alpha_deg``: its trim
    alpha* in an envelope over alpha*, else ``None``)."""

    h_km: float
    mach: float
    Q_Pa: float
    cost_mean: float
    alpha_deg: float | None = optional()


@dataclasses.dataclass(frozen=True)
class EnvelopeRow(Result):
    """One candidate (``gains``: its name) under one design model (``model``: scheduled or fixed)
    over the held-out points x seeds with ``sign``: the scenario's aggregate, the mean, the worst
    point, the divergences out of ``runs``, each point's mean and the design loop's margins."""

    gains: str
    model: str
    cost: float
    cost_mean: float
    worst_point: WorstOperatingPoint
    n_diverged: int
    runs: int
    per_point_mean: list
    margins: EnvelopeMargins


@dataclasses.dataclass(frozen=True)
class HeldoutPoints(Result):
    """The held-out operating points: altitude, Mach and dynamic pressure, one entry per point, and
    the trim alpha* in an envelope over alpha* (else ``None``)."""

    h_km: list
    mach: list
    Q_Pa: list
    alpha_deg: list | None = optional()


@dataclasses.dataclass(frozen=True)
class EnvelopeReport(Result):
    """:func:`envelope_report`'s result (gains.json's ``report`` of an envelope tune): the held-out
    ``points`` (h, M, Q), ``seeds``, the ``aggregate`` (and ``cvar_alpha``), per candidate and model
    a row (cost, mean, worst point, divergences, per-point means, margins), and the schedules' JSON."""

    points: HeldoutPoints
    seeds: int
    aggregate: str
    cvar_alpha: float
    rows: dict  # {"name/scheduled_model" | "name/fixed_model": EnvelopeRow}
    schedule_json: dict


def envelope_report(key, scn: Scenario, candidates: dict, *, seeds: int | None = None) -> EnvelopeReport:
    """Every candidate (parameters or a schedule) on the held-out points x held-out seeds, with
    ``sign``, under the scheduled and the fixed model: the scenario's aggregate over all (point,
    seed) pairs, the mean, the worst point's mean, divergences, and the per-point means."""
    _require_envelope(scn)
    t = scn.tuning
    n = t.heldout_seeds if seeds is None else seeds
    pts = flight_points(scn.plant, *heldout_points(scn.envelope))
    bank = t.heldout_start + np.arange(n)
    sign = scn.law.replace(switching="sign")
    rows = {}
    for name, params in candidates.items():
        for scheduled in (True, False):
            per, div = envelope_costs(key, scn, params, pts, bank, law=sign, scheduled=scheduled)
            point_mean = per.mean(axis=0)
            w = int(np.argmax(point_mean))
            rows[f"{name}/{'scheduled' if scheduled else 'fixed'}_model"] = EnvelopeRow(
                gains=name, model="scheduled" if scheduled else "fixed",
                cost=aggregate_np(per.reshape(-1), t.aggregate, t.cvar_alpha), cost_mean=float(per.mean()),
                worst_point=WorstOperatingPoint(h_km=float(pts.h[w]), mach=float(pts.M[w]), Q_Pa=float(pts.Q[w]), cost_mean=float(point_mean.max()),
                                                alpha_deg=None if pts.alpha is None else float(pts.alpha[w])),
                n_diverged=int(div.sum()), runs=int(div.size * len(scn.commands)), per_point_mean=point_mean.tolist(),
                margins=_margins_summary(envelope_margins(scn, params, pts.h, pts.M, scheduled=scheduled, alpha_deg=pts.alpha)),
            )
    return EnvelopeReport(points=HeldoutPoints(h_km=pts.h.tolist(), mach=pts.M.tolist(), Q_Pa=pts.Q.tolist(),
                                               alpha_deg=None if pts.alpha is None else pts.alpha.tolist()), seeds=n,
                          aggregate=t.aggregate, cvar_alpha=t.cvar_alpha, rows=rows,
                          schedule_json={k: schedule_json(scn.law, v, scn.T) for k, v in candidates.items() if isinstance(v, GainSchedule)})


def envelope_table(report: dict) -> str:
    """The held-out table: one row per candidate and model."""
    agg = report["aggregate"] + (f" {report['cvar_alpha']:g}" if report["aggregate"] == "cvar" else "")
    alpha = report["points"].get("alpha_deg") is not None
    worst = "worst point (h km, M, alpha*)" if alpha else "worst point (h km, M)"
    ww = len(worst)
    rows = [f"{'gains':10s} {'model':9s} | {agg:>9s} {'mean':>7s} | {worst:>{ww}s} {'its mean':>8s} | {'div':>5s}"
            f" | {'min disk':>8s} {'MIL met':>8s}"]
    for r in report["rows"].values():
        w = r["worst_point"]
        where = f"{w['h_km']:.1f}, {w['mach']:.2f}" + (f", {w['alpha_deg']:.1f}" if alpha else "")
        rows.append(f"{r['gains']:10s} {r['model']:9s} | {r['cost']:9.4f} {r['cost_mean']:7.4f} |"
                    f" {where:>{ww}s} {w['cost_mean']:8.4f} | {r['n_diverged']:5d}"
                    + (f" | {r['margins']['min_disk_alpha']:8.3f} {r['margins']['n_meet_mil']:>3d}/{r['margins']['points']:<4d}" if "margins" in r else ""))
    return "\n".join(rows)
