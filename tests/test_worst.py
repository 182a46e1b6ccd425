"""Worst case over the uncertainty set (SPEC §12) at a small size."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from scenarios import scenario

from jdsmc.cli import main
from jdsmc.errors import ConfigError
from tuning.worst import ascend, uncertainty_set, worst_case


@pytest.mark.parametrize("peak", [0.3, -0.55])
def test_ascent_finds_the_known_interior_maximum_of_a_1d_function(peak):
    V0 = jnp.asarray([[-0.9], [0.0], [0.9]])
    paths, costs = ascend(lambda v: -((v[0] - peak) ** 2) + 0.1 * jnp.cos(3 * v[0] - 3 * peak), V0, steps=200, lr=0.05)
    np.testing.assert_allclose(paths[-1, :, 0], peak, atol=1e-3)
    assert paths.shape == (201, 3, 1) and costs.shape == (201, 3)


def test_ascent_stays_in_the_box_and_ends_on_a_boundary_maximum():
    paths, _ = ascend(lambda v: 2.0 * v[0] - v[1] ** 2, jnp.asarray([[0.2, 0.5], [-0.7, -0.9]]), steps=80, lr=0.2)
    assert np.all(np.abs(np.asarray(paths)) <= 1.0)
    np.testing.assert_allclose(paths[-1, :, 0], 1.0)
    np.testing.assert_allclose(paths[-1, :, 1], 0.0, atol=2e-2)


@pytest.fixture(scope="module")
def robust_small():
    return scenario(
        horizon=0.5,
        tables={"disturbance.slow": {"bias": 0.5}, "disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3, "cmd": 0.2},
                "actuator": {"limit": 20.0}},
    )


def test_worst_case_reaches_the_grid_maximum_in_fewer_evaluations(robust_small):
    # the random parts held fixed as seeds 0..1 (the CLI test below runs with them off)
    res = worst_case(robust_small, seeds=2, starts=3, steps=8, grid=7, mc_seeds=8)
    assert res["random_parts"] == "seeds 0..1 (cost averaged)"
    assert list(res["uncertainty_set"]) == ["cma", "cmd"]
    ev = res["evaluations"]
    assert ev["ascent_gradients"] + ev["sign"] < ev["grid"] == 49 and ev["vertices"] == 4
    assert res["ascent_reached_grid_max"]
    assert res["worst"]["cost_sign"] >= res["vertex_max"]["cost"] * (1 - 0.01)
    assert res["worst"]["cost_sign"] >= res["sampled"]["max"] - 1e-12 or res["sampling_misses_by_rel"] < 0
    w = res["worst"]["point"]
    assert 0.7 <= w["cma"] <= 1.3 and 0.8 <= w["cmd"] <= 1.2
    assert res["slice"]["axes"] and np.shape(res["slice"]["cost"]) == (15, 15)


def test_an_empty_uncertainty_set_is_refused(tmp_path, capsys):
    with pytest.raises(ConfigError, match=r"uncertainty set is empty; declare \[uncertainty\] cma"):
        uncertainty_set(scenario(horizon=0.5))
    assert main(["worst-case", "--scenario", "paper-fig7", "--out", str(tmp_path / "w")]) == 2
    err = capsys.readouterr().err
    assert "uncertainty set is empty" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "w").exists()


def test_cli_worst_case_from_a_gains_file(robust_small, tmp_path, capsys):
    scn_file = tmp_path / "s.toml"
    from scenarios import scenario_toml

    scn_file.write_text(scenario_toml(horizon=0.5, tables={"uncertainty": {"cmd": 0.2}, "actuator": {"limit": 20.0}}))
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"law": "improved", "tuned": {"c1": 6.0, "c2": 2.0, "q": 3.0, "eps": 0.1, "g": 0.1}}))
    out = tmp_path / "w"
    assert main(["worst-case", "--scenario", str(scn_file), "--from", str(gains), "--starts", "2", "--steps", "3", "--grid", "3", "--out", str(out)]) == 0
    res = json.loads((out / "worst.json").read_text())
    assert res["params"]["c1"] == 6.0 and list(res["worst"]["point"]) == ["cmd"] and (out / "worst.png").stat().st_size > 0
    assert "worst point cmd" in capsys.readouterr().out
    gains.write_text(json.dumps({"law": "improved", "tuned": {"c1": 6.0, "k9": 1.0}}))
    assert main(["worst-case", "--scenario", str(scn_file), "--from", str(gains), "--out", str(tmp_path / "x")]) == 2
    assert "k9 are not parameters of law improved" in capsys.readouterr().err
