import dataclasses
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from profiles import examples
from scenarios import cost_fn, scenario_toml, tuning_toml

from jdsmc import Gains
from jdsmc.analysis import experiment
from jdsmc.cli import main
from jdsmc.config import parse_scenario
from jdsmc.sim import tail_count
from tuning import from_unconstrained, to_unconstrained, tune
from tuning.objective import problem
from tuning.step import make_step

SMALL = tuning_toml(
    steps=12, train_seeds=4, heldout_seeds=8, checkpoint_every=4,
    # two restarts from fixed points: the interrupt tests count the loop's device_get calls
    restarts=2, restart_pool=0,
)


@pytest.fixture(scope="module")
def scn():
    return parse_scenario(tomllib.loads(SMALL), name="tiny")


@settings(max_examples=examples(50), deadline=None)
@given(c1=st.floats(0.01, 100), c2=st.floats(0.01, 50), qT=st.floats(0.001, 0.999), eps=st.floats(0.01, 20),
       g=st.floats(0.001, 0.999), g_max=st.sampled_from([1.0, 2.0]))
def test_bijection_round_trip(c1, c2, qT, eps, g, g_max):
    T = 0.005
    gains = Gains(c1, c2, qT / T, eps, g * g_max)
    back = from_unconstrained(to_unconstrained(gains, T, g_max), T, g_max)
    for k in ("c1", "c2", "q", "eps", "g"):
        np.testing.assert_allclose(float(getattr(back, k)), float(getattr(gains, k)), rtol=1e-9)


def test_bijection_maps_everything_into_the_feasible_set():
    T = 0.005
    for z in (jnp.full(5, -40.0), jnp.full(5, 40.0), jnp.zeros(5)):
        g = from_unconstrained(z, T, 1.0)
        assert float(g.c1) > 0 and float(g.q) * T < 1 and 0 < float(g.g) < 1 and float(g.eps) >= 0
        Gains(**g.as_dict())  # passes validation


def _loss(scn, how):
    return cost_fn(scn, width=0.1, how=how, tail=tail_count(4, 0.5) if how == "cvar" else None)


@pytest.mark.parametrize("how", ["mean", "cvar"])
def test_objective_gradient_matches_finite_differences(scn, how):
    f = _loss(scn, how)
    z = to_unconstrained(Gains(5.0, 1.0, 2.0, 1.0, 0.9), scn.T, 1.0)
    g = np.asarray(jax.grad(f)(z))
    for i in range(5):
        e = np.zeros(5)
        e[i] = 1e-5
        fd = (float(f(z + e)) - float(f(z - e))) / 2e-5
        assert abs(g[i] - fd) <= 1e-5 * max(abs(fd), 1e-3), (i, g[i], fd)
    assert np.isfinite(float(f(z)))


def test_diverged_seed_gives_bounded_cost_and_finite_gradient(scn):
    lagged = scn.replace(actuator=dataclasses.replace(scn.actuator, lag_tau=0.05), horizon=2.0)
    f = _loss(lagged, "mean")
    z = to_unconstrained(Gains(10.0, 1.0, 20.0, 1.0, 0.99), scn.T, 1.0)
    v, g = jax.value_and_grad(f)(z)
    assert np.isfinite(float(v)) and np.all(np.isfinite(np.asarray(g)))


def test_short_run_decreases_training_cost(scn):
    res = tune(scn.key(scn.tuning.seed), scn, steps=12)
    costs = [h["cost"] for h in res.history]
    assert costs[-1] < costs[0]
    assert all(h["finite"] for h in res.history)


def test_no_recompilation_after_first_step(scn, traces):
    ts = make_step(problem(scn), np.arange(4), jax.random.key(0), 10)
    z = to_unconstrained(scn.params, scn.T, 1.0)[None]  # one restart
    s = ts.init(z)
    z, s, _ = ts.step(z, s, jnp.asarray(0.5))
    name = ts.update.__name__
    assert name in traces, "the first step traces the update"
    traces.clear()
    for width in (0.3, 0.1, 0.01):
        z, s, _ = ts.step(z, s, jnp.asarray(width))
    # other gains, seeds and objective weights are traced too
    exp, obj, key, seeds = ts.args
    ts.update(z, s, ts.law.replace(width=jnp.asarray(0.5)), exp, obj.replace(w_chat=obj.w_chat * 3), jax.random.key(9), seeds + 7, None)
    assert name not in traces  # (the eager `* 3` and `+ 7` above trace their own small ops)


