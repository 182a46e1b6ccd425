"""docs/model.md §3 facts as property tests (hypothesis)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from profiles import examples

import jdsmc
from jdsmc import Gains, PitchPlant, discretize

T = 0.005
DP = discretize(PitchPlant(), T)
CeF = lambda c1: c1 * float(DP.F[0]) + float(DP.F[1])  # noqa: E731

gains_st = st.builds(
    Gains,
    c1=st.floats(0.5, 30.0),
    c2=st.floats(0.0, 10.0),
    q=st.floats(0.5, 150.0),
    eps=st.floats(0.0, 5.0),
    g=st.floats(0.0, 1.9),
)
SETTINGS = settings(max_examples=examples(25), deadline=None)


def _linear_command(N, r0, a, b, c):
    t = np.arange(N) * T
    return r0 + a * t, b + c * t  # linear in k: the extrapolation R1 = 2R(k) - R(k-1) is exact


def _reaching_residual(tr, gains, switching):
    s = np.asarray(tr.s)
    sw = np.asarray(jdsmc.switch(s, switching, 0.05))
    pred = (1 - gains.q * T) * s[:-1] - gains.eps * T * sw[:-1]
    return s[1:] - pred, 1e-9 * (1 + np.abs(s).max())


@SETTINGS
@given(gains=gains_st, r0=st.floats(-2, 2), b=st.floats(-1, 1), switching=st.sampled_from(["sign", "tanh", "sat", "frac"]))
def test_reaching_law_identity_constant_command(gains, r0, b, switching):
    """d = 0, constant R (exact preview from k = 0): s(k+1) = (1-qT)s(k) - eps T sw(s(k)), dhat = 0."""
    N = 300
    tr = jdsmc.simulate(DP, gains, r=np.full(N, r0), rd=np.full(N, b), x0=[-3.0, 0.0], switching=switching, width=0.05)
    res, tol = _reaching_residual(tr, gains, switching)
    assert np.max(np.abs(res)) <= tol
    np.testing.assert_allclose(np.asarray(tr.dhat), 0.0, atol=1e-9)


@SETTINGS
@given(gains=gains_st, r0=st.floats(-2, 2), a=st.floats(-1, 1), b=st.floats(-1, 1), c=st.floats(-1, 1),
       switching=st.sampled_from(["sign", "tanh", "sat", "frac"]))
def test_reaching_law_identity_linear_command(gains, r0, a, b, c, switching):
    """A command linear in k is extrapolated exactly from k = 1 on (R(-1) := R(0) makes step 0 inexact);
    with the observer off the identity then holds for every k >= 1."""
    gains = gains.replace(g=0.0)
    N = 300
    r, rd = _linear_command(N, r0, a, b, c)
    tr = jdsmc.simulate(DP, gains, r=r, rd=rd, x0=[-3.0, 0.0], switching=switching, width=0.05)
    res, tol = _reaching_residual(tr, gains, switching)
    assert np.max(np.abs(res[1:])) <= tol


@SETTINGS
@given(gains=gains_st, seed=st.integers(0, 2**16))
def test_observer_is_a_delayed_low_pass_of_the_effective_disturbance(gains, seed):
    N = 300
    rng = np.random.default_rng(seed)
    d = 0.5 + 0.3 * rng.standard_normal(N)
    ref = jdsmc.sine(N, T)  # nonlinear: the extrapolation error enters d_eff
    tr = jdsmc.simulate(DP, gains, r=ref.r, rd=ref.rd, d=d, x0=[-3.0, 0.0])
    dhat = np.asarray(tr.dhat)
    R = np.stack([np.asarray(ref.r), np.asarray(ref.rd)], -1)
    Rprev = np.concatenate([R[:1], R[:-1]])
    R1 = 2 * R - Rprev  # R1(k)
    Ce = np.array([gains.c1, 1.0])
    # d_eff(k) = d(k) - Ce (R(k+1) - R1(k)) / CeF
    d_eff = d[:-1] - (R[1:] - R1[:-1]) @ Ce / CeF(gains.c1)
    g = gains.g
    np.testing.assert_allclose(dhat[0], 0.0)
    np.testing.assert_allclose(dhat[1:], (1 - g) * dhat[:-1] + g * d_eff, atol=1e-9 * (1 + np.abs(dhat).max()))


@SETTINGS
@given(c1=st.floats(0.5, 30.0), c2=st.floats(0.0, 10.0), q=st.floats(10.0, 150.0), eps=st.floats(0.1, 5.0),
       g=st.floats(0.0, 1.9), level=st.floats(-2, 2))
def test_quasi_sliding_band_with_sign(c1, c2, q, eps, g, level):
    gains = Gains(c1, c2, q, eps, g)
    a = 1 - q * T
    N = int(np.ceil(40 / (q * T))) + 400
    r = np.full(N, level)
    tr = jdsmc.simulate(DP, gains, r=r, rd=np.zeros(N), x0=[-3.0, 0.0], switching="sign")
    s = np.asarray(tr.s)
    flips = np.nonzero(np.sign(s[1:]) != np.sign(s[:-1]))[0]
    assert flips.size > 0
    band = eps * T
    tol = 1e-9 * (1 + np.abs(s).max())
    assert np.all(np.abs(s[flips[0] + 1:]) <= band + tol)
    amp = eps * T / (2 - q * T)
    # the 2-cycle attracts at rate (1 - qT) per step
    late = np.abs(s[-10:])
    np.testing.assert_allclose(late, amp, atol=tol + band * a ** (N - flips[0] - 20))
