"""One argument check at every public entry point, before anything runs (keys, scenarios,
parameters of the right law), and one validation in the working precision."""

import json

import jax
import numpy as np
import pytest

import jdsmc
import tuning
from jdsmc.cli import main


@pytest.fixture(scope="module")
def scn():
    return jdsmc.load_scenario("robust")


@pytest.mark.parametrize("name", ["tune", "heldout_report", "worst_case", "compare", "pareto"])
def test_a_scenario_where_the_key_goes_is_one_clear_error(scn, name):
    args = {"heldout_report": (scn, scn.key(), {}), "worst_case": (scn, scn.key(), scn.params)}.get(name, (scn, scn.key()))
    with pytest.raises(jdsmc.ConfigError, match=rf"^{name}: the first argument is a Scenario: the PRNG key comes first"):
        getattr(tuning, name)(*args)


def test_a_batch_of_keys_or_no_key_is_one_clear_error(scn):
    with pytest.raises(jdsmc.ConfigError, match=r"monte_carlo: key is a batch of keys \(3,\): give one key"):
        jdsmc.monte_carlo(jax.random.split(jax.random.key(0), 3), scn)
    with pytest.raises(jdsmc.ConfigError, match="monte_carlo: key = 7: must be a PRNG key"):
        jdsmc.monte_carlo(7, scn)
    with pytest.raises(jdsmc.ConfigError, match="tune: scn = 'robust' is a name: load it first"):
        tuning.tune(scn.key(), "robust")
    with pytest.raises(jdsmc.ConfigError, match="tune: scn is a int: must be a jdsmc.Scenario"):
        tuning.tune(scn.key(), 5)


def test_parameters_of_another_law_are_named_before_anything_runs(scn):
    pid = jdsmc.laws.get("pid").params()
    for call in (lambda: tuning.margins(scn, pid), lambda: tuning.worst_case(scn.key(), scn, pid),
                 lambda: tuning.heldout_report(scn.key(), scn, {"x": pid})):
        with pytest.raises(jdsmc.ConfigError, match="params is a PidParams, not law improved's Gains"):
            call()
    with pytest.raises(jdsmc.ConfigError, match="margins: scn is a str"):
        tuning.margins("robust")


def test_the_robustness_condition_is_json(scn):
    rc = tuning.robustness_condition(scn, scn.params, scn.key(), np.arange(2))
    assert json.loads(json.dumps(rc.to_json())) == dict(rc) and all(type(v) in (float, bool) for v in rc.values())
    assert isinstance(rc.holds, bool) and rc.lhs_CeF_m_over_g == rc["lhs_CeF_m_over_g"]


def test_a_margin_weight_without_a_margin_goal_is_refused(tmp_path):
    path = tmp_path / "w.toml"
    path.write_text('name = "w"\n[gains]\nc1 = 5.0\nc2 = 1.0\nq = 2.0\neps = 1.0\ng = 0.95\n[tuning]\nmargin_weight = 5.0\n')
    with pytest.raises(jdsmc.ConfigError, match="tuning.margin_weight = 5: there is no margin goal to weigh"):
        jdsmc.load_scenario(str(path))
    path.write_text(path.read_text() + "margin_gain_db = 6.0\n")
    assert jdsmc.load_scenario(str(path)).tuning.margin_weight == 5.0


