"""The law interface: a user's own law through the public API only, the registry, parameters,
and the helpers every law shares (chunking, labels)."""

import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scenarios import scenario_toml

import jdsmc
import tuning
from jdsmc import ConfigError, laws
from jdsmc.laws import Law, Param, Signals, make_params_type


@make_params_type
class StateFeedbackParams:
    """``u = sb (k0 e + k1 (rd - omega))``: a PD on the error with the plant's input sign."""

    PARAMS = (Param("k0", 2.0, lower=0.0, lower_open=True), Param("k1", 0.5, lower=0.0, lower_open=True))
    k0: jax.Array
    k1: jax.Array


def _sf_prepare(law, p, model):
    return (jnp.sign(jnp.asarray(model.F)[1]), p.k0, p.k1)


def _sf_init(law, coef, R0):
    return ()


def _sf_step(law, coef, state, inp):
    sb, k0, k1 = coef
    e = inp.R[0] - inp.x[0]
    u = sb * (k0 * e + k1 * (inp.R[1] - inp.x[1]))
    z = jnp.zeros_like(e)
    return state, u, Signals(s=e, dhat=z, theta=z)


STATE_FEEDBACK = Law(name="state_feedback", params_type=StateFeedbackParams, init_fn=_sf_init, step_fn=_sf_step, prepare_fn=_sf_prepare)
T = 0.005
DP = jdsmc.discretize(jdsmc.PitchPlant(), T)


def test_user_law_simulates_as_its_equation():
    p = STATE_FEEDBACK.params(k0=3.0, k1=0.8)
    N = 400
    ref = jdsmc.sine(N, T)
    traj = jdsmc.simulate(DP, p, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0], law=STATE_FEEDBACK)
    # an independent loop of u = -(k0 e + k1 e_dot) with sb = sign(F[1]) = -1
    G, F = np.asarray(DP.G), np.asarray(DP.F)
    x = np.array([-3.0, 0.0])
    for k in range(N):
        u = -(3.0 * (float(ref.r[k]) - x[0]) + 0.8 * (float(ref.rd[k]) - x[1]))
        assert abs(float(traj.u[k]) - u) < 1e-9
        x = G @ x + F * u


def test_user_law_monte_carlo_and_tuning_without_internals():
    scn = jdsmc.config.parse_scenario(tomllib.loads(scenario_toml(
        horizon=0.4, tables={"disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3},
                             "tuning": {"steps": 4, "train_seeds": 4, "heldout_seeds": 4, "restarts": 2, "restart_pool": 4, "validation_seeds": 2}})), name="sf")
    scn = scn.replace(law=STATE_FEEDBACK, params=STATE_FEEDBACK.params())
    mc = jdsmc.monte_carlo(jax.random.key(0), scn, n_seeds=8)
    assert mc.per_seed["iae"].shape == (8, 2) and not mc.diverged.any()
    res = tuning.tune(scn.key(scn.tuning.seed), scn)
    assert isinstance(res.params, StateFeedbackParams) and res.steps == 4
    assert res.history[-1]["cost"] < res.history[0]["cost"]
    rep = tuning.heldout_report(scn.key(scn.tuning.seed), scn, {"tuned": res.params})
    assert rep["candidates"]["tuned"]["law"] == "state_feedback"
    assert set(rep["candidates"]["tuned"]["gains"]) == {"k0", "k1"}
    rs = tuning.random_search(scn.key(scn.tuning.seed), scn, 16)
    assert isinstance(rs.params, StateFeedbackParams)


def test_registry_and_params():
    assert laws.names()[:2] == ("improved", "traditional")
    assert laws.get("improved") is laws.IMPROVED
    with pytest.raises(ConfigError, match=r"unknown law 'improvd' \(did you mean 'improved'\?\)"):
        laws.get("improvd")
    trad = laws.get("traditional")
    assert trad.free_names == ("c1", "q", "eps")
    assert trad.params(c1=3.0).as_dict() == {"c1": 3.0, "c2": 0.0, "q": 2.0, "eps": 1.0, "g": 0.0}
    with pytest.raises(ConfigError, match="c2 is fixed at 0"):
        trad.params(c2=1.0)
    with pytest.raises(ConfigError, match=r"unknown parameter 'cc1' \(did you mean 'c1'\?\)"):
        laws.IMPROVED.params(cc1=1.0)
    assert jdsmc.PAPER_IMPROVED == laws.IMPROVED.params(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)
    assert jdsmc.PAPER_TRADITIONAL.as_dict() == {"c1": 5.0, "c2": 0.0, "q": 2.0, "eps": 1.0, "g": 0.0}


def test_traditional_law_equals_improved_with_zero_c2_g():
    ref = jdsmc.sine(300, T)
    a = jdsmc.simulate(DP, jdsmc.PAPER_TRADITIONAL, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0], law=laws.TRADITIONAL)
    b = jdsmc.simulate(DP, jdsmc.PAPER_TRADITIONAL, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0])
    np.testing.assert_array_equal(a.u, b.u)


