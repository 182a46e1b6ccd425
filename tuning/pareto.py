"""The tracking / chattering trade-off (docs/model.md §12): one tuning run per ``w_chat``, all at once.

Each weight of a log grid of ``w_chat`` (default 12 values from 0.01 to 100) gets its own row of
the vmapped tuning step (:func:`tuning.step.make_step` with per-row objectives), started from
the best of the scenario's parameters and ``restart_pool`` random candidates under that weight
(the candidates are simulated once; their cost under every weight is recombined from their cost
terms, :func:`tuning.objective.batched_terms`). CMA-ES gets the same budget per weight (its steps
plus its share of the scored pool) from the same start. Every result, the paper's gains and the
traditional law are judged on the held-out seeds with ``sign`` in (IAE, TV(u)/s), each the mean
over seeds and commands; the non-dominated set of each method is its front.

Hypervolume (both objectives minimised) is the area dominated by a front and bounded by the
reference point, written down in ``pareto.json``: 1.1 x the largest IAE and TV(u)/s among all
judged points (both fronts, the paper, traditional). The knee is the front point farthest from the
line through the front's two ends, in coordinates normalised by the front's ranges.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis import monte_carlo
from jdsmc.common import ConfigError, Interrupted, Result, optional
from jdsmc.config import Scenario, check_key
from tuning.baselines import cma_es
from tuning.compare import require_one_point
from tuning.margins import margins
from tuning.objective import problem
from tuning.optimize import check_tune, descend
from tuning.params import tuning_bounds
from tuning.report import candidate_margins, reference_candidates
from tuning.restarts import weight_starts
from tuning.step import design_steps, make_step

__all__ = ["ParetoFront", "ParetoPoint", "MethodFront", "ReferencePoint", "pareto", "default_weights", "check_weights", "check_pareto", "non_dominated", "hypervolume", "knee", "pareto_rows"]


def default_weights(n: int = 12) -> tuple[float, ...]:
    return tuple(float(w) for w in np.geomspace(0.01, 100.0, n))


def check_weights(weights) -> tuple[float, ...]:
    """A non-empty list of finite ``w_chat`` > 0, each once."""
    try:
        w = tuple(float(v) for v in weights)
    except (TypeError, ValueError):
        raise ConfigError(f"w_chat grid {weights!r}: give numbers, e.g. 0.01,0.1,1,10") from None
    if not w:
        raise ConfigError("w_chat grid is empty: give at least one weight > 0")
    bad = [v for v in w if not (math.isfinite(v) and v > 0)]
    if bad:
        raise ConfigError(f"w_chat grid: {bad[0]:g} is not > 0 (finite); every chattering weight must be positive")
    if len(set(w)) != len(w):
        raise ConfigError("w_chat grid: a weight is given twice; give each once")
    lo, hi = W_RANGE
    out = [v for v in w if not lo <= v <= hi]
    if out:
        # in float32 a cost term times 1e300 overflows: the row would stay at its untuned start
        raise ConfigError(f"w_chat grid: {out[0]:g} is outside [{lo:g}, {hi:g}], where the tuning cost stays finite in float32;"
                          " give weights in that range (the trade-off is relative: 1e-4 .. 1e4 spans it)")
    return w


#: The chattering weights a Pareto row may have (w_track = 1 beside them).
W_RANGE = (1e-6, 1e6)


def check_pareto(scn: Scenario, weights, steps: int) -> tuple[float, ...]:
    """Everything :func:`pareto` checks before its work (the CLI's ``--dry-run`` too)."""
    weights = check_weights(weights)
    if scn.tuning.aggregate == "worst":
        raise ConfigError("pareto: tuning.aggregate = 'worst' (minimax) takes one objective; use 'cvar' or 'mean' for the front")
    check_tune(scn, steps, scn.tuning.train_seeds, scn.params)
    return weights


def pareto_rows(key, scn: Scenario, weights, *, steps: int | None = None):
    """Tune one row per weight at once. Returns ``(params per weight, starts, evaluations per
    weight, wall_s)``."""
    t = scn.tuning
    steps = t.steps if steps is None else steps
    weights = check_pareto(scn, weights, steps)
    K = len(weights)
    train = np.arange(t.train_seeds)
    t0 = time.perf_counter()
    prob = problem(scn, design=design_steps(t, steps) > 0)
    base = prob.obj
    obj = jax.tree.map(lambda a: jnp.broadcast_to(a, (K, *jnp.shape(a))), base).replace(w_chat=jnp.asarray(weights, base.w_chat.dtype))
    ts = make_step(prob, train, key, steps, obj=obj)
    Z0 = weight_starts(key, prob.on_design() if ts.design_steps else prob, scn.params, weights, train, t.restart_pool)
    Z, _, _, _, _ = descend(ts, jnp.asarray(Z0, jnp.result_type(float)), steps, t)
    params = [ts.params(Z[i]) for i in range(K)]
    return params, Z0, steps + -(-t.restart_pool // K), time.perf_counter() - t0


def non_dominated(points: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated rows of ``points`` (n, 2), both minimised, sorted by the first."""
    pts = np.asarray(points, dtype=float)
    keep = [i for i in range(len(pts)) if not np.any(np.all(pts <= pts[i], axis=1) & np.any(pts < pts[i], axis=1))]
    return np.asarray(sorted(keep, key=lambda i: (pts[i, 0], pts[i, 1])), dtype=int)


def hypervolume(points: np.ndarray, ref) -> float:
    """Area dominated by ``points`` (n, 2, both minimised) and bounded by ``ref``."""
    pts = np.asarray(points, dtype=float)
    pts = pts[np.all(pts < np.asarray(ref), axis=1)]
    if len(pts) == 0:
        return 0.0
    pts = pts[non_dominated(pts)]
    xs = np.append(pts[1:, 0], ref[0])
    return float(np.sum((xs - pts[:, 0]) * (ref[1] - pts[:, 1])))


def knee(front: np.ndarray) -> int:
    """Index (into ``front``, sorted by the first objective) of the point farthest from the line
    through its two ends, in coordinates normalised by the front's ranges."""
    f = np.asarray(front, dtype=float)
    if len(f) <= 2:
        return 0
    span = np.where(np.ptp(f, axis=0) > 0, np.ptp(f, axis=0), 1.0)
    g = (f - f.min(axis=0)) / span
    a, b = g[0], g[-1]
    u, w = b - a, g - a
    d = np.abs(u[0] * w[:, 1] - u[1] * w[:, 0]) / max(np.linalg.norm(u), 1e-300)
    return int(np.argmax(d))


def _judge(key, scn: Scenario, law, params) -> dict:
    t = scn.tuning
    mc = monte_carlo(key, scn, params, t.heldout_seeds, law=law.replace(switching="sign"), start=t.heldout_start)
    m = {lab: mc.summary[lab].metrics for lab in mc.commands}
    iae = float(np.mean([m[lab]["iae"].mean for lab in mc.commands]))
    tv = float(np.mean([m[lab]["tv_u_per_s"].mean for lab in mc.commands]))
    row = {"iae": iae, "tv_u_per_s": tv, "n_diverged": mc.summary["all"].n_diverged, "params": law.as_dict(params)}
    m = candidate_margins(margins(scn, params, law=law), t)  # margins along the front
    return row | {"margins": {k: m[k] for k in ("stable", "gain_db", "phase_deg", "delay_ms", "disk", "meets_goals")}}


def _judge_rows(key, scn: Scenario, law, weights, params, Z0, budget: int, cma: bool, rows: dict, say, design_budget: int = 0) -> None:
    """Judge each weight's gradient result (and tune and judge CMA-ES from the same start, with the
    gradient rows' split of the budget between the design model and the truth) into ``rows``."""

    for w, p in zip(weights, params, strict=True):
        rows["gradient"].append(ParetoPoint(w_chat=w, **_judge(key, scn, law, p)))
    if cma:
        t0 = time.perf_counter()
        t = scn.tuning
        upper = tuning_bounds(law, t.g_max)
        for w, z0 in zip(weights, Z0, strict=True):
            start = law.from_unconstrained(jnp.asarray(z0, jnp.result_type(float)), scn.T, upper)
            s = scn.replace(tuning=dataclasses.replace(t, w_chat=w), params=law.params_type(**law.as_dict(start)))
            rows["cma_es"].append(ParetoPoint(w_chat=w, **_judge(key, scn, law, cma_es(key, s, budget, design_budget=design_budget).params)))
        say(f"CMA-ES: {len(weights)} weights x {budget} evaluations in {time.perf_counter() - t0:.1f} s")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ParetoPoint(Result):
    """One judged point: a weight's tuned parameters (``w_chat``), or a reference's (with the
    gradient front's points that dominate it), on the held-out seeds with ``sign``: the mean IAE
    and TV(u)/s over the commands, the divergences, the parameters and the design loop's margins."""

    w_chat: float | None = optional()
    iae: float
    tv_u_per_s: float
    n_diverged: int
    params: dict
    margins: dict
    dominated_by: list | None = optional()


@dataclasses.dataclass(frozen=True)
class MethodFront(Result):
    """One method's points (one per weight), the indices of its non-dominated ``front`` (sorted by
    IAE), its ``hypervolume`` and, for the gradient's, the ``knee``."""

    rows: list  # [ParetoPoint]
    front: list
    hypervolume: float
    knee: int | None = optional()


@dataclasses.dataclass(frozen=True)
class ReferencePoint(Result):
    """The hypervolume's reference point and the rule that placed it."""

    iae: float
    tv_u_per_s: float
    rule: str


@dataclasses.dataclass(frozen=True)
class ParetoFront(Result):
    """:func:`pareto`'s result, written as ``pareto.json``: per method (``gradient``, ``cma_es``)
    its ``rows`` (one per weight: IAE, TV(u)/s, divergences, margins, parameters), the indices of
    its non-dominated ``front``, its ``hypervolume`` from ``reference_point`` (and the gradient's
    ``knee``); ``references``: the paper's and the traditional gains, each with the front points
    that dominate it."""

    scenario: str
    law: str
    weights: list
    steps: int
    budget_per_weight: int
    gradient_wall_s: float
    reference_point: dict
    references: dict
    methods: dict
    wall_s: float | None = optional()


def pareto(key, scn: Scenario, weights=None, *, steps: int | None = None, cma: bool = True, progress=None) -> ParetoFront:
    """The tracking / chattering trade-off (docs/model.md §12): the objective tuned for each weight
    ``w_chat`` at once (and CMA-ES per weight), every result judged on the held-out seeds with ``sign``.

    Args:
        key: the PRNG key of the training and held-out draws (the CLI passes ``scn.key([tuning] seed)``).
        scn: the scenario (one operating point).
        weights: the ``w_chat`` values, > 0 (default :func:`default_weights`: 12 from 0.01 to 100).
        steps: optimiser steps (default ``[tuning] steps``).
        cma: also CMA-ES per weight.
        progress: ``progress(line)`` after each phase.

    Returns:
        A :class:`ParetoFront` (``pareto.json``): per method its rows, non-dominated front,
        hypervolume (and the gradient's knee); the references and what dominates them.

    Raises:
        Interrupted: on Ctrl-C, with the tuned parameters and the rows judged so far.
    """

    check_key(key, "pareto", scn)
    require_one_point(scn, "pareto")

    weights = default_weights() if weights is None else check_weights(weights)
    say = progress or (lambda line: None)
    law = scn.law
    params, Z0, budget, wall = pareto_rows(key, scn, weights, steps=steps)
    say(f"gradient: {len(weights)} weights tuned at once in {wall:.1f} s")
    rows = {"gradient": [], "cma_es": []}
    try:
        # steps (and the starts' scoring) on the design model: CMA-ES gets the same split
        n = steps or scn.tuning.steps
        design_budget = (design_steps(scn.tuning, n) + budget - n) if design_steps(scn.tuning, n) else 0
        _judge_rows(key, scn, law, weights, params, Z0, budget, cma, rows, say, design_budget)
        refs = {name: _judge(key, scn, *cand) for name, cand in reference_candidates(scn).items()}
    except KeyboardInterrupt:  # the tuned parameters of every weight, and the rows judged so far
        raise Interrupted(f"interrupted after judging {len(rows['gradient'])} + {len(rows['cma_es'])} of {len(weights)} weights",
                          partial={"scenario": scn.name, "weights": list(weights), "gradient_params": [law.as_dict(p) for p in params],
                                   "rows": rows}) from None
    pts = {k: np.array([[r["iae"], r["tv_u_per_s"]] for r in v]) for k, v in rows.items() if v}
    every = np.concatenate([*pts.values(), [[r["iae"], r["tv_u_per_s"]] for r in refs.values()]])
    ref = (1.1 * every[:, 0].max(), 1.1 * every[:, 1].max())
    methods = {}
    for k, P in pts.items():
        front = non_dominated(P)
        methods[k] = {"rows": rows[k], "front": front.tolist(), "hypervolume": hypervolume(P, ref)}
    g = methods["gradient"]
    g["knee"] = g["front"][knee(pts["gradient"][g["front"]])]
    references = {}
    for name, r in refs.items():  # is the reference dominated by a point of the gradient front?
        q = np.array([r["iae"], r["tv_u_per_s"]])
        dom = [int(i) for i in g["front"] if np.all(pts["gradient"][i] <= q) and np.any(pts["gradient"][i] < q)]
        references[name] = ParetoPoint(**r, dominated_by=dom)
    out = {"scenario": scn.name, "law": law.name, "weights": list(weights), "steps": steps or scn.tuning.steps,
           "budget_per_weight": budget, "gradient_wall_s": wall,
           "reference_point": ReferencePoint(iae=ref[0], tv_u_per_s=ref[1], rule="1.1 x the largest IAE and TV(u)/s among all judged points"),
           "references": references, "methods": {k: MethodFront(**v) for k, v in methods.items()}}
    return ParetoFront(**out)
