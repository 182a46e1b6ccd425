"""The winged-cone vehicle as a nonlinear truth (docs/model.md): its equations against an independent
NumPy transcription, the trim, the design model, the integrator against scipy, the loop's
linearisation, gradients, float32, and bad input."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from profiles import examples
from scipy.integrate import solve_ivp

import jdsmc
import jdsmc.plants.winged_cone._aero as wc
from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.plants import TruePlant, true_plant
from jdsmc.plants.winged_cone._plant import VehicleTruth, WingedCone, winged_cone
from jdsmc.sim import loop_params, rollout

T = 0.005


def reference_derivatives(X, de, beta, f=None):
    """docs/model.md's equations, transcribed in plain float64 NumPy (no code shared with jdsmc)."""
    f = dict(cma=1, cmw=1, cmd=1, cl=1, cd=1, rho=1, iyy=1) | (f or {})
    V, gamma, h, alpha, q = (float(x) for x in X)
    m, Iyy, S, cbar, RE, mu = 9375.0, 7.0e6, 3603.0, 80.0, 20903500.0, 1.39e16
    r = h + RE
    rho = f["rho"] * 0.00238 * math.exp(-h / 24000.0)
    qbar = rho * V * V / 2
    CL = f["cl"] * 0.6203 * alpha
    CD = f["cd"] * (0.6450 * alpha**2 + 0.0043378 * alpha + 0.003772)
    CT = 0.02576 * beta if beta < 1 else 0.0224 + 0.00336 * beta
    CM = (f["cma"] * (-0.035 * alpha**2 + 0.036617 * alpha + 5.3261e-6)
          + f["cmw"] * (cbar / (2 * V)) * q * (-6.796 * alpha**2 + 0.3015 * alpha - 0.2289)
          + f["cmd"] * 0.0292 * (de - alpha))
    L, D, Th, M = qbar * S * CL, qbar * S * CD, qbar * S * CT, qbar * S * cbar * CM
    Vdot = (Th * math.cos(alpha) - D) / m - mu * math.sin(gamma) / r**2
    gdot = (L + Th * math.sin(alpha)) / (m * V) - (mu - V * V * r) * math.cos(gamma) / (V * r * r)
    return np.array([Vdot, gdot, V * math.sin(gamma), q - gdot, M / (f["iyy"] * Iyy)])


@pytest.mark.parametrize("beta", [0.3, 1.4])  # both branches of C_T
def test_derivatives_match_independent_transcription(beta):
    rng = np.random.default_rng(0)
    for _ in range(20):
        X = np.array([15060.0, 0.02, 110000.0, 0.03, 0.01]) + rng.normal(size=5) * [500, 0.05, 5000, 0.05, 0.05]
        de = rng.normal() * 0.1
        factors = dict(zip(wc.FACTORS, 1 + 0.3 * rng.uniform(-1, 1, 7), strict=True))
        got = np.asarray(wc.derivatives(jnp.asarray(X), de, beta, wc.NOMINAL.replace(**factors)))
        np.testing.assert_allclose(got, reference_derivatives(X, de, beta, factors), rtol=1e-12, atol=1e-15)


def test_trim_residual_and_known_values():
    tr = wc.trim()
    X = np.array([tr.V, 0.0, tr.h, tr.alpha, 0.0])
    res = reference_derivatives(X, tr.delta_e, tr.beta)
    assert np.max(np.abs(res[[0, 1, 4]])) < 1e-10 and tr.residual < 1e-10
    # the benchmark's published trim at Mach 15, 110 000 ft: alpha ~ 1.79 deg, beta ~ 0.18
    assert abs(math.degrees(tr.alpha) - 1.789) < 0.01 and abs(tr.beta - 0.176) < 0.002


@settings(max_examples=examples(10), deadline=None)
@given(dV=st.floats(100.0, 1500.0), dh=st.floats(1000.0, 10000.0))
def test_trim_moves_the_right_way(dV, dh):
    """Less dynamic pressure (slower or higher) needs more angle of attack and more throttle."""
    base = wc.trim()
    for tr in (wc.trim(wc.V_FPS - dV, wc.H_FT), wc.trim(wc.V_FPS, wc.H_FT + dh)):
        assert tr.residual < 1e-10
        assert tr.alpha > base.alpha and tr.beta > base.beta
    assert wc.trim(wc.V_FPS + dV, wc.H_FT).alpha < base.alpha