def test_resume_equals_uninterrupted(scn, tmp_path):
    full = tune(scn.key(scn.tuning.seed), scn, steps=12, out=tmp_path / "a")
    part = tune(scn.key(scn.tuning.seed), scn, steps=12, out=tmp_path / "b", stop_after=5)
    assert part.steps == 5
    rest = tune(scn.key(scn.tuning.seed), scn, steps=12, out=tmp_path / "b", resume=True)
    assert rest.steps == 12
    np.testing.assert_array_equal(rest.z, full.z)
    assert [h["cost"] for h in rest.history] == [h["cost"] for h in full.history]


@pytest.fixture(scope="module")
def full_run(scn):
    return tune(scn.key(scn.tuning.seed), scn, steps=12)


@pytest.mark.parametrize("where", ["after-compute", "in-progress", "in-checkpoint-write"])
@pytest.mark.parametrize("at", [4, 9])
def test_interrupt_anywhere_then_resume_equals_uninterrupted(scn, full_run, tmp_path, monkeypatch, where, at):
    """Ctrl-C lands wherever the loop is: while it waits for a step's result (the result is then
    not committed), after the commit, or inside the checkpoint write. Resuming always gives the
    uninterrupted run's gains exactly (no step applied twice or lost)."""
    import tuning.optimize as opt
    from jdsmc.output import atomic_path
    from tuning import TuneInterrupted

    full = full_run
    calls = {"n": 0}

    def trip():
        calls["n"] += 1
        if calls["n"] == at:
            raise KeyboardInterrupt

    if where == "after-compute":
        real = jax.device_get
        monkeypatch.setattr(opt.jax, "device_get", lambda x: (trip(), real(x))[1])
    elif where == "in-checkpoint-write":
        at = 1 if at == 4 else 2  # the 1st or 2nd of the checkpoints at steps 4, 8, 12
        real_save = opt.save

        def save(path, *a):
            if calls["n"] + 1 == at:  # die inside the atomic write: after the temp file exists
                calls["n"] += 1
                with atomic_path(path) as tmp:
                    open(tmp, "wb").write(b"half a checkpoint")
                    raise KeyboardInterrupt
            calls["n"] += 1
            return real_save(path, *a)

        monkeypatch.setattr(opt, "save", save)
    progress = (lambda k, n, rec: trip()) if where == "in-progress" else None
    with pytest.raises(TuneInterrupted):
        tune(scn.key(scn.tuning.seed), scn, steps=12, out=tmp_path, progress=progress)
    monkeypatch.undo()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    rest = tune(scn.key(scn.tuning.seed), scn, steps=12, out=tmp_path, resume=True)
    np.testing.assert_array_equal(rest.z, full.z)
    assert [h["cost"] for h in rest.history] == [h["cost"] for h in full.history]


def test_an_interrupted_second_tune_leaves_the_finished_runs_checkpoint_with_its_files(scn, tmp_path):
    """A tune interrupted in the --out of a finished one kept run A's gains.json beside run B's
    checkpoint.npz. Progress now lives in checkpoint.partial.npz: A's files (checkpoint included)
    stay together and as the manifest stamped them, and --resume continues B from its progress."""
    import json

    from jdsmc.output import output_dir, read_manifest, write_json
    from tuning import TuneInterrupted

    key = scn.key(scn.tuning.seed)
    with output_dir(tmp_path, "tune"):
        a = tune(key, scn, steps=8, out=tmp_path)
        write_json(tmp_path / "gains.json", {"tuned": scn.law.as_dict(a.params)})
    finished = (tmp_path / "checkpoint.npz").read_bytes()
    assert not (tmp_path / "checkpoint.partial.npz").exists()
    assert "checkpoint.npz" in read_manifest(tmp_path)["runs"]["tune"]

    def stop(k, n, rec):
        if k == 5:
            raise KeyboardInterrupt

    with pytest.raises(TuneInterrupted, match="checkpoint.partial.npz"), output_dir(tmp_path, "tune"):
        tune(key, scn, steps=12, out=tmp_path, progress=stop)
    assert (tmp_path / "checkpoint.npz").read_bytes() == finished  # run A's, with its gains.json
    m = read_manifest(tmp_path)["meta"]["tune"]
    assert all(m["stamps"][f] == [(tmp_path / f).stat().st_size, (tmp_path / f).stat().st_mtime_ns] for f in m["files"])
    with output_dir(tmp_path, "tune"):
        b = tune(key, scn, steps=12, out=tmp_path, resume=True)
    assert [h["cost"] for h in b.history] == [h["cost"] for h in tune(key, scn, steps=12).history]
    assert not (tmp_path / "checkpoint.partial.npz").exists()
    with np.load(tmp_path / "checkpoint.npz") as f:
        assert int(f["step"]) == 12 and json.loads(str(f["meta"]))["steps"] == 12
    assert "checkpoint.partial.npz" not in read_manifest(tmp_path)["runs"]["tune"]


