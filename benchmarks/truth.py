"""Monte Carlo throughput on the nonlinear winged-cone truth against its linear truth, same run.

Workload: ``jdsmc.monte_carlo`` (fresh noise drawn inside the scan, metrics in the scan) on the
built-in ``winged-cone`` (the vehicle integrated by RK4, one step per sample) and
``winged-cone-linear`` (the same scenario with the short-period linearisation as the truth, exact
ZOH), and ``robust`` (the pitch plant) for scale: B seeds x 3 commands (2 for robust) x N = 2000
steps, float32, the paper's gains, ``sign`` switching. Repeats alternate between the scenarios so
machine noise hits all alike; reported: median seed-steps per second, compile time separately, the
ratio nonlinear / linear (target >= 0.25x).

    python benchmarks/truth.py [--seeds 2048] [--repeats 5] [--json results/truth_cpu.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import jax
import numpy as np

import jdsmc

SCENARIOS = ("winged-cone", "winged-cone-linear", "robust")


def run(seeds: int = 2048, repeats: int = 5) -> dict:
    scns = {n: jdsmc.load_scenario(n) for n in SCENARIOS}
    compile_s, times = {}, {n: [] for n in scns}
    for n, s in scns.items():
        t0 = time.perf_counter()
        jdsmc.monte_carlo(s.key(), s, n_seeds=seeds, chunk=seeds)
        compile_s[n] = time.perf_counter() - t0
    for _ in range(repeats):
        for n, s in scns.items():
            t0 = time.perf_counter()
            jdsmc.monte_carlo(s.key(), s, n_seeds=seeds, chunk=seeds)
            times[n].append(time.perf_counter() - t0)
    rows = {}
    for n, s in scns.items():
        t = float(np.median(times[n]))
        rows[n] = {"seed_steps_per_s": seeds * len(s.commands) * s.N / t, "median_s": t, "first_call_s": compile_s[n]}
    ratio = rows["winged-cone"]["seed_steps_per_s"] / rows["winged-cone-linear"]["seed_steps_per_s"]
    return {
        "rows": rows,
        "ratio_nonlinear_over_linear": ratio,
        "seeds": seeds,
        "repeats": repeats,
        "device": jax.devices()[0].device_kind,
        "jax": jax.__version__,
        "machine": f"{platform.machine()}, {len(jax.devices())} device(s)",
        "date": time.strftime("%Y-%m-%d"),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    res = run(a.seeds, a.repeats)
    print(f"device {res['device']}, jax {res['jax']}, {a.seeds} seeds, median of {a.repeats} alternating repeats")
    for n, r in res["rows"].items():
        print(f"  {n:20s} {r['seed_steps_per_s'] / 1e6:7.2f} Mseed-steps/s  (first call incl. compile {r['first_call_s']:.1f} s)")
    print(f"nonlinear / linear truth: {res['ratio_nonlinear_over_linear']:.2f}x   [target >= 0.25x]")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
