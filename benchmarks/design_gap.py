"""The design-model gap on a vehicle: every law tuned on its linear design model and on the nonlinear
vehicle, all judged held-out with ``sign`` on the vehicle (tuning/gap.py).

    python benchmarks/design_gap.py [--vehicle winged-cone|missile] [--steps 150] [--laws improved,pid] [--out DIR]
    python benchmarks/design_gap.py --plot-only      # the figure from an existing gap.json

Writes ``gap.json``, ``gap.md`` and a figure (seed 0 of three candidates on the nominal vehicle:
the winged-cone's pull-up, ``pullup.png``; the missile's 15 deg step while coasting from Mach 4,
``flight.png``) into ``--out`` (default docs/nonlinear, docs/missile) and prints the tables. The
default sizes are the scenarios' own ``[tuning]``. The missile is judged over its 3 s (Mach held)
and on ``missile-flight`` (30 s coasting from Mach 4 across the stability boundary).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

from jdsmc import laws, load_scenario
from jdsmc.io import write_json
from jdsmc.montecarlo import run_seed
from jdsmc.plots import response_figure, save
from tuning.compare import DEFAULT_LAWS
from tuning.gap import design_gap, gap_markdown


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vehicle", choices=tuple(VEHICLES), default="winged-cone")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--laws", default=",".join(DEFAULT_LAWS))
    ap.add_argument("--long-horizon", type=float, default=30.0)
    ap.add_argument("--out")
    ap.add_argument("--plot-only", action="store_true")
    a = ap.parse_args()
    v = VEHICLES[a.vehicle]
    out = Path(a.out or v["out"])
    if a.plot_only:
        save(response_figure_of(json.loads((out / "gap.json").read_text()), v), out / v["figure"])
        return
    t0 = time.perf_counter()
    nl = load_scenario(v["nonlinear"])
    long = load_scenario(v["long"]) if v.get("long") else None
    res = design_gap(nl.key(nl.tuning.seed), nl, load_scenario(v["linear"]), tuple(a.laws.split(",")), steps=a.steps,
                     long_horizon=a.long_horizon, long_scenario=long, progress=print)
    res["wall_s"] = time.perf_counter() - t0
    res["device"] = jax.devices()[0].device_kind
    res["jax"] = jax.__version__
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "gap.json", res)
    md = gap_markdown(res)
    (out / "gap.md").write_text(md)
    print(md)
    save(response_figure_of(res, v), out / v["figure"])
    print(f"wall {res['wall_s']:.0f} s; wrote {out}/gap.json, gap.md, {v['figure']}")


VEHICLES = {
    "winged-cone": {"nonlinear": "winged-cone", "linear": "winged-cone-linear", "out": "docs/nonlinear", "figure": "pullup.png",
                    "shown": "winged-cone", "command": "pullup", "candidates": ("paper", "improved/linear", "pid/linear")},
    "missile": {"nonlinear": "missile", "linear": "missile-linear", "long": "missile-flight", "out": "docs/missile",
                "figure": "flight.png", "shown": "missile-flight", "command": "step15",
                "candidates": ("paper", "improved/linear", "improved/nonlinear")},
}


def response_figure_of(res: dict, v: dict):
    """Seed 0 of some candidates on the nominal vehicle (the shown scenario's command): the loop's
    signals and the vehicle's columns (V, gamma, h; or Mach)."""
    scn = load_scenario(v["shown"])
    command = v["command"]
    candidates = [c for c in v["candidates"] if c in res["rows"]]
    trajs = []
    for name in candidates:
        row = res["rows"][name]
        law = laws.get(row["law"]).replace(switching="sign")
        runs = run_seed(scn.key(), scn.replace(law=law, params=law.params(**row["params"])), seed=0)
        trajs.append(next(tr for label, tr, _ in runs if label == command))
    return response_figure(trajs, list(candidates), title=f"{scn.name}, {command} command, nominal vehicle, seed 0 (sign switching)", observer=False)


if __name__ == "__main__":
    main()