def test_resume_with_other_settings_is_refused(scn, tmp_path):
    from jdsmc import ConfigError

    tune(scn.key(scn.tuning.seed), scn, steps=12, out=tmp_path, stop_after=4)
    with pytest.raises(ConfigError, match="other settings"):
        tune(scn.key(scn.tuning.seed), scn, steps=20, out=tmp_path, resume=True)


@pytest.mark.slow
def test_cli_tune_end_to_end(tmp_path, capsys):
    import json

    p = tmp_path / "tiny.toml"
    p.write_text(SMALL)
    out = tmp_path / "run"
    assert main(["tune", "--scenario", str(p), "--out", str(out)]) == 0
    g = json.loads((out / "gains.json").read_text())
    assert set(g["tuned"]) == {"c1", "c2", "q", "eps", "g"}
    assert set(g["baselines"]) == {"random_search", "cma_es"}
    cands = g["report"]["candidates"]
    assert {"tuned", "paper", "traditional"} <= set(cands)
    assert "holds" in cands["paper"]["robustness_condition"]
    for f in ("history.csv", "checkpoint.npz", "cost.png", "responses.png", "heldout_hist.png"):
        assert (out / f).stat().st_size > 0
    assert not (out / "checkpoint.partial.npz").exists()  # the progress file goes when the run's files are switched to
    assert "tuned / paper" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv,match",
    [
        (["tune", "--scenario", "nope", "--out", "x"], "unknown scenario 'nope'"),
        (["tune", "--init", "q=500", "--out", "x"], "qT = 2.5 must be < 1"),
        (["tune", "--init", "g=1.5", "--out", "x"], r"g = 1.5: must be < tuning.g_max = 1.0"),
        (["tune", "--steps", "-4", "--out", "x"], "--steps: -4 must be >= 1"),
        (["tune", "--resume", "--out", "/nonexistent/dir"], "no checkpoint"),
    ],
)
def test_cli_tune_bad_input(argv, match, capsys):
    import re

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err


LONG = scenario_toml(
    horizon=1.5,  # 300 samples: two whole noise blocks and a padded third
    tables={
        "disturbance.white": {"sigma": 0.1},
        "disturbance.gauss_markov": {"sigma": 0.2, "tau": 0.1},
        "sensor": {"alpha_sigma": 0.02, "omega_sigma": 0.1},
        "uncertainty": {"cma": 0.3, "cmd": 0.2},
        "actuator": {"limit": 20.0},
    },
)


@pytest.mark.parametrize("which", ["tiny", "long"])
def test_running_sums_equal_trajectory_metrics(scn, which):
    """The objective's path (noise drawn block by block inside the scan, running sums) equals the
    trajectory path (noise drawn whole, every signal kept), horizon shorter and longer than a block."""
    from jdsmc.analysis import rollout_seed, rollout_seed_sums
    from jdsmc.sim import BLOCK, batch_metrics

    scn = scn if which == "tiny" else parse_scenario(tomllib.loads(LONG), name="long")
    assert (scn.N < BLOCK) == (which == "tiny") and scn.N % BLOCK
    exp = experiment(scn)
    key = jax.random.key(5)
    tr = rollout_seed(exp, scn.law, scn.params, key)
    for remat in (False, True):
        acc = rollout_seed_sums(exp, scn.law, scn.params, key, remat=remat)
        m = batch_metrics(tr, scn.T, steady_start=scn.steady_start, u_limit=20.0)
        for a, b in ((acc.iae, m["iae"]), (acc.ise, m["ise"]), (acc.tv_u, m["tv_u"]), (acc.effort, m["effort"])):
            np.testing.assert_allclose(a, b, rtol=1e-12)
        over = np.sum(np.maximum(np.abs(np.asarray(tr.u)) - 20.0, 0.0) ** 2, axis=-1)
        np.testing.assert_allclose(acc.over2, over, rtol=1e-12, atol=1e-300)
        np.testing.assert_array_equal(acc.steps, scn.N)
        np.testing.assert_array_equal(acc.diverged, tr.diverged)
    # the same sums from arrays drawn beforehand (simulate.array_draw): the same numbers
    from jdsmc.analysis import seed_inputs, seed_loop
    from jdsmc.sim import array_draw, rollout_sums

    lp = seed_loop(exp, scn.law, scn.params, key)
    d, noise = seed_inputs(exp, key)
    arr = jax.vmap(lambda r, rd: rollout_sums(scn.law, lp, exp.x0, r, rd, *array_draw(d, noise), 20.0))(exp.r, exp.rd)
    for a, b in zip(arr, acc, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12)


