"""``monte_carlo`` on ``robust`` (16384 seeds x 2 commands x 2000 steps), Mseed-steps/s, median of 5,
for a before/after comparison of two trees (run as benchmarks/compare/throughput_rows.py says)."""

import os
import time

os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jdsmc.analysis import monte_carlo  # noqa: E402
from jdsmc.config import load_scenario  # noqa: E402


def main() -> None:
    scn = load_scenario("robust")

    def run():
        return monte_carlo(jax.random.key(0), scn, n_seeds=16384, chunk=16384).per_seed["iae"]

    run()
    ts = []
    for _ in range(5):
        t = time.perf_counter()
        run()
        ts.append(time.perf_counter() - t)
    print(round(16384 * 2 * 2000 / np.median(ts) / 1e6, 1))


if __name__ == "__main__":
    main()
