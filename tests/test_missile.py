"""The tail-controlled missile (docs/missile.md): trim, design model, truth against DOP853, coasting, the
stability boundary, precision, gradients and bad input."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jdsmc
import jdsmc.plants.missile._aero as ms
from jdsmc.cli import main
from jdsmc.plants.missile._plant import missile

V = ms.NOMINAL


def _cm_alpha(a, M):
    return V.a_m * a**3 + V.b_m * a * abs(a) + V.c_m * (-7 + 8 * M / 3) * a


@pytest.mark.parametrize("alpha,mach", [(0.0, 3.0), (5.0, 2.0), (10.0, 3.0), (-12.0, 4.0), (18.0, 4.5)])
def test_trim_is_the_closed_form_and_an_equilibrium(alpha, mach):
    tr = ms.trim(alpha_deg=alpha, mach=mach, h_ft=20000.0)
    assert tr.delta == pytest.approx(-_cm_alpha(alpha, mach) / V.d_m, rel=1e-12, abs=1e-12)  # C_m = 0 solved for the fin
    f = np.asarray(ms.derivatives(jnp.array([alpha, tr.q, mach]), tr.delta, 20000.0))
    assert abs(f[0]) < 1e-9 and abs(f[1]) < 1e-9  # alphadot = qdot = 0: a turn at constant incidence
    if alpha == 0.0:
        assert tr.delta == 0.0 and tr.q == 0.0


@pytest.mark.parametrize("alpha,mach", [(0.0, 3.0), (10.0, 3.0), (15.0, 2.0)])
def test_short_period_is_the_jacobian_by_central_differences(alpha, mach):
    tr = ms.trim(alpha, mach)
    A, B = (np.asarray(a) for a in ms.short_period(tr))
    h = 1e-7  # small: the alpha|alpha| term is not twice differentiable at 0 (central differences err by b_m h there)
    f = lambda x, d: np.asarray(ms.derivatives(jnp.array([x[0], x[1], mach]), d))[:2]  # noqa: E731
    x0 = np.array([tr.alpha, tr.q])
    A_fd = np.stack([(f(x0 + h * e, tr.delta) - f(x0 - h * e, tr.delta)) / (2 * h) for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(B, (f(x0, tr.delta + h) - f(x0, tr.delta - h)) / (2 * h), rtol=1e-6, atol=1e-7)


def test_the_short_period_changes_tenfold_and_the_static_stability_changes_sign_at_2_625():
    m0 = ms.short_period(ms.trim(0.0, 3.0))[0][1, 0]
    m20 = ms.short_period(ms.trim(20.0, 3.0))[0][1, 0]
    assert m0 > 0 and m20 < 0 and abs(m20) > 9 * abs(m0)  # unstable at 0 deg, 9.2x as stiff (stable) at 20 deg
    below, at, above = (float(ms.short_period(ms.trim(0.0, M))[0][1, 0]) for M in (2.6, ms.MACH_STABILITY, 2.65))
    assert below < 0 < above and abs(at) < 1e-12


def test_coasting_mach_is_the_closed_form():
    assert ms.coast_mach(40.0, 4.0) == pytest.approx(2.0069, abs=1e-4)
    scn = jdsmc.load_scenario("missile-flight").replace(horizon=5.0, steady_start=4.0)
    plant = scn.plant
    truth = plant.truth_at(scn.T)
    z0 = truth.initial((jnp.zeros(()), jnp.zeros(())))
    step = lambda z, _: (truth.advance(z, jnp.zeros(()), jnp.zeros(())), truth.observe(z)["mach"])  # noqa: E731
    mach = np.asarray(jax.lax.scan(step, z0, None, length=1000)[1])
    t = np.arange(1000) * scn.T
    np.testing.assert_allclose(mach, ms.coast_mach(t, 4.0), rtol=1e-10)  # alpha = 0 stays 0: Mach alone coasts


def _rhs_numpy(x, d, mach_dynamics):
    """The equations of docs/missile.md written again in plain NumPy (an independent copy of the equations, in rad inside)."""
    a, q, M = x[0], np.radians(x[1]), x[2]
    Ka, Kq = 0.7 * V.P * V.S / (V.m * V.v_s), 0.7 * V.P * V.S * V.d / V.Iy
    Cn = 0.000103 * a**3 - 0.00945 * a * abs(a) - 0.1696 * (2 - M / 3) * a - 0.034 * d
    Cm = 0.000215 * a**3 - 0.0195 * a * abs(a) + 0.051 * (-7 + 8 * M / 3) * a - 0.206 * d
    alphadot = Ka * M * Cn * np.cos(np.radians(a)) + q
    return np.array([np.degrees(alphadot), np.degrees(Kq * M * M * Cm), Ka * M * M * -0.3 if mach_dynamics else 0.0])


def _dop853(x0, fins, T, mach_dynamics):
    """The missile under the held fins, sample by sample, by scipy's DOP853 at rtol 1e-11."""
    def rhs(_, x, d):
        return _rhs_numpy(x, d, mach_dynamics)

    x, out = np.asarray(x0, float), []
    for d in fins:
        out.append(x.copy())
        x = solve_ivp(rhs, (0.0, T), x, args=(float(d),), method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
    return np.array(out)


@pytest.mark.parametrize("mach_dynamics", [False, True])
def test_the_truth_matches_dop853_open_and_closed_loop(mach_dynamics):
    T, N = 0.005, 500
    plant = missile(mach=3.0, mach0=3.5 if mach_dynamics else None, mach_dynamics=mach_dynamics)
    truth = plant.truth_at(T)
    # open loop: a small fin doublet (the airframe is unstable at Mach 3: keep it short)
    fins = np.where(np.arange(60) < 30, -0.5, 0.5)
    z = truth.initial((jnp.zeros(()), jnp.zeros(())))
    alpha = []
    for d in fins:
        alpha.append(float(z[0]))
        z = truth.advance(z, jnp.asarray(d), jnp.zeros(()))
    ref = _dop853([0.0, 0.0, float(plant.mach0)], fins, T, mach_dynamics)
    np.testing.assert_allclose(alpha, ref[:, 0], atol=1e-7)
    # closed loop: the paper's law on a 10 deg prefiltered step; the fins it applied, replayed through DOP853
    ref_cmd = jdsmc.step_command(N, T, amplitude=10.0, filtered=True)
    r, rd = np.asarray(ref_cmd.r), np.asarray(ref_cmd.rd)
    dp = jdsmc.discretize(plant, T)
    tr = jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, r=r, rd=rd, plant=plant, switching="sign")
    ref = _dop853([0.0, 0.0, float(plant.mach0)], np.asarray(tr.u_applied), T, mach_dynamics)
    np.testing.assert_allclose(np.asarray(tr.alpha), ref[:, 0], atol=1e-6)
    assert np.max(np.asarray(tr.alpha)) > 8.5  # it flew the step (into alpha where the fits bend)