def test_short_period_matches_central_differences():
    tr = wc.trim()
    A, B = (np.asarray(m) for m in wc.short_period(tr))

    def f(y, de):
        X = np.array([tr.V, 0.0, tr.h, tr.alpha + y[0], y[1]])
        xd = reference_derivatives(X, tr.delta_e + de, tr.beta)
        return xd[[3, 4]]

    h = 1e-6
    A_fd = np.stack([(f(np.eye(2)[j] * h, 0) - f(-np.eye(2)[j] * h, 0)) / (2 * h) for j in range(2)], axis=1)
    B_fd = (f(np.zeros(2), h) - f(np.zeros(2), -h)) / (2 * h)
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(B, B_fd, rtol=1e-6)
    assert A.shape == (2, 2) and B.shape == (2,) and B[0] == 0.0
    assert np.max(np.linalg.eigvals(A).real) > 0.5  # statically unstable: one real pole in the RHP


def _solve_ivp_alpha(tr, u_deg, x0_deg, d=None):
    """Integrate the reference equations with u (deg, one per sample) held: alpha - alpha* (deg) per sample."""
    X = np.array([tr.V, 0.0, tr.h, tr.alpha + math.radians(x0_deg[0]), math.radians(x0_deg[1])])
    out = [x0_deg[0]]
    for k, u in enumerate(u_deg[:-1]):
        de = tr.delta_e + math.radians(u + (0.0 if d is None else d[k]))
        sol = solve_ivp(lambda t, y, de=de: reference_derivatives(y, de, tr.beta), (0, T), X, method="DOP853", rtol=1e-11, atol=1e-12)
        X = sol.y[:, -1]
        out.append(math.degrees(X[3] - tr.alpha))
    return np.array(out)


