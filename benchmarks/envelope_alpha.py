"""The missile's envelope over alpha* (docs/missile.md): does training over the trim alpha* matter?

    python benchmarks/envelope_alpha.py [--steps N] [--out docs/missile]

Two envelope tunes with the same tuner and budget (``missile-envelope-alpha``'s ``[tuning]``: the
same steps, restarts and 54 (point, seed) pairs per step), the fixed gains and a 4-knot schedule in
``log Q`` each:

* **over alpha***: ``missile-envelope-alpha`` itself, 18 training points (10 000 / 30 000 ft x Mach
  2, 3, 4 x alpha* -5, 0, 5 deg) x 3 seeds;
* **at alpha* = 0**: the same scenario without the axis (``missile-envelope``'s 6 points, each
  trimmed at alpha* = 0) x 9 seeds.

Every candidate (and the paper's gains) is judged with ``sign`` on two held-out sets, both under the
scheduled model: ``missile-envelope-alpha``'s 12 points drawn over (h, M, alpha*), and
``missile-envelope``'s 8 points at alpha* = 0, x 16 held-out seeds each. Writes
``envelope_alpha.json`` and ``envelope_alpha.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax
import numpy as np

from jdsmc import load_scenario
from jdsmc.analysis import heldout_points
from jdsmc.output import write_json
from jdsmc.plants import flight_points
from jdsmc.sim import GainSchedule, schedule_json
from tuning.envelope import envelope_costs, tune_envelope
from tuning.objective import aggregate_np


def judge(scn, candidates: dict, seeds: int) -> dict:
    """Each candidate on ``scn``'s held-out points x ``seeds`` held-out seeds with ``sign`` on the
    scheduled model: the scenario's aggregate, the mean, divergences and each point's mean."""
    t = scn.tuning
    pts = flight_points(scn.plant, *heldout_points(scn.envelope))
    bank = t.heldout_start + np.arange(seeds)
    sign = scn.law.replace(switching="sign")
    out = {"points": {"h_km": pts.h.tolist(), "mach": pts.M.tolist(), "Q_Pa": pts.Q.tolist(),
                      "alpha_deg": (np.zeros_like(pts.h) if pts.alpha is None else pts.alpha).tolist()}, "rows": {}}
    for name, params in candidates.items():
        per, div = envelope_costs(scn.key(t.seed), scn, params, pts, bank, law=sign, scheduled=True)
        out["rows"][name] = {"cost": aggregate_np(per.reshape(-1), t.aggregate, t.cvar_alpha), "cost_mean": float(per.mean()),
                             "n_diverged": int(div.sum()), "runs": int(div.size * len(scn.commands)), "per_point_mean": per.mean(axis=0).tolist()}
    return out


def markdown(res: dict) -> str:
    sets = list(res["judged"])
    lines = [f"Judged with `sign`, the scheduled model, {res['heldout_seeds']} held-out seeds per point; cost: CVaR_0.9 over the"
             f" (point, seed) pairs. Both tunes: {res['steps']} steps per phase, {res['restarts']} restarts, 54 (point, seed) pairs per"
             f" step. `python benchmarks/envelope_alpha.py` ({res['wall_s']:.0f} s, {res['device']}, jax {res['jax']}).", "",
             "| trained | gains | " + " | ".join(f"{s}: cost (mean)" for s in sets) + " | diverged | tune |",
             "| --- | --- | " + " | ".join("---" for _ in sets) + " | --- | --- |"]
    for name in res["judged"][sets[0]]["rows"]:
        trained, gains = name.split("/") if "/" in name else ("-", name)
        cells = [f"{res['judged'][s]['rows'][name]['cost']:.4f} ({res['judged'][s]['rows'][name]['cost_mean']:.4f})" for s in sets]
        div = " / ".join(str(res["judged"][s]["rows"][name]["n_diverged"]) for s in sets)
        tune = f"{res['tune_wall_s'][trained]:.0f} s" if trained in res["tune_wall_s"] else ""
        lines.append(f"| {trained} | {gains} | " + " | ".join(cells) + f" | {div} | {tune} |")
    over = res["judged"][sets[0]]
    lines += ["", f"Per held-out point of `{sets[0]}` (mean cost over the seeds):", "",
              "| h km | Mach | alpha* deg | " + " | ".join(over["rows"]) + " |", "| --- | --- | --- | " + " | ".join("---" for _ in over["rows"]) + " |"]
    p = over["points"]
    for i in np.argsort(p["alpha_deg"]):
        lines.append(f"| {p['h_km'][i]:.1f} | {p['mach'][i]:.2f} | {p['alpha_deg'][i]:.1f} | "
                     + " | ".join(f"{r['per_point_mean'][i]:.4f}" for r in over["rows"].values()) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None, help="steps per phase (default: the scenario's)")
    ap.add_argument("--out", default="docs/missile")
    args = ap.parse_args()
    t0 = time.perf_counter()
    over = load_scenario("missile-envelope-alpha")
    t = over.tuning
    at0 = over.replace(envelope=dataclasses.replace(over.envelope, alpha_deg=None, grid=over.envelope.grid[:2]),
                       tuning=dataclasses.replace(t, train_seeds=t.train_seeds * over.envelope.grid[2]))  # the same 54 pairs per step
    tuned, tune_s = {}, {}
    for name, scn in (("alpha* = 0", at0), ("over alpha*", over)):
        s0 = time.perf_counter()
        res = tune_envelope(scn.key(scn.tuning.seed), scn, steps=args.steps)
        tune_s[name] = time.perf_counter() - s0
        tuned[f"{name}/fixed"], tuned[f"{name}/schedule"] = res.fixed, res.schedule
        print(f"tuned {name}: {tune_s[name]:.1f} s", flush=True)
    cands = {"paper": over.params, **tuned}
    at0_judge = load_scenario("missile-envelope")
    seeds = t.heldout_seeds
    judged = {"over alpha* (12 points)": judge(over, cands, seeds), "alpha* = 0 (missile-envelope's 8 points)": judge(at0_judge, cands, seeds)}
    res = {"heldout_seeds": seeds, "steps": args.steps or t.steps, "restarts": t.restarts, "tune_wall_s": tune_s,
           "gains": {k: over.law.as_dict(v) for k, v in cands.items() if not isinstance(v, GainSchedule)},
           "judged": judged, "wall_s": time.perf_counter() - t0, "device": jax.devices()[0].device_kind, "jax": jax.__version__}
    res["schedules"] = {k: schedule_json(over.law, v, over.T) for k, v in cands.items() if isinstance(v, GainSchedule)}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "envelope_alpha.json", res)
    (out / "envelope_alpha.md").write_text(markdown(json.loads((out / "envelope_alpha.json").read_text())), encoding="utf-8")
    print(markdown(res))


if __name__ == "__main__":
    main()