@pytest.mark.parametrize("mode", ["fwd", "rev"])
def test_gradient_memory_does_not_grow_with_horizon(mode):
    """XLA's temporary buffers for the gradient at N = 256 and N = 2560 (compile-time numbers)."""
    temp = []
    for horizon in (1.28, 12.8):
        s = parse_scenario(tomllib.loads(scenario_toml(horizon=horizon, tables={"disturbance.white": {"sigma": 0.1}})), name="m")
        f = cost_fn(s, seeds=8)

        g = jax.jacfwd(f) if mode == "fwd" else jax.grad(f)
        temp.append(jax.jit(g).lower(to_unconstrained(s.params, s.T, 1.0)).compile().memory_analysis().temp_size_in_bytes)
    # reverse mode keeps one carry per block (N / 128 of them): a few kB more, not 10x
    assert temp[1] < 1.25 * temp[0] + 64_000, temp


def test_forward_mode_gradient_equals_reverse(scn):
    assert scn.tuning.grad_mode == "fwd"  # the default
    rev = scn.replace(tuning=dataclasses.replace(scn.tuning, grad_mode="rev"))
    a = tune(rev.key(rev.tuning.seed), rev, steps=3)
    b = tune(scn.key(scn.tuning.seed), scn, steps=3)
    np.testing.assert_allclose([h["grad_norm"] for h in a.history], [h["grad_norm"] for h in b.history], rtol=1e-9)
    np.testing.assert_allclose(a.z, b.z, rtol=1e-9)


def test_tune_takes_any_optax_optimizer():
    import optax

    scn = parse_scenario(tomllib.loads(tuning_toml(horizon=0.2, steps=3, train_seeds=2, restarts=1)), name="opt")
    frozen = tune(scn.key(scn.tuning.seed), scn, optimizer=optax.sgd(0.0))  # a zero step: the parameters stay where they started
    assert scn.law.as_dict(frozen.params) == pytest.approx(scn.law.as_dict(scn.params), rel=1e-6)
    moved = tune(scn.key(scn.tuning.seed), scn, optimizer=optax.sgd(1.0))
    assert scn.law.as_dict(moved.params) != pytest.approx(scn.law.as_dict(scn.params), rel=1e-3)


def test_typed_results_read_as_their_json():
    import json

    import tuning
    from jdsmc.output import to_jsonable

    scn = parse_scenario(tomllib.loads(tuning_toml(horizon=0.2, steps=2, train_seeds=2, heldout_seeds=2)), name="typed")
    rep = tuning.heldout_report(scn.key(scn.tuning.seed), scn, {"paper": scn.params}, cells=("heldout/sign",), lag_margin=False)
    assert isinstance(rep, tuning.HeldoutReport) and rep.candidates is rep["candidates"]
    assert list(rep.to_json()) == ["banks", "switching", "candidates"] == list(rep)
    assert json.loads(json.dumps(to_jsonable(rep))) == json.loads(json.dumps(to_jsonable(rep.to_json())))
    w = tuning.worst_case(scn.key(scn.tuning.seed), scn, starts=1, steps=1, grid=2, mc_seeds=2)
    assert w.worst["found_by"] in ("ascent", "vertex", "grid", "sampled") and "grid_max" in w  # 2 axes: the grid is searched
    assert "wall_s" not in w and dataclasses.replace(w, wall_s=1.0)["wall_s"] == 1.0  # an optional key appears once set
    with pytest.raises(dataclasses.FrozenInstanceError):
        w.worst = {}
    # frozen all the way down (issue 35): a nested change is refused, the JSON is a fresh plain copy
    with pytest.raises(TypeError, match="read-only"):
        rep.candidates["paper"]["heldout/sign"]["cost"] = -1.0
    with pytest.raises(TypeError, match="read-only"):
        rep.candidates["paper"]["heldout/sign"]["per_seed_cost"].append(0.0)
    j = rep.to_json()
    j["candidates"]["paper"]["heldout/sign"]["cost"] = -1.0
    assert rep.candidates["paper"]["heldout/sign"]["cost"] > 0 and type(rep.to_json()["candidates"]) is dict
    # issue 31: the nested tables are typed records that still read as the JSON's tables
    paper = rep.candidates["paper"]
    assert isinstance(paper, tuning.CandidateReport) and isinstance(paper.cells["heldout/sign"], tuning.Cell)
    assert paper.cells["heldout/sign"] is paper["heldout/sign"] and paper.margins.loop.stable == paper["margins"]["stable"]
    assert paper.heldout_sign is paper.cells["heldout/sign"] and paper.heldout_sign.cost == paper["heldout/sign"]["cost"]
    assert paper.train_sign is None and "heldout_sign" not in paper.to_json()  # a cell not evaluated; attributes are not JSON
    assert paper.robustness_condition.holds == paper["robustness_condition"]["holds"]
    assert list(paper) == ["law", "gains", "robustness_condition", "heldout/sign", "margins"]
    changed = rep.replace(candidates={**rep.candidates, "other": {"law": "pid"}})
    assert set(changed.candidates) == {"paper", "other"} and set(rep.candidates) == {"paper"}


