"""Value and gradient time of the tuning objective (benchmarks/gradients.py's ``objective``), B = 4096,
for a before/after comparison of two trees (run as benchmarks/compare/throughput_rows.py says)."""

import json
import os
import sys

os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
sys.path.insert(0, os.path.join(os.getcwd(), "benchmarks"))

import gradients as gb  # noqa: E402
import jax  # noqa: E402

from jdsmc.config import load_scenario  # noqa: E402


def main() -> None:
    f, z = gb.objective(load_scenario("robust"), 4096)
    fv = jax.jit(f)
    fwd = jax.jit(lambda z: (f(z), jax.jacfwd(f)(z)))
    rev = jax.jit(jax.value_and_grad(f))
    t_f, t_w, t_r = (gb._median_time(lambda fn=fn: fn(z), 5) for fn in (fv, fwd, rev))
    print(json.dumps({"value": t_f, "fwd": t_w, "rev": t_r, "fwd_ratio": t_w / t_f, "rev_ratio": t_r / t_f}))


if __name__ == "__main__":
    main()
