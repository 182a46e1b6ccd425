"""reference.py and disturbance.py."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jdsmc
from jdsmc import ConfigError, Disturbance, PitchPlant, Uncertainty, sample_disturbance, sample_plant
from jdsmc.sim import BLOCK, SensorNoise, disturbance_block

T = 0.005


def test_sine_and_step():
    ref = jdsmc.sine(2000, T)
    t = np.arange(2000) * T
    np.testing.assert_allclose(ref.r, 0.5 * np.sin(np.pi * t), atol=1e-12)
    np.testing.assert_allclose(ref.rd, 0.5 * np.pi * np.cos(np.pi * t), atol=1e-12)
    st = jdsmc.step_command(100, T, amplitude=1.0, t_step=0.1)
    assert float(st.r[19]) == 0.0 and float(st.r[20]) == 1.0
    np.testing.assert_array_equal(st.rd, 0.0)


def test_prefilter_is_critically_damped_and_consistent():
    n = 2000
    pf = jdsmc.step_command(n, T, amplitude=1.0, t_step=1.0, filtered=True)
    r, rd = np.asarray(pf.r), np.asarray(pf.rd)
    assert r[:199].max() == 0.0
    assert r.max() <= 1.0 + 1e-12  # no overshoot
    np.testing.assert_allclose(r[-1], 1.0, atol=1e-6)
    # analytic step response 1 - (1 + w t) e^{-w t}
    tt = np.arange(n) * T - 1.0
    w = 4.0
    exact = np.where(tt >= 0, 1 - (1 + w * tt) * np.exp(-w * tt), 0.0)
    np.testing.assert_allclose(r, exact, atol=1e-10)
    np.testing.assert_allclose(rd, np.where(tt >= 0, w**2 * tt * np.exp(-w * tt), 0.0), atol=1e-9)


def test_from_arrays():
    ref = jdsmc.from_arrays([0.0, 1.0, 3.0], T=0.5)
    np.testing.assert_allclose(ref.rd, [0.0, 2.0, 4.0])
    with pytest.raises(ConfigError, match=r"command r has shape \(2, 2\)"):
        jdsmc.from_arrays(np.zeros((2, 2)), T=0.1)
    with pytest.raises(ConfigError, match="NaN"):
        jdsmc.from_arrays([0.0, np.nan], T=0.1)
    with pytest.raises(ConfigError, match=r"command rd has shape \(2,\): must match r \(3,\)"):
        jdsmc.from_arrays([0.0, 1.0, 2.0], [0.0, 1.0])


def test_white_and_slow_and_seed_streams():
    key = jax.random.key(0)
    N = 20000
    white = np.asarray(sample_disturbance(key, Disturbance(white_sigma=0.5), N, T))
    assert abs(white.std() - 0.5) < 0.02 and abs(white.mean()) < 0.02
    slow = np.asarray(sample_disturbance(key, Disturbance.slow(), N, T))
    np.testing.assert_allclose(slow, 0.5 + 0.5 * np.sin(np.pi * np.arange(N) * T), atol=1e-12)
    both = np.asarray(sample_disturbance(key, Disturbance(white_sigma=0.5, slow_bias=0.5, slow_amplitude=0.5, slow_frequency_hz=0.5), N, T))
    np.testing.assert_allclose(both, white + slow, atol=1e-12)  # adding a component leaves the others' paths alone


def test_gauss_markov_statistics():
    key = jax.random.key(1)
    tau, sigma, N = 0.05, 0.3, 200000
    x = np.asarray(sample_disturbance(key, Disturbance(gm_sigma=sigma, gm_tau=tau), N, T))
    assert abs(x.std() - sigma) < 0.02
    lag = int(round(tau / T))
    rho = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert abs(rho - np.exp(-1)) < 0.03


def test_plant_samples_within_bounds():
    keys = jax.vmap(jax.random.fold_in, (None, 0))(jax.random.key(2), jnp.arange(500))
    p = PitchPlant()
    plants = jax.vmap(lambda k: sample_plant(k, p, Uncertainty(cma=0.3, cmw=0.5, cmd=0.2)))(keys)
    f21 = np.asarray(plants.A[:, 1, 0]) / float(p.A[1, 0])
    f22 = np.asarray(plants.A[:, 1, 1]) / float(p.A[1, 1])
    fb = np.asarray(plants.B[:, 1]) / float(p.B[1])
    for f, w in ((f21, 0.3), (f22, 0.5), (fb, 0.2)):
        assert f.min() >= 1 - w and f.max() <= 1 + w
        assert f.max() - f.min() > 1.8 * w  # actually spread over the range


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: Disturbance(white_sigma=-1.0), r"disturbance.white_sigma = -1.0: must be >= 0 deg"),
        (lambda: Disturbance(gm_sigma=1.0), "gauss_markov needs both sigma"),
        (lambda: Disturbance(gm_sigma=1.0, gm_tau=0.0), r"gm_tau = 0.0: must be > 0 s"),
        (lambda: Uncertainty(cmd=1.2), r"uncertainty.cmd = 1.2: must be in \[0, 1\)"),
        (lambda: jdsmc.Actuator(limit=-1.0), r"actuator.limit = -1.0: must be > 0 deg"),
        (lambda: jdsmc.SensorNoise(alpha_sigma=float("nan")), r"sensor.alpha_sigma = nan"),
    ],
)
def test_signal_validation_messages(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


@pytest.mark.parametrize("N", [1, BLOCK, 2 * BLOCK + 37])
def test_streams_are_their_blocks(N):
    """A full-horizon draw is the blocks a scan draws one at a time (same numbers), cut to N."""
    key = jax.random.key(4)
    spec = Disturbance(white_sigma=0.2, slow_bias=0.1, slow_amplitude=0.3, slow_frequency_hz=0.5, gm_sigma=0.3, gm_tau=0.05)
    d = np.asarray(sample_disturbance(key, spec, N, T))
    gm, blocks = jnp.zeros(()), []
    for b in range(-(-N // BLOCK)):
        blk, gm = disturbance_block(key, spec, b, T, gm)
        blocks.append(np.asarray(blk))
    assert d.shape == (N,)
    np.testing.assert_allclose(d, np.concatenate(blocks)[:N], rtol=0, atol=1e-15)
    sensor = SensorNoise(alpha_sigma=0.1, omega_sigma=0.2)
    nz = np.asarray(sensor.sample(key, N))
    assert nz.shape == (N, 2)
    np.testing.assert_array_equal(nz, np.concatenate([sensor.block(key, b) for b in range(-(-N // BLOCK))])[:N])


def test_gauss_markov_is_continuous_across_blocks():
    """The Gauss-Markov state carries over block boundaries: lag-1 correlation is a there too."""
    tau, sigma = 0.05, 0.3
    keys = jax.vmap(jax.random.fold_in, (None, 0))(jax.random.key(6), jnp.arange(400))
    x = np.asarray(jax.vmap(lambda k: sample_disturbance(k, Disturbance(gm_sigma=sigma, gm_tau=tau), 2 * BLOCK, T))(keys))
    a = np.exp(-T / tau)
    at_edge = np.corrcoef(x[:, BLOCK - 1], x[:, BLOCK])[0, 1]
    inside = np.corrcoef(x[:, BLOCK // 2 - 1], x[:, BLOCK // 2])[0, 1]
    assert abs(at_edge - a) < 0.03 and abs(inside - a) < 0.03
