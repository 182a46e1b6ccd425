import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scenarios import scenario

from jdsmc import ConfigError, Gains
from jdsmc.analysis import experiment, monte_carlo, rollout_seed, seed_keys, seed_trajectories

SMALL_TABLES = {
    "disturbance.white": {"sigma": 0.1},
    "disturbance.gauss_markov": {"sigma": 0.2, "tau": 0.1},
    "uncertainty": {"cma": 0.3, "cmd": 0.2, "cmw": 0.5},
    "sensor": {"alpha_sigma": 0.05, "omega_sigma": 0.02},
    "montecarlo": {"chunk": 64},
}


@pytest.fixture(scope="module")
def scn():
    return scenario("small", tables=SMALL_TABLES)


@pytest.mark.xla_defaults
def test_seed_trajectory_is_bitwise_independent_of_batch_size(scn):
    key = jax.random.key(7)
    ref = seed_trajectories(key, scn, seeds=[0])
    for B in (7, 4096):
        tr = seed_trajectories(key, scn, seeds=np.arange(B))
        for a, b in zip(jax.tree.leaves(tr), jax.tree.leaves(ref), strict=True):
            np.testing.assert_array_equal(np.asarray(a)[:1], np.asarray(b))
    # and in the middle of another batch
    mid = seed_trajectories(key, scn, seeds=[3, 0, 9])
    np.testing.assert_array_equal(np.asarray(mid.u)[1], np.asarray(ref.u)[0])


def test_seed_metrics_independent_of_batch_and_chunk_size(scn):
    # Trajectories are bit-identical (above); metric sums may differ in the last ulp because XLA
    # vectorises a reduction differently for different batch shapes.
    key = jax.random.key(7)
    big = monte_carlo(key, scn, n_seeds=1024, chunk=1024)
    one = monte_carlo(key, scn, n_seeds=1, start=5)
    seven = monte_carlo(key, scn, n_seeds=7, chunk=3)
    chunked = monte_carlo(key, scn, n_seeds=300, chunk=128)
    for name in big.per_seed:
        np.testing.assert_allclose(one.per_seed[name][0], big.per_seed[name][5], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(seven.per_seed[name], big.per_seed[name][:7], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(chunked.per_seed[name], big.per_seed[name][:300], rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(chunked.diverged, big.diverged[:300])
    assert big.per_seed["iae"].shape == (1024, 2)
    assert big.summary["sine"]["n"] == 1024 and "all" in big.summary


def test_vmap_consistency_of_rollout_seed(scn):
    exp = experiment(scn)
    assert exp.uncertain
    keys = seed_keys(jax.random.key(3), jnp.arange(5))
    f = jax.jit(lambda k: rollout_seed(exp, scn.law, scn.params, k))
    batched = jax.vmap(f)(keys)
    for i in range(5):
        # an unbatched call is a different XLA program (no SIMD lanes): equal to rounding
        single = f(keys[i])
        np.testing.assert_allclose(batched.alpha[i], single.alpha, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(batched.u[i], single.u, rtol=1e-13, atol=1e-12)


def test_seeds_differ_and_plants_differ(scn):
    res = monte_carlo(jax.random.key(0), scn, n_seeds=16)
    assert np.unique(res.per_seed["iae"][:, 0]).size == 16


def test_divergent_seeds_are_counted_not_averaged():
    # unmodelled actuator lag + a large observer gain: some plant samples lose stability
    scn = scenario("fragile", horizon=2.0, steady_start=0.25, tables={"actuator": {"lag_tau": 0.01}, **SMALL_TABLES})
    res = monte_carlo(jax.random.key(0), scn, Gains(10.0, 1.0, 20.0, 1.0, 1.5), n_seeds=16)
    div = res.diverged[:, 0]
    assert 0 < div.sum() < 16
    s = res.summary["sine"]
    assert s["n_diverged"] == int(div.sum()) and s["n"] == 16
    iae = res.per_seed["iae"][:, 0]
    assert np.all(np.isfinite(iae))
    np.testing.assert_allclose(s["metrics"]["iae"]["mean"], iae[~div].mean(), rtol=1e-12)


def test_bad_arguments(scn):
    with pytest.raises(ConfigError, match="seeds = 0: must be an integer >= 1"):
        monte_carlo(jax.random.key(0), scn, n_seeds=0)
    with pytest.raises(ConfigError, match="qT"):
        monte_carlo(jax.random.key(0), scn, Gains(5.0, 1.0, 500.0, 1.0, 0.5), n_seeds=2)


@pytest.mark.parametrize("horizon", [0.4, 1.5])  # shorter than one noise block; two blocks and a part
def test_in_scan_metrics_equal_trajectory_metrics(horizon):
    """monte_carlo computes docs/model.md §7 metrics inside the scan; they equal trajectory_metrics of the
    stored trajectories of the same seeds (float64: to rounding of the sequential sums)."""
    from jdsmc.sim import batch_metrics

    s = scenario("m", horizon=horizon, steady_start=horizon / 2, tables=SMALL_TABLES)
    key = jax.random.key(11)
    res = monte_carlo(key, s, n_seeds=6)
    tr = seed_trajectories(key, s, seeds=range(6))
    ref = batch_metrics(tr, s.T, steady_start=s.steady_start, u_limit=s.u_limit)
    assert set(res.per_seed) == set(ref)
    for name, v in ref.items():
        np.testing.assert_allclose(res.per_seed[name], np.asarray(v), rtol=1e-11, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(res.diverged, np.asarray(tr.diverged))
    # the steady-window and band metrics are not trivially zero here
    for name in ("t_settle", "t_s_settle", "rms_obs_err", "max_s_steady", "tv_u_per_s_steady"):
        assert np.all(res.per_seed[name] > 0), name


def test_a_scenario_is_converted_to_arrays_once_per_precision():
    """experiment(scn) was rebuilt by every layer (28 times in one small tune_and_judge); now a
    scenario value is converted once per float precision, and a conversion traced inside jit is
    not kept (no tracer leaks out of the cache)."""
    import jax
    import jax.numpy as jnp

    from jdsmc.analysis import experiment
    from jdsmc.config import load_scenario

    scn = load_scenario("robust")
    assert experiment(scn) is experiment(scn)
    with jax.enable_x64(not jax.config.jax_enable_x64):
        other = experiment(scn)
        assert other.r.dtype == jnp.result_type(float)
    assert other.r.dtype != experiment(scn).r.dtype
    fresh = scn.replace(horizon=1.0)
    inside = jax.jit(lambda: experiment(fresh).r.sum())()
    assert float(inside) == float(experiment(fresh).r.sum())
    assert not any(isinstance(v, jax.core.Tracer) for v in jax.tree_util.tree_leaves(experiment(fresh)))