def test_law_is_a_pytree_with_static_settings():
    law = laws.IMPROVED.replace(switching="tanh", width=0.2)
    leaves, treedef = jax.tree_util.tree_flatten(law)
    assert [float(v) for v in leaves] == [0.2]
    assert jax.tree_util.tree_unflatten(treedef, leaves).switching == "tanh"
    # the width is traced: one trace (so one compilation) for any width. Counted by the trace
    # itself, not by jit's C++ dispatch cache, whose size depends on what ran before in the process.
    traces = []

    def switch(law, s):
        traces.append(law.width)
        return law.switch(s)

    f = jax.jit(switch)
    a = f(law, jnp.ones(3))
    b = f(law.replace(width=0.05), jnp.ones(3))
    assert len(traces) == 1 and isinstance(traces[0], jax.core.Tracer)
    assert not np.allclose(a, b)
    with pytest.raises(ConfigError, match="width = inf"):
        law.replace(width=float("inf"))


def test_per_seed_costs_do_not_depend_on_chunk_size():
    from tuning.objective import evaluate_cost, problem

    scn = jdsmc.config.parse_scenario(tomllib.loads(scenario_toml(
        horizon=0.3, tables={"disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3, "cmd": 0.2}})), name="c")
    key = jax.random.key(0)
    seeds = np.arange(5, 42)
    _, ref = evaluate_cost(problem(scn), scn.params, key, seeds, chunk=256)
    for chunk in (1, 7, 16, 33):
        _, per = evaluate_cost(problem(scn), scn.params, key, seeds, chunk=chunk)
        np.testing.assert_array_equal(per, ref)
    mc = [jdsmc.monte_carlo(key, scn, n_seeds=20, start=3, chunk=c).per_seed["iae"] for c in (1, 5, 64)]
    np.testing.assert_array_equal(mc[0], mc[1])
    np.testing.assert_array_equal(mc[0], mc[2])


def test_two_commands_of_one_kind_get_distinct_labels():
    text = scenario_toml(horizon=0.2, commands=("sine", "sine", "step")).replace(
        '[[command]]\nkind = "sine"\n', '[[command]]\nkind = "sine"\namplitude = 1.0\n', 1)
    scn = jdsmc.config.parse_scenario(tomllib.loads(text), name="two")
    assert scn.command_labels == ("sine", "sine2", "step")
    mc = jdsmc.monte_carlo(jax.random.key(0), scn, n_seeds=2)
    assert set(mc.summary) == {"sine", "sine2", "step", "all"}
    assert mc.summary["sine"]["metrics"]["iae"]["mean"] != mc.summary["sine2"]["metrics"]["iae"]["mean"]
    dup = text.replace('amplitude = 1.0\n', 'amplitude = 1.0\nlabel = "step"\n')
    with pytest.raises(ConfigError, match="label 'step' is used twice"):
        jdsmc.config.parse_scenario(tomllib.loads(dup), name="dup")


def test_top_level_api():
    for name in ("monte_carlo", "MonteCarloResult", "seed_trajectories", "load_scenario", "Scenario", "laws", "run_seed", "step_command"):
        assert hasattr(jdsmc, name), name
    assert isinstance(jdsmc.PAPER_IMPROVED, jdsmc.Gains)
    assert jdsmc.__version__ and jdsmc.__version__ != "0+unknown"
    assert not hasattr(jdsmc, "step")  # one name per concept: step_command


def test_law_options_are_one_list_and_carry_over_to_another_law():
    """The controller options are declared once (jdsmc.laws.OPTIONS); a law has those it declares
    (PID no observer_input, a user's law none); a law switch carries the switching, the width and
    only the options the old law set away from its defaults that the new law has."""
    from jdsmc import laws

    assert set(laws.OPTIONS) == {"observer_input", "integral"}
    assert laws.IMPROVED.options() == {"observer_input": "commanded", "integral": "always"}
    assert laws.PID.options() == {"integral": "conditional"} and laws.PID.observer_input is None
    with pytest.raises(ConfigError, match="law pid has no observer_input option .its options: integral.; drop it"):
        laws.PID.replace(observer_input="applied")
    with pytest.raises(ConfigError, match="law state_feedback has no integral option .it has no controller options."):
        STATE_FEEDBACK.replace(integral="always")
    with pytest.raises(ConfigError, match="integral = 'sometimes': must be one of always, conditional"):
        laws.IMPROVED.replace(integral="sometimes")
    aware = laws.IMPROVED.replace(switching="tanh", width=0.2, observer_input="applied", integral="conditional")
    assert (aware.observer_input, aware.integral) == ("applied", "conditional") and repr(aware).endswith("observer_input='applied', integral='conditional')")
    pid = laws.carry_over(aware, laws.get("pid"))
    assert (pid.switching, float(pid.width), pid.options()) == ("tanh", 0.2, {"integral": "conditional"})
    back = laws.carry_over(laws.PID, laws.get("improved"))
    assert back.integral == "always"  # PID's own default is not an option it set
