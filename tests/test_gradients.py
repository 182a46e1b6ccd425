import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jdsmc
from jdsmc import Gains, PitchPlant, discretize

T = 0.005
N = 600


def _cost_fn(dtype):
    dp = discretize(PitchPlant(), T)
    dp = jdsmc.DiscretePlant(jnp.asarray(dp.G, dtype), jnp.asarray(dp.F, dtype), jnp.asarray(T, dtype))
    ref = jdsmc.sine(N, T)
    r, rd = jnp.asarray(ref.r, dtype), jnp.asarray(ref.rd, dtype)
    rng = np.random.default_rng(0)
    d = jnp.asarray(0.5 + 0.5 * np.sin(np.pi * np.arange(N) * T) + 0.1 * rng.standard_normal(N), dtype)

    def cost(v):
        tr = jdsmc.simulate(dp, Gains(*v), r=r, rd=rd, d=d, x0=jnp.asarray([-3.0, 0.0], dtype),
                            switching="tanh", width=jnp.asarray(0.05, dtype))
        ise = jnp.sum(tr.e**2) * T
        tv = jnp.sum(jnp.abs(jnp.diff(tr.u))) / (N * T)
        return ise + 0.01 * tv

    return cost


V0 = np.array([5.0, 1.0, 2.0, 1.0, 0.95])


def test_gradient_matches_central_differences_float64():
    cost = _cost_fn(jnp.float64)
    v = jnp.asarray(V0)
    g = np.asarray(jax.grad(cost)(v))
    gf = np.asarray(jax.jacfwd(cost)(v))
    fd = np.zeros(5)
    for i in range(5):
        h = 1e-5 * max(1.0, abs(V0[i]))
        e = np.zeros(5)
        e[i] = h
        fd[i] = (float(cost(v + e)) - float(cost(v - e))) / (2 * h)
    rel = np.abs(g - fd) / np.maximum(np.abs(fd), 1e-8)
    assert np.all(rel <= 1e-5), (g, fd, rel)
    np.testing.assert_allclose(gf, g, rtol=1e-9)


def test_check_grads_rollout():
    cost = _cost_fn(jnp.float64)
    check_grads(cost, (jnp.asarray(V0),), order=1, modes=("fwd", "rev"), atol=1e-5, rtol=1e-5, eps=1e-6)


def test_gradient_finite_nonzero_float32():
    with jax.enable_x64(False):
        cost = _cost_fn(jnp.float32)
        g = jax.grad(cost)(jnp.asarray(V0, jnp.float32))
        assert g.dtype == jnp.float32
        assert np.all(np.isfinite(g)) and np.all(g != 0), g


@pytest.mark.parametrize("switching", ["sat", "frac"])
def test_other_smooth_switching_differentiable(switching):
    dp = discretize(PitchPlant(), T)
    ref = jdsmc.sine(200, T)

    def cost(eps):
        tr = jdsmc.simulate(dp, Gains(5.0, 1.0, 2.0, eps, 0.5), r=ref.r, rd=ref.rd, x0=[-3.0, 0.0],
                            switching=switching, width=0.5)
        return jnp.sum(tr.s**2)

    g = jax.grad(cost)(1.0)
    h = 1e-6
    fd = (cost(1.0 + h) - cost(1.0 - h)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-5)
