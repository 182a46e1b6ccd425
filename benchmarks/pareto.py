"""The Pareto run's cost: 12 weights in one vmapped run against one default tune.

    python benchmarks/pareto.py [--json results/pareto_cpu.json]

Prints, measured in this process: the wall time of ``tuning.tune`` on ``robust`` with its defaults
(8 restarts, the scored pool, validation) and of ``tuning.pareto.pareto_rows`` for the 12 default
weights (the gradient part of ``jdsmc pareto``: pool scoring, 12 rows x 150 steps), each run twice
with the second (compiled) time reported, and their ratio (target < 4x); and the compiled tuning
step's temporary memory for 12 rows at N = 2000 and N = 8000 (target: flat in N, forward mode).
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import tuning
from jdsmc import load_scenario
from tuning.objective import objective, problem
from tuning.pareto import default_weights, pareto_rows
from tuning.step import make_step


def _timed(fn):
    fn()  # compile (and fill the caches)
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def step_memory_mb(scn, weights) -> float:
    K = len(weights)
    base = objective(scn)
    obj = jax.tree.map(lambda a: jnp.broadcast_to(a, (K, *jnp.shape(a))), base).replace(w_chat=jnp.asarray(weights, base.w_chat.dtype))
    ts = make_step(problem(scn), np.arange(scn.tuning.train_seeds), jax.random.key(0), scn.tuning.steps, obj=obj)
    Z = jnp.zeros((K, len(scn.law.free_names)), jnp.result_type(float))
    law = ts.law.replace(width=jnp.asarray(0.5, Z.dtype))
    # the scenario's pytrees closed over (they validate on unflattening, which lowering's arg info would trip)
    step = jax.jit(lambda Z, state: ts.update(Z, state, law, *ts.args, None))  # no minimax population
    return step.lower(Z, ts.init(Z)).compile().memory_analysis().temp_size_in_bytes / 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    a = ap.parse_args()
    scn = load_scenario("robust")
    w = default_weights()
    t_tune = _timed(lambda: tuning.tune(scn.key(scn.tuning.seed), scn))
    t_par = _timed(lambda: pareto_rows(scn.key(scn.tuning.seed), scn, w))
    print(f"one default tune (8 restarts x 150 steps, 32 seeds): {t_tune:.1f} s; {len(w)} weights in one vmapped run: {t_par:.1f} s;"
          f" ratio {t_par / t_tune:.2f}x   [target < 4x]")
    mem = {}
    for N in (2000, 8000):
        s = scn.replace(horizon=N * scn.T)
        mem[N] = step_memory_mb(s, w)
    print(f"tuning step temporaries, {len(w)} rows: N = 2000 {mem[2000]:.2f} MB, N = 8000 {mem[8000]:.2f} MB   [target: flat in N]")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"device": jax.devices()[0].device_kind, "tune_s": t_tune, "pareto_rows_s": t_par, "ratio": t_par / t_tune,
                       "step_temp_MB": {str(k): v for k, v in mem.items()}}, f, indent=2)


if __name__ == "__main__":
    main()