def test_open_loop_truth_matches_solve_ivp():
    plant = winged_cone()
    truth = true_plant(plant, T)
    N = 2001  # 10 s
    rng = np.random.default_rng(1)
    u = np.repeat(rng.normal(size=N // 50 + 1) * 0.05, 50)[:N]  # a held input sequence, 0.25 s pieces
    step = jax.jit(truth.advance)
    z = truth.initial((jnp.asarray(0.01), jnp.asarray(0.0)))
    alpha = [float(z[0])]
    for k in range(N - 1):
        z = step(z, jnp.asarray(u[k]), jnp.asarray(0.0))
        alpha.append(float(z[0]))
    ref = _solve_ivp_alpha(plant.trim, u, (0.01, 0.0))
    assert np.max(np.abs(ref)) > 0.05  # the unstable pole really moved it
    np.testing.assert_allclose(np.array(alpha), ref, atol=1e-6)


@pytest.fixture(scope="module")
def closed_loop():
    """The paper's law on the nonlinear truth over 10 s (sine command, slow disturbance)."""
    plant = winged_cone()
    dp = jdsmc.discretize(plant, T)
    ref = jdsmc.sine(2001, T)
    d = 0.5 + 0.5 * np.sin(np.pi * np.arange(2001) * T)
    tr = jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, r=ref.r, rd=ref.rd, d=d, x0=[-3.0, 0.0], plant=plant)
    return plant, dp, tr, d


def test_closed_loop_truth_matches_solve_ivp(closed_loop):
    plant, _, tr, d = closed_loop
    assert not bool(tr.diverged)
    ref = _solve_ivp_alpha(plant.trim, np.asarray(tr.u_applied), (-3.0, 0.0), d)
    np.testing.assert_allclose(np.asarray(tr.alpha), ref, atol=1e-6)
    assert tr.V.shape == tr.alpha.shape and abs(float(tr.h[-1]) - 110000.0) > 1.0  # V, gamma, h really move


def _rollout(plant_truth, dp, params, x0, N, switching="tanh", width=1.0):
    law = jdsmc.laws.IMPROVED.replace(switching=switching, width=width)
    lp = loop_params(law, params, dp)._replace(plant=plant_truth)
    z = jnp.zeros(N)
    return rollout(law, lp, jnp.asarray(x0), z, z, z, None)


def test_small_amplitude_loop_matches_its_linearisation_to_second_order():
    """The nonlinear truth against the exact ZOH of its own 5-state linearisation at trim (the
    Jacobian of the truth's right-hand side): the difference must scale with the amplitude squared."""
    plant = winged_cone()
    dp = jdsmc.discretize(plant, T)
    truth = true_plant(plant, T)
    zero = jnp.zeros(())
    z0 = truth.initial((zero, zero))
    rhs = lambda z, u: jnp.stack(truth._rhs(tuple(z), u))  # noqa: E731
    A5 = jax.jacfwd(rhs, 0)(jnp.stack(z0), zero)
    B5 = jax.jacfwd(rhs, 1)(jnp.stack(z0), zero)
    np.testing.assert_allclose(np.asarray(rhs(jnp.stack(z0), zero)), 0.0, atol=1e-14)  # the trim is an equilibrium
    G, F = jdsmc.common.zoh(A5, B5[:, None], T)
    linear = TruePlant(G=G, Fu=F[:, 0], Fd=F[:, 0])
    diffs = []
    for a in (0.02, 0.01, 0.005):
        nl = _rollout(truth, dp, jdsmc.PAPER_IMPROVED, [a, 0.0], 1000)
        li = _rollout(linear, dp, jdsmc.PAPER_IMPROVED, [a, 0.0], 1000)
        diffs.append(float(jnp.max(jnp.abs(nl.alpha - li.alpha))))
    ratios = np.array(diffs[:-1]) / np.array(diffs[1:])
    assert diffs[0] > 1e-9, diffs
    assert np.all((ratios > 3.6) & (ratios < 4.4)), (diffs, ratios)


def test_gradient_through_nonlinear_truth_matches_finite_differences():
    plant = winged_cone()
    dp = jdsmc.discretize(plant, T)
    truth = true_plant(plant, T)
    ref = jdsmc.sine(400, T)

    def cost(v):
        law = jdsmc.laws.IMPROVED.replace(switching="tanh", width=0.05)
        lp = loop_params(law, jdsmc.Gains(*v), dp)._replace(plant=truth)
        d = 0.5 * jnp.ones(400)
        tr = rollout(law, lp, jnp.asarray([-3.0, 0.0]), ref.r, ref.rd, d, None)
        return jnp.sum(tr.e**2) * T + 1e-3 * jnp.sum(jnp.abs(jnp.diff(tr.u)))

    v = jnp.asarray([5.0, 1.0, 2.0, 1.0, 0.95])
    g = np.asarray(jax.grad(cost)(v))
    gf = np.asarray(jax.jacfwd(cost)(v))
    fd = np.array([(float(cost(v + e)) - float(cost(v - e))) / 2e-6 for e in np.eye(5) * 1e-6])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(gf, g, rtol=1e-9)


def test_float32_monte_carlo_agrees_with_float64():
    """The same seeds in float32 and float64. The random draws differ between the two dtypes (a
    float32 normal is not a rounded float64 one), so the random parts are set to what both draw
    alike: the slow disturbance, and a true vehicle at a fixed point of the uncertainty set."""
    from jdsmc.analysis import experiment, point_loop, rollout_seed

    def run():
        scn = jdsmc.load_scenario("winged-cone").replace(horizon=4.0)
        scn = scn.replace(disturbance=jdsmc.Disturbance.slow())
        exp = experiment(scn)
        u = jnp.asarray([0.9, -0.7, -1.0, 0.5, 0.8, -0.6, 1.0], exp.r.dtype)
        lp = point_loop(exp, scn.law, scn.params, u, jnp.zeros(2, exp.r.dtype))
        return jax.jit(rollout_seed)(exp, scn.law, scn.params, jax.random.key(0), lp)

    tr64 = run()
    with jax.enable_x64(False):
        tr32 = run()
        assert tr32.alpha.dtype == jnp.float32
    assert not np.any(np.asarray(tr64.diverged))
    np.testing.assert_allclose(np.asarray(tr32.alpha, np.float64), np.asarray(tr64.alpha), atol=1e-3)
    # V and h are kept as deviations from trim: in float32 a step's increment is below V's resolution
    assert np.max(np.abs(np.asarray(tr64.V)[:, -1] - wc.V_FPS)) > 1.0
    np.testing.assert_allclose(np.asarray(tr32.V, np.float64), np.asarray(tr64.V), atol=0.05)
    np.testing.assert_allclose(np.asarray(tr32.h, np.float64), np.asarray(tr64.h), atol=0.05)


def test_actuator_lag_on_the_vehicle_is_exact_and_short_lags_vanish():
    """The lag is integrated exactly (no RK4 stiffness): a 0.1 ms lag gives the lag-free loop, and a
    20 ms lag matches solve_ivp of the vehicle with the lag as a sixth state."""
    plant = winged_cone()
    dp = jdsmc.discretize(plant, T)
    ref = jdsmc.step_command(600, T, amplitude=1.0)
    sim = lambda act: jdsmc.simulate(dp, jdsmc.PAPER_TRADITIONAL, r=ref.r, rd=ref.rd, x0=[-1.0, 0.0], plant=plant,  # noqa: E731
                                     actuator=act, law=jdsmc.laws.get("traditional"))
    free, short = sim(jdsmc.Actuator()), sim(jdsmc.Actuator(lag_tau=1e-4))
    assert not bool(short.diverged)
    np.testing.assert_allclose(np.asarray(short.alpha), np.asarray(free.alpha), atol=2e-3)
    tau = 0.02
    lagged = sim(jdsmc.Actuator(lag_tau=tau))
    tr = plant.trim
    y = np.array([tr.V, 0.0, tr.h, tr.alpha + math.radians(-1.0), 0.0, 0.0])
    out = [-1.0]
    for u in np.asarray(lagged.u_applied)[:-1]:
        def f(t, y, u=u):
            xd = reference_derivatives(y[:5], tr.delta_e + math.radians(y[5]), tr.beta)
            return np.append(xd, (u - y[5]) / tau)
        y = solve_ivp(f, (0, T), y, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
        out.append(math.degrees(y[3] - tr.alpha))
    np.testing.assert_allclose(np.asarray(lagged.alpha), np.array(out), atol=1e-6)


def test_uncertainty_samples_vehicle_factors():
    scn = jdsmc.load_scenario("winged-cone")
    from jdsmc.sim import plant_axes, sample_plant

    assert plant_axes(scn.plant) == wc.FACTORS
    p = sample_plant(jax.random.key(3), scn.plant, scn.uncertainty)
    assert isinstance(p, WingedCone)
    f = np.array([float(getattr(p.vehicle, a)) for a in wc.FACTORS])
    half = np.array([0.3, 0.5, 0.2, 0.1, 0.1, 0.1, 0.1])
    assert np.all(np.abs(f - 1) <= half) and np.any(f != 1)
    # the nominal trim is not an equilibrium of a perturbed vehicle: that is model error to absorb
    assert isinstance(true_plant(p, T), VehicleTruth)


def test_linear_truth_is_the_perturbed_short_period():
    scn = jdsmc.load_scenario("winged-cone-linear")
    assert scn.plant.truth == "linear"
    lp = loop_params(scn.law, scn.params, scn.model(), scn.plant)
    assert isinstance(lp.plant, TruePlant)
    np.testing.assert_allclose(np.asarray(lp.plant.G), np.asarray(scn.model().G), rtol=1e-12)


def _toml(tmp_path, plant: str, extra: str = "") -> str:
    p = tmp_path / "wc.toml"
    p.write_text(f'T = 0.005\nhorizon = 0.2\nsteady_start = 0.1\n[plant]\n{plant}\n{extra}\n[gains]\nc1 = 5.0\nc2 = 1.0\nq = 2.0\neps = 1.0\ng = 0.95\n')
    return str(p)


@pytest.mark.parametrize(
    "plant,extra,match",
    [
        ('kind = "winged-cone"\nV_fsp = 15000.0', "", "did you mean 'V_fps'"),
        ('kind = "pitch"', "[uncertainty]\ncl = 0.1", "uncertainty.cl is a factor of kind 'winged-cone', not of this plant"),
        ('kind = "pitch"', "[uncertainty]\niyy = 0.1", "uncertainty.iyy is a factor of kind 'winged-cone'"),
        ('kind = "winged-cone"\nV_fps = -5.0', "", "plant.V_fps = -5.0: must be > 0 ft/s"),
        ('kind = "winged-cone"\nV_fps = 0.0', "", "plant.V_fps = 0.0: must be > 0"),
        ('kind = "winged-cone"\nh_ft = 250000.0', "", "outside the curve fits' range"),
        ('kind = "winged-cone"\nV_fps = 3000.0', "", "winged-cone: "),
        ('kind = "pitch"\nh_ft = 1.0', "", "plant.h_ft is only for kind = 'winged-cone'"),
        ('kind = "winged-cone"\ncma = -0.2', "", "plant.cma is only for kind = 'pitch'"),
        ('kind = "winged-cone"\noutside = "ignore"', "", "plant.outside"),
        ('kind = "winged-cone"\ntruth = "linaer"', "", "did you mean 'linear'"),
    ],
)
def test_bad_winged_cone_input_exits_2_with_one_line(tmp_path, capsys, plant, extra, match):
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", _toml(tmp_path, plant, extra), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    assert not out.exists()


def test_trim_refuses_bad_conditions():
    for V, h, match in ((-1.0, 1e5, "must be > 0"), (15060.0, -10.0, "outside"), (float("nan"), 1e5, "finite")):
        with pytest.raises(ConfigError, match=match):
            wc.trim(V, h)


def test_simulate_cli_writes_flight_path_columns(tmp_path, capsys):
    out = tmp_path / "sim"
    scn = _toml(tmp_path, 'kind = "winged-cone"', '[[command]]\nkind = "step"\n')
    assert main(["simulate", "--scenario", scn, "--out", str(out)]) == 0
    header = (out / "trajectory_step.csv").read_text().splitlines()[0].split(",")
    assert header[-3:] == ["V", "gamma", "h"] and header[4:6] == ["alpha", "omega"]
    assert json.loads((out / "metrics.json").read_text())["metrics"]["step"]["diverged"] is False


def _validity_toml(tmp_path, outside: str, x0=(-3.0, 0.0)) -> str:
    p = tmp_path / f"wc-{outside}.toml"
    p.write_text(f'T = 0.005\nhorizon = 3.0\nsteady_start = 2.0\nx0 = [{x0[0]}, {x0[1]}]\n[plant]\nkind = "winged-cone"\noutside = "{outside}"\n'
                 '[[command]]\nkind = "step"\namplitude = 40.0\nprefilter = true\nlabel = "big"\n'
                 '[[command]]\nkind = "step"\namplitude = 1.0\nprefilter = true\nlabel = "small"\n'
                 '[gains]\nc1 = 5.0\nc2 = 1.0\nq = 2.0\neps = 1.0\ng = 0.95\n')
    return str(p)


def test_a_run_beyond_the_fits_is_flagged_per_seed_or_counted_as_diverged(tmp_path, capsys):
    """issue 35: a 40 deg prefiltered step takes the vehicle far beyond the fits' |alpha| <= 10 deg;
    the run says so (metrics, summaries, a line on screen), or with outside = "diverge" it diverges."""
    out = tmp_path / "flag"
    assert main(["simulate", "--scenario", _validity_toml(tmp_path, "flag"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())["metrics"]
    assert m["big"]["frac_outside"] > 0.3 and m["small"]["frac_outside"] == 0.0
    assert m["big"]["diverged"] is False
    assert "OUTSIDE its validity range" in text and "note: big left the range where the winged-cone model holds (|alpha| <= 10 deg" in text
    alpha = np.loadtxt(out / "trajectory_big.csv", delimiter=",", skiprows=1)[:, 4]
    trim = math.degrees(float(wc.trim(wc.V_FPS, wc.H_FT).alpha))
    inside = np.abs(alpha + trim) <= 10.0
    assert m["big"]["frac_outside"] == pytest.approx(np.mean(~inside), abs=1e-12)  # the flag is the fits' range, step by step
    mc = tmp_path / "mc"
    assert main(["montecarlo", "--scenario", _validity_toml(tmp_path, "flag"), "--seeds", "3", "--out", str(mc)]) == 0
    summary = json.loads((mc / "summary.json").read_text())["summary"]
    assert summary["big"]["n_outside"] == 3 and summary["small"]["n_outside"] == 0
    assert "3 of 3 seeds of big left the range" in capsys.readouterr().out
    assert main(["simulate", "--scenario", _validity_toml(tmp_path, "diverge"), "--out", str(tmp_path / "div")]) == 0
    m = json.loads((tmp_path / "div" / "metrics.json").read_text())["metrics"]
    assert m["big"]["diverged"] is True and m["small"]["diverged"] is False


def test_a_run_that_starts_beyond_the_fits_is_flagged_from_its_first_step():
    scn = jdsmc.load_scenario("winged-cone").replace(horizon=0.05, steady_start=0.02, x0=(-80.0, 500.0))
    runs = jdsmc.run_seed(scn.key(), scn, seed=0, nominal=True)
    for _, tr, m in runs:
        assert bool(np.asarray(tr.outside)[0]) and float(m["frac_outside"]) > 0
    lin = jdsmc.load_scenario("robust").replace(horizon=0.05, steady_start=0.02, x0=(-80.0, 500.0))
    for _, tr, m in jdsmc.run_seed(lin.key(), lin, seed=0, nominal=True):
        assert tr.outside is None and float(m["frac_outside"]) == 0.0  # a linear plant holds everywhere


def _tiny_vehicle_tune(**tuning_changes):
    import dataclasses

    scn = jdsmc.load_scenario("winged-cone")
    t = dataclasses.replace(scn.tuning, **{"steps": 4, "train_seeds": 2, "heldout_seeds": 2, "validation_seeds": 2, "restarts": 1,
                                           "restart_pool": 0, **tuning_changes})
    return scn.replace(horizon=0.2, steady_start=0.1, tuning=t)


def test_design_fraction_descends_on_the_design_model_then_on_the_truth():
    """[tuning] design_fraction = 0.5 of 4 steps: the first two steps are, bit for bit, a tune on the design
    model (the vehicle's linear stand-in, the same banks and schedule); the last two descend on the
    truth from there, so they differ from the design model's own steps 3 and 4."""
    import dataclasses

    from tuning.objective import design_scenario
    from tuning.optimize import tune

    scn = _tiny_vehicle_tune(design_fraction=0.5)
    key = scn.key(scn.tuning.seed)
    res = tune(key, scn)
    mixed = res.history
    assert [r["design_model"] for r in mixed] == [1.0, 1.0, 0.0, 0.0] and res.design_evaluations == 2 == res.evaluations - 2
    design = tune(key, design_scenario(scn.replace(tuning=dataclasses.replace(scn.tuning, design_fraction=0.0)))).history
    assert [r["cost"] for r in mixed[:2]] == [r["cost"] for r in design[:2]]
    assert [r["c1"] for r in mixed[:2]] == [r["c1"] for r in design[:2]]
    assert all(a["cost"] != b["cost"] for a, b in zip(mixed[2:], design[2:], strict=True))
    truth = tune(key, scn.replace(tuning=dataclasses.replace(scn.tuning, design_fraction=0.0))).history
    assert mixed[0]["cost"] != truth[0]["cost"]  # the truth's cost is another number: the switch is real


def test_refine_restarts_lets_only_the_best_at_the_switch_descend_on_the_truth(tmp_path):
    """[tuning] refine_restarts = 1 of 3 restarts, 2 of 4 steps on the design model: at the switch every
    restart is scored on the validation bank on the truth (recorded in the switch's history row), only
    the best descends on; it ends where it ends when all three descend, the others stay where the
    design model took them (their validation score reused, their truth columns NaN), the budget counts
    one restart on the truth, and a tune resumed past the switch refines the same restart."""
    import dataclasses

    from jdsmc.output import to_jsonable
    from tuning.objective import problem
    from tuning.optimize import tune
    from tuning.restarts import validation_costs

    scn = _tiny_vehicle_tune(design_fraction=0.5, restarts=3, refine_restarts=0)  # the scenario refines 1
    key = scn.key(scn.tuning.seed)
    every = tune(key, scn)
    refined_scn = scn.replace(tuning=dataclasses.replace(scn.tuning, refine_restarts=1))
    res = tune(key, refined_scn)
    switch = res.history[1]
    v = [switch[f"validation_r{i}"] for i in range(3)]
    (best,) = res.refined
    assert best == int(np.argmin(v)) and res.chosen == best
    assert res.evaluations == 2 * 3 + 2 * 1 and every.evaluations == 4 * 3 and res.design_evaluations == every.design_evaluations
    np.testing.assert_allclose([res.restarts[best]["params"][n] for n in scn.law.free_names],
                               [every.restarts[best]["params"][n] for n in scn.law.free_names], rtol=1e-5)
    for i in range(3):
        rec = res.restarts[i]
        assert rec["refined"] == (i == best)
        if i != best:  # stopped at the switch: its score there is its validation cost, and it is that point's
            assert rec["validation_cost"] == v[i] and np.isnan(rec["train_cost"])
            assert all(np.isnan(h[f"cost_r{i}"]) for h in res.history[2:])
            p = scn.law.params(**rec["params"])
            assert validation_costs(problem(scn), key, [p])[0] == pytest.approx(v[i], rel=1e-9)
    part = tune(key, refined_scn, out=tmp_path, stop_after=3)
    assert part.steps == 3 and "validation_r0" in part.history[1]
    rest = tune(key, refined_scn, out=tmp_path, resume=True)
    np.testing.assert_array_equal(rest.z, res.z)
    assert to_jsonable(rest.restarts) == to_jsonable(res.restarts) and rest.refined == res.refined  # (NaN != NaN: compared as JSON)
    # without steps on the design model there is no switch: every restart descends on the truth
    assert tune(key, scn.replace(tuning=dataclasses.replace(scn.tuning, design_fraction=0.0, refine_restarts=1, steps=1))).refined is None


def test_a_design_fraction_that_cannot_apply_is_refused():
    import dataclasses

    from tuning.optimize import tune

    robust = jdsmc.load_scenario("robust")
    with pytest.raises(ConfigError, match="tuning.design_fraction = 0.5: robust's truth is its design model already"):
        tune(jax.random.key(0), robust.replace(tuning=dataclasses.replace(robust.tuning, design_fraction=0.5)))
    wc = _tiny_vehicle_tune(design_fraction=0.5)
    with pytest.raises(ConfigError, match="tuning.design_fraction = 0.5 with aggregate = 'worst': minimax searches"):
        tune(jax.random.key(0), wc.replace(tuning=dataclasses.replace(wc.tuning, aggregate="worst")))
    with pytest.raises(ConfigError, match=r"tuning.design_fraction = 1.0: must be in \[0, 1\)"):
        jdsmc.config.parse_scenario({"plant": {"kind": "winged-cone"}, "tuning": {"design_fraction": 1.0}}, name="x")


def test_the_baselines_get_the_tuners_split_of_the_budget_between_design_model_and_truth():
    """With design_budget d of b evaluations: random search scores every sample on the design model
    and the best b - d on the truth, CMA-ES runs its first d on the design model; both return the
    best on the truth (its cost is the truth's at the parameters returned). d >= b is refused."""
    from tuning.baselines import batched_objective, cma_es, random_search
    from tuning.objective import problem

    scn = _tiny_vehicle_tune()
    key = scn.key(scn.tuning.seed)
    law = scn.law
    f = batched_objective(key, problem(scn), np.arange(scn.tuning.train_seeds))

    def truth_cost(params):
        from tuning.params import tuning_bounds

        z = law.to_unconstrained(params, scn.T, tuning_bounds(law, scn.tuning.g_max))
        return float(f(z[None])[0])

    rs = random_search(key, scn, 12, design_budget=8, batch=4)
    assert rs.evaluations == 12 and len(rs.history) == 1 and rs.cost == pytest.approx(truth_cost(rs.params), rel=1e-12)
    assert len(random_search(key, scn, 12, batch=4).history) == 3  # without the split: all 12 on the truth
    cm = cma_es(key, scn, 24, design_budget=16)
    assert cm.evaluations == 24 and cm.cost == pytest.approx(truth_cost(cm.params), rel=1e-12)
    assert len(cm.history) == 3 and np.isinf(cm.history[:2]).all() and np.isfinite(cm.history[2])  # design-model costs are never the best
    for f_, what in ((random_search, "random_search"), (cma_es, "cma_es")):
        with pytest.raises(ConfigError, match=rf"{what}: design_budget = 12: must be < budget = 12"):
            f_(key, scn, 12, design_budget=12)


def test_the_design_gap_tunes_on_the_truth_with_every_step_on_it(monkeypatch):
    """design_gap's "tuned on the nonlinear truth" candidates descend on the truth at every step,
    whatever the scenario's design_fraction (which the vehicle's own tune uses)."""
    import tuning.gap as gap
    from tuning.optimize import NoBoundedRunError

    seen = {}

    def fake_tune(key, s, steps=None):
        seen[s.plant.truth] = s.tuning.design_fraction
        raise NoBoundedRunError("not run")

    monkeypatch.setattr(gap, "tune", fake_tune)
    monkeypatch.setattr(gap, "heldout_report", lambda *a, **k: {"candidates": {}})
    nl = jdsmc.load_scenario("winged-cone").replace(horizon=0.2, steady_start=0.1)
    li = jdsmc.load_scenario("winged-cone-linear").replace(horizon=0.2, steady_start=0.1)
    assert nl.tuning.design_fraction > 0
    gap.design_gap(nl.key(), nl, li, ("pid",), long_horizon=0.4)
    assert seen == {"linear": li.tuning.design_fraction, "nonlinear": 0.0}
