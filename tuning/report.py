"""Honest evaluation: train and held-out seeds, smoothed and ``sign`` switching, side by side.

Held-out seeds are the indices ``heldout_start .. heldout_start + heldout_seeds - 1`` of the same
root key as the training seeds ``0 .. train_seeds - 1``: disjoint disturbance paths and disjoint
plant samples. Each candidate is scored with the tuning cost and the docs/model.md §7 metrics, and checked
against the paper's robustness condition ``|CeF| m / g < eps T`` with ``m = max |d(k+1) - d(k)|``
measured on the held-out disturbances.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc import laws
from jdsmc.analysis import MIL_GAIN_DB, MIL_PHASE_DEG, Margins, alpha_for, monte_carlo, seed_keys
from jdsmc.analysis._experiment import DISTURBANCE
from jdsmc.common import ConfigError, Result, flattened, optional
from jdsmc.config import Scenario, TuningSpec, check_key
from jdsmc.laws import PAPER_IMPROVED, PAPER_TRADITIONAL, Candidate, Law
from jdsmc.plants import has_lag_model
from jdsmc.sim import METRICS, sample_disturbance
from tuning import simulated_margins
from tuning.margins import margins
from tuning.objective import aggregate_np, evaluate_cost, judging_chunk, problem

__all__ = ["HeldoutReport", "judge_cell", "CandidateReport", "Cell", "WideLagCheck", "RobustnessCondition", "CandidateMargins", "MarginGoals",
           "heldout_report", "robustness_condition", "reference_candidates", "candidate"]


def reference_candidates(scn: Scenario | None = None) -> dict[str, Candidate]:
    """The paper's rows: its improved gains (Fig. 7) and its traditional law (Fig. 6).

    Args:
        scn: where given, its controller options (e.g. the actuator-aware observer) are applied.

    Returns:
        ``{"paper": Candidate(law, params), "traditional": Candidate(law, params)}``.
    """
    opts = {} if scn is None else scn.law.options()
    return {"paper": Candidate(laws.IMPROVED.replace(**opts), PAPER_IMPROVED),
            "traditional": Candidate(laws.TRADITIONAL.replace(**opts), PAPER_TRADITIONAL)}


@dataclasses.dataclass(frozen=True)
class RobustnessCondition(Result):
    """The paper's robustness condition (§4, (3)) on some seeds: ``lhs_CeF_m_over_g = |Ce F| m / g``
    against ``rhs_eps_T = eps T``, with ``m`` the largest disturbance change per sample."""

    m: float
    lhs_CeF_m_over_g: float
    rhs_eps_T: float
    holds: bool


def robustness_condition(scn: Scenario, gains, key, seeds: np.ndarray) -> RobustnessCondition:
    """The paper's robustness condition (§4, (3)): ``|Ce F| m / g < eps T``, with ``m`` the largest
    disturbance change per sample measured on the seeds.

    Args:
        scn: the scenario.
        gains: SMC parameters with ``g`` and ``eps``.
        key: the root key.
        seeds: the seed indices.

    Returns:
        A :class:`RobustnessCondition` (its JSON: ``{"m", "lhs_CeF_m_over_g", "rhs_eps_T", "holds"}``).
    """
    keys = seed_keys(key, jnp.asarray(seeds, jnp.uint32))
    d = jax.vmap(lambda k: sample_disturbance(jax.random.fold_in(k, DISTURBANCE), scn.disturbance, scn.N, scn.T))(keys)
    m = float(np.max(np.abs(np.diff(np.asarray(d), axis=-1)))) if scn.N > 1 else 0.0
    F = np.asarray(scn.model().F)
    cef = abs(float(gains.c1) * float(F[0]) + float(F[1]))  # Python floats: the JSON takes no numpy float32
    g = float(gains.g)
    lhs = cef * m / g if g > 0 else float("inf")
    rhs = float(gains.eps) * scn.T
    return RobustnessCondition(m=m, lhs_CeF_m_over_g=lhs, rhs_eps_T=rhs, holds=bool(lhs < rhs))


def candidate(law: Law, cand, what: str = "candidate") -> Candidate:
    """``cand`` as a :class:`jdsmc.laws.Candidate`: one as it is, a ``(law, params)`` pair, or
    ``law``'s parameters (the scenario's law; another law's are one :class:`ConfigError` naming ``what``)."""
    return Candidate.of(law, cand, what)


@dataclasses.dataclass(frozen=True)
class WideLagCheck(Result):
    """The held-out ``sign`` cell rerun with a declared actuator-lag range stretched 1.5x."""

    lag_tau: list  # [lo, 1.5 hi] s
    n_diverged: int
    iae: dict  # {command: mean IAE}


