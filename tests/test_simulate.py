import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference_loop import simulate_numpy

import jdsmc
from jdsmc import PAPER_IMPROVED, PAPER_TRADITIONAL, ConfigError, Gains, LinearPlant, PitchPlant, discretize

T = 0.005
N = 2000
DP = discretize(PitchPlant(), T)


def _compare(dp_model, dp_true, gains, r, rd, d, x0, plant=None):
    traj = jdsmc.simulate(dp_model, gains, r=r, rd=rd, d=d, x0=x0, plant=plant)
    ref = simulate_numpy(
        np.asarray(dp_model.G), np.asarray(dp_model.F), np.asarray(dp_true.G), np.asarray(dp_true.F),
        float(dp_model.T), *(gains.as_dict()[k] for k in ("c1", "c2", "q", "eps", "g")),
        np.asarray(r), np.asarray(rd), np.asarray(d), x0,
    )
    worst = max(float(np.max(np.abs(np.asarray(getattr(traj, k)) - ref[k]))) for k in ref)
    assert not bool(traj.diverged)
    return worst


def _random_gains(rng, T):
    return Gains(
        c1=float(rng.uniform(0.5, 30)), c2=float(rng.uniform(0, 10)), q=float(rng.uniform(0.1, 0.9 / T)),
        eps=float(rng.uniform(0, 5)), g=float(rng.uniform(0, 1.9)),
    )


@pytest.mark.parametrize("which", ["paper", "traditional", "random0", "random1", "random2"])
def test_matches_numpy_reference_pitch(which):
    rng = np.random.default_rng(abs(sum(map(ord, which))) + 11)
    gains = {"paper": PAPER_IMPROVED, "traditional": PAPER_TRADITIONAL}.get(which) or _random_gains(rng, T)
    ref = jdsmc.sine(N, T)
    d = 0.5 + 0.5 * np.sin(np.pi * np.arange(N) * T) + 0.1 * rng.standard_normal(N)
    worst = _compare(DP, DP, gains, ref.r, ref.rd, d, [-3.0, 0.0])
    assert worst <= 1e-9, worst


def test_matches_numpy_reference_with_model_error():
    true = jdsmc.perturb(PitchPlant(), a21=1.3, a22=0.5, b2=0.8)
    dpt = discretize(true, T)
    ref = jdsmc.step_command(N, T)
    d = 0.3 * np.ones(N)
    worst = _compare(DP, dpt, PAPER_IMPROVED, ref.r, ref.rd, d, [-3.0, 0.0], plant=dpt)
    assert worst <= 1e-9, worst


def test_matches_numpy_reference_textbook_plant():
    Tm = 0.001
    dp = discretize(LinearPlant([[0.0, 1.0], [0.0, -25.0]], [0.0, 133.0]), Tm)
    n = 3000
    ref = jdsmc.sine(n, Tm, amplitude=1.0, frequency_hz=1.0)
    rng = np.random.default_rng(3)
    d = 0.05 * rng.standard_normal(n)
    for gains in (Gains(15.0, 5.0, 30.0, 2.0, 0.8), PAPER_TRADITIONAL):
        worst = _compare(dp, dp, gains, ref.r, ref.rd, d, [0.5, 0.0])
        assert worst <= 1e-9, worst


def test_jit_equals_no_jit():
    ref = jdsmc.sine(60, T)
    g = PAPER_IMPROVED
    a = jdsmc.simulate(DP, g, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0], switching="tanh", width=0.1)
    with jax.disable_jit():
        b = jdsmc.simulate(DP, g, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0], switching="tanh", width=0.1)
    for f in ("alpha", "u", "s", "dhat"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-12, atol=1e-12)


def test_vmap_over_gains_matches_loop():
    ref = jdsmc.sine(200, T)
    c1s = jnp.array([2.0, 5.0, 10.0])

    def run(c1):
        return jdsmc.simulate(DP, Gains(c1, 1.0, 2.0, 1.0, 0.5), r=ref.r, rd=ref.rd, x0=[-3.0, 0.0]).alpha

    batched = jax.vmap(run)(c1s)
    for i, c1 in enumerate(c1s):
        # batched gains compile to a different program; agreement is to rounding (FMA contraction)
        np.testing.assert_allclose(batched[i], run(c1), rtol=1e-12, atol=1e-13)


