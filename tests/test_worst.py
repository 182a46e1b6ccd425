"""Worst case over the uncertainty set (docs/model.md §12) at a small size."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scenarios import scenario

from jdsmc.cli import main
from jdsmc.common import ConfigError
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


@pytest.mark.slow
def test_worst_case_reaches_the_grid_maximum_in_fewer_evaluations(robust_small):
    # the random parts held fixed as seeds 0..1 (the CLI test below runs with them off)
    res = worst_case(robust_small.key(robust_small.tuning.seed), robust_small, seeds=2, starts=3, steps=8, grid=7, mc_seeds=8)
    assert res["random_parts"] == "seeds 0..1 (cost averaged)"
    assert list(res["uncertainty_set"]) == ["cma", "cmd"]
    ev = res["evaluations"]
    assert ev["ascent_gradients"] + ev["sign"] < ev["grid"] == 49 and ev["vertices"] == 4
    assert res["ascent_reached_grid_max"]
    # the worst case is the highest point anything evaluated with sign: never below the grid's or the samples'
    assert res["worst"]["cost_sign"] >= max(res["grid_max"]["cost"], res["vertex_max"]["cost"], res["sampled"]["max"])
    assert res["sampling_misses_by_rel"] >= 0 and res["worst"]["found_by"] in ("ascent", "vertex", "grid", "sampled")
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
    printed = capsys.readouterr().out
    assert "worst point (" in printed and "cmd" in printed
    gains.write_text(json.dumps({"law": "improved", "tuned": {"c1": 6.0, "k9": 1.0}}))
    assert main(["worst-case", "--scenario", str(scn_file), "--from", str(gains), "--out", str(tmp_path / "x")]) == 2
    assert "k9 are not parameters of law improved" in capsys.readouterr().err


MINIMAX = {"aggregate": "worst", "steps": 6, "train_seeds": 3, "heldout_seeds": 4, "validation_seeds": 2, "restarts": 2,
           "restart_pool": 0, "worst_points": 2, "worst_every": 2, "worst_ascent_steps": 2, "worst_seeds": 2, "checkpoint_every": 2,
           "width_start": 0.5, "width_final": 0.01}


@pytest.fixture(scope="module")
def minimax_scn():
    return scenario(horizon=0.4, tables={"disturbance.slow": {"bias": 0.5}, "uncertainty": {"cma": 0.3, "cmd": 0.2},
                                         "actuator": {"limit": 20.0}, "tuning": MINIMAX})


@pytest.mark.slow
def test_minimax_resume_equals_an_uninterrupted_run(minimax_scn, tmp_path):
    from tuning import tune

    full = tune(minimax_scn.key(minimax_scn.tuning.seed), minimax_scn)
    part = tune(minimax_scn.key(minimax_scn.tuning.seed), minimax_scn, out=tmp_path, stop_after=3)  # stops between two refreshes of the worst points
    assert part.steps == 3
    rest = tune(minimax_scn.key(minimax_scn.tuning.seed), minimax_scn, out=tmp_path, resume=True)
    np.testing.assert_array_equal(rest.z, full.z)
    assert [h["cost"] for h in rest.history] == [h["cost"] for h in full.history]


def test_minimax_loss_is_the_largest_cost_over_the_worst_points(minimax_scn):
    """One step's loss equals the maximum of worst.point_cost over the population at the start."""
    import jax

    from tuning.losses import scenario_loss
    from tuning.objective import problem
    from tuning.step import make_step
    from tuning.worst import point_cost

    ts = make_step(problem(minimax_scn), np.arange(3), jax.random.key(0), 6, objective=scenario_loss(minimax_scn))
    z = jnp.asarray(minimax_scn.law.to_unconstrained(minimax_scn.params, minimax_scn.T, {"g": 1.0}))[None]
    V = jnp.asarray(ts.population)[None]
    width = jnp.asarray(0.05)
    _, _, info = ts.step(z, ts.init(z), width, V)
    exp, obj, key, seeds = ts.args
    keys = jax.vmap(jax.random.fold_in, (None, 0))(key, jnp.arange(2, dtype=jnp.uint32))
    law = ts.law.replace(width=width)
    costs = [float(point_cost(exp.replace(uncertain=False), obj, law, minimax_scn.params, uncertainty_set(minimax_scn), v, keys)) for v in V[0]]
    assert float(info["cost"][0]) == pytest.approx(max(costs), rel=1e-12)
    assert ts.population.shape == (2 + 4, 2)  # two ascended points and the four vertices


def test_minimax_needs_an_uncertainty_set():
    from tuning import tune

    with pytest.raises(ConfigError, match="uncertainty set is empty"):
        tune(jax.random.key(0), scenario(horizon=0.4, tables={"tuning": MINIMAX}))


def test_the_grid_line_names_the_search_that_found_the_worst_point_when_the_ascent_stopped_short():
    """issue 50 item 6: 'worst point (vertex) 18.1194 ... ascent did NOT reach the grid max (-98.82 %)' read as a
    contradiction; the line now says how far the ascent alone got and whose point the worst one is."""
    from jdsmc.cli.worst_case import grid_line

    res = {"grid_max": {"cost": 18.1194, "per_axis": 5}, "vertex_max": {"cost": 18.1194}, "evaluations": {"grid": 25},
           "worst": {"found_by": "vertex", "cost_sign": 18.1194}, "ascent": {"best": {"cost_sign": 0.2138}},
           "ascent_reached_grid_max": False, "ascent_minus_grid_max_rel": 0.2138 / 18.1194 - 1}
    line = grid_line(res, 2)
    assert "did NOT" not in line and "stopped at 0.2138 (-98.82 % from the grid max)" in line and "the vertex search's" in line
    reached = {**res, "worst": {"found_by": "ascent"}, "ascent": {"best": {"cost_sign": 18.2}}, "ascent_reached_grid_max": True,
               "ascent_minus_grid_max_rel": 18.2 / 18.1194 - 1}
    assert "the gradient ascent reached the grid max (18.2000, +0.44 %)" in grid_line(reached, 2)
