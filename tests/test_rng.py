"""The ``counter`` generator (jdsmc.common): Gaussian quality, seed-i determinism, threefry's plant samples."""

from __future__ import annotations

import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from jdsmc.analysis import experiment, monte_carlo, seed_keys, seed_loop
from jdsmc.common import ConfigError, is_counter, root_key
from jdsmc.config import parse_scenario
from jdsmc.sim import normal_block
from tests.scenarios import scenario_toml


def _samples(dtype, seeds=4096, blocks=2) -> np.ndarray:
    keys = seed_keys(root_key(7, "counter"), jnp.arange(seeds, dtype=jnp.uint32))
    draw = jax.jit(jax.vmap(lambda k: jnp.concatenate([normal_block(k, b, (), dtype) for b in range(blocks)])))
    return np.asarray(draw(keys), dtype=np.float64)  # (seeds, blocks * BLOCK)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_counter_gaussians_on_a_million_samples(dtype):
    """Moments, normality and (lag-1, across-seed) correlation of 2^20 samples, each within 5
    standard errors (fixed seeds: the same numbers every run, so this cannot flake)."""
    x = _samples(dtype)
    z = x.reshape(-1)
    n = z.size
    assert n == 2**20
    se = 1.0 / np.sqrt(n)
    assert abs(z.mean()) < 5 * se
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2.0) * se
    assert abs(stats.skew(z)) < 5 * np.sqrt(6.0) * se
    assert abs(stats.kurtosis(z)) < 5 * np.sqrt(24.0) * se
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(np.corrcoef(x[:, :-1].ravel(), x[:, 1:].ravel())[0, 1]) < 5 * se  # along a stream
    assert abs(np.corrcoef(x[:-1].ravel(), x[1:].ravel())[0, 1]) < 5 * se  # between neighbouring seeds
    assert np.isfinite(z).all() and np.abs(z).max() < 7.0


def test_counter_streams_are_counter_based_and_differ_from_threefry():
    keys = seed_keys(root_key(0, "counter"), jnp.arange(64, dtype=jnp.uint32))
    assert is_counter(keys) and not is_counter(root_key(0))
    small = jax.vmap(lambda k: normal_block(k, 3, (2,)))(keys[:8])
    big = jax.jit(jax.vmap(lambda k: normal_block(k, 3, (2,))))(keys)[:8]
    np.testing.assert_array_equal(small, big)  # seed i's block does not depend on the batch
    tf = jax.vmap(lambda k: normal_block(k, 3, (2,)))(seed_keys(root_key(0), jnp.arange(8, dtype=jnp.uint32)))
    assert not np.allclose(small, tf)  # its own numbers, not threefry's
    assert not np.allclose(normal_block(keys[0], 0), normal_block(keys[0], 1))  # blocks differ


def _scn(generator: str):
    text = scenario_toml(horizon=0.7, tables={"disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3, "cmd": 0.2},
                                              "montecarlo": {"generator": generator}})
    return parse_scenario(tomllib.loads(text), name=generator)


def test_counter_scenario_keeps_threefrys_plant_samples_and_its_seeds_are_chunk_free():
    ctr, tf = _scn("counter"), _scn("threefry")
    assert is_counter(ctr.key()) and not is_counter(tf.key())
    law, params = ctr.law, ctr.params
    for i in (0, 5):
        pc = seed_loop(experiment(ctr), law, params, jax.random.fold_in(ctr.key(), i)).plant
        pt = seed_loop(experiment(tf), law, params, jax.random.fold_in(tf.key(), i)).plant
        np.testing.assert_array_equal(pc.G, pt.G)  # the plant samples are threefry's own
    a = monte_carlo(ctr.key(), ctr, n_seeds=6, chunk=6)
    b = monte_carlo(ctr.key(), ctr, n_seeds=24, chunk=8)
    np.testing.assert_array_equal(a.per_seed["iae"], b.per_seed["iae"][:6])  # seed i whatever the batch and chunk
    c = monte_carlo(tf.key(), tf, n_seeds=6, chunk=6)
    assert not np.array_equal(a.per_seed["iae"], c.per_seed["iae"])  # another noise path (sigma 0.1: a small change)


def test_bad_generator_and_too_long_a_counter_stream_are_one_clear_error():
    with pytest.raises(ConfigError, match=r"montecarlo.generator = 'countr': must be one of 'threefry', 'counter' \(did you mean 'counter'\?\)"):
        parse_scenario(tomllib.loads('[montecarlo]\ngenerator = "countr"\n'), name="x")
    long = (f"T = 0.5\nhorizon = {(2**30 + 1) * 0.5!r}\n[montecarlo]\ngenerator = \"counter\"\n"
            "[gains]\nc1 = 5.0\nc2 = 1.0\nq = 1.0\neps = 1.0\ng = 0.95\n")
    with pytest.raises(ConfigError, match=r"generator = 'counter' serves at most 1073741824 samples per stream; this horizon is N = 1073741825"):
        parse_scenario(tomllib.loads(long), name="x")
    parse_scenario(tomllib.loads(long.replace("counter", "threefry")), name="x")  # threefry has no such limit


def test_the_cipher_is_threefry_2x32_20():
    """Random123's known answers, and bit-equality with JAX's own ``threefry_2x32``."""
    from jax.extend.random import threefry_2x32

    from jdsmc.common import threefry2x32_20

    u = jnp.uint32
    assert [int(v) for v in threefry2x32_20(u(0), u(0), u(0), u(0))] == [0x6B200159, 0x99BA4EFE]
    f = u(0xFFFFFFFF)
    assert [int(v) for v in threefry2x32_20(f, f, f, f)] == [0x1CB996FC, 0xBB002BE7]
    c = jnp.arange(512, dtype=jnp.uint32)
    k = (u(0x12345678), u(0x9ABCDEF0))
    np.testing.assert_array_equal(jnp.concatenate(threefry2x32_20(*k, c[:256], c[256:])), threefry_2x32(k, c))
