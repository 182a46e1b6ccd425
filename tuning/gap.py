"""The design-model gap: does a design made on the linear model survive the nonlinear vehicle?

For each law, the same tuner (:func:`tuning.optimize.tune`, the scenario's ``[tuning]``) runs twice:
(a) on the ``linear`` scenario, whose truth is the design model's own form (the winged-cone's
short-period linearisation, perturbed per seed), and (b) on the ``nonlinear`` scenario, whose truth is
the vehicle. Every candidate, and the scenario's own parameters (``paper``), is then judged on the
*nonlinear* truth on the same held-out seeds and vehicles with exact ``sign`` switching, over the
scenario's horizon and over a longer one (where ``V``, ``h`` and ``Q`` have drifted further). The
linear-tuned candidates are also judged on the linear truth: what the linear design predicted.
The gap of a linear design is its nonlinear held-out cost minus that prediction.

Gain schedules (``schedules``: tuned elsewhere, e.g. over the missile's envelope) join as candidates
``<law>/schedule``: on the held-Mach scenario read at its design point's ``Q`` (where the scheduled
model is the design model), on the long scenario (the missile's coast) read from the table at the
truth's measured Mach with the scheduled model (:mod:`jdsmc.sim`). With ``margin_mach``, every
candidate's design-loop margins at those Mach numbers along the coast (the plant flown there; a
fixed design keeps its one model, a schedule its scheduled one).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from jdsmc.analysis import experiment, glide_monte_carlo, seed_indices
from jdsmc.common import ConfigError, map_chunks
from jdsmc.config import Scenario
from jdsmc.plants.missile._aero import FT
from jdsmc.sim import GainSchedule, schedule_json, schedule_params, summarize
from tuning.compare import DEFAULT_LAWS, law_scenario
from tuning.margins import envelope_margins
from tuning.objective import aggregate_np, batch_cost, objective
from tuning.optimize import NoBoundedRunError, tune
from tuning.report import heldout_report

__all__ = ["design_gap", "gap_markdown"]

#: Per command: the metrics the gap table shows (mean over held-out seeds).
SHOWN = ("iae", "tv_u_per_s", "rms_e_steady", "max_u", "max_rate")


def _judged(cell: dict) -> dict:
    return {
        "cost": cell["cost"],
        "n_diverged": cell["n_diverged"],
        **{m: {c: v[m] for c, v in cell["metrics"].items()} for m in SHOWN},
    }


def flight_cell(key, scn: Scenario, law, sched: GainSchedule) -> dict:
    """A schedule judged on the held-out seeds of ``scn``'s own flight, in :func:`_judged`'s form:
    the scenario's cost rule over the per-seed costs, the divergences, and each of :data:`SHOWN`
    per command (the mean over the runs that did not diverge)."""
    t = scn.tuning
    law = law.replace(switching="sign", width=t.width_final)
    seeds = t.heldout_start + np.arange(t.heldout_seeds)
    exp, obj = experiment(scn), objective(scn).replace(aggregate="mean", tail=None)
    per_seed = map_chunks(lambda s: batch_cost(exp, obj, law, sched, key, s)[1][0], seed_indices(seeds), 64, mesh=None)
    runs = glide_monte_carlo(key, scn, sched, len(seeds), law=law, start=int(seeds[0]))
    summ = {lab: summarize({m: runs.metrics[m][:, c] for m in SHOWN}, runs.diverged[:, c]) for c, lab in enumerate(scn.command_labels)}
    return {"cost": aggregate_np(np.asarray(per_seed), t.aggregate, t.cvar_alpha), "n_diverged": int(runs.diverged.sum()),
            **{m: {lab: v.metrics[m].mean for lab, v in summ.items()} for m in SHOWN}}


def flight_margins(scn: Scenario, law, params, mach) -> dict:
    """The design loop's margins of ``params`` (a schedule: on its scheduled model; fixed gains: on
    the scenario's one design model) on the plant flown at each Mach of ``mach`` at the scenario's
    altitude (:func:`tuning.margins.envelope_margins`)."""
    fl = experiment(scn).flight  # its knots' altitudes: where the plant is flown along the flight
    h = np.interp(np.asarray(mach, float), np.asarray(fl.mach, float), np.asarray(fl.h_km, float))
    m = envelope_margins(scn, params, h, np.asarray(mach, float), law=law, scheduled=isinstance(params, GainSchedule))
    return {"mach": [float(v) for v in mach], "stable": [bool(v) for v in m["stable"]], "disk_alpha": [float(v) for v in m["disk_alpha"]],
            "meets_mil": [bool(v) for v in m["meets_mil"]]}


def design_gap(
    key,
    nonlinear: Scenario,
    linear: Scenario,
    laws=DEFAULT_LAWS,
    *,
    steps: int | None = None,
    long_horizon: float = 30.0,
    long_scenario: Scenario | None = None,
    schedules: dict | None = None,
    margin_mach=None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Tune each of ``laws`` on ``linear`` and on ``nonlinear``; judge all on ``nonlinear`` (its
    horizon and ``long_horizon`` s) and the linear designs on ``linear`` too (module docstring).
    Returns a JSON-ready dict: ``rows[candidate]`` with ``law``, ``tuned_on``, ``params`` and the
    judged cells ``nonlinear``, ``nonlinear_long`` (and ``linear`` for linear designs). ``key``:
    the PRNG key of every draw (``nonlinear.key([tuning] seed)`` in the benchmark). ``long_scenario``:
    judge on this scenario instead of ``nonlinear`` over ``long_horizon`` (the missile's coasting
    flight: the same commands, another truth and horizon). ``schedules``: ``{law name: (law,
    GainSchedule)}`` judged as ``<law>/schedule`` (module docstring; needs ``long_scenario``, a
    flight). ``margin_mach``: Mach numbers along the flight where every candidate's margins are
    computed (row ``margins_flight``)."""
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
    # the long scenario is judged on the nonlinear scenario's held-out bank, whatever its own [tuning] sizes
    long = long.replace(tuning=dataclasses.replace(long.tuning, heldout_start=nonlinear.tuning.heldout_start,
                                                   heldout_seeds=nonlinear.tuning.heldout_seeds))
    schedules = dict(schedules or {})
    if schedules and long_scenario is None:
        raise ConfigError("design_gap: schedules are judged along a flight: give long_scenario (e.g. missile-flight)")
    at_design = {}
    if schedules:
        p = nonlinear.plant
        Q0 = p.flown_at(float(np.asarray(p.trim.h)) * FT / 1000, float(np.asarray(p.trim.mach))).Q  # the missile's design point
        for name, (law, sched) in schedules.items():  # read at the design point: its scheduled model is the design model
            at_design[f"{name}/schedule"] = (law, law.runtime(schedule_params(law, sched, Q0, nonlinear.T))[1])
    judged = heldout_report(key, nonlinear, {**candidates, **at_design}, cells=("heldout/sign",))["candidates"]
    judged_long = heldout_report(key, long, candidates, cells=("heldout/sign",))["candidates"]
    linear_cands = {k: v for k, v in candidates.items() if k == "paper" or k.endswith("/linear")}
    predicted = heldout_report(key, linear, linear_cands, cells=("heldout/sign",))["candidates"]
    say(f"judged {len(candidates)} candidates on {nonlinear.tuning.heldout_seeds} held-out seeds: {time.perf_counter() - t0:.1f} s")
    rows = {}
    for cand, entry in judged.items():
        if cand in at_design:  # the schedules' rows below
            continue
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
        if margin_mach is not None:
            row["margins_flight"] = flight_margins(long, *candidates[cand], margin_mach)
        rows[cand] = row
    for name, (law, sched) in schedules.items():
        cand = f"{name}/schedule"
        entry = judged[cand]
        rows[cand] = {"law": entry["law"], "tuned_on": "schedule", "schedule": schedule_json(law, sched, nonlinear.T),
                      "params": entry["gains"], "nonlinear": _judged(entry["heldout/sign"]), "nonlinear_long": flight_cell(key, long, law, sched)}
        if margin_mach is not None:
            rows[cand]["margins_flight"] = flight_margins(long, law, sched, margin_mach)
        say(f"{cand:28s} judged along {long.name}")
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
        **({"margin_mach": [float(v) for v in margin_mach]} if margin_mach is not None else {}),
    }