def test_every_reports_nested_tables_are_typed_records_that_read_as_their_json():
    """issue 31: the comparison's rows and verdict, the Pareto front's points and methods, the worst
    case's searches and the envelope report's rows are typed records (attributes), each still
    reading as its JSON table (the same numbers through both), frozen, and to_json() plain."""
    import json

    import tuning
    from tuning.compare import ComparisonRow, Verdict
    from tuning.envelope import EnvelopeRow, envelope_report
    from tuning.pareto import MethodFront, ParetoPoint
    from tuning.worst_records import Evaluations, WorstPoint

    scn = parse_scenario(tomllib.loads(tuning_toml(horizon=0.2, steps=2, train_seeds=2, heldout_seeds=2, restarts=1, restart_pool=0)),
                         name="typed")
    key = scn.key(scn.tuning.seed)
    cmp = tuning.compare(key, scn, laws=("pid",), steps=2, cma=False)
    row = cmp.rows["pid"]
    assert isinstance(row, ComparisonRow) and isinstance(cmp.verdict, Verdict)
    assert row.heldout_cost == row["heldout_cost"] and cmp.verdict.per_law["pid"].candidate == cmp["verdict"]["per_law"]["pid"]["candidate"]
    front = tuning.pareto(key, scn, weights=(0.1, 10.0), steps=2, cma=False)
    g = front.methods["gradient"]
    assert isinstance(g, MethodFront) and all(isinstance(r, ParetoPoint) for r in g.rows) and g.knee in g.front
    assert front.references["paper"].dominated_by == front["references"]["paper"]["dominated_by"]
    assert "w_chat" not in front.references["paper"] and g.rows[0].w_chat == 0.1
    w = tuning.worst_case(key, scn, starts=1, steps=1, grid=2, mc_seeds=2)
    assert isinstance(w.worst, WorstPoint) and isinstance(w.evaluations, Evaluations)
    assert w.worst.cost_sign == w["worst"]["cost_sign"] and w.evaluations.grid == w["evaluations"]["grid"] == 4
    env = parse_scenario(tomllib.loads(scenario_toml(name="env", horizon=0.2, commands=("step",), tables={
        "tuning": {"heldout_seeds": 2}, "envelope": {"grid": [2, 1], "heldout_points": 2, "knots": 2}})), name="env")
    rep = envelope_report(env.key(), env, {"paper": env.params})
    r = rep.rows["paper/scheduled_model"]
    assert isinstance(r, EnvelopeRow) and r.worst_point.mach == r["worst_point"]["mach"] and r.margins.points == 2
    for res in (cmp, front, w, rep):
        j = res.to_json()
        assert type(j) is dict and json.loads(json.dumps(j)) == j
    with pytest.raises(TypeError, match="read-only"):
        row["heldout_cost"] = 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.cost = 0.0


