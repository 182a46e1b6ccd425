import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.signal import cont2discrete

import jdsmc
from jdsmc import ConfigError, DiscretePlant, LinearPlant, PitchPlant, discretize


def test_spec_numbers():
    p = PitchPlant()
    np.testing.assert_allclose(p.A, [[0, 1], [-5.36368, -0.0687651]], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(p.B, [0, -4.02276], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(float(p.Q), 16091, rtol=1e-4)
    poles = np.linalg.eigvals(np.asarray(p.A))
    poles = poles[np.argsort(poles.imag)]
    np.testing.assert_allclose(poles, [-0.03438 - 2.31571j, -0.03438 + 2.31571j], rtol=1e-4)
    dp = discretize(p, 0.005)
    np.testing.assert_allclose(dp.G, [[0.99993296, 0.00499903], [-0.02681319, 0.99958920]], rtol=1e-6)
    np.testing.assert_allclose(dp.F, [-5.02782e-5, -2.010989e-2], rtol=1e-6)


@pytest.mark.parametrize(
    "A,B,T",
    [
        (PitchPlant().A, PitchPlant().B, 0.005),
        ([[0.0, 1.0], [0.0, -25.0]], [0.0, 133.0], 0.001),
        ([[0.0, 1.0], [3.0, -0.5]], [0.2, 1.5], 0.05),
    ],
)
def test_zoh_matches_scipy(A, B, T):
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Gs, Fs, *_ = cont2discrete((A, B[:, None], np.eye(2), np.zeros((2, 1))), T, method="zoh")
    dp = discretize(LinearPlant(A, B), T)
    np.testing.assert_allclose(dp.G, Gs, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dp.F, Fs[:, 0], rtol=1e-12, atol=1e-14)


def test_linear_plant_accepts_column_B():
    p = LinearPlant([[0.0, 1.0], [0.0, -25.0]], [[0.0], [133.0]])
    assert p.B.shape == (2,)


def test_discretize_is_differentiable_in_plant_parameters():
    def f(cma):
        return discretize(PitchPlant(cma=cma), 0.005).G[1, 0]

    g = jax.grad(f)(-0.2)
    h = 1e-6
    fd = (f(-0.2 + h) - f(-0.2 - h)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-7)


def test_pitch_plant_under_vmap_and_jit():
    cma = jnp.linspace(-0.3, -0.1, 5)
    G = jax.jit(jax.vmap(lambda c: discretize(PitchPlant(cma=c), 0.005).G))(cma)
    assert G.shape == (5, 2, 2)
    np.testing.assert_allclose(G[2], discretize(PitchPlant(cma=-0.2), 0.005).G, rtol=1e-12)


def test_perturb_scales_the_three_entries():
    p = PitchPlant()
    q = jdsmc.perturb(p, a21=1.3, a22=0.5, b2=0.8)
    ref = PitchPlant(cma=-0.2 * 1.3, cmw=-2.0 * 0.5, cmd=-0.15 * 0.8)
    np.testing.assert_allclose(q.A, ref.A, rtol=1e-12)
    np.testing.assert_allclose(q.B, ref.B, rtol=1e-12)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: LinearPlant(np.eye(3), [0.0, 1.0]), r"LinearPlant.A has shape \(3, 3\): must be \(2, 2\)"),
        (lambda: LinearPlant(np.eye(2), [0.0, 1.0, 2.0]), r"LinearPlant.B has shape \(3,\): must be \(2,\) or \(2, 1\)"),
        (lambda: LinearPlant([[0.0, np.nan], [0.0, 1.0]], [0.0, 1.0]), "must be finite"),
        (lambda: PitchPlant(V=-1.0), r"PitchPlant.V = -1.0: must be > 0 m/s"),
        (lambda: PitchPlant(cma=float("nan")), r"PitchPlant.cma = nan: must be finite"),
        (lambda: discretize(PitchPlant(), 0.0), r"T = 0.0: the sampling time must be a finite scalar > 0 s"),
        (lambda: DiscretePlant(np.eye(2), np.ones(3), 0.01), "must be \\(n, n\\) and \\(n,\\)"),
        (lambda: DiscretePlant(np.eye(2), np.ones(2), -0.01), r"DiscretePlant.T = -0.01"),
    ],
)
def test_plant_validation_messages(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


@pytest.mark.parametrize("scale", [0.0, 1e-3, 0.3, 1.0, 7.0, 60.0])
@pytest.mark.parametrize("n", [2, 3, 4])
def test_expm_small_matches_scipy(n, scale):
    """The solve-free matrix exponential behind the ZOH, small and large norms (squarings)."""
    from scipy.linalg import expm

    from jdsmc.common import expm_small

    rng = np.random.default_rng(n * 100 + int(scale * 10))
    M = scale * rng.standard_normal((n, n))
    ref = expm(M)
    # exp of a large-norm matrix is ill-conditioned (and scipy's own answer is only that good)
    rtol = 1e-12 if scale <= 1 else 1e-10
    np.testing.assert_allclose(np.asarray(expm_small(jnp.asarray(M))), ref, rtol=rtol, atol=1e-14 * max(1.0, np.abs(ref).max()))
    # differentiable in reverse mode: directional derivative against central differences
    V = rng.standard_normal((n, n))
    f = lambda t: jnp.sum(expm_small(jnp.asarray(M) + t * V) * jnp.asarray(V))  # noqa: E731
    h = 1e-6 * max(1.0, scale)
    fd = (f(h) - f(-h)) / (2 * h)
    np.testing.assert_allclose(jax.grad(f)(0.0), fd, rtol=1e-5, atol=1e-8 * max(1.0, np.abs(ref).max()))


def test_zoh_refuses_a_norm_beyond_the_squaring_budget():
    from jdsmc.common import EXPM_NORM_MAX

    A = np.array([[0.0, 1.0], [-EXPM_NORM_MAX, 0.0]])
    with pytest.raises(ConfigError, match=r"ZOH: \|\|\[A B\]\|\|_1 T = .* use a smaller T"):
        discretize(LinearPlant(A, [0.0, 1.0]), 2.0)


def test_plants_survive_ahead_of_time_lowering():
    """``jit(f).lower(plant)`` rebuilds the plant pytree with JAX's own placeholders (``ArgInfo``):
    the input checks must let them through (they raised before, so ``.lower()`` failed)."""
    dp = discretize(PitchPlant(), 0.005)
    f = jax.jit(lambda dp, pp: dp.G @ dp.F + pp.V)
    out = f.lower(dp, PitchPlant()).compile()(dp, PitchPlant())
    np.testing.assert_allclose(out, f(dp, PitchPlant()))
    with pytest.raises(ConfigError, match="DiscretePlant.G"):
        DiscretePlant(object(), np.ones(2), 0.005)  # a user's object is still refused
