"""A vehicle from its equations (jdsmc.plants.from_equations): the trim, the design model and the
truth are those of the user's f, checked against outside references (the analytic trim, central
differences, scipy's DOP853), and a bad f, parameter or trim is one clear error."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jdsmc
from jdsmc import ConfigError


def cubic(x, u, p):
    return jnp.stack([x[1], p.M_a * x[0] + p.M_a3 * x[0] ** 3 + p.M_q * x[1] + p.M_d * u])


def short_period(x, u, p):  # alphadot depends on alpha and the fin: the trim's pitch rate is not 0
    return jnp.stack([p.Z_a * x[0] + x[1] + p.Z_d * u, p.M_a * x[0] + p.M_q * x[1] + p.M_d * u + p.M_0])


def _kind(name, f, params, **kw):
    if name in jdsmc.plants.PLANTS:
        return jdsmc.plants.get(name)
    return jdsmc.plants.from_equations(name, f, params, **kw)


CUBIC = dict(M_a=-5.0, M_a3=0.004, M_q=-0.5, M_d=-4.0)


def _cubic():
    return _kind("test-cubic", cubic, {k: (v, "1/s^2") for k, v in CUBIC.items()}, factors={"stiffness": ("M_a", "M_a3"), "effectiveness": "M_d"},
                 alpha_trim=8.0, alpha_range=(-20.0, 20.0), validity=(-15.0, 25.0))


def test_the_trim_is_newtons_root_of_f_and_matches_the_analytic_one():
    p = _cubic()(alpha_trim=8.0)
    a = 8.0
    assert float(p.u_trim) == pytest.approx(-(CUBIC["M_a"] * a + CUBIC["M_a3"] * a**3) / CUBIC["M_d"], rel=1e-10)
    assert float(p.q_trim) == pytest.approx(0.0, abs=1e-12)
    sp = _kind("test-short-period", short_period, dict(Z_a=-1.2, Z_d=-0.1, M_a=-6.0, M_q=-1.5, M_d=-9.0, M_0=0.3), alpha_trim=4.0)()
    r = np.asarray(sp.rhs(sp.x_trim, sp.u_trim))
    assert np.max(np.abs(r)) < 1e-9 and abs(float(sp.q_trim)) > 1.0  # a real 2x2 Newton solve: q* = 1.2 * 4 + 0.1 u*


def test_the_design_model_is_the_jacobian_of_f_at_the_trim():
    p = _cubic()()
    A, B = p.linearization()
    x0, u0, h = np.array([8.0, 0.0]), float(p.u_trim), 1e-4
    f = lambda x, u: np.asarray(cubic(jnp.asarray(x), u, p))  # noqa: E731
    A_fd = np.stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(np.asarray(A), A_fd, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.asarray(B), (f(x0, u0 + h) - f(x0, u0 - h)) / (2 * h), rtol=1e-7)
    lin = p.linear()
    assert isinstance(lin, jdsmc.LinearPlant)
    np.testing.assert_allclose(np.asarray(lin.A), np.asarray(A))


@pytest.mark.parametrize("lag_tau", [None, 0.02])
def test_the_truth_integrates_f_as_dop853_does_with_the_fin_held_and_the_lag_exact(lag_tau):
    p = _cubic()()
    T, n = 0.01, 60
    truth = p.truth_at(T, lag_tau)
    us = 2.0 * np.sin(np.arange(n) * 0.3)  # the fin command, deviation from trim, held over each sample
    z = truth.initial(jnp.array([1.0, -2.0]))
    zs = []
    for k in range(n):
        z = truth.advance(z, jnp.asarray(us[k]), jnp.asarray(0.1))
        zs.append(np.array([float(c) for c in z]))
    a0, u0 = 8.0, float(p.u_trim)

    def rhs(t, y, u):
        fin = u + 0.1 if lag_tau is None else y[2] + 0.1
        dx = np.asarray(cubic(jnp.asarray([y[0] + a0, y[1]]), u0 + fin, p))
        return [dx[0], dx[1]] if lag_tau is None else [dx[0], dx[1], (u - y[2]) / lag_tau]

    y = np.array([1.0, -2.0] + ([] if lag_tau is None else [0.0]))
    for k in range(n):
        y = solve_ivp(rhs, (0, T), y, args=(us[k],), method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        np.testing.assert_allclose(zs[k][:2], y[:2], atol=2e-6 if lag_tau is None else 5e-5)


def test_factors_scale_their_parameters_and_keep_the_nominal_trim():
    p = _cubic()()
    q = p.perturbed({"stiffness": 1.1, "effectiveness": 0.8})
    assert float(q.M_a) == pytest.approx(-5.5) and float(q.M_a3) == pytest.approx(0.0044) and float(q.M_d) == pytest.approx(-3.2)
    assert float(q.u_trim) == float(p.u_trim)  # the true vehicle flies the nominal trim inputs: it starts off its equilibrium
    assert [f.name for f in type(p).FACTORS] == ["stiffness", "effectiveness"]


def test_a_scenario_names_the_kind_sets_its_keys_and_runs_a_monte_carlo():
    _cubic()
    scn = jdsmc.config.parse_scenario({"name": "eq", "horizon": 0.5, "steady_start": 0.25, "plant": {"kind": "test-cubic", "alpha_trim": 5.0, "M_q": -0.8},
                                       "uncertainty": {"stiffness": 0.2}, "command": [{"kind": "step", "amplitude": 1.0}],
                                       "gains": dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)})
    assert float(scn.plant.alpha_trim) == 5.0 and float(scn.plant.M_q) == -0.8
    mc = jdsmc.monte_carlo(jax.random.key(0), scn, n_seeds=4)
    assert not np.any(mc.diverged) and np.ptp(np.asarray(mc.per_seed["iae"])[:, 0]) > 0
    (_, traj, _), = jdsmc.run_seed(scn.key(), scn)
    np.testing.assert_allclose(np.asarray(traj.columns["alpha_abs"]), np.asarray(traj.alpha) + 5.0, atol=1e-5)
    with pytest.raises(ConfigError, match="alpha_trim"):
        jdsmc.config.parse_scenario({"name": "eq", "plant": {"kind": "test-cubic", "alpha_trim": 40.0}, "gains": dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)})


def test_leaving_the_validity_range_is_flagged():
    cls = _cubic()
    truth = cls().truth_at(0.01)
    assert bool(truth.inside((jnp.asarray(0.0), jnp.asarray(0.0)))) and not bool(truth.inside((jnp.asarray(20.0), jnp.asarray(0.0))))
    assert cls.VALIDITY == "-15 <= alpha <= 25 deg" and "outside" in cls.keys()


def test_bad_equations_are_one_clear_error():
    with pytest.raises(ConfigError, match="must be an identifier other than"):
        jdsmc.plants.from_equations("bad-1", cubic, {"alpha_trim": 1.0}, register=False)
    with pytest.raises(ConfigError, match="failed at the defaults"):
        jdsmc.plants.from_equations("bad-2", lambda x, u, p: jnp.stack([x[1]]), dict(a=1.0), register=False)
    with pytest.raises(ConfigError, match="factor 'k' scales"):
        jdsmc.plants.from_equations("bad-3", cubic, CUBIC, factors={"k": "nope"}, register=False)
    with pytest.raises(ConfigError, match="no trim at alpha_trim"):
        jdsmc.plants.from_equations("bad-4", cubic, {**CUBIC, "M_d": 0.0}, alpha_trim=5.0, register=False)
    with pytest.raises(ConfigError, match="not an equilibrium"):
        jdsmc.plants.from_equations("bad-5", lambda x, u, p: jnp.stack([x[1], p.M_0 + 0 * u]), dict(M_0=1.0), alpha_trim=None, register=False)
    with pytest.raises(ConfigError, match="the default must be a finite number"):
        jdsmc.plants.from_equations("bad-6", cubic, {**CUBIC, "M_q": float("nan")}, register=False)


    def branching(x, u, p):  # a Python if on the state: fine at the defaults, impossible inside the scan
        return jnp.stack([x[1], (p.M_a if x[0] > 5.0 else -p.M_a) * x[0] + p.M_d * u])

    def in_numpy(x, u, p):
        return np.array([x[1], p.M_a * np.sin(x[0]) + p.M_d * u])

    for bad, f in (("bad-7", branching), ("bad-8", in_numpy)):
        with pytest.raises(ConfigError, match=r"cannot run on JAX's traced arrays \(Tracer.*jnp.where\(...\) or jax.lax.cond") as err:
            jdsmc.plants.from_equations(bad, f, dict(M_a=-5.0, M_d=-4.0), register=False)
        assert "\n" not in str(err.value)


def test_simulate_asks_which_plant_to_fly_for_a_nonlinear_vehicles_design_model():
    """issue 50 item 4: simulate(discretize(vehicle, T), ...) used to fly the linearisation without a word (0.13 deg
    of alpha, 3.1 deg of u apart on a nonlinear vehicle); now the truth or the model is a choice that is made."""
    p = _cubic()()
    T, N = 0.01, 60
    dp = jdsmc.discretize(p, T)
    r, rd = np.full(N, 1.0), np.zeros(N)
    with pytest.raises(ConfigError, match=r"linearised design model of a .*plant=<the .*> to fly its nonlinear truth, or plant=dp"):
        jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, r=r, rd=rd)
    truth = jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, r=r, rd=rd, plant=p)
    model = jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, r=r, rd=rd, plant=dp)
    assert np.all(np.isfinite(truth.alpha)) and not np.allclose(truth.alpha, model.alpha)  # two different flights, each asked for
    lin = jdsmc.discretize(jdsmc.PitchPlant(), T)  # a linear plant's model is its truth: nothing to ask
    jdsmc.simulate(lin, jdsmc.PAPER_IMPROVED, r=r, rd=rd)
