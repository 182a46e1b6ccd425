"""What switching off XLA:CPU's ynn fusion costs (jdsmc/_xla_guard.py): the Monte Carlo with the
fusion off (jdsmc's default on jaxlib >= 0.10.2) and on, each in its own process
(XLA reads its flags once), alternated, median of ``--repeats``.

    python benchmarks/xla_guard.py [--seeds 4096] [--repeats 3]

Both runs import jdsmc; the "on" run starts JAX first, so that the guard leaves XLA's default in
place (and warns). Prints the throughput of each and the ratio off / on.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r"""
import json, sys, time, warnings
fusion_on = sys.argv[1] == "on"
import jax
if fusion_on:
    import jax.numpy as jnp
    jnp.ones(1)  # JAX's backend starts before jdsmc: the guard cannot switch the fusion off
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import jdsmc
scn = jdsmc.load_scenario("robust")
n = int(sys.argv[2])
key = jax.random.key(0)
jdsmc.monte_carlo(key, scn, n_seeds=n)  # compile
t = time.perf_counter()
jdsmc.monte_carlo(key, scn, n_seeds=n)
mc = time.perf_counter() - t
print(json.dumps({"mc_s": mc, "mseed_steps_per_s": n * scn.N * len(scn.commands) / mc / 1e6}))
"""


def run(mode: str, seeds: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JDSMC_XLA_CACHE"] = ""
    out = subprocess.run([sys.executable, "-c", CHILD, mode, str(seeds)], capture_output=True, text=True, env=env, check=True,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    res = {"off": [], "on": []}
    for _ in range(a.repeats):
        for mode in ("off", "on"):
            res[mode].append(run(mode, a.seeds)["mseed_steps_per_s"])
    off, on = statistics.median(res["off"]), statistics.median(res["on"])
    print(f"robust Monte Carlo (float32), {a.seeds} seeds, median of {a.repeats} alternated runs:")
    print(f"  ynn fusion off (jdsmc's default) {off:8.2f} Mseed-steps/s")
    print(f"  ynn fusion on  (XLA's default)   {on:8.2f} Mseed-steps/s")
    print(f"  off / on: {off / on:.3f}x")


if __name__ == "__main__":
    main()
