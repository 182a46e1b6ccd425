"""The missile with the controller's design model scheduled on alpha (``[plant] design_model``,
docs/missile.md): does reading the short period of the trim where the missile flies close the
design-model gap that the fixed Mach 3, alpha* = 0 model opens?

    python benchmarks/alpha_model.py [--laws improved,traditional,power_rate,super_twisting] [--command-laws improved] [--out docs/missile]

Each law is tuned on ``missile-alpha`` (the scenario's own ``[tuning]``, every step on the truth, as
the design gap tunes on the missile) with the model read at the measured alpha, and the laws of
``--command-laws`` also with it read at the commanded alpha. Every candidate is judged with
``sign`` on the missile's held-out bank (the same seeds and sampled missiles as
``benchmarks/design_gap.py``), Mach held (3 s) and along the coast from Mach 4 (``missile-flight``,
30 s; the table stays at the design Mach there), next to the gap study's own candidates from
``gap.json`` (each law tuned on the missile with the fixed model; the paper's gains), judged again
here on the same bank. Writes ``alpha_model.json`` and ``alpha_model.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax

from jdsmc import load_scenario
from jdsmc.output import write_json
from tuning.compare import law_scenario
from tuning.gap import SHOWN, _judged
from tuning.optimize import tune
from tuning.report import heldout_report

MODEL_BASED = ("improved", "traditional", "power_rate", "super_twisting")


def with_model(scn, design_model: str):
    return scn.replace(plant=scn.plant.replace(design_model=design_model))


def judge(key, held, coast, cands: dict) -> dict:
    """``cands`` ``{name: (law, params)}`` judged on the held-Mach scenario and along the coast."""
    if not cands:
        return {}
    a = heldout_report(key, held, cands, cells=("heldout/sign",))["candidates"]
    b = heldout_report(key, coast.replace(tuning=dataclasses.replace(coast.tuning, heldout_start=held.tuning.heldout_start,
                                                                      heldout_seeds=held.tuning.heldout_seeds)),
                       cands, cells=("heldout/sign",))["candidates"]
    return {n: {"law": a[n]["law"], "params": a[n]["gains"], "held": _judged(a[n]["heldout/sign"]), "coast": _judged(b[n]["heldout/sign"])}
            for n in cands}


def markdown(res: dict) -> str:
    cmds = res["commands"]
    lines = [f"Judged with `sign` on {res['heldout_seeds']} held-out missiles (`missile`'s bank), Mach 3 held (3 s) and coasting from"
             " Mach 4 (`missile-flight`, 30 s). Cost: the scenario's CVaR_0.9. `python benchmarks/alpha_model.py`"
             f" ({res['wall_s']:.0f} s, {res['device']}, jax {res['jax']}).", "",
             "| candidate | design model | tuned on | cost, Mach held | cost, coast | IAE " + " / ".join(cmds) + " (held) | peak fin (held), deg | diverged |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, row in res["rows"].items():
        h, c = row["held"], row["coast"]
        iae = " / ".join(f"{h['iae'][k]:.3f}" for k in cmds)
        fin = max(h["max_u"].values())
        lines.append(f"| {name} | {row['design_model']} | {row['tuned_on']} | {h['cost']:.4f} | {c['cost']:.4f} | {iae} | {fin:.1f} |"
                     f" {h['n_diverged']} / {c['n_diverged']} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--laws", default=",".join(MODEL_BASED))
    ap.add_argument("--command-laws", default="improved")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--out", default="docs/missile")
    a = ap.parse_args()
    t0 = time.perf_counter()
    out = Path(a.out)
    gap = json.loads((out / "gap.json").read_text())
    fixed, alpha = load_scenario("missile"), load_scenario("missile-alpha")
    coast = load_scenario("missile-flight")
    key = fixed.key(fixed.tuning.seed)
    rows, walls = {}, {}
    for variant, design_model, names in (("alpha", "alpha", a.laws.split(",")), ("alpha_command", "alpha_command", a.command_laws.split(","))):
        cands = {}
        held = with_model(alpha, design_model)
        for name in filter(None, names):
            s = law_scenario(held, name)
            if s.tuning.design_fraction:  # every step on the truth, as the gap study's missile-tuned designs
                s = s.replace(tuning=dataclasses.replace(s.tuning, design_fraction=0.0))
            t1 = time.perf_counter()
            res = tune(key, s, steps=a.steps)
            walls[f"{name}/{variant}"] = time.perf_counter() - t1
            cands[f"{name}/{variant}"] = (s.law, res.params)
            print(f"{name}/{variant}: tuned on {held.name} ({design_model}) in {walls[f'{name}/{variant}']:.1f} s", flush=True)
        if variant == "alpha":
            cands["paper/alpha"] = (alpha.law, alpha.params)
        for n, row in judge(key, held, with_model(coast, design_model), cands).items():
            rows[n] = {**row, "design_model": design_model, "tuned_on": "paper" if n.startswith("paper") else held.name,
                       **({"tune_wall_s": walls[n]} if n in walls else {})}
    # the gap study's designs with the fixed model, judged again on the same bank
    known = {}
    for n, r in gap["rows"].items():
        if n == "paper" or (n.endswith("/nonlinear") and n.split("/")[0] in a.laws.split(",")):
            law = law_scenario(fixed, r["law"]).law
            known[n] = (law, law.params(**r["params"]))
    for n, row in judge(key, fixed, coast, known).items():
        rows[n] = {**row, "design_model": "fixed", "tuned_on": "paper" if n == "paper" else "missile",
                   "gap_json_cost": {"held": gap["rows"][n]["nonlinear"]["cost"], "coast": gap["rows"][n]["nonlinear_long"]["cost"]}}
    res = {"commands": list(fixed.command_labels), "heldout_seeds": fixed.tuning.heldout_seeds, "shown": list(SHOWN), "rows": rows,
           "wall_s": time.perf_counter() - t0, "device": jax.devices()[0].device_kind, "jax": jax.__version__}
    write_json(out / "alpha_model.json", res)
    md = markdown(res)
    (out / "alpha_model.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
