"""The design-model gap: does a design made on the linear model survive the nonlinear vehicle?

For each law, the same tuner (:func:`tuning.optimize.tune`, the scenario's ``[tuning]``) runs twice:
(a) on the ``linear`` scenario, whose truth is the design model's own form (the winged-cone's
short-period linearisation, perturbed per seed), and (b) on the ``nonlinear`` scenario, whose truth is
the vehicle. Every candidate, and the scenario's own parameters (``paper``), is then judged on the
*nonlinear* truth on the same held-out seeds and vehicles with exact ``sign`` switching, over the
scenario's horizon and over a longer one (where ``V``, ``h`` and ``Q`` have drifted further). The
linear-tuned candidates are also judged on the linear truth: what the linear design predicted.
The gap of a linear design is its nonlinear held-out cost minus that prediction.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

from jdsmc.errors import ConfigError
from jdsmc.scenario import Scenario
from tuning.compare import DEFAULT_LAWS, law_scenario
from tuning.optimize import NoBoundedRunError, tune
from tuning.report import heldout_report

__all__ = ["design_gap", "gap_markdown"]

#: Per command: the metrics the gap table shows (mean over held-out seeds).
SHOWN = ("iae", "tv_u_per_s", "rms_e_steady", "max_u")


def _judged(cell: dict) -> dict:
    return {
        "cost": cell["cost"],
        "n_diverged": cell["n_diverged"],
        **{m: {c: v[m] for c, v in cell["metrics"].items()} for m in SHOWN},
    }


def design_gap(
    key,
    nonlinear: Scenario,
    linear: Scenario,
    laws=DEFAULT_LAWS,
    *,
    steps: int | None = None,
    long_horizon: float = 30.0,
    long_scenario: Scenario | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Tune each of ``laws`` on ``linear`` and on ``nonlinear``; judge all on ``nonlinear`` (its
    horizon and ``long_horizon`` s) and the linear designs on ``linear`` too (module docstring).
    Returns a JSON-ready dict: ``rows[candidate]`` with ``law``, ``tuned_on``, ``params`` and the
    judged cells ``nonlinear``, ``nonlinear_long`` (and ``linear`` for linear designs). ``key``:
    the PRNG key of every draw (``nonlinear.key([tuning] seed)`` in the benchmark). ``long_scenario``:
    judge on this scenario instead of ``nonlinear`` over ``long_horizon`` (the missile's coasting
    flight: the same commands, another truth and horizon)."""
    if nonlinear.commands != linear.commands or nonlinear.N != linear.N or nonlinear.T != linear.T:
        raise ConfigError("design_gap: the two scenarios must have the same commands, T and horizon (only the truth differs)")
    if long_scenario is not None:
        if long_scenario.commands != nonlinear.commands or long_scenario.T != nonlinear.T:
            raise ConfigError("design_gap: long_scenario must have the commands and T of the nonlinear scenario")
        long_horizon = long_scenario.horizon
    elif not long_horizon > nonlinear.horizon:
        raise ConfigError(f"design_gap: long_horizon = {long_horizon} s must be > the scenario's horizon {nonlinear.horizon} s")
    say = progress or (lambda line: None)
    candidates = {"paper": (nonlinear.law, nonlinear.params)}
    walls: dict[str, float] = {}
    failed: dict[str, str] = {}
    for name in laws:
        for source, scn in (("linear", linear), ("nonlinear", nonlinear)):
            t0 = time.perf_counter()
            s = law_scenario(scn, name)
            if source == "nonlinear" and s.tuning.design_fraction:  # "tuned on the truth" means every step on it
                s = s.replace(tuning=dataclasses.replace(s.tuning, design_fraction=0.0))
            try:
                res = tune(key, s, steps=steps)
            except NoBoundedRunError as err:
                failed[f"{s.law.name}/{source}"] = str(err)
                say(f"{s.law.name}/{source}: not tuned: {err}")
                continue
            cand = f"{s.law.name}/{source}"
            candidates[cand] = (s.law, res.params)
            walls[cand] = time.perf_counter() - t0
            say(f"{cand:28s} tuned in {walls[cand]:.1f} s")
    t0 = time.perf_counter()
    long = long_scenario if long_scenario is not None else nonlinear.replace(horizon=float(long_horizon), steady_start=nonlinear.steady_start)
    judged = heldout_report(key, nonlinear, candidates, cells=("heldout/sign",))["candidates"]
    judged_long = heldout_report(key, long, candidates, cells=("heldout/sign",))["candidates"]
    linear_cands = {k: v for k, v in candidates.items() if k == "paper" or k.endswith("/linear")}
    predicted = heldout_report(key, linear, linear_cands, cells=("heldout/sign",))["candidates"]
    say(f"judged {len(candidates)} candidates on {nonlinear.tuning.heldout_seeds} held-out seeds: {time.perf_counter() - t0:.1f} s")
    rows = {}
    for cand, entry in judged.items():
        row = {
            "law": entry["law"],
            "tuned_on": "paper" if cand == "paper" else cand.split("/")[1],
            "params": entry["gains"],
            "nonlinear": _judged(entry["heldout/sign"]),
            "nonlinear_long": _judged(judged_long[cand]["heldout/sign"]),
        }
        if cand in predicted:
            row["linear"] = _judged(predicted[cand]["heldout/sign"])
            row["gap"] = row["nonlinear"]["cost"] - row["linear"]["cost"]
        if cand in walls:
            row["tune_wall_s"] = walls[cand]
        rows[cand] = row
    return {
        "nonlinear_scenario": nonlinear.name,
        "linear_scenario": linear.name,
        "long_scenario": long.name,
        "commands": list(nonlinear.command_labels),
        "horizon_s": nonlinear.horizon,
        "long_horizon_s": float(long_horizon),
        "steps": nonlinear.tuning.steps if steps is None else steps,
        "heldout_seeds": nonlinear.tuning.heldout_seeds,
        "rows": rows,
        "not_tuned": failed,
    }


