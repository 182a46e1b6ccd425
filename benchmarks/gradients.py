"""Gradient cost and memory, tuning-step compile time, scaling in seeds and horizon.

    python benchmarks/gradients.py [--batch 4096] [--json out.json]

Measured on the tuning objective of `robust` (both commands, running sums in the scan carry):
* value-and-gradient w.r.t. the five gains, reverse and forward mode, against the value alone
  (ratio, target <= 4 at B = 4096);
* XLA's temporary memory of the compiled gradient at N = 2000 and N = 20000 (the noise is drawn
  inside the scan a block at a time; forward mode keeps no residuals, reverse mode one carry per
  checkpointed block);
* the tuning step's trace + compile time (target < 2 s);
* fitted exponents of the forward cost in seeds and in horizon over a 16x range (linear = 1);
* the JAX gradient against central finite differences on the Numba baseline (10 evaluations of
  the same workload), target >= 20x faster per gradient.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

_n = os.environ.get("JDSMC_BENCH_DEVICES", str(os.cpu_count() or 1))
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_n}").strip()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jdsmc.analysis import experiment  # noqa: E402
from jdsmc.common import seed_mesh, shard_seeds  # noqa: E402
from jdsmc.config import load_scenario  # noqa: E402
from tuning.objective import batch_cost, problem  # noqa: E402
from tuning.objective import objective as tuning_objective  # noqa: E402
from tuning.params import from_unconstrained, to_unconstrained  # noqa: E402
from tuning.step import make_step  # noqa: E402


def _median_time(fn, repeats=3):
    jax.block_until_ready(fn())
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def objective(scn, B: int):
    exp, obj = experiment(scn), tuning_objective(scn, B).replace(aggregate="mean", tail=None)
    law = scn.law.replace(switching="tanh", width=0.05)
    key = jax.random.key(0)
    seeds = shard_seeds(jnp.arange(B, dtype=jnp.uint32), seed_mesh())

    def f(z):
        return batch_cost(exp, obj, law, from_unconstrained(z, scn.T, 1.0), key, seeds)[0]

    return f, to_unconstrained(scn.params, scn.T, 1.0)


def with_horizon(scn, N: int):
    return scn.replace(horizon=N * scn.T, steady_start=min(scn.steady_start, 0.5 * N * scn.T))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--json")
    a = ap.parse_args()
    base = load_scenario("robust")
    out = {"device": jax.devices()[0].device_kind, "devices": jax.local_device_count(), "jax": jax.__version__}

    f, z = objective(base, a.batch)
    fv = jax.jit(f)
    rev = jax.jit(jax.value_and_grad(f))
    fwd = jax.jit(lambda z: (f(z), jax.jacfwd(f)(z)))
    t_f, t_r, t_w = _median_time(lambda: fv(z)), _median_time(lambda: rev(z)), _median_time(lambda: fwd(z))
    out["grad_vs_forward"] = {"B": a.batch, "forward_s": t_f, "rev_s": t_r, "fwd_s": t_w, "rev_ratio": t_r / t_f, "fwd_ratio": t_w / t_f}
    print(f"B = {a.batch}, N = 2000, 2 commands: value {t_f:.3f} s, value+grad reverse {t_r:.3f} s ({t_r / t_f:.2f}x),"
          f" forward-mode {t_w:.3f} s ({t_w / t_f:.2f}x)   [target <= 4x]")

    mem = {}
    for N in (2000, 20000):
        fN, zN = objective(with_horizon(base, N), 64)
        for mode, g in (("rev", jax.grad(fN)), ("fwd", jax.jacfwd(fN))):
            ma = jax.jit(g).lower(zN).compile().memory_analysis()
            mem[f"{mode}_N{N}_MB"] = ma.temp_size_in_bytes / 1e6
    out["gradient_memory"] = mem
    print(f"gradient temp memory (B = 64): reverse {mem['rev_N2000_MB']:.1f} MB at N = 2000 -> {mem['rev_N20000_MB']:.1f} MB at N = 20000;"
          f" forward {mem['fwd_N2000_MB']:.2f} MB -> {mem['fwd_N20000_MB']:.2f} MB   [target: independent of N]")

    comp = {}
    for mode in ("rev", "fwd"):
        scn = base.replace(tuning=dataclasses.replace(base.tuning, grad_mode=mode))
        ts = make_step(problem(scn), np.arange(scn.tuning.train_seeds), jax.random.key(0), scn.tuning.steps)
        zz = to_unconstrained(scn.params, scn.T, 1.0)[None]  # one restart
        args = (zz, ts.init(zz), ts.law.replace(width=jnp.asarray(0.5, zz.dtype)), *ts.args, None)  # no minimax population
        t0 = time.perf_counter()
        lowered = ts.update.lower(*args)
        t1 = time.perf_counter()
        lowered.compile()
        t2 = time.perf_counter()
        comp[mode] = {"trace_lower_s": t1 - t0, "compile_s": t2 - t1, "total_s": t2 - t0}
    out["tuning_step_compile"] = comp
    print("tuning step (32 seeds): " + ", ".join(f"{m} trace+lower {c['trace_lower_s']:.2f} s + compile {c['compile_s']:.2f} s = {c['total_s']:.2f} s" for m, c in comp.items()) + "   [target < 2 s]")

    def forward_time(scn, B):
        fn, z0 = objective(scn, B)
        fn = jax.jit(fn)
        return _median_time(lambda: fn(z0))

    seeds_t = {B: forward_time(base, B) for B in (256, 1024, 4096)}
    hor_t = {N: forward_time(with_horizon(base, N), 1024) for N in (500, 2000, 8000)}
    es = np.polyfit(np.log(list(seeds_t)), np.log(list(seeds_t.values())), 1)[0]
    eh = np.polyfit(np.log(list(hor_t)), np.log(list(hor_t.values())), 1)[0]
    out["scaling"] = {"seeds_s": seeds_t, "horizon_s": hor_t, "exponent_seeds": es, "exponent_horizon": eh}
    print(f"cost ~ seeds^{es:.2f} over 256..4096 seeds, ~ horizon^{eh:.2f} over 500..8000 steps   [linear = 1]")

    try:
        import throughput as tp
    except ImportError:
        import sys

        sys.path.insert(0, os.path.dirname(__file__))
        import throughput as tp
    if tp.numba is None:
        print("Numba not installed: finite-difference comparison skipped")
    else:
        p, _, _ = tp.problem(a.batch, 2000)
        noise = np.random.default_rng(0).standard_normal((a.batch, 2000)).astype(np.float32)
        tp.numba_run(p, noise, False)
        t0 = time.perf_counter()
        tp.numba_run(p, noise, False)
        t_numba = time.perf_counter() - t0
        fd = 10 * 2 * t_numba  # central differences on 5 gains, 2 commands per seed
        t_best = min(t_r, t_w)
        out["fd_numba"] = {"numba_forward_s_per_command": t_numba, "fd_gradient_s": fd, "jax_grad_s": t_best,
                           "jax_rev_s": t_r, "jax_fwd_s": t_w, "speedup": fd / t_best}
        print(f"finite-difference gradient on Numba: {fd:.2f} s; JAX value+gradient {t_best:.3f} s"
              f" ({'forward' if t_w <= t_r else 'reverse'} mode): {fd / t_best:.1f}x faster   [target >= 20x]")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=2, default=float)


if __name__ == "__main__":
    main()