@pytest.mark.parametrize("command", ["simulate", "margins"])
@pytest.mark.parametrize("gains,match", [("c1=1e-50", "c1=1e-50: is 0.0 in float32"), ("g=1.99999999999", "g=1.99999999999: is 2.0 in float32")])
def test_a_value_the_working_precision_makes_infeasible_is_refused_by_every_command(tmp_path, capsys, command, gains, match):
    with jax.enable_x64(False):
        assert main([command, "--gains", gains, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    assert not (tmp_path / "o").exists()


# Fuzz of the API's argument orders and types: every public entry point that takes a key, a
# scenario, parameters or candidates, called with its arguments swapped or one replaced by a
# value of the wrong kind, raises one ConfigError before anything runs (never another exception),
# whose message starts with the function's name. (Run over every case, not sampled, it found the
# baselines and the envelope and glide Monte Carlo unchecked: AttributeErrors and JAX TypeErrors.)
_TINY = None


def _tiny():
    global _TINY
    if _TINY is None:
        from scenarios import tuning_toml

        from jdsmc.config import parse_scenario

        _TINY = parse_scenario(__import__("tomllib").loads(tuning_toml(horizon=0.1, steps=2, train_seeds=2, heldout_seeds=2,
                                                                            restarts=1, restart_pool=0, validation_seeds=2)), name="tiny")
    return _TINY


def _entry_points():
    from jdsmc.analysis import envelope_monte_carlo, glide_monte_carlo

    s = _tiny()
    K, P = s.key(), s.params
    C = {"paper": P}
    return {
        "tune": (tuning.tune, [K, s]),
        "heldout_report": (tuning.heldout_report, [K, s, C]),
        "worst_case": (tuning.worst_case, [K, s, P]),
        "compare": (tuning.compare, [K, s]),
        "pareto": (tuning.pareto, [K, s]),
        "readiness": (tuning.readiness, [K, s, C]),
        "margins": (tuning.margins, [s, P]),
        "cma_es": (tuning.cma_es, [K, s, 4]),
        "random_search": (tuning.random_search, [K, s, 4]),
        "monte_carlo": (jdsmc.monte_carlo, [K, s, P]),
        "seed_trajectories": (jdsmc.seed_trajectories, [K, s, P]),
        "run_seed": (jdsmc.run_seed, [K, s, P]),
        "envelope_monte_carlo": (envelope_monte_carlo, [K, s, P]),
        "glide_monte_carlo": (glide_monte_carlo, [K, s, P]),
    }


def _wrong_values():
    s = _tiny()
    return {"int": 7, "str": "robust", "float": 1.5, "list": [1.0, 2.0], "dict": {"c1": 1.0}, "array": np.zeros(3),
            "keys": jax.random.split(s.key(), 3), "pid": jdsmc.laws.get("pid").params(), "scenario": s, "key": s.key()}


def _cases():
    """Every entry point x (each pair of arguments of different kinds swapped, or each argument
    replaced by each wrong value), less the replacements that are not wrong."""
    import itertools

    wrongs = _wrong_values()
    for name, (f, good) in _entry_points().items():
        for i, j in itertools.permutations(range(len(good)), 2):
            if type(good[i]) is not type(good[j]):
                args = list(good)
                args[i], args[j] = args[j], args[i]
                yield name, f, f"swap {i} {j}", args
        for i, w in itertools.product(range(len(good)), wrongs):
            if (isinstance(good[i], int) and w == "int") or (w == "scenario" and good[i] is _tiny()):
                continue  # a budget given as an int, the scenario where it goes: not wrong
            if w == "key" and i == 0 and name != "margins":
                continue  # the key where the key goes
            args = list(good)
            args[i] = wrongs[w]
            yield name, f, f"argument {i} = {w}", args


def test_api_argument_orders_and_types_are_one_config_error():
    """All of them, not a sample: each is one ConfigError whose message starts with the call's name
    (a sampled version missed readiness naming a bad candidate 'candidate:' instead of 'readiness:')."""
    wrong = []
    n = 0
    for name, f, how, args in _cases():
        n += 1
        try:
            f(*args)
            wrong.append(f"{name} {how}: accepted")
        except jdsmc.ConfigError as err:
            if not str(err).startswith(f"{name}: "):
                wrong.append(f"{name} {how}: {str(err)[:100]}")
        except Exception as err:  # noqa: BLE001 - what the test is looking for
            wrong.append(f"{name} {how}: {type(err).__name__}: {str(err)[:100]}")
    assert n > 150 and not wrong, "\n".join(wrong)


def test_a_candidate_is_one_value_every_judge_takes(scn):
    """A Candidate(law, params) is taken by the held-out report, margins, worst case and the
    Monte Carlo in place of parameters plus law=, and unpacks as the (law, params) pair."""
    pid = jdsmc.laws.get("pid")
    cand = jdsmc.laws.Candidate(pid, pid.params())
    law, params = cand
    assert law is pid and params == pid.params()
    assert cand.to_json() == {"law": "pid", "controller": pid.options(), "params": pid.as_dict(pid.params())}
    s = _tiny()
    m_cand, m_pair = tuning.margins(s, cand), tuning.margins(s, pid.params(), law=pid)
    assert m_cand.to_json() == m_pair.to_json()
    a = jdsmc.monte_carlo(s.key(), s, cand, 2)
    b = jdsmc.monte_carlo(s.key(), s, pid.params(), 2, law=pid)
    np.testing.assert_array_equal(a.per_seed["iae"], b.per_seed["iae"])
    rep = tuning.heldout_report(s.key(), s, {"pid": cand, "paper": tuning.reference_candidates(s)["paper"]}, cells=("heldout/sign",))
    assert rep.candidates["pid"]["law"] == "pid" and rep.candidates["paper"]["law"] == "improved"
    assert all(isinstance(c, jdsmc.laws.Candidate) for c in tuning.reference_candidates(s).values())
    with pytest.raises(jdsmc.ConfigError, match="Candidate: params is a Gains, not law pid's PidParams"):
        jdsmc.laws.Candidate(pid, s.params)
    with pytest.raises(jdsmc.ConfigError, match="worst_case: params is a Candidate of law pid and law= is given too"):
        tuning.worst_case(s.key(), s, cand, law=jdsmc.laws.get("improved"))
