"""The missile's design model scheduled on alpha *and* Mach (``[plant] design_model = "alpha_mach"``,
docs/missile.md): along the coast from Mach 4, where the alpha table stays at Mach 3, does reading
the short period at the measured alpha and the truth's Mach close the gap to the Q schedule?

    python benchmarks/alpha_mach_model.py [--laws improved] [--steps N] [--out docs/missile]

Each law is tuned on ``missile-flight`` (its own ``[tuning]``: 60 steps x 2 restarts on 16 seeds,
reverse mode) three times, with the fixed Mach 3 model, the model read at the measured alpha (at
Mach 3) and the model read at the measured alpha and the truth's Mach, and judged with ``sign`` on
the missile's 256 held-out seeds along the coast and with Mach held (``missile`` with the same
controller), next to the rows of ``alpha_model.json`` and ``gap.json`` judged on the same bank
(tuned with Mach held, and the envelope's Q schedule: quoted, not rerun). Writes ``alpha_mach_model.json`` and ``alpha_mach_model.md`` into ``--out``.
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
from tuning.compare import law_scenario
from tuning.gap import _judged
from tuning.optimize import tune
from tuning.report import heldout_report


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--laws", default="improved")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--out", default="docs/missile")
    a = ap.parse_args()
    t0 = time.perf_counter()
    out = Path(a.out)
    rows = {}
    for model in ("fixed", "alpha", "alpha_mach"):
        held = with_model(load_scenario("missile"), model)
        coast = with_model(load_scenario("missile-flight"), model)
        bank = dict(heldout_start=held.tuning.heldout_start, heldout_seeds=held.tuning.heldout_seeds)
        judged_coast = coast.replace(tuning=dataclasses.replace(coast.tuning, **bank))
        key = held.key(held.tuning.seed)
        for name in a.laws.split(","):
            s = law_scenario(coast, name)
            t1 = time.perf_counter()
            res = tune(key, s, steps=a.steps)
            wall = time.perf_counter() - t1
            print(f"{name}: tuned on missile-flight ({model}) in {wall:.1f} s", flush=True)
            cand = {f"{name}/{model}": (s.law, res.params)}
            h = heldout_report(key, held, cand, cells=("heldout/sign",))["candidates"]
            c = heldout_report(key, judged_coast, cand, cells=("heldout/sign",))["candidates"]
            for n in cand:
                rows[n] = {"law": h[n]["law"], "params": h[n]["gains"], "design_model": model, "held": _judged(h[n]["heldout/sign"]),
                           "coast": _judged(c[n]["heldout/sign"]), "tune_wall_s": wall, "tuned_on": "missile-flight"}
    held = load_scenario("missile")
    quoted = {}
    am = json.loads((out / "alpha_model.json").read_text())["rows"]
    for n in ("improved/nonlinear", "improved/alpha"):
        if n in am:
            quoted[n] = {"held": am[n]["held"]["cost"], "coast": am[n]["coast"]["cost"], "from": "alpha_model.json"}
    gap = json.loads((out / "gap.json").read_text())["rows"]
    for n, r in gap.items():
        if n.endswith("/schedule") and "nonlinear_long" in r:
            quoted[n] = {"held": r["nonlinear"]["cost"], "coast": r["nonlinear_long"]["cost"], "from": "gap.json"}
    res = {"commands": list(held.command_labels), "heldout_seeds": held.tuning.heldout_seeds, "rows": rows, "quoted": quoted,
           "wall_s": time.perf_counter() - t0, "device": jax.devices()[0].device_kind, "jax": jax.__version__}
    write_json(out / "alpha_mach_model.json", res)
    cmds = res["commands"]
    lines = [f"Tuned on `missile-flight` with each design model, judged with `sign` on {res['heldout_seeds']} held-out"
             f" missiles along the coast (30 s) and with Mach 3 held (3 s); CVaR_0.9 cost. `python benchmarks/alpha_mach_model.py`"
             f" ({res['wall_s']:.0f} s, {res['device']}, jax {res['jax']}).", "",
             "| candidate | cost, coast | cost, Mach held | IAE " + " / ".join(cmds) + " (coast) | steady rms error (coast), deg | peak fin (coast), deg | diverged |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in rows.items():
        c = r["coast"]
        lines.append(f"| {n} | {c['cost']:.4f} | {r['held']['cost']:.4f} | " + " / ".join(f"{c['iae'][k]:.3f}" for k in cmds)
                     + " | " + " / ".join(f"{c['rms_e_steady'][k]:.2f}" for k in cmds) + f" | {max(c['max_u'].values()):.1f} |"
                     f" {r['held']['n_diverged']} / {c['n_diverged']} |")
    for n, q in quoted.items():
        lines.append(f"| {n} (tuned with Mach held; {q['from']}) | {q['coast']:.4f} | {q['held']:.4f} | | | | |")
    md = "\n".join(lines) + "\n"
    (out / "alpha_mach_model.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