@dataclasses.dataclass(frozen=True)
class Cell(Result):
    """One candidate on one bank of seeds with one switching (``"heldout/sign"`` etc.): the tuning
    cost (its aggregate, its mean, per seed) and, on the held-out bank, the diverged runs and the
    docs/model.md §7 metrics' means per command."""

    cost: float
    cost_mean: float
    per_seed_cost: list
    n_diverged: int | None = optional()
    metrics: dict | None = optional()  # {command: {metric: mean}}
    lag_range_x1_5: WideLagCheck | None = optional(json="lag_range_x1.5")


@dataclasses.dataclass(frozen=True)
class MarginGoals(Result):
    """The margin goals a candidate is held to: the scenario's (MIL-F-9490D's where it sets none)
    and the disk margin that guarantees both."""

    gain_db: float
    phase_deg: float
    disk_alpha: float


@dataclasses.dataclass(frozen=True)
class CandidateMargins(Result):
    """A candidate's design-model margins (``loop``, :class:`jdsmc.analysis.Margins`, whose JSON is
    spliced in as ``margins.json`` has it) against its goals."""

    loop: Margins = flattened()
    goals: MarginGoals
    meets_goals: bool
    meets_disk_goal: bool


@dataclasses.dataclass(frozen=True, kw_only=True)
class CandidateReport(Result):
    """One candidate of a :class:`HeldoutReport`. ``cells`` maps ``"train/smooth"``,
    ``"train/sign"``, ``"heldout/smooth"``, ``"heldout/sign"`` (those evaluated) to a :class:`Cell`,
    also read as attributes (``heldout_sign``, ``train_smooth``, ...); in the JSON (and read as a
    mapping) they are keys of the candidate itself, as before."""

    law: str
    gains: dict
    robustness_condition: RobustnessCondition | None = optional()
    cells: dict = flattened()
    lag_margin: simulated_margins.LagMargin | None = optional()
    margins: CandidateMargins
    worst_case: dict | None = optional()  # a minimax tune's searched worst case (tuning.tune_and_judge)

    # The cells by attribute (``candidate.heldout_sign.cost``); ``None`` for a cell not evaluated.
    train_smooth = property(lambda self: self.cells.get("train/smooth"), doc="The training bank, the tuner's smooth switching.")
    train_sign = property(lambda self: self.cells.get("train/sign"), doc="The training bank, ``sign``.")
    heldout_smooth = property(lambda self: self.cells.get("heldout/smooth"), doc="The held-out bank, the tuner's smooth switching.")
    heldout_sign = property(lambda self: self.cells.get("heldout/sign"), doc="The held-out bank, ``sign``: the headline cell.")


@dataclasses.dataclass(frozen=True)
class HeldoutReport(Result):
    """:func:`heldout_report`'s result (``report.json`` / gains.json's ``report``).

    Attributes:
        banks: ``{"train": [first, last], "heldout": [first, last]}`` seed indices.
        switching: ``{"smooth": [kind, width], "sign": ["sign", width]}``.
        candidates: ``{name: CandidateReport}``: ``law``, ``gains``, per cell (``"heldout/sign"``
            etc.) a :class:`Cell`, ``margins``, ``lag_margin``.
    """

    banks: dict
    switching: dict
    candidates: dict


