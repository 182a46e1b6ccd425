"""The tuner's objective as a value (tuning.losses): the scenario's objective is a chain of parts,
a user's part from outside the package tunes, and minimax composes with the margin goal."""

import tomllib

import jax
import numpy as np
import pytest
from scenarios import tuning_toml

import jdsmc
from jdsmc.config import parse_scenario
from tuning import tune
from tuning.losses import MarginGoal, RolloutCost, chain, margin_goal, scenario_loss

SMALL = dict(horizon=0.3, steps=4, train_seeds=4, heldout_seeds=2, restarts=2, restart_pool=0, validation_seeds=2)
WORST = dict(aggregate="worst", worst_points=2, worst_every=2, worst_ascent_steps=2, worst_seeds=2)
GOAL = dict(margin_gain_db=8.0, margin_weight=3.0)


def _scn(**extra):
    return parse_scenario(tomllib.loads(tuning_toml(**SMALL, **extra)), name="tiny")


def _history(res):
    return [(h["cost"], h["grad_norm"]) for h in res.history]


def test_the_scenarios_objective_is_the_chain_it_declares_bit_for_bit():
    """Built by hand from its parts, the objective a scenario declares (the rollout cost, then the
    margin goal) tunes to the same bits as the default."""
    scn = _scn(**GOAL)
    key = scn.key(scn.tuning.seed)
    goal = margin_goal(scn.law, scn.tuning)
    assert isinstance(goal, MarginGoal) and scenario_loss(scn).parts == (RolloutCost(), goal)
    by_hand = tune(key, scn, objective=chain(RolloutCost(), MarginGoal(goal=goal.goal, weight=3.0, law=scn.law)))
    default = tune(key, scn)
    np.testing.assert_array_equal(by_hand.z, default.z)
    assert _history(by_hand) == _history(default)


def test_minimax_composes_with_the_margin_goal():
    """Minimax used to drop the margin goal without a word: its step took the worst point's cost
    alone. The goal is now a part after the minimax cost: logged, and it moves the gains."""
    key = _scn().key(0)
    plain = tune(key, _scn(**WORST))
    goal = tune(key, _scn(**WORST, **GOAL))
    assert "margin" in goal.history[0] and "margin" not in plain.history[0]
    assert goal.history[0]["margin"] > 0  # the paper's gains miss an 8 dB goal
    assert not np.array_equal(goal.z, plain.z)


def small_c1(cost, terms, params, ctx):
    """A user's own part, written outside the package: a penalty on the gain c1."""
    pen = 0.05 * params.c1**2
    return cost + pen, {**terms, "c1_penalty": pen}


def test_a_users_own_part_tunes_and_is_logged():
    scn = _scn()
    key = scn.key(scn.tuning.seed)
    plain = tune(key, scn, steps=8)
    mine = tune(key, scn, steps=8, objective=chain(RolloutCost(), small_c1))
    assert "c1_penalty" in mine.history[-1]
    assert float(mine.params.c1) < float(plain.params.c1)  # the part pulls c1 down


def test_a_bad_objective_is_one_config_error(tmp_path):
    scn = _scn()
    key = scn.key(0)
    with pytest.raises(jdsmc.ConfigError, match="objective is a str"):
        tune(key, scn, objective="mean")
    with pytest.raises(jdsmc.ConfigError, match="no part made a cost"):
        tune(key, scn, objective=chain(lambda c, t, p, ctx: (c, t)))
    with pytest.raises(jdsmc.ConfigError, match="is not a part"):
        chain(RolloutCost(), 3.0)
    with pytest.raises(jdsmc.ConfigError, match=r"made a cost of shape \(2,\): the cost is one number"):
        tune(key, scn, steps=1, objective=chain(RolloutCost(), lambda c, t, p, ctx: (jax.numpy.stack([c, c]), t)))
    with pytest.raises(jdsmc.ConfigError, match="must return \\(cost, terms\\)"):
        tune(key, scn, steps=1, objective=chain(RolloutCost(), lambda c, t, p, ctx: c))
    tune(key, scn, out=tmp_path, stop_after=2)
    with pytest.raises(jdsmc.ConfigError, match="other settings"):  # a checkpoint of another objective is not resumed
        tune(key, scn, out=tmp_path, resume=True, objective=chain(RolloutCost(), small_c1))


def test_a_part_sees_the_traced_context():
    """The context's fields are what the step traces (the law at the annealed width, the bank)."""
    scn = _scn()
    seen = {}

    def spy(cost, terms, params, ctx):
        seen["seeds"], seen["width"] = ctx.seeds.shape, ctx.law.width
        return cost, terms

    tune(scn.key(0), scn, steps=1, objective=chain(RolloutCost(), spy))
    assert seen["seeds"] == (4,) and isinstance(seen["width"], jax.core.Tracer)


def test_a_resume_with_a_changed_part_of_the_same_name_is_refused(tmp_path):
    """issue 50: the checkpoint recorded a user part by its __qualname__ only, so a changed body resumed."""
    from tuning.losses import code_hash

    def penalty_a(cost, terms, params, ctx):
        return cost + 0.01 * params.c1, terms

    def penalty_b(cost, terms, params, ctx):
        return cost + 0.02 * params.c1, terms

    penalty_b.__qualname__ = penalty_a.__qualname__  # the same name, another body
    assert code_hash(penalty_a) != code_hash(penalty_b) and code_hash(penalty_a) == code_hash(penalty_a)
    scale = 0.01
    closure_a = lambda c, t, p, ctx: (c + scale * p.c1, t)  # noqa: E731
    h = code_hash(closure_a)
    scale = 0.02  # what the closure holds is part of it
    assert code_hash(closure_a) != h
    scn = _scn()
    key = scn.key(0)
    tune(key, scn, out=tmp_path, stop_after=2, objective=chain(RolloutCost(), penalty_a))
    with pytest.raises(jdsmc.ConfigError, match="other settings"):
        tune(key, scn, out=tmp_path, resume=True, objective=chain(RolloutCost(), penalty_b))
    tune(key, scn, out=tmp_path, resume=True, objective=chain(RolloutCost(), penalty_a))  # the same part resumes


def test_an_objective_that_returns_nan_stops_the_tune_with_one_line_instead_of_nan_gains(tmp_path):
    """issue 50: an objective returning NaN yielded 'tuned' gains with every history cost NaN and no word."""
    scn = _scn()
    key = scn.key(0)
    broken = chain(RolloutCost(), lambda c, t, p, ctx: (c + jax.numpy.log(p.c1 - p.c1), t))  # log 0 = -inf, then NaN on its gradient
    with pytest.raises(jdsmc.ConfigError, match=r"the cost is not finite \(NaN or inf\) at step 1 for every restart: the objective \("):
        tune(key, scn, steps=3, objective=broken, out=tmp_path)
