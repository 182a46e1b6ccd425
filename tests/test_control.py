import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jdsmc import PAPER_IMPROVED, ConfigError, DiscretePlant, Gains, PitchPlant, check_feasible, discretize, switch

DP = discretize(PitchPlant(), 0.005)


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("c1", 0.0, r"gain c1 = 0.0: must be > 0"),
        ("c1", -1.0, r"gain c1 = -1.0: must be > 0"),
        ("c2", -0.1, r"gain c2 = -0.1: must be >= 0"),
        ("q", 0.0, r"gain q = 0.0: must be > 0"),
        ("eps", -1.0, r"gain eps = -1.0: must be >= 0"),
        ("g", 2.0, r"gain g = 2.0: must be in \[0, 2\)"),
        ("g", -0.5, r"gain g = -0.5: must be in \[0, 2\)"),
        ("c1", float("nan"), r"gain c1 = nan: must be finite"),
    ],
)
def test_gain_ranges(field, value, match):
    kw = PAPER_IMPROVED.as_dict()
    kw[field] = value
    with pytest.raises(ConfigError, match=match):
        Gains(**kw)


def test_qT_must_be_below_one():
    with pytest.raises(ConfigError, match=r"qT = 1.0 must be < 1.*use q < 200"):
        check_feasible(DP, Gains(5.0, 1.0, 200.0, 1.0, 0.5))


def test_singular_CeF():
    dp = DiscretePlant(np.eye(2), np.array([1.0, -2.0]), 0.01)  # CeF = c1 - 2
    with pytest.raises(ConfigError, match=r"CeF = c1\*F\[0\] \+ F\[1\] = 0.0 is ~0"):
        check_feasible(dp, Gains(2.0, 0.0, 1.0, 1.0, 0.0))


def test_gains_from_traced_values():
    def f(v):
        gg = Gains(*v)
        return gg.c1 * gg.q + gg.g

    v = jnp.array([5.0, 1.0, 2.0, 1.0, 0.95])
    np.testing.assert_allclose(jax.grad(f)(v), [2.0, 0.0, 5.0, 0.0, 1.0])
    np.testing.assert_allclose(jax.jit(f)(v), 10.95)
    # vmap over gains as a pytree
    batch = Gains(*(jnp.full(3, x) for x in v))
    assert jax.vmap(lambda gg: gg.c1)(batch).shape == (3,)


def test_from_dict_reports_unknown_and_missing():
    with pytest.raises(ConfigError, match=r"unknown gain 'c3' \(did you mean 'c1'\?\)|unknown gain 'c3' \(did you mean 'c2'\?\)"):
        Gains.from_dict({**PAPER_IMPROVED.as_dict(), "c3": 1.0})
    with pytest.raises(ConfigError, match="missing gain"):
        Gains.from_dict({"c1": 1.0})


def test_switching_functions():
    s = jnp.array([-2.0, -0.01, 0.0, 0.01, 2.0])
    np.testing.assert_allclose(switch(s, "sign", 0.1), [-1, -1, 0, 1, 1])
    np.testing.assert_allclose(switch(s, "sat", 0.1), [-1, -0.1, 0, 0.1, 1])
    np.testing.assert_allclose(switch(s, "tanh", 0.1), np.tanh(np.asarray(s) / 0.1))
    np.testing.assert_allclose(switch(s, "frac", 0.1), np.asarray(s) / (np.abs(np.asarray(s)) + 0.1))
    with pytest.raises(ConfigError, match="switching = 'sgn': must be one of sign, sat, tanh, frac"):
        switch(s, "sgn", 0.1)
