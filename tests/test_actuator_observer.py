"""The actuator-aware observer (issue 16): equal to the paper's when the limiter is idle, free of
windup when it is not, differentiable; unmodelled lag as uncertainty; the lag margin."""

import dataclasses
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scenarios import scenario_toml

import jdsmc
from jdsmc import Actuator, laws
from jdsmc.config import parse_scenario

T = 0.005
DP = jdsmc.discretize(jdsmc.PitchPlant(), T)
APPLIED = laws.IMPROVED.replace(observer_input="applied")
SIGNALS = ("alpha", "omega", "u", "u_applied", "s", "dhat", "theta")


def _scn(horizon=1.0, **tables):
    return parse_scenario(tomllib.loads(scenario_toml(horizon=horizon, tables=tables)), name="act")


@pytest.mark.parametrize("actuator", [None, Actuator(limit=1e6, rate_limit=1e9)])
def test_aware_observer_is_the_papers_while_the_limiter_is_idle(actuator):
    ref = jdsmc.sine(600, T)
    d = 0.5 + 0.3 * np.sin(np.arange(600) * T * 3.0)
    kw = dict(r=ref.r, rd=ref.rd, d=d, x0=[-3.0, 0.0], actuator=actuator)
    a = jdsmc.simulate(DP, jdsmc.PAPER_IMPROVED, **kw)
    b = jdsmc.simulate(DP, jdsmc.PAPER_IMPROVED, law=APPLIED, **kw)
    c = jdsmc.simulate(DP, jdsmc.PAPER_IMPROVED, law=APPLIED.replace(integral="conditional"), **kw)
    for k in SIGNALS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)  # bit-identical
        # conditional integration is its own graph (XLA may contract differently): equal to rounding
        np.testing.assert_allclose(getattr(a, k), getattr(c, k), rtol=1e-13, atol=1e-13, err_msg=k)


def test_papers_observer_winds_up_under_a_rate_limit_and_the_aware_one_does_not():
    scn = _scn(**{"disturbance.slow": {"bias": 0.5}, "actuator": {"limit": 20.0, "rate_limit": 150.0, "lag_tau": 0.02}})
    paper = {lab: m for lab, _, m in jdsmc.run_seed(scn.key(), scn)}
    aware = {lab: m for lab, _, m in jdsmc.run_seed(scn.key(), scn, law=scn.law.replace(observer_input="applied"))}
    for lab in ("sine", "step"):
        assert paper[lab]["max_u"] > 500, paper[lab]  # the commanded u runs away (windup)
        assert aware[lab]["max_u"] < 20, aware[lab]
        assert aware[lab]["iae"] < 0.9 * paper[lab]["iae"]


def test_gradients_through_the_aware_observer_and_an_active_limiter_match_finite_differences():
    """The limiter is not smoothed for gradients: clip has derivative 1 inside its band and 0
    outside, so the gradient is that of the piecewise-linear loop (exact almost everywhere; the
    tuner's smooth switching keeps the cost continuous). Checked where the rate limit is active."""
    ref = jdsmc.step_command(400, T)
    act = Actuator(limit=20.0, rate_limit=150.0)
    law = APPLIED.replace(switching="tanh", width=0.05)
    d = 0.3 * np.ones(400)

    def cost(v):
        g = jdsmc.Gains(c1=v[0], c2=v[1], q=v[2], eps=v[3], g=v[4])
        tr = jdsmc.simulate(DP, g, r=ref.r, rd=ref.rd, d=d, x0=[-3.0, 0.0], law=law, actuator=act)
        return jnp.sum(tr.e**2) * T + 1e-3 * jnp.sum(jnp.abs(jnp.diff(tr.u)))

    v = jnp.array([5.0, 1.0, 2.0, 1.0, 0.8])
    ref_tr = jdsmc.simulate(DP, jdsmc.Gains(*v), r=ref.r, rd=ref.rd, d=d, x0=[-3.0, 0.0], law=law, actuator=act)
    assert np.mean(np.asarray(ref_tr.u) != np.asarray(ref_tr.u_applied)) > 0.01  # the limiter acts
    g = np.asarray(jax.grad(cost)(v))
    for i in range(5):
        e = np.zeros(5)
        e[i] = 1e-6
        fd = (float(cost(v + e)) - float(cost(v - e))) / 2e-6
        assert abs(g[i] - fd) <= 1e-4 * max(abs(fd), 1e-2), (i, g[i], fd)


