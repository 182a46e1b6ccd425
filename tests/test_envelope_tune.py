"""Tuning over the envelope and the schedule's file form through the CLI (small sizes)."""

from __future__ import annotations

import json
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jdsmc.cli import main
from jdsmc.config import parse_scenario
from tests.scenarios import scenario_toml

pytestmark = pytest.mark.slow  # subprocesses / several processes / whole notebooks or examples: not in the fast lane

ENVELOPE = {"grid": [2, 1], "heldout_points": 2, "knots": 2, "smoothness": 0.01}
TUNING = {"steps": 3, "train_seeds": 2, "heldout_seeds": 3, "restarts": 2, "restart_pool": 0, "validation_seeds": 2,
          "width_start": 0.5, "width_final": 0.01}


def _text(**extra):
    tables = {"disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3, "cmd": 0.2}, "actuator": {"limit": 20.0},
              "tuning": TUNING, "envelope": ENVELOPE, **extra}
    return scenario_toml(name="tinyenv", horizon=0.3, commands=("step",), tables=tables)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    d = tmp_path_factory.mktemp("envtune")
    (d / "env.toml").write_text(_text())
    (d / "glide.toml").write_text(_text(glide={"start": [45.0, 8.0], "end": [30.0, 5.0]}))
    assert main(["tune", "--scenario", str(d / "env.toml"), "--out", str(d / "out"), "--no-maps"]) == 0  # the maps: test_envelope's CLI test
    return d