def test_float32_follows_float64():
    quiet = dict(horizon=1.0, steady_start=0.5, disturbance=jdsmc.Disturbance())  # the random draws differ by dtype
    scn = jdsmc.load_scenario("missile").replace(**quiet)
    runs64 = jdsmc.analysis.run_seed(scn.key(), scn)
    with jax.enable_x64(False):
        scn32 = jdsmc.load_scenario("missile").replace(**quiet)
        runs32 = jdsmc.analysis.run_seed(scn32.key(), scn32)
    for (_, a, _), (_, b, _) in zip(runs64, runs32, strict=True):
        assert np.asarray(b.alpha).dtype == np.float32
        np.testing.assert_allclose(np.asarray(b.alpha), np.asarray(a.alpha), atol=2e-3)


def test_gradients_through_the_truth_match_finite_differences():
    plant = missile(alpha_trim_deg=5.0, mach=3.0)
    T, N = 0.005, 200
    ref = jdsmc.step_command(N, T, amplitude=8.0, filtered=True)
    dp = jdsmc.discretize(plant, T)
    law = jdsmc.laws.get("improved").replace(switching="tanh", width=0.05)

    def cost(c1):
        p = jdsmc.PAPER_IMPROVED.replace(c1=c1)
        tr = jdsmc.simulate(dp, p, r=ref.r, rd=ref.rd, plant=plant, law=law)
        return jnp.sum(jnp.abs(tr.e)) * T

    g = float(jax.grad(cost)(jnp.asarray(5.0)))
    h = 1e-4
    fd = (float(cost(jnp.asarray(5.0 + h))) - float(cost(jnp.asarray(5.0 - h)))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-4)


