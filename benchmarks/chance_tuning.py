"""Tuning for the chance of failure (docs/readiness.md): the scenario's default CVaR tune against the
same tune with the chance term on (``[tuning] w_chance``), both judged by the readiness report on
the same held-out seeds, with what the chance term costs in IAE and TV(u).

    python benchmarks/chance_tuning.py [--scenario robust] [--w-chance 1.0] [--seeds 1000] [--out docs/readiness]

Writes ``chance.json`` and ``chance.md`` into ``--out`` and prints the table. Nothing here is chosen
after seeing a result: the weight is the script's default (1.0, the size of one full violation
against a tuned cost of about 0.6), the requirements are the scenario's own.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from jdsmc import load_scenario, monte_carlo
from jdsmc.output import write_json
from tuning import reference_candidates, tune
from tuning.readiness import readiness


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="robust")
    ap.add_argument("--w-chance", type=float, default=1.0)
    ap.add_argument("--seeds", type=int, default=1000)
    ap.add_argument("--out", default="docs/readiness")
    a = ap.parse_args()
    scn = load_scenario(a.scenario)
    key = scn.key(scn.tuning.seed)
    runs, walls = {}, {}
    for name, w in (("cvar", 0.0), ("chance", a.w_chance)):
        s = scn.replace(tuning=dataclasses.replace(scn.tuning, w_chance=w))
        t0 = time.perf_counter()
        runs[name] = tune(key, s).params
        walls[name] = time.perf_counter() - t0
        print(f"tuned {name} (w_chance = {w:g}) in {walls[name]:.1f} s: {scn.law.as_dict(runs[name])}", flush=True)
    cands = {"paper": reference_candidates(scn)["paper"], **{k: (scn.law, p) for k, p in runs.items()}}
    rep = readiness(scn.key(), scn, cands, n_seeds=a.seeds)
    rows = {}
    for c in rep.candidates:
        law, params = cands[c.name]
        mc = monte_carlo(scn.key(), scn, params, a.seeds, law=law, start=rep.start)
        rows[c.name] = {
            "params": dict(c.params),
            "passes": c.passes,
            "violations": {v.requirement: v.violations for v in c.verdicts},
            "upper": {v.requirement: v.upper for v in c.verdicts},
            "iae": {lab: mc.summary[lab].metrics["iae"].mean for lab in mc.commands},
            "tv_u_per_s": {lab: mc.summary[lab].metrics["tv_u_per_s"].mean for lab in mc.commands},
            "tune_s": walls.get(c.name),
        }
    data = {"scenario": scn.name, "w_chance": a.w_chance, "chance_width": scn.tuning.chance_width, "n_seeds": a.seeds, "start": rep.start,
            "confidence": rep.confidence, "allowed": rep.allowed, "rows": rows}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "chance.json", data)
    text = markdown(data, [r.name for r in rep.requirements])
    (out / "chance.md").write_text(text, encoding="utf-8")
    print(text)


def markdown(d: dict, reqs: list[str]) -> str:
    names = list(d["rows"])
    lines = [f"# Tuning for the chance of failure on `{d['scenario']}`", "",
             f"Violations of each requirement on the same {d['n_seeds']} held-out seeds ({d['start']} ..), sign switching; `cvar` is the"
             f" scenario's default tune, `chance` the same tune with `w_chance = {d['w_chance']:g}` (width {d['chance_width']:g}).",
             f" In brackets: the exact one-sided {100 * d['confidence']:g} % upper bound of P(violation).", "",
             "| requirement | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for r in reqs:
        lines.append(f"| {r} | " + " | ".join(f"{d['rows'][n]['violations'][r]} ({100 * d['rows'][n]['upper'][r]:.3g} %)" for n in names) + " |")
    lines.append("| all pass | " + " | ".join("yes" if d["rows"][n]["passes"] else "no" for n in names) + " |")
    for m, unit in (("iae", "deg s"), ("tv_u_per_s", "deg/s")):
        for lab in d["rows"][names[0]][m]:
            lines.append(f"| mean {m} {lab} ({unit}) | " + " | ".join(f"{d['rows'][n][m][lab]:.4g}" for n in names) + " |")
    lines.append("| tune wall (s) | " + " | ".join("-" if d["rows"][n]["tune_s"] is None else f"{d['rows'][n]['tune_s']:.0f}" for n in names) + " |")
    lines.append("")
    lines.append("Gains: " + "; ".join(f"{n}: " + ", ".join(f"{k}={v:.4g}" for k, v in d["rows"][n]["params"].items()) for n in names))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
