"""GPU-sized benchmarks in one command: ``jdsmc bench --suite gpu`` (item 4).

    jdsmc bench --suite gpu [--small] [--json results/suite_<device>.json]

Runs, on whatever JAX's default backend is (a GPU when there is one; it never requires one):

- **throughput**: ``jdsmc.monte_carlo`` on ``robust`` (both commands, in-scan metrics, noise drawn
  in the scan) at 10^4, 10^5 and 10^6 seeds (chunks of at most 2^17), M seed-steps/s;
- **gradient**: value + gradient of the tuning objective (forward mode, the tuner's default) at
  4096, 32 768 and 262 144 training seeds, ms per evaluation;
- **tune**: ``tuning.tune`` on ``robust`` for 20 steps with 4096 training seeds, one restart, wall s;

each compiled once and timed on a second call, and writes one JSON and a table with the device
kind. ``--small`` runs the same code at CPU-test sizes (a 0.2 s horizon, tens of seeds).
"""

from __future__ import annotations

import dataclasses
import json
import time

import jax
import jax.numpy as jnp

SIZES = {"throughput": (10_000, 100_000, 1_000_000), "chunk": 2**17, "gradient": (4096, 32_768, 262_144), "tune_seeds": 4096, "tune_steps": 20}
SMALL = {"throughput": (16, 64), "chunk": 16, "gradient": (16, 32), "tune_seeds": 8, "tune_steps": 2}  # one Monte Carlo program for both sizes


def _timed(fn):
    jax.block_until_ready(fn())  # compile
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - t0


def run(small: bool = False) -> dict:
    import tuning
    from jdsmc import load_scenario, monte_carlo
    from jdsmc.common import seed_mesh, shard_seeds
    from tuning.objective import batch_cost, objective
    from tuning.params import from_unconstrained, to_unconstrained

    sizes = SMALL if small else SIZES
    scn = load_scenario("robust")
    if small:
        scn = scn.replace(horizon=0.2, steady_start=0.1)
    dev = jax.devices()[0]
    out = {"device_kind": dev.device_kind, "platform": dev.platform, "devices": jax.device_count(), "jax": jax.__version__,
           "date": time.strftime("%Y-%m-%d"), "N": scn.N, "commands": len(scn.commands), "small": small, "rows": []}
    key = jax.random.key(0)
    for B in sizes["throughput"]:
        chunk = min(B, sizes["chunk"])
        t = _timed(lambda B=B, chunk=chunk: monte_carlo(key, scn, n_seeds=B, chunk=chunk).diverged)
        out["rows"].append({"what": "monte_carlo", "seeds": B, "s": t, "Mseed_steps_per_s": B * scn.N * len(scn.commands) / t / 1e6})
    law = scn.law.replace(switching="tanh", width=0.05)
    from jdsmc.analysis import experiment

    exp = experiment(scn)
    for B in sizes["gradient"]:
        obj = objective(scn, B).replace(aggregate="mean", tail=None)
        seeds = shard_seeds(jnp.arange(B, dtype=jnp.uint32), seed_mesh())
        z0 = to_unconstrained(scn.params, scn.T, 1.0)

        def cost(z, obj=obj, seeds=seeds):
            return batch_cost(exp, obj, law, from_unconstrained(z, scn.T, 1.0), key, seeds)[0]

        g = jax.jit(jax.jacfwd(cost))
        t = _timed(lambda g=g, z0=z0: g(z0))
        out["rows"].append({"what": "gradient (fwd)", "seeds": B, "s": t, "ms": 1e3 * t})
    t_scn = scn.replace(tuning=dataclasses.replace(scn.tuning, restarts=1, train_seeds=sizes["tune_seeds"], steps=sizes["tune_steps"]))
    t0 = time.perf_counter()
    res = tuning.tune(t_scn.key(t_scn.tuning.seed), t_scn)
    out["rows"].append({"what": "tune", "seeds": sizes["tune_seeds"], "steps": res.steps, "s": time.perf_counter() - t0,
                        "compile_s": res.compile_s, "step_ms": 1e3 * res.wall_s / max(1, res.steps)})
    return out


def table(res: dict) -> str:
    lines = [f"jdsmc benchmark suite on {res['devices']} x {res['device_kind']} ({res['platform']}), N = {res['N']}, jax {res['jax']}"
             + (" [small]" if res["small"] else "")]
    for r in res["rows"]:
        if r["what"] == "monte_carlo":
            lines.append(f"  monte_carlo      {r['seeds']:>9d} seeds  {r['s']:8.3f} s  {r['Mseed_steps_per_s']:9.1f} M seed-steps/s")
        elif r["what"].startswith("gradient"):
            lines.append(f"  {r['what']:16s} {r['seeds']:>9d} seeds  {r['ms']:8.1f} ms")
        else:
            lines.append(f"  tune             {r['seeds']:>9d} seeds  {r['s']:8.1f} s  ({r['steps']} steps, {r['step_ms']:.1f} ms/step, first step {r['compile_s']:.1f} s)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from jdsmc.cli.args import Parser

    ap = Parser(prog="jdsmc bench --suite gpu", description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true", help="CPU-test sizes")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    res = run(a.small)
    print(table(res))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
