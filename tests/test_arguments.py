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
    assert json.loads(json.dumps(rc)) == rc and all(type(v) in (float, bool) for v in rc.values())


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
