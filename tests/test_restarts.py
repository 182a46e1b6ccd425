"""Restarts (docs/model.md §12): several starting points tuned at once, the best kept on a validation bank."""

import dataclasses
import tomllib

import numpy as np
import pytest
from scenarios import tuning_toml

from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.config import parse_scenario
from tuning import tune
from tuning.params import restart_points, search_box

SMALL = tuning_toml(steps=8, train_seeds=4, heldout_seeds=8, validation_seeds=4, restarts=3, restart_pool=0)


@pytest.fixture(scope="module")
def scn():
    return parse_scenario(tomllib.loads(SMALL), name="tiny")


def _with(scn, **tuning):
    return scn.replace(tuning=dataclasses.replace(scn.tuning, **tuning))


def test_restart_points_start_from_init_and_stratify_the_box(scn):
    Z = restart_points(scn.law, scn.T, scn.tuning.g_max, scn.params, 9, seed=3)
    law = scn.law
    assert Z.shape == (9, len(law.free_names))
    np.testing.assert_allclose(Z[0], np.asarray(law.to_unconstrained(scn.params, scn.T, {"g": 1.0})))
    lo, hi = (np.log(b) for b in search_box(scn.law, scn.T, scn.tuning.g_max))
    rows = np.log([[float(v) for v in law.as_dict(law.from_unconstrained(z, scn.T, {"g": 1.0})).values()] for z in Z[1:]])
    strata = np.floor(8 * (rows - lo) / (hi - lo)).astype(int)
    for j in range(rows.shape[1]):  # a Latin hypercube: each parameter has one sample in each of 8 strata
        assert sorted(strata[:, j]) == list(range(8))


@pytest.fixture(scope="module")
def batch(scn):
    return tune(scn.key(scn.tuning.seed), scn)


def test_vmapped_restarts_equal_sequential_runs(scn, batch):
    """Each restart of the batched run ends where a single run from its start ends."""
    assert len(batch.restarts) == 3 and batch.evaluations == 3 * 8
    for r in batch.restarts:
        one = tune(scn.key(scn.tuning.seed), _with(scn, restarts=1), init=scn.law.params(**r["init"]))
        assert one.restarts == [] and one.evaluations == 8
        for k, v in scn.law.as_dict(one.params).items():
            np.testing.assert_allclose(r["params"][k], v, rtol=1e-9, atol=1e-12)
        assert r["train_cost"] == pytest.approx(one.history[-1]["cost"], rel=1e-9)


def test_the_kept_restart_is_the_best_on_the_validation_bank(scn, batch):
    v = [r["validation_cost"] for r in batch.restarts]
    assert batch.chosen == int(np.argmin(v)) and batch.restarts[batch.chosen].get("chosen")
    assert scn.law.as_dict(batch.params) == pytest.approx(batch.restarts[batch.chosen]["params"], rel=1e-12)
    # the history follows the restart with the lowest training cost at each step, and logs them all
    last = batch.history[-1]
    assert last["cost"] == min(last[f"cost_r{i}"] for i in range(3))


def test_scoring_a_pool_picks_the_best_candidates(scn):
    res = tune(scn.key(scn.tuning.seed), _with(scn, restart_pool=12), steps=2)
    assert res.screened == 12 and res.evaluations == 3 * 2 + 12
    assert res.restarts[0]["init"] == pytest.approx(scn.law.as_dict(scn.params))


def test_resume_with_restarts_equals_an_uninterrupted_run(scn, batch, tmp_path):
    part = tune(scn.key(scn.tuning.seed), scn, out=tmp_path, stop_after=3)
    assert part.steps == 3
    rest = tune(scn.key(scn.tuning.seed), scn, out=tmp_path, resume=True)
    np.testing.assert_array_equal(rest.z, batch.z)
    assert rest.restarts == batch.restarts


def test_the_validation_bank_must_not_overlap_the_others(scn):
    with pytest.raises(ConfigError, match=r"heldout seeds \[1000000, 1000008\) overlap the validation seeds"):
        tune(scn.key(scn.tuning.seed), _with(scn, validation_start=scn.tuning.heldout_start + 2))
    with pytest.raises(ConfigError, match="train seeds .* overlap the validation seeds"):
        tune(scn.key(scn.tuning.seed), _with(scn, validation_start=1))


def test_restarts_zero_is_refused_with_the_fix(capsys):
    assert main(["tune", "--restarts", "0", "--out", "x", "--dry-run"]) == 2
    assert "--restarts: 0 must be >= 1" in capsys.readouterr().err
