"""Throughput over the flight envelope: points x seeds against one point's Monte Carlo.

    python benchmarks/envelope.py [--points 16] [--seeds 64] [--json results/envelope_cpu.json]

Measured in this process, each compiled once and timed on a second call, all with the ``envelope``
scenario's law, disturbances and uncertainty (N = 2000, 2 commands):

- ``jdsmc.analysis.envelope_monte_carlo`` over ``points`` operating points x ``seeds`` seeds (one
  compiled program; the scheduled model discretised per point inside it);
- ``jdsmc.monte_carlo`` at the scenario's own point over ``points x seeds`` seeds: the same number
  of seed-steps, the baseline (target: the envelope within 20 % of it);
- ``jdsmc.analysis.glide_monte_carlo`` over ``points x seeds`` seeds: the time-varying loop, whose
  true plant is discretised at every step per seed before the scan.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import jax
import numpy as np

from jdsmc import load_scenario, monte_carlo
from jdsmc.analysis import envelope_grid, envelope_monte_carlo, glide_monte_carlo


def _timed(fn):
    fn()  # compile
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=16, help="operating points (a square grid: 4, 9, 16, ...)")
    ap.add_argument("--seeds", type=int, default=64, help="seeds per point")
    ap.add_argument("--json")
    a = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    scn = load_scenario("envelope")
    n = int(round(np.sqrt(a.points)))
    h, M = envelope_grid(scn.envelope.h_km, scn.envelope.mach, (n, n))
    P, S = h.size, a.seeds
    seed_steps = P * S * len(scn.commands) * scn.N
    t_env = _timed(lambda: envelope_monte_carlo(scn.key(), scn, scn.params, h, M, S))
    t_mc = _timed(lambda: monte_carlo(jax.random.key(0), scn, n_seeds=P * S, chunk=P * S))
    glide = load_scenario("glide")
    t_gl = _timed(lambda: glide_monte_carlo(glide.key(), glide, glide.params, P * S, chunk=P * S))
    rate = lambda t: seed_steps / t / 1e6  # noqa: E731
    print(f"{P} points x {S} seeds x {len(scn.commands)} commands x N = {scn.N} ({seed_steps / 1e6:.1f} M seed-steps):")
    print(f"  envelope (one program over points x seeds): {t_env:.2f} s, {rate(t_env):.2f} M seed-steps/s")
    print(f"  one point's monte_carlo, {P * S} seeds:      {t_mc:.2f} s, {rate(t_mc):.2f} M seed-steps/s")
    print(f"  glide, {P * S} seeds (time-varying loop):   {t_gl:.2f} s, {rate(t_gl):.2f} M seed-steps/s")
    print(f"  envelope / single point time: {t_env / t_mc:.2f}x   [target <= 1.2x]; glide / single point: {t_gl / t_mc:.2f}x")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"machine": f"{platform.machine()} {platform.processor()}".strip(), "jax": jax.__version__, "date": time.strftime("%Y-%m-%d"),
                       "points": P, "seeds_per_point": S, "N": scn.N, "commands": len(scn.commands), "envelope_s": t_env,
                       "single_point_s": t_mc, "glide_s": t_gl, "envelope_over_single": t_env / t_mc, "glide_over_single": t_gl / t_mc},
                      f, indent=2)


if __name__ == "__main__":
    main()
