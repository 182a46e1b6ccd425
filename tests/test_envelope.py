"""Monte Carlo over the flight envelope (docs/model.md §11) at a small size."""

import json

import jax
import numpy as np
import pytest
from scenarios import scenario

from jdsmc import monte_carlo
from jdsmc.analysis import envelope_grid, envelope_monte_carlo
from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.plants import operating_plant


@pytest.fixture(scope="module")
def scn():
    return scenario(horizon=0.4, tables={"uncertainty": {"cma": 0.3}, "actuator": {"limit": 20.0}, "disturbance.white": {"sigma": 0.1}})


def test_one_program_over_points_equals_a_monte_carlo_at_each_point(scn):
    """Point i of the vmapped run is the ordinary Monte Carlo of the scenario flown at that point."""
    h, M = envelope_grid(n=(2, 1))
    res = envelope_monte_carlo(scn.key(), scn, None, h, M, seeds=3)
    for i in range(len(h)):
        at = scn.replace(plant=operating_plant(h[i], M[i], scn.plant))  # its model is the nominal plant there: scheduled
        mc = monte_carlo(jax.random.key(scn.seed), at, scn.params, 3)
        iae = np.mean([mc.summary[c]["metrics"]["iae"]["mean"] for c in mc.commands])
        assert res["iae"][i] == pytest.approx(iae, rel=1e-9)
    assert res["Q"][0] > res["Q"][1]  # 30 km is denser than 45 km


def test_bad_envelopes_are_refused():
    with pytest.raises(ConfigError, match=r"envelope h_km = \[45, 30\]: give \[min, max\] with min <= max"):
        envelope_grid((45.0, 30.0))
    with pytest.raises(ConfigError, match="Mach M = 0"):
        envelope_monte_carlo(jax.random.key(0), scenario(horizon=0.4), None, [35.0], [0.0], seeds=1)


def test_cli_envelope_small(tmp_path, capsys):
    out = tmp_path / "e"
    assert main(["envelope", "--scenario", "paper-fig7", "--grid", "2", "--seeds", "1", "--out", str(out)]) == 0
    res = json.loads((out / "envelope.json").read_text())
    assert len(res["iae"]) == 4 and res["model"].startswith("scheduled") and (out / "envelope.png").stat().st_size > 0
    assert "36 points" not in capsys.readouterr().out
    assert main(["envelope", "--h", "30,95", "--out", str(tmp_path / "x")]) == 2
    assert "altitude h = 95 km" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_everything_that_samples_takes_the_key_first():
    """The envelope and glide Monte Carlo, the glide's trajectories and run_seed take the PRNG key
    first (DESIGN.md: no default keys): seed i draws from fold_in(key, i), so the same key gives the
    same draws and another key other draws; a Scenario first (the old order) or a bad key is one
    ConfigError that says the form of the call."""
    import jdsmc
    from jdsmc.analysis import glide_monte_carlo, glide_trajectories

    scn = jdsmc.load_scenario("robust").replace(horizon=0.3, steady_start=0.1)
    h, m = np.array([30.0]), np.array([6.0])
    base = envelope_monte_carlo(scn.key(), scn, None, h, m, 2)
    same = envelope_monte_carlo(scn.key(), scn, None, h, m, 2)
    other = envelope_monte_carlo(jax.random.key(123), scn, None, h, m, 2)
    assert np.array_equal(base["iae"], same["iae"]) and not np.array_equal(base["iae"], other["iae"])
    a, b = (jdsmc.run_seed(k, scn, seed=1, nominal=False) for k in (scn.key(), jax.random.key(123)))
    assert a[0].label == scn.command_labels[0] and not np.array_equal(a[0].trajectory.alpha, b[0].trajectory.alpha)
    glide = jdsmc.load_scenario("glide").replace(horizon=0.3, steady_start=0.1)
    calls = {"envelope_monte_carlo": lambda *a: envelope_monte_carlo(*a, None, h, m, 2),
             "glide_monte_carlo": lambda *a: glide_monte_carlo(*a, None, 2),
             "glide_trajectories": lambda *a: glide_trajectories(*a),
             "run_seed": lambda *a: jdsmc.run_seed(*a)}
    for name, call in calls.items():
        s = glide if name.startswith("glide") else scn
        with pytest.raises(ConfigError, match=rf"^{name}: the first argument is a Scenario: the PRNG key comes first"):
            call(s, s.key())
        with pytest.raises(ConfigError, match=rf"^{name}: key = 7: must be a PRNG key"):
            call(7, s)


def test_the_envelope_map_is_a_typed_result_whose_fields_are_the_map_metrics():
    """envelope_monte_carlo returned a dict; now an EnvelopeMap, frozen, that reads as that dict."""
    import dataclasses

    from jdsmc.analysis import MAP_METRICS, EnvelopeMap

    assert set(MAP_METRICS) <= {f.name for f in dataclasses.fields(EnvelopeMap)}
    scn = scenario(horizon=0.2)
    res = envelope_monte_carlo(scn.key(), scn, None, [30.0, 40.0], [6.0, 8.0], seeds=2)
    assert isinstance(res, EnvelopeMap) and res["Q"].shape == (2,) and res.runs == 2 * len(scn.commands)
    with pytest.raises(ValueError):
        res.iae[0] = 0.0
    assert set(res.to_json()) >= {"h_km", "mach", "Q", "V", "n_diverged", *MAP_METRICS}