@pytest.mark.parametrize(
    "plant,match",
    [
        ('mach = 5.5', "plant.mach = 5.5"),
        ('mach = 1.0', "plant.mach = 1"),
        ('alpha_trim_deg = 25.0', "alpha_trim_deg = 25"),
        ('alpha_trim_deg = 20.0\nmach = 1.5', "beyond its +-30 deg limit"),
        ('mach0 = 7.0', "plant.mach0 = 7"),
        ('mach_dynamics = "yes"', "mach_dynamics"),
    ],
)
def test_bad_missile_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, plant, match):
    path = tmp_path / "m.toml"
    path.write_text(f'name = "m"\nhorizon = 1.0\nsteady_start = 0.5\nx0 = [0.0, 0.0]\n[plant]\nkind = "missile"\n{plant}\n'
                    '[gains]\nc1 = 5.0\nc2 = 1.0\nq = 2.0\neps = 1.0\ng = 0.95\n')
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    assert not out.exists()


def test_the_built_in_missile_scenarios_run_every_law(tmp_path):
    for name in ("missile", "missile-linear", "missile-flight", "missile-envelope"):
        scn = jdsmc.load_scenario(name)
        assert type(scn.plant).kind == "missile" and jdsmc.plants.get("missile") is type(scn.plant)
    scn = jdsmc.load_scenario("missile-flight").replace(horizon=0.5, steady_start=0.25)
    for law_name in ("improved", "super_twisting", "pid"):  # every law runs in the gap study (docs/missile.md); here, one of each kind
        law = jdsmc.laws.get(law_name)
        params = scn.params if law_name == "improved" else law.params()
        runs = jdsmc.analysis.run_seed(scn.key(), scn.replace(law=law, params=params))
        for _, tr, m in runs:
            assert np.isfinite(float(m["iae"])) and tr.columns["mach"][0] == pytest.approx(4.0)
    out = tmp_path / "sim"
    assert main(["simulate", "--scenario", "missile", "--out", str(out)]) == 0
    header = (out / "trajectory_step5.csv").read_text().splitlines()[0]
    assert header.split(",")[-1] == "mach"
    assert json.loads((out / "metrics.json").read_text())["scenario"] == "missile"


def test_the_missile_says_when_a_run_leaves_its_fits():
    """issue 35: |alpha| <= 20 deg and Mach in [1.5, 5] (the fits' range), checked per step."""
    import numpy as np

    import jdsmc
    from jdsmc.plants.missile._plant import missile

    truth = missile(alpha_trim_deg=10.0, mach=3.0).truth_at(0.005)
    inside = lambda a, q, m: bool(truth.inside((a, q, m)))  # noqa: E731  (deviations from trim and from mach0)
    assert inside(9.9, 0.0, 0.0) and not inside(10.1, 0.0, 0.0) and inside(-29.9, 0.0, 0.0) and not inside(-30.1, 0.0, 0.0)
    assert inside(0.0, 0.0, 1.99) and not inside(0.0, 0.0, 2.01) and not inside(0.0, 0.0, -1.51)
    scn = jdsmc.load_scenario("missile").replace(horizon=0.05, steady_start=0.02, x0=(-30.0, 0.0))
    for _, tr, m in jdsmc.run_seed(scn.key(), scn, seed=0, nominal=True):
        assert bool(np.asarray(tr.outside)[0]) and float(m["frac_outside"]) > 0
    scn = jdsmc.load_scenario("missile").replace(horizon=0.05, steady_start=0.02)
    for _, tr, m in jdsmc.run_seed(scn.key(), scn, seed=0, nominal=True):
        assert not np.any(np.asarray(tr.outside)) and float(m["frac_outside"]) == 0.0
