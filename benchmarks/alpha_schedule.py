"""Gains scheduled on alpha on the missile (tuning/alpha_schedule.py, docs/missile.md): what does
reading the gains at the measured alpha buy, on the one design model (Mach 3, alpha* = 0: the
classic gain schedule) and where the design model is itself read at the measured alpha?

    python benchmarks/alpha_schedule.py [--knots 5] [--steps N] [--out docs/missile]

For ``missile`` and ``missile-alpha``, what ``jdsmc tune --schedule-knots K`` runs
(:func:`tuning.pipeline.tune_alpha_and_judge`, each scenario's own ``[tuning]``): the fixed tune,
then from its gains, with the same budget each, the fixed gains continued and a K-knot schedule.
The paper's gains, the continued fixed gains and the schedule are judged with ``sign`` on the
missile's 256 held-out seeds, Mach held (3 s), and along the coast from Mach 4 (``missile-flight``
with the same controller: its tables stay at Mach 3), with the margins of the loop frozen at each
knot's trim. Writes ``alpha_schedule.json``, ``alpha_schedule.md`` and each schedule's figure
(``alpha_schedule_<model>.png``) into ``--out``; ``--figures-only`` redraws the figures from the JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax
from alpha_model import with_model  # benchmarks/ is the script's directory

from jdsmc import load_scenario
from jdsmc.output import write_json
from tuning.alpha_schedule import alpha_schedule_report
from tuning.pipeline import tune_alpha_and_judge


def _row(held, coast, tune_s=None) -> dict:
    h, c = held.heldout_sign, coast.heldout_sign
    cmds = list(h.metrics)
    return {"held": {"cost": h.cost, "n_diverged": h.n_diverged, "iae": {k: h.metrics[k]["iae"] for k in cmds},
                     "tv_u_per_s": {k: h.metrics[k]["tv_u_per_s"] for k in cmds}, "max_u": {k: h.metrics[k]["max_u"] for k in cmds}},
            "coast": {"cost": c.cost, "n_diverged": c.n_diverged, "iae": {k: c.metrics[k]["iae"] for k in cmds}},
            "margins": held.margins.to_json(), "gains": held.gains, **({} if tune_s is None else {"tune_wall_s": tune_s})}


def markdown(res: dict) -> str:
    cmds = res["commands"]
    lines = [f"Judged with `sign` on {res['heldout_seeds']} held-out missiles (`missile`'s bank), Mach 3 held (3 s) and coasting from"
             f" Mach 4 (`missile-flight`'s 30 s with the same controller). Cost: the scenario's CVaR_0.9. Schedules: {res['knots']} knots"
             f" over +-20 deg of the measured alpha. `python benchmarks/alpha_schedule.py` ({res['wall_s']:.0f} s, {res['device']},"
             f" jax {res['jax']}).", "",
             "| design model | gains | cost, Mach held | cost, coast | IAE " + " / ".join(cmds) + " (held) | TV(u)/s " + " / ".join(cmds)
             + " (held) | min disk margin over the knots | diverged |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, row in res["rows"].items():
        model, cand = name.split("/")
        h, c, m = row["held"], row["coast"], row["margins"]
        disk = min(m["disk_alpha"]) if all(m["stable"]) else 0.0
        lines.append(f"| {model} | {cand} | {h['cost']:.4f} | {c['cost']:.4f} | " + " / ".join(f"{h['iae'][k]:.3f}" for k in cmds)
                     + " | " + " / ".join(f"{h['tv_u_per_s'][k]:.2f}" for k in cmds) + f" | {disk:.3f} | {h['n_diverged']} / {c['n_diverged']} |")
    return "\n".join(lines) + "\n"


SCENARIOS = (("missile", "fixed"), ("missile-alpha", "alpha"))


def figures(res: dict, out: Path) -> None:
    """Each schedule's gains along alpha against its fixed gains (tuning.plots.alpha_schedule_figure)."""
    from jdsmc.output.plots import save
    from jdsmc.sim import schedule_from_json
    from tuning.plots import alpha_schedule_figure

    for name, model in SCENARIOS:
        scn = load_scenario(name)
        rows = res["rows"]
        sched = schedule_from_json(rows[f"{model}/schedule"]["gains"], scn.law, scn.T)
        save(alpha_schedule_figure(scn, sched, scn.law.params(**rows[f"{model}/fixed"]["gains"])), out / f"alpha_schedule_{model}.png")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--knots", type=int, default=5)
    ap.add_argument("--steps", type=int)
    ap.add_argument("--out", default="docs/missile")
    ap.add_argument("--figures-only", action="store_true")
    a = ap.parse_args()
    t0 = time.perf_counter()
    out = Path(a.out)
    if a.figures_only:
        figures(json.loads((out / "alpha_schedule.json").read_text()), out)
        return
    fixed = load_scenario("missile")
    coast = load_scenario("missile-flight")
    coast = coast.replace(tuning=dataclasses.replace(coast.tuning, heldout_start=fixed.tuning.heldout_start,
                                                     heldout_seeds=fixed.tuning.heldout_seeds))
    rows = {}
    for name, model in SCENARIOS:
        scn = load_scenario(name)
        scn = scn.replace(tuning=dataclasses.replace(scn.tuning, schedule_knots=a.knots))
        key = scn.key(scn.tuning.seed)
        run = tune_alpha_and_judge(key, scn, steps=a.steps)
        print(f"{name}: tuned in {run.tune_s:.1f} s", flush=True)
        on_coast = with_model(coast, model)
        judged = alpha_schedule_report(key, on_coast, run.candidates)
        for cand in run.candidates:
            rows[f"{model}/{cand}"] = _row(run.report.rows[cand], judged.rows[cand], run.tune_s if cand == "schedule" else None)
    res = {"commands": list(fixed.command_labels), "heldout_seeds": fixed.tuning.heldout_seeds, "knots": a.knots, "rows": rows,
           "wall_s": time.perf_counter() - t0, "device": jax.devices()[0].device_kind, "jax": jax.__version__}
    write_json(out / "alpha_schedule.json", res)
    md = markdown(res)
    (out / "alpha_schedule.md").write_text(md)
    figures(res, out)
    print(md)


if __name__ == "__main__":
    main()
