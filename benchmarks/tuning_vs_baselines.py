"""Gradient tuner vs random search vs CMA-ES at an equal budget, over several restarts.

Each restart r uses tuning.seed = r: its own training bank and its own held-out bank. Every method
gets the same number of objective evaluations on that training bank (the gradient tuner's steps;
its reverse pass is not charged). Reported: held-out cost with `sign` switching (the deployed law)
for each method and for the paper's gains, median and range over restarts, and wall time.

    python benchmarks/tuning_vs_baselines.py [--restarts 3] [--scenario robust] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time

import jax
import numpy as np

import tuning
from jdsmc import PAPER_IMPROVED
from jdsmc.config import load_scenario
from tuning.objective import evaluate_cost, problem


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--scenario", default="robust")
    p.add_argument("--restarts", type=int, default=3)
    p.add_argument("--json")
    a = p.parse_args()
    base = load_scenario(a.scenario)
    rows = {k: [] for k in ("gradient", "random_search", "cma_es", "paper")}
    walls = {k: [] for k in ("gradient", "random_search", "cma_es")}
    for r in range(a.restarts):
        scn = base.replace(tuning=dataclasses.replace(base.tuning, seed=r))
        t = scn.tuning
        held = t.heldout_start + np.arange(t.heldout_seeds)
        key = jax.random.key(t.seed)
        t0 = time.perf_counter()
        res = tuning.tune(scn.key(scn.tuning.seed), scn)
        walls["gradient"].append(time.perf_counter() - t0)
        found = {"gradient": res.params}
        for name, fn in (("random_search", tuning.random_search), ("cma_es", tuning.cma_es)):
            t0 = time.perf_counter()
            found[name] = fn(scn, res.steps, seed=r).params
            walls[name].append(time.perf_counter() - t0)
        found["paper"] = PAPER_IMPROVED
        sign = scn.law.replace(switching="sign", width=t.width_final)
        for name, g in found.items():
            c, _ = evaluate_cost(problem(scn), g, key, held, law=sign)
            rows[name].append(c)
        print(f"restart {r}: " + "  ".join(f"{k} {v[-1]:.4f}" for k, v in rows.items()), flush=True)
    print(f"\n{a.scenario}: held-out cost (sign switching), {a.restarts} restarts, budget {base.tuning.steps} evaluations"
          f" x {base.tuning.train_seeds} training seeds; {platform.processor() or platform.machine()}, jax {jax.__version__}, {jax.devices()[0].device_kind}")
    print(f"{'method':14s} {'median':>8s} {'min':>8s} {'max':>8s} {'wall s (median)':>16s}")
    for k, v in rows.items():
        w = f"{np.median(walls[k]):16.1f}" if k in walls else f"{'':16s}"
        print(f"{k:14s} {np.median(v):8.4f} {np.min(v):8.4f} {np.max(v):8.4f} {w}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"costs": rows, "walls": walls}, f, indent=2)


if __name__ == "__main__":
    main()
