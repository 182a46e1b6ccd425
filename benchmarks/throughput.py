"""Monte Carlo throughput: JAX vs a plain NumPy loop, NumPy vectorised over seeds, and Numba.

Workload: the `robust` scenario's dynamics — sine command, slow + white (0.1 deg)
disturbance, a perturbed true plant per seed, 20 deg saturation, `sign` switching — N steps at
T = 5 ms, B seeds, float32. Every implementation returns IAE and TV(u) per seed, and they are
checked against each other before anything is timed. Reported: seed-steps per second (median of
repeats, `block_until_ready`), ratios to each baseline, JAX compile time separately, device kind
and versions.

    python benchmarks/throughput.py [--batch 16384] [--horizon 2000] [--repeats 5] [--json out.json]
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import time

# Layout choice: on a CPU, XLA runs one device's loop on one thread, so the seed axis is split over
# one host device per core (jdsmc.common). This must be set before JAX initialises its backend;
# it does not affect GPUs. Set JDSMC_BENCH_DEVICES=1 to measure a single device.
_n = os.environ.get("JDSMC_BENCH_DEVICES", str(os.cpu_count() or 1))
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_n}").strip()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from baselines import Problem, numba, numba_run, numba_seed_inner_run, numpy_loop, numpy_vectorised  # noqa: E402

from jdsmc import PAPER_IMPROVED, laws
from jdsmc.analysis import experiment, monte_carlo, seed_keys
from jdsmc.analysis._experiment import PLANT  # noqa: E402
from jdsmc.cli.args import Parser, int_at_least, positive_int  # noqa: E402
from jdsmc.common import per_device, seed_mesh, shard_seeds  # noqa: E402
from jdsmc.config import load_scenario  # noqa: E402
from jdsmc.laws import IMPROVED  # noqa: E402
from jdsmc.plants import DiscretePlant, discretize  # noqa: E402
from jdsmc.sim import (  # noqa: E402  # noqa: E402
    Disturbance,
    array_draw,
    disturbance_block,
    loop_params,
    rollout,
    rollout_sums,  # noqa: E402
    sample_plant,
)

# --- the shared problem -------------------------------------------------------------------------


def problem(batch: int, horizon: int):
    """Everything every implementation needs: the baselines' :class:`Problem` (float32 NumPy), the
    scenario and the seeds' keys."""
    scn = load_scenario("robust")
    T = scn.T
    exp = experiment(scn)
    coef = IMPROVED.prepare(PAPER_IMPROVED, exp.model)
    keys = seed_keys(jax.random.key(0), jnp.arange(batch, dtype=jnp.uint32))
    plants = jax.vmap(lambda k: discretize(sample_plant(jax.random.fold_in(k, PLANT), exp.plant, exp.uncertainty), T))(keys)
    t = np.arange(horizon) * T
    f32 = lambda a: np.asarray(a, dtype=np.float32)  # noqa: E731
    p = Problem(
        T=np.float32(T), Ce0=np.float32(coef.Ce[0]), CeG0=np.float32(coef.CeG[0]), CeG1=np.float32(coef.CeG[1]),
        inv_CeF=np.float32(coef.inv_CeF), a=np.float32(coef.reach[0]), b=np.float32(coef.reach[1]), c2T=np.float32(coef.c2T),
        gC=np.float32(coef.g_over_CeF), Gt=f32(plants.G), Ft=f32(plants.F),
        r=f32(0.5 * np.sin(np.pi * t)), rd=f32(0.5 * np.pi * np.cos(np.pi * t)), slow=f32(0.5 + 0.5 * np.sin(np.pi * t)),
        sigma=np.float32(0.1), limit=np.float32(20.0), x00=np.float32(-3.0), x01=np.float32(0.0),
    )
    return p, scn, keys


# --- JAX ------------------------------------------------------------------------------------------