def heldout_report(
    key: jax.Array, scn: Scenario, candidates: dict, *, heldout_seeds: int | None = None, lag_margin: bool = False, cells: tuple[str, ...] | None = None,
    between: Callable[[], None] | None = None,
) -> HeldoutReport:
    """Each candidate judged on the training and the held-out seeds, with the tuner's smooth switching
    and with ``sign``, and its stability margins.

    Args:
        key: the PRNG key of the banks' draws; seed ``i`` uses ``fold_in(key, i)`` (the CLI and the
            tuner's reports pass ``scn.key([tuning] seed)``, the key :func:`tune` trained on).
        scn: the scenario (its banks: ``[tuning] train_seeds``, ``heldout_start``, ``heldout_seeds``).
        candidates: ``{name: params}`` (the scenario's law) or ``{name: (law, params)}``.
        heldout_seeds: the held-out bank's size (default ``[tuning] heldout_seeds``).
        lag_margin: also each candidate's lag margin on the held-out seeds (:func:`lag_margin`); none
            for a plant whose truth takes no actuator lag (:func:`jdsmc.plants.has_lag_model`).
        cells: evaluate only some of ``"train/smooth"``, ``"train/sign"``, ``"heldout/smooth"``,
            ``"heldout/sign"``.
        between: called before each unit of work (a cell, a lag margin, the margins); what it
            raises stops the report (:func:`jdsmc.common.beside` stops a report run beside so).

    Returns:
        A :class:`HeldoutReport`: per candidate its ``law``, ``gains``, per cell ``cost``,
        ``cost_mean``, ``per_seed_cost``, ``n_diverged`` and ``metrics``, and ``margins``.
    """
    check_key(key, "heldout_report", scn)
    cells_wanted = cells
    if not isinstance(candidates, dict):
        raise ConfigError(f"heldout_report: candidates is a {type(candidates).__name__}: give a dict {{name: params or (law, params)}}")
    t = scn.tuning
    n_held = t.heldout_seeds if heldout_seeds is None else heldout_seeds
    banks = {"train": np.arange(t.train_seeds), "heldout": t.heldout_start + np.arange(n_held)}
    switchings = {"smooth": (t.switching, t.width_final), "sign": ("sign", t.width_final)}
    report = {"banks": {k: [int(v[0]), int(v[-1])] for k, v in banks.items()}, "switching": {k: list(v) for k, v in switchings.items()}, "candidates": {}}
    lagged = has_lag_model(scn.plant, scn.T)  # a plant whose truth takes no actuator lag has no lag margin
    between = between or (lambda: None)
    for name, cand in candidates.items():
        law, params = candidate(scn.law, cand, f"heldout_report: candidate {name!r}")
        between()
        rc = robustness_condition(scn, params, key, banks["heldout"]) if "g" in law.param_names and "eps" in law.param_names else None
        cells = {}
        for bank, seeds in banks.items():
            for sw_name, (sw, width) in switchings.items():
                if cells_wanted is not None and f"{bank}/{sw_name}" not in cells_wanted:
                    continue
                between()
                cells[f"{bank}/{sw_name}"] = judge_cell(key, scn, law.replace(switching=sw, width=width), params, seeds,
                                                   heldout=bank == "heldout", wide_lag=sw_name == "sign")
        between()
        lag = simulated_margins.lag_margin(key, scn, law, params, banks["heldout"]) if lag_margin and lagged else None
        between()
        report["candidates"][name] = CandidateReport(law=law.name, gains=law.as_dict(params), robustness_condition=rc, cells=cells,
                                                     lag_margin=lag, margins=candidate_margins(margins(scn, params, law=law), t))
    return HeldoutReport(**report)


def judge_cell(key, scn: Scenario, law: Law, params, seeds: np.ndarray, *, heldout: bool, wide_lag: bool) -> Cell:
    """One :class:`Cell`: the tuning cost on ``seeds``; on the held-out bank also the metrics, and
    (for ``sign`` with a declared lag range) the same seeds with the range stretched 1.5x. Both
    simulations in chunks of :func:`judging_chunk` (the readiness line's metrics share the program)."""
    chunk = judging_chunk(scn.tuning)
    cost, per_seed = evaluate_cost(problem(scn), params, key, seeds, law=law, chunk=chunk)
    if not heldout:
        return Cell(cost=cost, cost_mean=aggregate_np(per_seed, "mean", 0.0), per_seed_cost=per_seed.tolist())
    mc = monte_carlo(key, scn, params, len(seeds), law=law, start=int(seeds[0]), chunk=chunk)
    wide = None
    if wide_lag and scn.uncertainty.lag_tau is not None:  # beyond the declared lag range
        lo, hi = scn.uncertainty.lag_tau
        stretched = scn.replace(uncertainty=dataclasses.replace(scn.uncertainty, lag_tau=(lo, 1.5 * hi)))
        mcw = monte_carlo(key, stretched, params, len(seeds), law=law, start=int(seeds[0]), chunk=chunk)
        wide = WideLagCheck(lag_tau=[lo, 1.5 * hi], n_diverged=mcw.summary["all"].n_diverged,
                            iae={lab: mcw.summary[lab].metrics["iae"].mean for lab in mcw.commands})
    return Cell(cost=cost, cost_mean=aggregate_np(per_seed, "mean", 0.0), per_seed_cost=per_seed.tolist(),
                n_diverged=mc.summary["all"].n_diverged,
                metrics={lab: {m: mc.summary[lab].metrics[m].mean for m in METRICS} for lab in mc.commands},
                lag_range_x1_5=wide)


def candidate_margins(m: Margins, spec: TuningSpec) -> CandidateMargins:
    """A candidate's stability margins ``m`` (of its design-model loop, docs/model.md §14: what
    :func:`tuning.margins` gives, as ``margins.json`` has them) against the margin goals of
    ``spec``, the scenario's ``[tuning]`` (``margin_gain_db``, ``margin_phase_deg``; MIL-F-9490D's
    6 dB / 45 deg where none is set)."""
    t = spec
    goals = {"gain_db": t.margin_gain_db or MIL_GAIN_DB, "phase_deg": t.margin_phase_deg or MIL_PHASE_DEG}
    disk_goal = alpha_for(goals["gain_db"], goals["phase_deg"])
    # the classical margins against the goals, and the (sufficient, stricter) disk margin the tuner's penalty acts on
    return CandidateMargins(loop=m, goals=MarginGoals(**goals, disk_alpha=disk_goal), meets_goals=m.meets(goals["gain_db"], goals["phase_deg"]),
                            meets_disk_goal=bool(m.stable and m.disk_alpha >= disk_goal))
