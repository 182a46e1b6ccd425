"""Monte Carlo throughput: JAX vs a plain NumPy loop, NumPy vectorised over seeds, and Numba.

Workload (issue 5): the `robust` scenario's dynamics — sine command, slow + white (0.1 deg)
disturbance, a perturbed true plant per seed, 20 deg saturation, `sign` switching — N steps at
T = 5 ms, B seeds, float32. Every implementation returns IAE and TV(u) per seed, and they are
checked against each other before anything is timed. Reported: seed-steps per second (median of
repeats, `block_until_ready`), ratios to each baseline, JAX compile time separately, device kind
and versions.

    python benchmarks/throughput.py [--batch 16384] [--horizon 2000] [--repeats 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

# Layout choice: on a CPU, XLA runs one device's loop on one thread, so the seed axis is split over
# one host device per core (jdsmc.sharding). This must be set before JAX initialises its backend;
# it does not affect GPUs. Set JDSMC_BENCH_DEVICES=1 to measure a single device.
_n = os.environ.get("JDSMC_BENCH_DEVICES", str(os.cpu_count() or 1))
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_n}").strip()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jdsmc.control import PAPER_IMPROVED, Gains, law_coefficients  # noqa: E402
from jdsmc.disturbance import Disturbance, disturbance_block, sample_plant  # noqa: E402
from jdsmc.montecarlo import PLANT, monte_carlo, seed_keys, world  # noqa: E402
from jdsmc.plant import DiscretePlant, discretize  # noqa: E402
from jdsmc.scenario import load_scenario  # noqa: E402
from jdsmc.sharding import per_device, seed_mesh, shard_seeds  # noqa: E402
from jdsmc.simulate import array_draw, loop_params, rollout, rollout_sums  # noqa: E402

try:
    import numba
except ImportError:  # the bench extra installs it
    numba = None


# --- the shared problem -------------------------------------------------------------------------


def problem(batch: int, horizon: int):
    """Everything every implementation needs, as NumPy float32 arrays."""
    scn = load_scenario("robust")
    T = scn.T
    w = world(scn)
    model = w.model
    coef = law_coefficients(model, Gains(**PAPER_IMPROVED))
    keys = seed_keys(jax.random.key(0), jnp.arange(batch, dtype=jnp.uint32))
    plants = jax.vmap(lambda k: discretize(sample_plant(jax.random.fold_in(k, PLANT), w.plant, w.uncertainty), T))(keys)
    t = np.arange(horizon) * T
    f32 = lambda a: np.asarray(a, dtype=np.float32)  # noqa: E731
    return {
        "T": np.float32(T),
        "G": f32(coef.G), "Ce": f32(coef.Ce), "CeG": f32(coef.CeG), "inv_CeF": np.float32(coef.inv_CeF),
        "a": np.float32(coef.a), "b": np.float32(coef.b), "c2T": np.float32(coef.c2T), "gC": np.float32(coef.g_over_CeF),
        "Gt": f32(plants.G), "Ft": f32(plants.F),
        "r": f32(0.5 * np.sin(np.pi * t)), "rd": f32(0.5 * np.pi * np.cos(np.pi * t)),
        "slow": f32(0.5 + 0.5 * np.sin(np.pi * t)), "sigma": np.float32(0.1), "limit": np.float32(20.0),
        "x0": f32([-3.0, 0.0]), "keys": keys, "scn": scn,
    }


# --- baselines ------------------------------------------------------------------------------------


def numpy_loop(p, noise):
    """Plain NumPy, one seed at a time, one step at a time (the MATLAB-style script)."""
    B, N = noise.shape
    out = np.zeros((B, 2), np.float32)
    Ce, CeG = p["Ce"], p["CeG"]
    for i in range(B):
        x = p["x0"].copy()
        theta = e_prev = dhat = s_pred = np.float32(0)
        armed = np.float32(0)
        Rp = np.array([p["r"][0], p["rd"][0]], np.float32)
        iae = tv = np.float32(0)
        u_prev = None
        for k in range(N):
            R = np.array([p["r"][k], p["rd"][k]], np.float32)
            R1 = 2 * R - Rp
            e = R[0] - x[0]
            theta = theta + p["c2T"] * e_prev
            s = Ce @ (R - x) + theta
            dhat = dhat + armed * p["gC"] * (s_pred - s)
            sw = np.sign(s)
            u = -dhat + (Ce @ R1 - CeG @ x - p["a"] * s + p["b"] * sw + theta + p["c2T"] * e) * p["inv_CeF"]
            ua = min(max(u, -p["limit"]), p["limit"])
            d = p["slow"][k] + p["sigma"] * noise[i, k]
            x = p["Gt"][i] @ x + p["Ft"][i] * (ua + d)
            iae += abs(e) * p["T"]
            if u_prev is not None:
                tv += abs(u - u_prev)
            u_prev = u
            e_prev, s_pred, armed, Rp = e, p["a"] * s - p["b"] * sw, np.float32(1), R
        out[i] = iae, tv
    return out


def numpy_vectorised(p, noise):
    """NumPy vectorised over seeds: one Python iteration per time step."""
    B, N = noise.shape
    Ce, CeG, Gt, Ft = p["Ce"], p["CeG"], p["Gt"][:B], p["Ft"][:B]
    x = np.tile(p["x0"], (B, 1))
    theta = np.zeros(B, np.float32)
    e_prev = np.zeros(B, np.float32)
    dhat = np.zeros(B, np.float32)
    s_pred = np.zeros(B, np.float32)
    armed = np.float32(0)
    Rp = np.array([p["r"][0], p["rd"][0]], np.float32)
    iae = np.zeros(B, np.float32)
    tv = np.zeros(B, np.float32)
    u_prev = None
    for k in range(N):
        R = np.array([p["r"][k], p["rd"][k]], np.float32)
        R1 = 2 * R - Rp
        e = R[0] - x[:, 0]
        theta = theta + p["c2T"] * e_prev
        s = (R - x) @ Ce + theta
        dhat = dhat + armed * p["gC"] * (s_pred - s)
        sw = np.sign(s)
        u = -dhat + (Ce @ R1 - x @ CeG - p["a"] * s + p["b"] * sw + theta + p["c2T"] * e) * p["inv_CeF"]
        ua = np.clip(u, -p["limit"], p["limit"])
        d = p["slow"][k] + p["sigma"] * noise[:, k]
        x = np.einsum("bij,bj->bi", Gt, x) + Ft * (ua + d)[:, None]
        iae += np.abs(e) * p["T"]
        if u_prev is not None:
            tv += np.abs(u - u_prev)
        u_prev = u
        e_prev, s_pred, armed, Rp = e, p["a"] * s - p["b"] * sw, np.float32(1), R
    return np.stack([iae, tv], -1)


def _numba_kernels():
    if numba is None:
        return None

    @numba.njit(parallel=True, fastmath=False, cache=False)
    def run(noise, fresh, seed, r, rd, slow, sigma, limit, Gt, Ft, Ce0, CeG0, CeG1, inv_CeF, a, b, c2T, gC, T, x00, x01):
        B, N = noise.shape if not fresh else (Gt.shape[0], r.shape[0])
        out = np.zeros((B, 2), np.float32)
        for i in numba.prange(B):
            if fresh:
                np.random.seed(seed + i)
            x0, x1 = x00, x01
            theta = np.float32(0.0)
            e_prev = np.float32(0.0)
            dhat = np.float32(0.0)
            s_pred = np.float32(0.0)
            armed = np.float32(0.0)
            rp, rdp = r[0], rd[0]
            iae = np.float32(0.0)
            tv = np.float32(0.0)
            u_prev = np.float32(0.0)
            for k in range(N):
                R0, R1v = r[k], rd[k]
                e = R0 - x0
                theta = theta + c2T * e_prev
                s = Ce0 * (R0 - x0) + (R1v - x1) + theta
                dhat = dhat + armed * gC * (s_pred - s)
                sw = np.float32(1.0) if s > 0 else (np.float32(-1.0) if s < 0 else np.float32(0.0))
                ce_r1 = Ce0 * (2 * R0 - rp) + (2 * R1v - rdp)
                u = -dhat + (ce_r1 - (CeG0 * x0 + CeG1 * x1) - a * s + b * sw + theta + c2T * e) * inv_CeF
                ua = min(max(u, -limit), limit)
                w = np.float32(np.random.standard_normal()) if fresh else noise[i, k]
                dk = slow[k] + sigma * w
                nx0 = Gt[i, 0, 0] * x0 + Gt[i, 0, 1] * x1 + Ft[i, 0] * (ua + dk)
                nx1 = Gt[i, 1, 0] * x0 + Gt[i, 1, 1] * x1 + Ft[i, 1] * (ua + dk)
                x0, x1 = nx0, nx1
                iae += abs(e) * T
                if k > 0:
                    tv += abs(u - u_prev)
                u_prev = u
                e_prev = e
                s_pred = a * s - b * sw
                armed = np.float32(1.0)
                rp, rdp = R0, R1v
            out[i, 0] = iae
            out[i, 1] = tv
        return out

    return run


def numba_run(kernel, p, noise, fresh: bool):
    B = p["Gt"].shape[0]
    nz = noise if not fresh else np.zeros((1, 1), np.float32)
    return kernel(nz, fresh, 12345, p["r"], p["rd"], p["slow"], p["sigma"], p["limit"], p["Gt"], p["Ft"],
                  p["Ce"][0], p["CeG"][0], p["CeG"][1], p["inv_CeF"], p["a"], p["b"], p["c2T"], p["gC"], p["T"],
                  p["x0"][0], p["x0"][1])[:B]


# --- JAX ------------------------------------------------------------------------------------------


def jax_fns(p):
    """Jitted JAX runs, each ``fn(G, F, noise_or_seeds) -> (B, 2)`` [IAE, TV(u)]:

    * ``trajectory``: :func:`jdsmc.simulate.rollout` (every per-step signal kept, as
      ``monte_carlo`` does for its metrics), then the sums, on pre-drawn noise;
    * ``sums``: :func:`jdsmc.simulate.rollout_sums` (running sums in the carry: the tuner's path)
      on the same pre-drawn noise (``array_draw``);
    * ``fresh(impl)``: ``rollout_sums`` drawing the noise inside the scan, a block at a time, from
      each seed's key (``disturbance_block``: what ``monte_carlo``'s running sums and the tuner do);
    * ``minimal``: not the library: the Numba kernel's arithmetic written directly as a JAX scan
      (no divergence guard, no generic actuator), to show what XLA makes of this recurrence.
    """
    scn = p["scn"]
    w = world(scn)
    gains = Gains(**PAPER_IMPROVED)
    r, rd = jnp.asarray(p["r"]), jnp.asarray(p["rd"])
    slow = jnp.asarray(p["slow"])
    dist = Disturbance(white_sigma=p["sigma"], slow_bias=0.5, slow_amplitude=0.5, slow_frequency_hz=0.5)

    def params(G, F):
        return loop_params(w.model, gains, DiscretePlant(G, F, w.model.T), actuator=w.actuator)

    def sums_of(acc):
        return jnp.stack([acc.iae, acc.tv_u])

    def trajectory(G, F, n):
        tr = rollout(params(G, F), w.x0, r, rd, slow + p["sigma"] * n, None, switching="sign")
        return jnp.stack([jnp.sum(jnp.abs(tr.e)) * scn.T, jnp.sum(jnp.abs(jnp.diff(tr.u)))])

    def sums(G, F, n):
        draw, s0 = array_draw(slow + p["sigma"] * n)
        return sums_of(rollout_sums(params(G, F), w.x0, r, rd, draw, s0, p["limit"], switching="sign"))

    def fresh(impl):
        def one(G, F, seed):
            key = jax.random.key(seed, impl=impl)

            def draw(b, state):
                return disturbance_block(key, dist, b, scn.T, state, r.dtype)[0], None, state

            return sums_of(rollout_sums(params(G, F), w.x0, r, rd, draw, jnp.zeros((), r.dtype), p["limit"], switching="sign"))

        return one

    f = lambda k: jnp.float32(p[k])  # noqa: E731

    def minimal(G, F, n):
        Ce0, CeG0, CeG1 = f("Ce")[0], f("CeG")[0], f("CeG")[1]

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
        c0 = (f("x0")[0], f("x0")[1], z, z, z, z, z, r[0], rd[0], z, z, z)
        c, _ = jax.lax.scan(step, c0, (r, rd, slow, n))
        return jnp.stack([c[9], c[10]])

    fns = {"jax_trajectory_predrawn": trajectory, "jax_sums_predrawn": sums, "jax_minimal_predrawn": minimal}
    fns.update({f"jax_sums_fresh_{impl}": fresh(impl) for impl in FRESH_IMPLS})
    # one program per device on its share of the seeds, as jdsmc.montecarlo and the tuner run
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
    p = problem(batch, horizon)
    rng = np.random.default_rng(0)
    noise = rng.standard_normal((batch, horizon)).astype(np.float32)
    steps = batch * horizon
    rows = {}

    # correctness first: all implementations agree on the pre-drawn noise
    fns = jax_fns(p)
    G, F = jnp.asarray(p["Gt"]), jnp.asarray(p["Ft"])
    sub = (G[:loop_seeds], F[:loop_seeds], jnp.asarray(noise[:loop_seeds]))
    ref = np.asarray(fns["jax_sums_predrawn"](*sub))
    chk = {"numpy_loop": numpy_loop(p, noise[:loop_seeds]), "numpy_vectorised": numpy_vectorised(p, noise[:loop_seeds])}
    chk.update({k: np.asarray(fn(*sub)) for k, fn in fns.items() if k.endswith("predrawn")})
    kernel = _numba_kernels()
    if kernel is not None:
        chk["numba"] = numba_run(kernel, {**p, "Gt": p["Gt"][:loop_seeds], "Ft": p["Ft"][:loop_seeds]}, noise[:loop_seeds], False)
    for name, v in chk.items():
        np.testing.assert_allclose(v, ref, rtol=2e-3, atol=2e-3, err_msg=name)

    t, _ = _time(lambda: numpy_loop(p, noise[:loop_seeds]), 1)
    rows["numpy_loop"] = {"seed_steps_per_s": loop_seeds * horizon / t, "note": f"timed on {loop_seeds} seeds"}
    nv = min(batch, 2048)
    t, _ = _time(lambda: numpy_vectorised(p, noise[:nv]), max(1, repeats // 2))
    rows["numpy_vectorised"] = {"seed_steps_per_s": nv * horizon / t, "note": f"timed on {nv} seeds"}
    if kernel is not None:
        t, first = _time(lambda: numba_run(kernel, p, noise, False), repeats)
        rows["numba_predrawn"] = {"seed_steps_per_s": steps / t, "compile_s": first - t}
        t, first = _time(lambda: numba_run(kernel, p, noise, True), repeats)
        rows["numba_fresh"] = {"seed_steps_per_s": steps / t, "compile_s": first - t}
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
    # threefry streams, all 19 SPEC 7 metrics computed in the scan (what `jdsmc montecarlo` runs)
    scn = p["scn"].replace(horizon=horizon * p["scn"].T, steady_start=min(p["scn"].steady_start, 0.5 * horizon * p["scn"].T))
    t, first = _time(lambda: monte_carlo(jax.random.key(0), scn, n_seeds=batch, chunk=batch).per_seed["iae"], repeats)
    rows["jdsmc_monte_carlo_fresh"] = {
        "seed_steps_per_s": batch * len(scn.commands) * horizon / t,
        "compile_s": first - t,
        "note": "monte_carlo(): both commands (seed-steps count each), all metrics in the scan, threefry",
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
    base = {k: rows[k]["seed_steps_per_s"] for k in ("numpy_loop", "numpy_vectorised", "numba_predrawn", "numba_fresh") if k in rows}
    print(f"{'implementation':28s} {'Mseed-steps/s':>14s} {'compile s':>10s}  " + "  ".join(f"{'x ' + k:>18s}" for k in base))
    for name, r in rows.items():
        ratios = "  ".join(f"{r['seed_steps_per_s'] / v:18.2f}" for v in base.values())
        comp = f"{r['compile_s']:10.2f}" if "compile_s" in r else f"{'':10s}"
        print(f"{name:28s} {r['seed_steps_per_s'] / 1e6:14.3f} {comp}  {ratios}")
    if "numba_fresh" in rows:
        best_fresh = np.nanmax([v["seed_steps_per_s"] for k, v in rows.items() if k.startswith("jax_sums_fresh")])
        pre = max(rows[k]["seed_steps_per_s"] for k in ("jax_trajectory_predrawn", "jax_sums_predrawn"))
        print(f"target fresh noise >= 4x Numba (fresh): {best_fresh / rows['numba_fresh']['seed_steps_per_s']:.2f}x (best generator)")
        print(f"target pre-drawn >= 8x Numba (pre-drawn): {pre / rows['numba_predrawn']['seed_steps_per_s']:.2f}x (library's best path);"
              f" minimal hand-written JAX step {rows['jax_minimal_predrawn']['seed_steps_per_s'] / rows['numba_predrawn']['seed_steps_per_s']:.2f}x")
    else:
        print("Numba not installed (pip install -e '.[bench]'): Numba baselines skipped")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="jdsmc bench", description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=16384)
    ap.add_argument("--horizon", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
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
