"""The design-model gap on the winged-cone vehicle: every law tuned on its linear design model and on
the nonlinear vehicle, all judged held-out with ``sign`` on the vehicle (tuning/gap.py).

    python benchmarks/design_gap.py [--steps 150] [--laws improved,pid] [--out docs/nonlinear]
    python benchmarks/design_gap.py --plot-only      # pullup.png from an existing gap.json

Writes ``gap.json``, ``gap.md`` and ``pullup.png`` (seed 0's pull-up of three candidates on the
nominal vehicle) into ``--out`` and prints the tables. The default sizes are the
scenarios' own (``[tuning]`` of ``winged-cone``: 150 steps x 8 restarts on 32 seeds, 256 held-out).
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
    ap.add_argument("--steps", type=int)
    ap.add_argument("--laws", default=",".join(DEFAULT_LAWS))
    ap.add_argument("--long-horizon", type=float, default=30.0)
    ap.add_argument("--out", default="docs/nonlinear")
    ap.add_argument("--plot-only", action="store_true")
    a = ap.parse_args()
    out = Path(a.out)
    if a.plot_only:
        save(response_figure_of(json.loads((out / "gap.json").read_text())), out / "pullup.png")
        return
    t0 = time.perf_counter()
    nl = load_scenario("winged-cone")
    res = design_gap(nl.key(nl.tuning.seed), nl, load_scenario("winged-cone-linear"), tuple(a.laws.split(",")), steps=a.steps,
                     long_horizon=a.long_horizon, progress=print)
    res["wall_s"] = time.perf_counter() - t0
    res["device"] = jax.devices()[0].device_kind
    res["jax"] = jax.__version__
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "gap.json", res)
    md = gap_markdown(res)
    (out / "gap.md").write_text(md)
    print(md)
    save(response_figure_of(res), out / "pullup.png")
    print(f"wall {res['wall_s']:.0f} s; wrote {out}/gap.json, gap.md, pullup.png")


def response_figure_of(res: dict, candidates=("paper", "improved/linear", "pid/linear"), command: str = "pullup"):
    """Seed 0's pull-up on the nominal vehicle for some candidates: alpha, q, de, V, gamma, h."""
    scn = load_scenario("winged-cone")
    trajs = []
    for name in candidates:
        row = res["rows"][name]
        law = laws.get(row["law"]).replace(switching="sign")
        runs = run_seed(scn.replace(law=law, params=law.params(**row["params"])), seed=0)
        trajs.append(next(tr for label, tr, _ in runs if label == command))
    return response_figure(trajs, list(candidates), title=f"winged-cone, {command} command, nominal vehicle, seed 0 (sign switching)", observer=False)


if __name__ == "__main__":
    main()