def test_schedule_phase_starts_from_the_kept_fixed_gains(tuned):
    """The schedule's first training cost is the envelope loss of the kept fixed gains at every
    knot, at the final width (zero roughness): the schedule can only start where fixed gains end."""
    import csv

    from jdsmc.analysis import experiment, training_points
    from jdsmc.plants import flight_points
    from jdsmc.sim import log_q_knots
    from tuning.envelope import envelope_loss, q_range
    from tuning.objective import objective, tuning_law

    scn = parse_scenario(tomllib.loads(_text()))
    data = json.loads((tuned / "out" / "gains.json").read_text())
    assert len(data["restarts"]) == 2 and sum(r.get("chosen", False) for r in data["restarts"]) == 1
    with open(tuned / "out" / "history.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["phase"] for r in rows] == ["fixed"] * 3 + ["fixed_continued"] * 3 + ["schedule"] * 3
    t = scn.tuning
    kept = next(r for r in data["restarts"] if r.get("chosen"))["params"]  # phase 1's kept gains: where both continuations start
    z = np.asarray(scn.law.to_unconstrained(scn.law.params(**kept), scn.T, {"g": 1.0}))
    pts = flight_points(scn.plant, *training_points(scn.envelope))
    loss = envelope_loss(scn.T, pts, log_q_knots(*q_range(scn.envelope, scn.plant), 2), True, scn.envelope.smoothness, {"g": 1.0})
    law = tuning_law(scn.law, t).replace(width=jnp.asarray(t.width_final))
    cost, _ = loss(jnp.asarray(np.tile(z, 2)), law, experiment(scn), objective(scn, 2 * len(pts.Q)), jax.random.key(t.seed),
                   jnp.arange(2, dtype=jnp.uint32))
    np.testing.assert_allclose(float(rows[6]["cost"]), float(cost), rtol=1e-6)  # the CSV keeps ~7 digits
    np.testing.assert_allclose(float(rows[3]["cost"]), float(cost), rtol=1e-6)  # the fixed continuation starts there too (roughness 0)


def test_tune_writes_the_schedule_and_every_command_reads_it(tuned, capsys):
    d = tuned
    data = json.loads((d / "out" / "gains.json").read_text())
    assert data["law"] == "improved" and len(data["schedule"]["knots"]) == 2 and len(data["schedule"]["Q_knots_Pa"]) == 2
    rows = data["report"]["rows"]
    assert set(rows) == {f"{g}/{m}_model" for g in ("paper", "fixed", "schedule") for m in ("scheduled", "fixed")}
    assert all(np.isfinite(r["cost"]) for r in rows.values())
    assert (d / "out" / "cost.png").stat().st_size > 0
    g = str(d / "out" / "gains.json")
    assert main(["simulate", "--scenario", str(d / "env.toml"), "--from", g, "--out", str(d / "sim")]) == 0
    assert main(["envelope", "--scenario", str(d / "env.toml"), "--from", g, "--grid", "2", "--seeds", "2", "--out", str(d / "map")]) == 0
    assert "schedule" in json.loads((d / "map" / "envelope.json").read_text())
    capsys.readouterr()
    assert main(["glide", "--scenario", str(d / "glide.toml"), "--from", g, "--seeds", "2", "--out", str(d / "glide")]) == 0
    out = capsys.readouterr().out
    for name in ("paper", "fixed", "schedule"):
        assert name in out
    rows = json.loads((d / "glide" / "glide.json").read_text())["rows"]
    assert set(rows) == {"paper", "fixed", "schedule"}
    assert set(rows["fixed"]["params"]) == {"c1", "c2", "q", "eps", "g"} and "Q_knots_Pa" in rows["schedule"]["schedule"]


def test_a_schedule_file_for_another_law_is_one_clear_error(tuned, capsys):
    d = tuned
    code = main(["simulate", "--scenario", str(d / "env.toml"), "--law", "pid", "--from", str(d / "out" / "gains.json"), "--out", str(d / "x")])
    err = capsys.readouterr().err
    assert code == 2 and "for law 'improved', not 'pid'" in err and len(err.strip().splitlines()) == 1
    assert not (d / "x").exists()


def test_bad_envelope_input_exits_2_with_nothing_written(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(_text(envelope={**ENVELOPE, "knots": 0}))
    assert main(["tune", "--scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "envelope.knots" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_finished_envelope_tune_resumes_from_its_checkpoints(tuned, capsys):
    """issue 35: the printed '--resume' was refused ('made with other settings ()'): the envelope's
    settings hold tuples, compared against their JSON form. Resuming a finished tune now reloads
    every phase's checkpoint and gives the same gains."""
    import json

    out = tuned / "out"
    before = json.loads((out / "gains.json").read_text())
    capsys.readouterr()
    assert main(["tune", "--scenario", str(tuned / "env.toml"), "--out", str(out), "--no-maps", "--resume"]) == 0
    after = json.loads((out / "gains.json").read_text())
    assert after["tuned"] == before["tuned"] and after["schedule"]["knots"] == before["schedule"]["knots"]


def test_an_envelope_tune_interrupted_in_its_first_phase_resumes_to_the_same_gains(tuned, tmp_path):
    """A resume after an interruption in the fixed-gains phase: that phase continues from its
    progress, and the later phases, which the interruption never reached, start afresh (they were
    refused as having no checkpoint); the result equals the uninterrupted tune's."""
    import tuning.envelope as te
    from tuning import TuneInterrupted

    scn = parse_scenario(tomllib.loads(_text()))
    key = scn.key(scn.tuning.seed)
    full = te.tune_envelope(key, scn)

    def stop(phase, k, n, rec):
        if phase == "fixed" and k == 2:
            raise KeyboardInterrupt

    with pytest.raises(TuneInterrupted):
        te.tune_envelope(key, scn, out=tmp_path, progress=stop)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint_fixed.partial.npz"]
    res = te.tune_envelope(key, scn, out=tmp_path, resume=True)
    assert scn.law.as_dict(res.fixed) == scn.law.as_dict(full.fixed)
    np.testing.assert_array_equal(np.asarray(res.schedule.z), np.asarray(full.schedule.z))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint_fixed.npz", "checkpoint_fixed_continued.npz", "checkpoint_schedule.npz"]
