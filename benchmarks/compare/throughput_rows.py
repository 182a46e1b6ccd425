"""Throughput rows of benchmarks/throughput.py for a before/after comparison of two trees.

Run from a tree's root with that tree first on the path, alternating trees:
    PYTHONPATH=. python benchmarks/compare/throughput_rows.py
Prints one JSON line of Mseed-steps/s (B = 16384, N = 2000, median of 5). Works with the tree before
the law interface too (its ``problem`` returned a dict), so both can be measured by the same script.
"""

import json
import os
import sys

os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
sys.path.insert(0, os.path.join(os.getcwd(), "benchmarks"))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import throughput as tp  # noqa: E402

from jdsmc.analysis import monte_carlo  # noqa: E402
from jdsmc.common import seed_mesh, shard_seeds  # noqa: E402

B, N = 16384, 2000


def main() -> None:
    out = tp.problem(B, N)
    if isinstance(out, tuple):  # this tree
        p, scn = out[0], out[1]
        fns, Gt, Ft = tp.jax_fns(p, scn), p.Gt, p.Ft
    else:  # the tree before the law interface
        p, scn = out, out["scn"]
        fns, Gt, Ft = tp.jax_fns(p), p["Gt"], p["Ft"]
    mesh = seed_mesh()
    G, F = shard_seeds(jnp.asarray(Gt), mesh), shard_seeds(jnp.asarray(Ft), mesh)
    noise = shard_seeds(jnp.asarray(np.random.default_rng(0).standard_normal((B, N)).astype(np.float32)), mesh)
    seeds = shard_seeds(jnp.arange(B, dtype=jnp.uint32), mesh)
    res = {}
    for name in ("jax_sums_predrawn", "jax_trajectory_predrawn", "jax_minimal_predrawn", "jax_sums_fresh_threefry2x32"):
        arg = noise if name.endswith("predrawn") else seeds
        t, _ = tp._time(lambda fn=fns[name], arg=arg: fn(G, F, arg), 5)
        res[name] = B * N / t / 1e6
    s2 = scn.replace(horizon=N * scn.T)
    t, _ = tp._time(lambda: monte_carlo(jax.random.key(0), s2, n_seeds=B, chunk=B).per_seed["iae"], 5)
    res["monte_carlo"] = B * 2 * N / t / 1e6
    print(json.dumps(res))


if __name__ == "__main__":
    main()