def _min_margin(row: dict) -> str:
    m = row.get("margins_flight")
    if m is None:
        return ""
    bad = [f"{M:g}" for M, ok in zip(m["mach"], m["stable"], strict=True) if not ok]
    return f"{min(m['disk_alpha']):.3f}" + (f" (unstable at M {', '.join(bad)})" if bad else "")


def gap_markdown(result: dict) -> str:
    """The design-model gap as Markdown tables: cost and divergences, then per command (tracking,
    then peak fin and fin rate)."""
    rows, cmds = result["rows"], result["commands"]
    margins = "margin_mach" in result
    lines = [
        f"Judged on `{result['nonlinear_scenario']}` (the nonlinear vehicle), {result['heldout_seeds']} held-out seeds and"
        f" vehicles, exact `sign` switching; 'predicted' = the same seeds on `{result['linear_scenario']}` (linear truth)."
        + (f" Margins: the smallest disk margin alpha of the design loop at Mach {', '.join(f'{v:g}' for v in result['margin_mach'])}"
           " along the flight." if margins else ""),
        "",
        f"| candidate | tuned on | predicted cost (linear) | cost, {result['horizon_s']:g} s | gap | div |"
        f" cost, {result.get('long_scenario', result['nonlinear_scenario'])} {result['long_horizon_s']:g} s | div |" + (" min disk margin |" if margins else ""),
        "| --- | --- | --- | --- | --- | --- | --- | --- |" + (" --- |" if margins else ""),
    ]
    order = sorted(rows, key=lambda n: (rows[n]["law"], n != "paper", rows[n]["tuned_on"]))
    for n in order:
        r = rows[n]
        pred = f"{r['linear']['cost']:.4f}" if "linear" in r else ""
        gap = f"{r['gap']:+.4f}" if "gap" in r else ""
        lines.append(
            f"| {n} | {r['tuned_on']} | {pred} | {r['nonlinear']['cost']:.4f} | {gap} | {r['nonlinear']['n_diverged']} |"
            f" {r['nonlinear_long']['cost']:.4f} | {r['nonlinear_long']['n_diverged']} |" + (f" {_min_margin(r)} |" if margins else "")
        )
    for title, cell in (("the nonlinear truth", "nonlinear"), (result.get("long_scenario", "the long horizon"), "nonlinear_long")):
        lines += ["", f"Per command on {title} (held-out means; IAE deg s, TV(u)/s deg/s, steady rms(e) deg):", ""]
        head = "| candidate | " + " | ".join(f"IAE {c} | TV/s {c} | rms e {c}" for c in cmds) + " |"
        lines += [head, "|" + " --- |" * (head.count("|") - 1)]
        for n in order:
            m = rows[n][cell]
            lines.append(f"| {n} | " + " | ".join(f"{m['iae'][c]:.4f} | {m['tv_u_per_s'][c]:.1f} | {m['rms_e_steady'][c]:.4f}" for c in cmds) + " |")
    lines += ["", "Peak commanded fin (deg) and fin rate (deg/s), held-out means, held Mach / flight:", ""]
    head = "| candidate | " + " | ".join(f"fin {c} | rate {c}" for c in cmds) + " |"
    lines += [head, "|" + " --- |" * (head.count("|") - 1)]
    for n in order:
        a, b = rows[n]["nonlinear"], rows[n]["nonlinear_long"]
        lines.append(f"| {n} | " + " | ".join(f"{a['max_u'][c]:.1f} / {b['max_u'][c]:.1f} | {a['max_rate'][c]:.0f} / {b['max_rate'][c]:.0f}"
                                             for c in cmds) + " |")
    return "\n".join(lines) + "\n"