def test_traditional_is_the_special_case():
    ref = jdsmc.sine(400, T)
    tr = jdsmc.simulate(DP, PAPER_TRADITIONAL, r=ref.r, rd=ref.rd, d=0.3 * np.ones(400), x0=[-3.0, 0.0])
    np.testing.assert_array_equal(tr.dhat, 0.0)
    np.testing.assert_array_equal(tr.theta, 0.0)


def test_actuator_saturation_and_rate_limit():
    ref = jdsmc.sine(400, T)
    act = jdsmc.Actuator(limit=2.0, rate_limit=100.0)
    tr = jdsmc.simulate(DP, PAPER_IMPROVED, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0], actuator=act)
    ua = np.asarray(tr.u_applied)
    assert np.max(np.abs(ua)) <= 2.0 + 1e-12
    assert np.max(np.abs(np.diff(ua))) <= 100.0 * T + 1e-12
    assert np.max(np.abs(np.asarray(tr.u))) > 2.0  # the law asked for more than it got


def test_actuator_lag_zoh_matches_scipy():
    from scipy.signal import cont2discrete

    from jdsmc.plants import true_plant

    p = PitchPlant()
    tp = true_plant(p, T, lag_tau=0.02)
    A, B = np.asarray(p.A), np.asarray(p.B)
    Aa = np.zeros((3, 3))
    Aa[:2, :2], Aa[:2, 2], Aa[2, 2] = A, B, -50.0
    Ba = np.zeros((3, 2))
    Ba[2, 0], Ba[:2, 1] = 50.0, B
    Gs, Fs, *_ = cont2discrete((Aa, Ba, np.eye(3), np.zeros((3, 2))), T, method="zoh")
    np.testing.assert_allclose(tp.G, Gs, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tp.Fu, Fs[:, 0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tp.Fd, Fs[:, 1], rtol=1e-12, atol=1e-14)
    # the lagged loop runs and stays close to the ideal one for a fast actuator
    ref = jdsmc.sine(1000, T)
    ideal = jdsmc.simulate(DP, PAPER_TRADITIONAL, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0])
    lag = jdsmc.simulate(DP, PAPER_TRADITIONAL, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0], plant=p,
                         actuator=jdsmc.Actuator(lag_tau=0.002))
    assert not bool(lag.diverged)
    assert np.max(np.abs(np.asarray(lag.alpha) - np.asarray(ideal.alpha))[500:]) < 0.05


def test_divergence_is_flagged_and_state_stays_finite():
    ref = jdsmc.sine(2000, T)
    wrong = LinearPlant(PitchPlant().A, -PitchPlant().B)  # elevator sign reversed: unstable loop
    tr = jdsmc.simulate(DP, PAPER_IMPROVED, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0], plant=wrong)
    assert bool(tr.diverged)
    assert np.all(np.isfinite(np.asarray(tr.alpha)))
    assert np.max(np.abs(np.asarray(tr.alpha))) <= 90.0


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(rd=np.zeros(5)), r"rd has shape \(5,\): must be \(N\) with N = 10"),
        (dict(d=np.full(10, np.nan)), "d contains NaN or inf"),
        (dict(x0=[1.0, 2.0, 3.0]), r"x0 has shape \(3,\)"),
        (dict(noise=np.zeros((10, 3))), r"noise has shape \(10, 3\): must be \(N, 2\)"),
        (dict(switching="sgn"), "switching = 'sgn': must be one of"),
        (dict(switching="tanh", width=0.0), "width = 0.0: the switching width must be > 0"),
    ],
)
def test_simulate_input_errors(kw, match):
    args = dict(r=np.zeros(10), rd=np.zeros(10))
    args.update(kw)
    with pytest.raises(ConfigError, match=match):
        jdsmc.simulate(DP, PAPER_IMPROVED, **args)


def test_simulate_rejects_infeasible_q():
    with pytest.raises(ConfigError, match="qT"):
        jdsmc.simulate(DP, Gains(5.0, 1.0, 250.0, 1.0, 0.5), r=np.zeros(10), rd=np.zeros(10))
