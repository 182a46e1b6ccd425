"""A plant whose truth takes no actuator lag gets a report without the lag margin, said on screen,
instead of a failure after the whole tune."""

import dataclasses

import jax
import jax.numpy as jnp

import jdsmc
import tuning
from jdsmc import ConfigError


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class NoLagPlant(jdsmc.plants.Plant):
    kind = "test-no-lag"

    def linearization(self):
        return jnp.array([[0.0, 1.0], [-5.0, -0.5]]), jnp.array([0.0, -4.0])

    def truth_at(self, T, lag_tau=None, *, norm_bound=None):
        if lag_tau is not None:
            raise ConfigError("test-no-lag: no actuator lag model; remove [actuator] lag_tau")
        return super().truth_at(T, None, norm_bound=norm_bound)


if "test-no-lag" not in jdsmc.plants.PLANTS:
    jdsmc.plants.register(NoLagPlant)


def _scenario():
    return jdsmc.config.parse_scenario({
        "name": "no-lag", "horizon": 0.5, "steady_start": 0.25, "plant": {"kind": "test-no-lag"},
        "command": [{"kind": "step", "amplitude": 1.0}], "gains": dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95),
        "tuning": dict(steps=1, train_seeds=2, heldout_seeds=4, restarts=1, validation_seeds=2)})


def test_the_lag_model_is_asked_of_the_plant():
    assert jdsmc.plants.has_lag_model(jdsmc.PitchPlant(), 0.005) and not jdsmc.plants.has_lag_model(NoLagPlant(), 0.005)


def test_a_plant_without_a_lag_model_gets_a_report_without_the_lag_margin_and_a_note():
    scn = _scenario()
    key = scn.key(scn.tuning.seed)
    report = tuning.heldout_report(key, scn, {"paper": scn.params}, lag_margin=True, cells=("heldout/sign",))
    assert report.candidates["paper"].lag_margin is None and "lag_margin" not in report.to_json()["candidates"]["paper"]
    run = tuning.tune_and_judge(key, scn, baselines=False)
    assert any("has no actuator lag model" in n and "no lag margin" in n for n in run.notes)
    assert run.report.candidates["tuned"].lag_margin is None


def test_a_lag_on_a_plant_without_a_lag_model_is_refused_when_the_scenario_is_read():
    """issue 50 item 7: [actuator] lag_tau (or an uncertain one) on such a plant was accepted at load and refused at run time."""
    import pytest

    base = {"name": "no-lag", "horizon": 0.5, "steady_start": 0.25, "plant": {"kind": "test-no-lag"}, "gains": dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)}
    for extra, named in (({"actuator": {"lag_tau": 0.02}}, "actuator.lag_tau"), ({"uncertainty": {"lag_tau": [0.0, 0.03]}}, "uncertainty.lag_tau")):
        with pytest.raises(ConfigError, match=rf"{named}: plant kind 'test-no-lag' has no actuator lag model .*remove {named}"):
            jdsmc.config.parse_scenario({**base, **extra})
    jdsmc.config.parse_scenario({**base, "plant": {"kind": "pitch"}, "actuator": {"lag_tau": 0.02}})  # a plant with one: accepted