def test_lag_range_is_sampled_per_seed_inside_its_bounds():
    from jdsmc.analysis import seed_keys
    from jdsmc.analysis._experiment import ACTUATOR
    from jdsmc.sim import sample_actuator

    scn = _scn(horizon=0.2, uncertainty={"lag_tau": [0.0, 0.03]}, actuator={"rate_limit": 150.0})
    assert scn.has_uncertainty and scn.uncertainty.lag_tau == (0.0, 0.03)
    keys = seed_keys(jax.random.key(0), jnp.arange(64, dtype=jnp.uint32))
    lags = jax.vmap(lambda k: sample_actuator(jax.random.fold_in(k, ACTUATOR), scn.actuator, scn.uncertainty).lag_tau)(keys)
    assert np.all(np.asarray(lags) >= 1e-4) and np.all(np.asarray(lags) <= 0.03) and np.std(np.asarray(lags)) > 0.005
    mc = jdsmc.monte_carlo(jax.random.key(0), scn, n_seeds=8)
    assert mc.per_seed["iae"].shape == (8, 2)
    with pytest.raises(jdsmc.ConfigError, match="uncertainty.lag_tau"):
        _scn(uncertainty={"lag_tau": [0.03, 0.01]})


def test_lag_margin_bisection_finds_a_constructed_threshold(monkeypatch):
    """``evaluate`` replaced by a constructed plant whose seeds diverge beyond 37 ms of lag and
    whose cost doubles beyond 61 ms: the bisection must bracket each threshold within ``tol``."""
    import tuning.simulated_margins as margin

    def fake(threshold_div, threshold_cost):
        def evaluate(prob, params, key, seeds, law=None):
            tau = float(prob.exp.actuator.lag_tau)
            n = len(seeds)
            div = np.zeros(n, bool)
            if tau > threshold_div:
                div[: max(1, n // 10)] = True
            cost = np.full(n, 2.0 if tau > threshold_cost else 1.0)
            return cost, div

        return evaluate

    scn = _scn(horizon=0.2)
    seeds = np.arange(100)
    for td, tc, want, why in ((0.037, 1.0, 0.037, "diverged"), (1.0, 0.061, 0.061, "cost")):
        monkeypatch.setattr(margin, "evaluate", fake(td, tc))
        m = margin.lag_margin(scn.key(scn.tuning.seed), scn, laws.IMPROVED, jdsmc.PAPER_IMPROVED, seeds, tol=1e-4)
        assert m["limited_by"] == why
        assert m["margin_s"] <= want < m["bracket_s"][1] and m["bracket_s"][1] - m["margin_s"] <= 1e-4
    monkeypatch.setattr(margin, "evaluate", fake(1.0, 1.0))
    m = margin.lag_margin(scn.key(scn.tuning.seed), scn, laws.IMPROVED, jdsmc.PAPER_IMPROVED, seeds, tau_max=0.2)
    assert m["limited_by"] == "tau_max" and m["margin_s"] == 0.2


def test_lag_margin_of_a_real_loop_is_where_it_says():
    from tuning.objective import evaluate, problem
    from tuning.simulated_margins import lag_margin, with_lag

    scn = _scn(horizon=1.0, **{"disturbance.slow": {"bias": 0.5}, "actuator": {"limit": 20.0, "rate_limit": 150.0}})
    seeds = np.arange(16)
    law = laws.IMPROVED.replace(observer_input="applied")
    gains = jdsmc.Gains(c1=6.5, c2=0.2, q=6.6, eps=0.05, g=0.03)
    m = lag_margin(scn.key(scn.tuning.seed), scn, law, gains, seeds, tau_max=0.2, tol=2e-3)
    assert 0 < m["margin_s"] < 0.2 and m["bracket_s"][1] - m["margin_s"] <= 2e-3, m
    per, div = evaluate(problem(with_lag(scn, m["bracket_s"][1])), gains, jax.random.key(scn.tuning.seed), seeds, law=law.replace(switching="sign"))
    from jdsmc.sim import cvar

    assert div.mean() > 0.01 or cvar(per, 0.9) > 1.5 * m["lag_free_cvar"]  # the bracket's upper end fails
    assert m["at_margin"]["diverged_frac"] <= 0.01 and m["at_margin"]["cvar"] <= 1.5 * m["lag_free_cvar"]
    # the bisection builds the experiment once and changes only its lag: the very numbers of the scenario with that lag
    per, div = evaluate(problem(with_lag(scn, m["margin_s"])), gains, jax.random.key(scn.tuning.seed), seeds, law=law.replace(switching="sign"))
    assert cvar(per, 0.9) == m["at_margin"]["cvar"] and div.mean() == m["at_margin"]["diverged_frac"]


def test_scenario_and_cli_options():
    scn = _scn(horizon=0.2, controller={"observer_input": "applied", "integral": "conditional"})
    assert scn.law.observer_input == "applied" and scn.law.integral == "conditional"
    with pytest.raises(jdsmc.ConfigError, match=r"controller.observer_input = 'aplied'.*did you mean 'applied'"):
        _scn(horizon=0.2, controller={"observer_input": "aplied"})
    ra = jdsmc.load_scenario("robust-actuator")
    assert ra.actuator.rate_limit == 150.0 and ra.uncertainty.lag_tau == (0.0, 0.03) and ra.law.observer_input == "applied"
    rob = jdsmc.load_scenario("robust")
    assert rob.law.observer_input == "commanded"  # the paper's law stays the default
    assert dataclasses.replace(rob.uncertainty, lag_tau=None) == rob.uncertainty