def gap_markdown(result: dict) -> str:
    """The design-model gap as Markdown tables: cost and divergences, then per command."""
    rows, cmds = result["rows"], result["commands"]
    lines = [
        f"Judged on `{result['nonlinear_scenario']}` (the nonlinear vehicle), {result['heldout_seeds']} held-out seeds and"
        f" vehicles, exact `sign` switching; 'predicted' = the same seeds on `{result['linear_scenario']}` (linear truth).",
        "",
        f"| candidate | tuned on | predicted cost (linear) | cost, {result['horizon_s']:g} s | gap | div |"
        f" cost, {result.get('long_scenario', result['nonlinear_scenario'])} {result['long_horizon_s']:g} s | div |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    order = sorted(rows, key=lambda n: (rows[n]["law"], n != "paper", rows[n]["tuned_on"]))
    for n in order:
        r = rows[n]
        pred = f"{r['linear']['cost']:.4f}" if "linear" in r else ""
        gap = f"{r['gap']:+.4f}" if "gap" in r else ""
        lines.append(
            f"| {n} | {r['tuned_on']} | {pred} | {r['nonlinear']['cost']:.4f} | {gap} | {r['nonlinear']['n_diverged']} |"
            f" {r['nonlinear_long']['cost']:.4f} | {r['nonlinear_long']['n_diverged']} |"
        )
    lines += ["", "Per command on the nonlinear truth (held-out means; IAE deg s, TV(u)/s deg/s, steady rms(e) deg):", ""]
    head = "| candidate | " + " | ".join(f"IAE {c} | TV/s {c} | rms e {c}" for c in cmds) + " |"
    lines += [head, "|" + " --- |" * (head.count("|") - 1)]
    for n in order:
        m = rows[n]["nonlinear"]
        lines.append(f"| {n} | " + " | ".join(f"{m['iae'][c]:.4f} | {m['tv_u_per_s'][c]:.1f} | {m['rms_e_steady'][c]:.4f}" for c in cmds) + " |")
    return "\n".join(lines) + "\n"
