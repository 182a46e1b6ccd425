"""The tracking / chattering front (docs/model.md §12) at a small size."""

import dataclasses
import json
import tomllib

import jax.numpy as jnp
import numpy as np
import pytest
from scenarios import tuning_toml

from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.config import parse_scenario
from tuning import tune
from tuning.pareto import check_weights, hypervolume, knee, non_dominated, pareto_rows

SMALL = tuning_toml(horizon=0.5, uncertainty={"cma": 0.3}, steps=6, train_seeds=4, heldout_seeds=4, restart_pool=6, validation_seeds=2)


@pytest.fixture(scope="module")
def scn():
    return parse_scenario(tomllib.loads(SMALL), name="tiny")


def test_hypervolume_non_dominated_and_knee_on_known_points():
    pts = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [2.5, 2.5], [5.0, 0.5]])
    assert non_dominated(pts).tolist() == [0, 1, 2, 4]
    assert hypervolume(pts[:3], (4.0, 4.0)) == pytest.approx(1 * 1 + 1 * 2 + 1 * 3)
    assert hypervolume(pts, (4.0, 4.0)) == pytest.approx(6.0)  # (2.5, 2.5) is dominated, (5, 0.5) outside the reference
    assert knee(np.array([[0.0, 1.0], [0.1, 0.1], [1.0, 0.0]])) == 1


def test_vmapped_weights_equal_sequential_runs(scn):
    weights = (0.3, 30.0)
    params, Z0, budget, _ = pareto_rows(scn.key(scn.tuning.seed), scn, weights)
    assert budget == 6 + 3  # steps + the pool's share per weight
    for w, p, z0 in zip(weights, params, Z0, strict=True):
        start = scn.law.from_unconstrained(jnp.asarray(z0), scn.T, {"g": 1.0})
        one = tune(scn.key(scn.tuning.seed), scn.replace(tuning=dataclasses.replace(scn.tuning, w_chat=w, restarts=1)), init=scn.law.params_type(**scn.law.as_dict(start)))
        for k, v in scn.law.as_dict(one.params).items():
            np.testing.assert_allclose(float(getattr(p, k)), v, rtol=1e-9, atol=1e-12)
    # a larger chattering weight buys a smoother law
    assert float(params[1].eps) <= float(params[0].eps) or float(params[1].c1) != float(params[0].c1)


@pytest.mark.parametrize("bad", [[0.0, 1.0], [-1.0], [], [1.0, float("nan")], [2.0, 2.0]])
def test_bad_weight_grids_are_refused(bad):
    with pytest.raises(ConfigError, match="w_chat grid"):
        check_weights(bad)


def test_cli_pareto_small_and_its_errors(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SMALL)
    assert main(["pareto", "--scenario", str(f), "--weights", "0,1", "--out", str(tmp_path / "bad")]) == 2
    assert "--weights: w_chat grid: 0 is not > 0" in capsys.readouterr().err
    out = tmp_path / "p"
    assert main(["pareto", "--scenario", str(f), "--weights", "0.1,10", "--steps", "2", "--no-cma", "--out", str(out)]) == 0
    res = json.loads((out / "pareto.json").read_text())
    assert [r["w_chat"] for r in res["methods"]["gradient"]["rows"]] == [0.1, 10.0]
    assert res["methods"]["gradient"]["hypervolume"] > 0 and "rule" in res["reference_point"]
    assert (out / "pareto.png").stat().st_size > 0 and (out / "knee_responses.png").stat().st_size > 0
    assert "hypervolume (reference IAE" in capsys.readouterr().out
