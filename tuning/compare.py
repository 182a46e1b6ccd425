"""A fair comparison of control laws (docs/model.md §10): every law tuned alike, all judged on the same seeds.

For each law: the same scenario (plant, commands, disturbance, uncertainty, actuator), the same
objective, training bank, step budget and width annealing (its ``[tuning]``), started from the
law's defaults with the scenario's values for the parameters it shares (``c1``, ``c2``, ``g``, ...);
and CMA-ES on the same objective at the same number of evaluations. All candidates, and the
scenario's own parameters as the "paper" row, are then evaluated on the same held-out seeds and
plants, the SMC laws with exact ``sign`` switching (PID has no switching). The verdict is the
lowest held-out cost among the tuned laws, computed here, never written by hand.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import numpy as np

from jdsmc import laws as law_registry
from jdsmc.common import ConfigError, Interrupted, Result, optional
from jdsmc.config import Scenario, check_key
from jdsmc.laws import Law
from tuning.baselines import cma_es
from tuning.optimize import NoBoundedRunError, tune
from tuning.report import heldout_report

__all__ = ["Comparison", "ComparisonRow", "Verdict", "LawChoice", "PairedDifference", "compare", "law_scenario", "require_one_point", "DEFAULT_LAWS", "comparison_markdown"]

DEFAULT_LAWS = ("improved", "traditional", "power_rate", "super_twisting", "pid")


def law_scenario(scn: Scenario, name: str | Law) -> Scenario:
    """``scn`` with another law: the scenario's switching and width, its observer and integral options
    where it set them, and the law's default parameters with the scenario's values for the parameters
    the two laws share.

    Args:
        scn: the scenario.
        name: a law's name or a :class:`~jdsmc.laws.Law`.

    Returns:
        A :class:`~jdsmc.Scenario`.
    """
    law = law_registry.carry_over(scn.law, law_registry.get(name) if isinstance(name, str) else name)
    shared = {k: v for k, v in scn.law.as_dict(scn.params).items() if k in law.free_names}
    return scn.replace(law=law, params=law.params(**shared))


def require_one_point(scn: Scenario, what: str) -> None:
    """``what`` tunes and judges one operating point: a scenario with ``[envelope]`` is refused
    rather than having its envelope silently ignored."""
    if scn.envelope is not None:
        raise ConfigError(f"{what} on {scn.name}: its [envelope] would be ignored ({what} works at one operating point);"
                          " remove [envelope], or tune over the envelope with jdsmc tune")


@dataclasses.dataclass(frozen=True)
class ComparisonRow(Result):
    """One candidate of a :class:`Comparison` on the held-out seeds with ``sign``: its cost, the
    IAE and TV(u)/s per command, the peaks over the commands, the divergences, the design loop's
    margins (the held-out report's, less what ``comparison.json`` never had) and its tuning time."""

    law: str
    params: dict
    heldout_cost: float
    iae: dict  # {command: mean}
    tv_u_per_s: dict  # {command: mean}
    max_u: float
    frac_saturated: float
    n_diverged: int
    margins: dict | None = optional()
    tune_wall_s: float | None = optional()


@dataclasses.dataclass(frozen=True)
class LawChoice(Result):
    """A law's better candidate (its gradient tune or its CMA-ES) and that one's held-out cost."""

    candidate: str
    heldout_cost: float


@dataclasses.dataclass(frozen=True)
class PairedDifference(Result):
    """The runner-up's held-out cost minus the best's, seed by seed: the mean and two standard errors."""

    runner_up: str
    mean_diff: float
    two_se: float | None


@dataclasses.dataclass(frozen=True)
class Verdict(Result):
    """What the comparison computed: the ``best`` law (fewest divergences, then cost), its
    candidate and cost, the ``ranking``, each law's better candidate, the paper's cost and the paired
    difference to the runner-up (``None`` with one law)."""

    best: str
    best_candidate: str
    best_cost: float
    ranking: list
    per_law: dict  # {law: LawChoice}
    paper_cost: float
    paired_vs_runner_up: PairedDifference | None


@dataclasses.dataclass(frozen=True)
class Comparison(Result):
    """:func:`compare`'s result, written as ``comparison.json``.

    Attributes:
        rows: per candidate (``paper``, each law, ``law/cma_es``): held-out cost, IAE and TV(u)/s
            per command, ``max |u|``, saturated fraction, divergences, margins, parameters.
        verdict: ``best`` law, ``best_candidate``, ``ranking``, ``per_law``, ``paper_cost`` and the
            paired difference to the runner-up (computed, never written by hand).
        wall_s: seconds per law; ``total_wall_s``: the whole comparison (set by the CLI).
    """

    scenario: str
    steps: int
    restarts: int
    train_seeds: int
    heldout_seeds: int
    banks: dict
    rows: dict
    verdict: dict
    wall_s: dict
    not_tuned: dict
    total_wall_s: float | None = optional()


def compare(
    key: jax.Array,
    scn: Scenario,
    laws=DEFAULT_LAWS,
    *,
    steps: int | None = None,
    cma: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Comparison:
    """A fair comparison of control laws (docs/model.md §10): each law tuned alike on ``scn`` (the same
    objective, bank, budget and annealing; and CMA-ES at the same budget), then every result and the
    scenario's own parameters judged on the same held-out seeds with ``sign`` switching.

    Args:
        key: the PRNG key every law is tuned and judged with (the CLI passes ``scn.key([tuning] seed)``).
        scn: the scenario (one operating point: a scenario with ``[envelope]`` is refused).
        laws: law names or :class:`~jdsmc.laws.Law` values (one name is a list of one).
        steps: optimiser steps per law (default ``[tuning] steps``).
        cma: also run CMA-ES per law.
        progress: ``progress(line)`` after each law.

    Returns:
        A :class:`Comparison` (``comparison.json``): ``rows`` per candidate, the computed ``verdict``.

    Raises:
        Interrupted: on Ctrl-C, with the laws tuned so far.
    """
    check_key(key, "compare", scn)
    require_one_point(scn, "compare")
    laws = (laws,) if isinstance(laws, (str, Law)) else tuple(laws)  # one law by name is a list of one, not of letters
    if not laws:
        raise ConfigError("compare: give at least one law")
    steps = scn.tuning.steps if steps is None else steps
    say = progress or (lambda line: None)
    candidates = {"paper": (scn.law, scn.params)}
    walls, failed = {}, {}
    try:
        _tune_each(key, scn, laws, steps, cma, candidates, walls, failed, say)
        t0 = time.perf_counter()
        report = heldout_report(key, scn, candidates, cells=("heldout/sign",))
    except KeyboardInterrupt:  # the laws tuned so far go with the interrupt (the CLI writes them to partial.json)
        tuned = {n: {"law": law.name, "params": law.as_dict(p)} for n, (law, p) in candidates.items() if n != "paper"}
        raise Interrupted(f"interrupted after tuning {len(walls)} of {len(laws)} laws",
                          partial={"scenario": scn.name, "steps": steps, "tuned": tuned, "not_tuned": failed, "wall_s": walls}) from None
    say(f"held-out evaluation of {len(candidates)} candidates on {scn.tuning.heldout_seeds} seeds: {time.perf_counter() - t0:.1f} s")
    rows = {name: _row(entry, walls.get(name)) for name, entry in report["candidates"].items()}
    if not walls:
        raise ConfigError(f"compare: no law could be tuned on {scn.name}: " + "; ".join(f"{k}: {v}" for k, v in failed.items()))
    # each law by the better of its two tuners at the same budget (fewest divergences, then cost)
    rank = lambda n: (rows[n].n_diverged, rows[n].heldout_cost)  # noqa: E731
    per_law = {law: min((n for n in (law, f"{law}/cma_es") if n in rows), key=rank) for law in walls}
    ranking = sorted(per_law, key=lambda law: rank(per_law[law]))
    best = ranking[0]
    paired = None
    if len(ranking) > 1:  # how sure: the runner-up minus the best, seed by seed on the same held-out seeds
        a = np.asarray(report["candidates"][per_law[best]]["heldout/sign"]["per_seed_cost"])
        b = np.asarray(report["candidates"][per_law[ranking[1]]]["heldout/sign"]["per_seed_cost"])
        d = (b - a)[np.isfinite(a) & np.isfinite(b)]
        paired = PairedDifference(runner_up=ranking[1], mean_diff=float(d.mean()),
                                  two_se=float(2 * d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else None)
    return Comparison(**{
        "scenario": scn.name,
        "steps": steps,
        "restarts": scn.tuning.restarts,
        "train_seeds": scn.tuning.train_seeds,
        "heldout_seeds": scn.tuning.heldout_seeds,
        "banks": report["banks"],
        "rows": rows,
        "verdict": Verdict(
            best=best,
            best_candidate=per_law[best],
            best_cost=rows[per_law[best]].heldout_cost,
            ranking=ranking,
            per_law={law: LawChoice(candidate=c, heldout_cost=rows[c].heldout_cost) for law, c in per_law.items()},
            paper_cost=rows["paper"].heldout_cost,
            paired_vs_runner_up=paired,
        ),
        "wall_s": walls,
        "not_tuned": failed,
    })


def _tune_each(key, scn, laws, steps, cma, candidates, walls, failed, say) -> None:
    """Tune each law (and CMA-ES at the same budget) into ``candidates``; ``walls`` and ``failed``
    record the time per law and the laws that could not be tuned."""
    for name in laws:
        t0 = time.perf_counter()
        s = law_scenario(scn, name)
        try:
            res = tune(key, s, steps=steps)
        except NoBoundedRunError as err:  # a law that cannot be tuned here is a finding, not a crash
            failed[s.law.name] = str(err)
            say(f"{s.law.name:15s} not tuned: {err}")
            continue
        candidates[s.law.name] = (s.law, res.params)
        line = f"{s.law.name:15s} tuned in {res.steps} steps"
        if cma:
            try:
                candidates[f"{s.law.name}/cma_es"] = (s.law, cma_es(key, s, res.evaluations, design_budget=res.design_evaluations).params)
                line += " + CMA-ES"
            except ConfigError as err:  # the optional package is missing
                line += f" (CMA-ES skipped: {err})"
        walls[s.law.name] = time.perf_counter() - t0
        say(f"{line}: {walls[s.law.name]:.1f} s")


def _row(entry, wall: float | None) -> ComparisonRow:
    """A candidate's :class:`ComparisonRow` from its held-out report entry (a ``CandidateReport``)."""
    cell = entry["heldout/sign"]
    m = cell["metrics"]
    margins = None
    if "margins" in entry:
        mg = entry["margins"]
        margins = {k: mg[k] for k in ("stable", "gain_db", "phase_deg", "delay_ms", "disk", "meets_goals", "goals")}
    return ComparisonRow(
        law=entry["law"],
        params=entry["gains"],
        heldout_cost=cell["cost"],
        iae={c: v["iae"] for c, v in m.items()},
        tv_u_per_s={c: v["tv_u_per_s"] for c, v in m.items()},
        max_u=max(v["max_u"] for v in m.values()),
        frac_saturated=max(v["frac_saturated"] for v in m.values()),
        n_diverged=cell["n_diverged"],
        margins=margins,
        tune_wall_s=wall,
    )


def _margin_cells(m: dict | None) -> str:
    """GM (the smaller of up and down), PM and disk margin of a row's design-model loop."""
    if m is None:
        return " | | "
    if not m["stable"]:
        return "unstable | | "
    gms = [abs(v) for v in (m["gain_db"]["upper"], m["gain_db"]["lower"]) if v is not None]
    gm = f"{min(gms):.2f}" if gms else "inf"
    pm = "inf" if m["phase_deg"] is None else f"{m['phase_deg']:.1f}"
    return f"{gm} | {pm} | {m['disk']['alpha']:.3f}"


def comparison_markdown(result: dict) -> str:
    """The comparison as a Markdown table, best first, with the computed verdict.

    Args:
        result: a :class:`Comparison` (or its JSON).

    Returns:
        The Markdown text.
    """
    rows = result["rows"]
    cmds = list(next(iter(rows.values()))["iae"])
    head = "| candidate | law | held-out cost | " + " | ".join(f"IAE {c}" for c in cmds) + " | " + " | ".join(f"TV(u)/s {c}" for c in cmds)
    head += " | max abs u | sat. frac | div | GM dB | PM deg | disk | parameters |"
    lines = [head, "|" + " --- |" * (head.count("|") - 1)]
    for name in sorted(rows, key=lambda n: (rows[n]["n_diverged"], rows[n]["heldout_cost"])):
        r = rows[name]
        params = ", ".join(f"{k}={v:.3g}" for k, v in r["params"].items())
        lines.append(
            f"| {name} | {r['law']} | {r['heldout_cost']:.4f} | " + " | ".join(f"{r['iae'][c]:.4f}" for c in cmds) + " | "
            + " | ".join(f"{r['tv_u_per_s'][c]:.3f}" for c in cmds)
            + f" | {r['max_u']:.2f} | {r['frac_saturated']:.3f} | {r['n_diverged']} | {_margin_cells(r.get('margins'))} | {params} |"
        )
    v = result["verdict"]
    lines += [
        "",
        f"Scenario `{result['scenario']}`: {result['steps']} steps x {result.get('restarts', 1)} restarts on {result['train_seeds']} training seeds per law; held-out"
        f" seeds {result['banks']['heldout'][0]}..{result['banks']['heldout'][1]}, SMC laws with exact sign switching.",
        f"Lowest held-out cost, each law by the better of its two tuners: **{v['best']}** ({v['best_candidate']},"
        f" {v['best_cost']:.4f}; the scenario's own parameters: {v['paper_cost']:.4f}). Ranking: "
        + ", ".join(f"{law} {v['per_law'][law]['heldout_cost']:.4f}" for law in v["ranking"]) + ".",
    ]
    pr = v.get("paired_vs_runner_up")
    if pr and pr["two_se"] is not None:
        clear = abs(pr["mean_diff"]) > pr["two_se"]
        lines.append(
            f"Per held-out seed, {pr['runner_up']} minus {v['best']}: {pr['mean_diff']:+.4f} ± {pr['two_se']:.4f} (2 s.e.) in the"
            f" per-seed cost: {'a clear margin' if clear else 'within noise: the two are tied on these seeds'}."
        )
    return "\n".join(lines) + "\n"