def jax_fns(p: Problem, scn):
    """Jitted JAX runs, each ``fn(G, F, noise_or_seeds) -> (B, 2)`` [IAE, TV(u)]:

    * ``trajectory``: :func:`jdsmc.sim.rollout` (every per-step signal kept, as
      ``monte_carlo`` does for its metrics), then the sums, on pre-drawn noise;
    * ``sums``: :func:`jdsmc.sim.rollout_sums` (running sums in the carry: the tuner's path)
      on the same pre-drawn noise (``array_draw``);
    * ``fresh(impl)``: ``rollout_sums`` drawing the noise inside the scan, a block at a time, from
      each seed's key (``disturbance_block``: what ``monte_carlo``'s running sums and the tuner do);
    * ``minimal``: not the library: the Numba kernel's arithmetic written directly as a JAX scan
      (no divergence guard, no generic actuator), to show what XLA makes of this recurrence.
    """
    exp = experiment(scn)
    law = IMPROVED
    r, rd = jnp.asarray(p.r), jnp.asarray(p.rd)
    slow = jnp.asarray(p.slow)
    dist = Disturbance(white_sigma=p.sigma, slow_bias=0.5, slow_amplitude=0.5, slow_frequency_hz=0.5)

    def params(G, F, law=law, law_params=PAPER_IMPROVED):
        return loop_params(law, law_params, exp.model, DiscretePlant(G, F, exp.model.T), actuator=exp.actuator)

    def sums_of(acc):
        return jnp.stack([acc.iae, acc.tv_u])

    def trajectory(G, F, n):
        tr = rollout(law, params(G, F), exp.x0, r, rd, slow + p.sigma * n, None)
        return jnp.stack([jnp.sum(jnp.abs(tr.e)) * scn.T, jnp.sum(jnp.abs(jnp.diff(tr.u)))])

    def sums(G, F, n):
        draw, s0 = array_draw(slow + p.sigma * n)
        return sums_of(rollout_sums(law, params(G, F), exp.x0, r, rd, draw, s0, p.limit))

    def fresh(impl, law=law, law_params=PAPER_IMPROVED):
        def one(G, F, seed):
            key = jax.random.key(seed, impl=impl)

            def draw(b, state):
                return disturbance_block(key, dist, b, scn.T, state, r.dtype)[0], None, state

            lp = params(G, F, law, law_params)
            return sums_of(rollout_sums(law, lp, exp.x0, r, rd, draw, jnp.zeros((), r.dtype), p.limit))

        return one

    f = lambda k: jnp.float32(getattr(p, k))  # noqa: E731

    def minimal(G, F, n):
        Ce0, CeG0, CeG1 = f("Ce0"), f("CeG0"), f("CeG1")

        def step(c, xs):
            x0, x1, theta, e_prev, dhat, s_pred, armed, rp, rdp, iae, tv, u_prev = c
            R0, R1v, sl, wk = xs
            e = R0 - x0
            theta = theta + f("c2T") * e_prev
            s = Ce0 * (R0 - x0) + (R1v - x1) + theta
            dhat = dhat + armed * f("gC") * (s_pred - s)
            sw = jnp.sign(s)
            ce_r1 = Ce0 * (2 * R0 - rp) + (2 * R1v - rdp)
            u = -dhat + (ce_r1 - (CeG0 * x0 + CeG1 * x1) - f("a") * s + f("b") * sw + theta + f("c2T") * e) * f("inv_CeF")
            ua = jnp.clip(u, -f("limit"), f("limit")) + sl + f("sigma") * wk
            nx0 = G[0, 0] * x0 + G[0, 1] * x1 + F[0] * ua
            nx1 = G[1, 0] * x0 + G[1, 1] * x1 + F[1] * ua
            tv = tv + armed * jnp.abs(u - u_prev)
            return (nx0, nx1, theta, e, dhat, f("a") * s - f("b") * sw, jnp.float32(1), R0, R1v, iae + jnp.abs(e) * f("T"), tv, u), None

        z = jnp.float32(0)
        c0 = (f("x00"), f("x01"), z, z, z, z, z, r[0], rd[0], z, z, z)
        c, _ = jax.lax.scan(step, c0, (r, rd, slow, n))
        return jnp.stack([c[9], c[10]])

    fns = {"jax_trajectory_predrawn": trajectory, "jax_sums_predrawn": sums, "jax_minimal_predrawn": minimal}
    fns.update({f"jax_sums_fresh_{impl}": fresh(impl) for impl in FRESH_IMPLS})
    # every other registered law on the same path (threefry, running sums), at its default parameters
    for name in laws.names():
        if name != law.name:
            other = laws.get(name)
            fns[f"law_{name}_fresh_threefry2x32"] = fresh("threefry2x32", other, other.params())
    # one program per device on its share of the seeds, as jdsmc.analysis and the tuner run
    mesh = seed_mesh()
    return {name: _per_device_jit(fn, mesh) for name, fn in fns.items()}


def _per_device_jit(fn, mesh):
    run = per_device(lambda args: jax.vmap(fn)(*args), mesh)
    return jax.jit(lambda G, F, x: run((G, F, x)))