def test_a_checkpoint_is_compared_in_one_normal_form_and_names_each_difference(tmp_path):
    """issue 35: settings holding a tuple (the envelope tune's grid) were refused on every resume
    with an empty list of differences; now both sides are compared as the checkpoint stores them."""
    import optax

    import tuning.checkpoint as ck
    from jdsmc import ConfigError

    z = np.zeros(3)
    opt_state = optax.adam(1e-2).init(jnp.asarray(z))
    meta = {"grid": (2, 3), "steps": 12, "point": {"h_km": (20.0, 30.0)}}
    path = tmp_path / "checkpoint_fixed.npz"
    ck.save(path, z, opt_state, 0, [], None, meta)
    ck.load(path, z, opt_state, dict(meta))  # the same settings, tuples and all: accepted
    with pytest.raises(ConfigError, match=r"other settings \(point.h_km: \[20.0, 30.0\] in the checkpoint, \[20.0, 31.0\] now\)"):
        ck.load(path, z, opt_state, {**meta, "point": {"h_km": (20.0, 31.0)}})


def test_a_tune_result_is_frozen_like_every_typed_result(full_run):
    """TuneResult, BaselineResult and EnvelopeTuneResult were mutable dataclasses; now they are
    frozen typed results, all the way down, whose to_json() is plain JSON."""
    import json

    from tuning.baselines import BaselineResult

    res = full_run
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.params = None
    with pytest.raises(TypeError, match="read-only"):
        res.history[0]["cost"] = -1.0
    with pytest.raises(ValueError):
        res.z[0] = 0.0
    data = res.to_json()
    assert set(data["params"]) == {"c1", "c2", "q", "eps", "g"} and json.loads(json.dumps(data, default=float))["steps"] == 12
    b = BaselineResult(res.params, 1.0, 4, [2.0, 1.0])
    with pytest.raises(TypeError, match="read-only"):
        b.history.append(0.5)


def test_ctrl_c_before_the_first_step_does_not_offer_a_resume_that_finds_nothing(tmp_path, monkeypatch, capsys):
    """issue 50: Ctrl-C during the restarts' screening printed a --resume that then failed with 'no checkpoint'."""
    import sys

    opt = sys.modules["tuning.optimize"]

    def screening(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(opt, "restart_starts", screening)
    p = tmp_path / "s.toml"
    p.write_text(tuning_toml(horizon=0.2, steps=2, train_seeds=2, heldout_seeds=2))
    rc = main(["tune", "--scenario", str(p), "--out", str(tmp_path / "run"), "--no-baselines"])
    err = capsys.readouterr().err
    assert rc == 130 and "before the first tuning step" in err and "nothing to resume" in err and "--resume" not in err, (rc, err)


def test_a_users_cost_term_of_the_wrong_shape_or_with_a_python_if_is_one_line(scn):
    """A cost term returning (B, C) instead of (B,), or branching with a Python if on a traced value,
    was a raw JAX error from inside the tuner's program; now one ConfigError naming the term and the fix."""
    import functools

    import tuning
    from jdsmc import ConfigError
    from tuning.objective import seed_costs

    def term(name, fn):
        cls = dataclasses.make_dataclass(name.title(), [("weight", float, 1.0)], bases=(tuning.CostTerm,), frozen=True,
                                         namespace={"name": name, "needs_metrics": True, "__call__": fn})
        return functools.partial(jax.tree_util.register_dataclass, data_fields=["weight"], meta_fields=[])(cls)()

    per_command = term("per_command", lambda self, b: self.weight * b.metrics["max_u"])  # (B, C): the reduction forgotten
    branching = term("branching", lambda self, b: b.metrics["max_u"][:, 0] if jnp.mean(b.metrics["max_u"]) > 3 else 0.0 * b.metrics["max_u"][:, 0])
    fine = term("fine", lambda self, b: self.weight * jnp.max(b.metrics["max_u"], axis=-1))
    exp = experiment(scn)
    keys = jax.random.split(jax.random.key(0), 3)
    for t, match in ((per_command, r"cost term 'per_command' returned shape \(3, \d+\): it must return one value per seed, shape \(3,\)"),
                     (branching, r"cost term 'branching': cannot run on JAX's traced arrays \(TracerBoolConversionError.*jnp.where")):
        obj = tuning.objective.objective(tuning.with_terms(scn, t))
        with pytest.raises(ConfigError, match=match):
            jax.jit(lambda k, obj=obj: seed_costs(exp, obj, scn.law, scn.params, k))(keys)
    obj = tuning.objective.objective(tuning.with_terms(scn, fine))
    per_seed, terms, _ = seed_costs(exp, obj, scn.law, scn.params, keys)
    assert per_seed.shape == (3,) and float(terms["fine"]) > 0