FRESH_IMPLS = ("threefry2x32", "philox4x32", "rbg", "unsafe_rbg")


def _time(fn, repeats: int) -> tuple[float, float]:
    """(median seconds over repeats, first-call seconds)."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), first


def run(batch: int = 16384, horizon: int = 2000, repeats: int = 5, loop_seeds: int = 4) -> dict:
    """Measure everything at one size; returns a JSON-able table."""
    p, scn, _ = problem(batch, horizon)
    rng = np.random.default_rng(0)
    noise = rng.standard_normal((batch, horizon)).astype(np.float32)
    steps = batch * horizon
    rows = {}

    # correctness first: all implementations agree on the pre-drawn noise
    fns = jax_fns(p, scn)
    G, F = jnp.asarray(p.Gt), jnp.asarray(p.Ft)
    sub = (G[:loop_seeds], F[:loop_seeds], jnp.asarray(noise[:loop_seeds]))
    ref = np.asarray(fns["jax_sums_predrawn"](*sub))
    chk = {"numpy_loop": numpy_loop(p, noise[:loop_seeds]), "numpy_vectorised": numpy_vectorised(p, noise[:loop_seeds])}
    chk.update({k: np.asarray(fn(*sub)) for k, fn in fns.items() if k.endswith("predrawn")})
    if numba is not None:
        chk["numba"] = numba_run(p.seeds(loop_seeds), noise[:loop_seeds], False)
        chk["numba_seed_inner"] = numba_seed_inner_run(p.seeds(loop_seeds), np.ascontiguousarray(noise[:loop_seeds].T), False)
    for name, v in chk.items():
        np.testing.assert_allclose(v, ref, rtol=2e-3, atol=2e-3, err_msg=name)

    t, _ = _time(lambda: numpy_loop(p, noise[:loop_seeds]), 1)
    rows["numpy_loop"] = {"seed_steps_per_s": loop_seeds * horizon / t, "note": f"timed on {loop_seeds} seeds"}
    nv = min(batch, 2048)
    t, _ = _time(lambda: numpy_vectorised(p, noise[:nv]), max(1, repeats // 2))
    rows["numpy_vectorised"] = {"seed_steps_per_s": nv * horizon / t, "note": f"timed on {nv} seeds"}
    if numba is not None:
        t, first = _time(lambda: numba_run(p, noise, False), repeats)
        rows["numba_predrawn"] = {"seed_steps_per_s": steps / t, "compile_s": first - t}
        t, first = _time(lambda: numba_run(p, noise, True), repeats)
        rows["numba_fresh"] = {"seed_steps_per_s": steps / t, "compile_s": first - t}
        # the strongest CPU baseline: seed loop innermost (noise handed over time-major, its own layout)
        noise_t = np.ascontiguousarray(noise.T)
        t, first = _time(lambda: numba_seed_inner_run(p, noise_t, False), repeats)
        rows["numba_seed_inner_predrawn"] = {"seed_steps_per_s": steps / t, "compile_s": first - t}
        t, first = _time(lambda: numba_seed_inner_run(p, noise_t, True), repeats)
        rows["numba_seed_inner_fresh"] = {"seed_steps_per_s": steps / t, "compile_s": first - t}
    mesh = seed_mesh()
    G, F = shard_seeds(G, mesh), shard_seeds(F, mesh)
    nz = shard_seeds(jnp.asarray(noise), mesh)
    seeds = shard_seeds(jnp.arange(batch, dtype=jnp.uint32), mesh)
    for name, fn in fns.items():
        arg = nz if name.endswith("predrawn") else seeds
        try:
            t, first = _time(lambda fn=fn, arg=arg: fn(G, F, arg), repeats)
        except Exception as err:  # noqa: BLE001 -- an XLA lowering failure is a result to report
            rows[name] = {"seed_steps_per_s": float("nan"), "note": f"failed: {str(err).splitlines()[0][:80]}"}
            continue
        rows[name] = {"seed_steps_per_s": steps / t, "compile_s": first - t}
    # the library's own Monte Carlo on the same scenario: both commands, its own plant samples and
    # threefry streams, all 19 docs/model.md §7 metrics computed in the scan (what `jdsmc montecarlo` runs)
    scn = scn.replace(horizon=horizon * scn.T, steady_start=min(scn.steady_start, 0.5 * horizon * scn.T))
    t, first = _time(lambda: monte_carlo(jax.random.key(0), scn, n_seeds=batch, chunk=batch).per_seed["iae"], repeats)
    rows["jdsmc_monte_carlo_fresh"] = {
        "seed_steps_per_s": batch * len(scn.commands) * horizon / t,
        "compile_s": first - t,
        "note": "monte_carlo(): both commands (seed-steps count each), all metrics in the scan, threefry",
    }
    # the same with [montecarlo] generator = "counter" (jdsmc.common: threefry in counter mode)
    ctr = scn.replace(montecarlo=dataclasses.replace(scn.montecarlo, generator="counter"))
    t, first = _time(lambda: monte_carlo(ctr.key(), ctr, n_seeds=batch, chunk=batch).per_seed["iae"], repeats)
    rows["jdsmc_monte_carlo_fresh_counter"] = {
        "seed_steps_per_s": batch * len(scn.commands) * horizon / t,
        "compile_s": first - t,
        "note": "the same with [montecarlo] generator = 'counter'",
    }
    return {
        "batch": batch,
        "horizon": horizon,
        "repeats": repeats,
        "device": jax.devices()[0].device_kind,
        "platform": jax.default_backend(),
        "jax": jax.__version__,
        "numba": None if numba is None else numba.__version__,
        "numpy": np.__version__,
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "devices": jax.local_device_count(),
        "rows": rows,
    }


def print_table(table: dict) -> None:
    rows = table["rows"]
    print(f"B = {table['batch']} seeds, N = {table['horizon']} steps, float32; {table['platform']} ({table['device']}), "
          f"{table['cores']} cores, {table['devices']} JAX device(s), jax {table['jax']}, numba {table['numba']}, numpy {table['numpy']}; median of {table['repeats']}")
    refs = ("numpy_vectorised", "numba_predrawn", "numba_fresh", "numba_seed_inner_predrawn", "numba_seed_inner_fresh")
    base = {k: rows[k]["seed_steps_per_s"] for k in refs if k in rows}
    print(f"{'implementation':38s} {'Mseed-steps/s':>14s} {'compile s':>10s}  " + "  ".join(f"{'x ' + k:>26s}" for k in base))
    for name, r in rows.items():
        ratios = "  ".join(f"{r['seed_steps_per_s'] / v:26.2f}" for v in base.values())
        comp = f"{r['compile_s']:10.2f}" if "compile_s" in r else f"{'':10s}"
        print(f"{name:38s} {r['seed_steps_per_s'] / 1e6:14.3f} {comp}  {ratios}")
    if "numba_seed_inner_predrawn" in rows:
        strong_pre, strong_fresh = rows["numba_seed_inner_predrawn"]["seed_steps_per_s"], rows["numba_seed_inner_fresh"]["seed_steps_per_s"]
        print(f"headline, against the strongest CPU baseline (Numba, seed loop innermost), same run:"
              f" rollout_sums pre-drawn {rows['jax_sums_predrawn']['seed_steps_per_s'] / strong_pre:.2f}x (target 0.6x);"
              f" monte_carlo fresh {rows['jdsmc_monte_carlo_fresh']['seed_steps_per_s'] / strong_fresh:.2f}x (target 0.5x)")
    if "numba_fresh" in rows:
        best_fresh = np.nanmax([v["seed_steps_per_s"] for k, v in rows.items() if k.startswith("jax_sums_fresh")])
        pre = max(rows[k]["seed_steps_per_s"] for k in ("jax_trajectory_predrawn", "jax_sums_predrawn"))
        print(f"target fresh noise >= 4x Numba (fresh): {best_fresh / rows['numba_fresh']['seed_steps_per_s']:.2f}x (best generator)")
        print(f"target pre-drawn >= 8x Numba (pre-drawn): {pre / rows['numba_predrawn']['seed_steps_per_s']:.2f}x (library's best path);"
              f" minimal hand-written JAX step {rows['jax_minimal_predrawn']['seed_steps_per_s'] / rows['numba_predrawn']['seed_steps_per_s']:.2f}x")
    else:
        print("Numba not installed (pip install -e '.[bench]'): Numba baselines skipped")


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="jdsmc bench", description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=positive_int("batch"), default=16384)
    ap.add_argument("--horizon", type=int_at_least(2, "horizon"), default=2000)
    ap.add_argument("--repeats", type=positive_int("repeats"), default=5)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    table = run(a.batch, a.horizon, a.repeats)
    print_table(table)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(table, f, indent=2)
    return 0


if __name__ == "__main__":
    main()
