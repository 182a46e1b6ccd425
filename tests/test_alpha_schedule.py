"""Gains scheduled on alpha on the missile's design model scheduled on alpha (jdsmc.sim's
``variable``, tuning.alpha_schedule): a flat schedule is the fixed gains, each knot of
the run's table is the law prepared there with the schedule's gains, a knot the flight never
reaches changes nothing, gradients, the file form, refusals, and the CLI from tune to montecarlo."""

import json
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jdsmc
from jdsmc.analysis import experiment
from jdsmc.analysis._experiment import loop_coef
from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.sim import (
    GainSchedule,
    alpha_knots,
    fixed_schedule,
    loop_params,
    rollout,
    schedule_from_json,
    schedule_json,
    schedule_params,
    step_command,
)
from tuning.objective import evaluate_cost, problem

UP = {"g": 1.0}


def _scn(horizon=None):
    scn = jdsmc.load_scenario("missile-alpha")
    return scn if horizon is None else scn.replace(horizon=horizon)


def _sched(scn, z_rows, knots=(-20.0, -10.0, 0.0, 10.0, 20.0), variable="alpha"):
    return GainSchedule(log_q=jnp.asarray(knots), z=jnp.asarray(z_rows), upper=tuple(UP.items()), variable=variable)


def _z(scn, **changes):
    law = scn.law
    return np.asarray(law.to_unconstrained(law.params(**{**law.as_dict(scn.params), **changes}), scn.T, UP))


def test_a_flat_schedule_in_alpha_is_the_fixed_gains():
    scn = _scn(0.5)
    seeds = np.arange(3)
    flat = fixed_schedule(scn.law, scn.params, alpha_knots(-20, 20, 5), scn.T, UP, variable="alpha")
    fixed, per_fixed = evaluate_cost(problem(scn), scn.params, scn.key(), seeds)
    sched, per_sched = evaluate_cost(problem(scn), flat, scn.key(), seeds)
    # equal to rounding: the schedule holds z (the gains through the bijection and back), and
    # interpolating equal knots, (1 - w) z + w z, is z only to an ulp
    np.testing.assert_allclose(per_sched, per_fixed, rtol=1e-12)
    np.testing.assert_allclose(sched, fixed, rtol=1e-12)
    # one knot: its gains everywhere (the table's one entry; it had read 0/0 between equal knots: NaN)
    one = fixed_schedule(scn.law, scn.params, alpha_knots(-20, 20, 1), scn.T, UP, variable="alpha")
    np.testing.assert_allclose(evaluate_cost(problem(scn), one, scn.key(), seeds)[1], per_fixed, rtol=1e-12)


def test_each_knot_of_the_table_is_the_law_prepared_there_with_the_schedules_gains():
    with jax.enable_x64(True):
        scn = _scn(0.5)
        rng = np.random.default_rng(0)
        Z = _z(scn) + 0.4 * rng.standard_normal((5, 5))
        sched = _sched(scn, Z)
        exp = experiment(scn)
        table = loop_coef(exp, scn.law, sched)
        knots = scn.plant.model_schedule()
        xk = np.asarray(sched.log_q)
        for i, (x, plant) in enumerate(zip(knots.values, knots.plants, strict=True)):
            z = np.array([np.interp(x, xk, Z[:, j]) for j in range(Z.shape[1])])  # numpy's interpolation in z
            want = scn.law.prepare(scn.law.from_unconstrained(jnp.asarray(z), scn.T, UP), jdsmc.plants.discretize(plant, scn.T))
            got = jax.tree.map(lambda c: c[i], table.coef)  # noqa: B023
            for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(table.trim, exp.models.trim)


def _fly(scn, sched, amplitude):
    exp = experiment(scn)
    N = 400
    ref = step_command(N, scn.T, amplitude=amplitude, filtered=True)
    lp = loop_params(scn.law, sched, exp.model, exp.plant, actuator=exp.actuator, coef=loop_coef(exp, scn.law, sched))
    return rollout(scn.law, lp, jnp.zeros(2), ref.r, ref.rd, jnp.zeros(N), None)


def test_the_schedule_is_read_at_the_measured_alpha_a_knot_never_reached_changes_nothing():
    """A 5 deg step flies alpha in about [0, 6] deg: the knot at -20 deg (which only the model's
    knots below -10 deg read) changes nothing, bit for bit; c1 at the knot at +10 deg (weight up to
    1/2 at 5 deg) changes the flight."""
    with jax.enable_x64(True):
        scn = _scn()
        Z = np.tile(_z(scn), (5, 1))
        base = _fly(scn, _sched(scn, Z), 5.0)
        assert float(jnp.min(base.alpha)) > -2.0 and float(jnp.max(base.alpha)) < 7.5
        far = Z.copy()
        far[0] += 1.0
        np.testing.assert_array_equal(_fly(scn, _sched(scn, far), 5.0).alpha, base.alpha)
        near = Z.copy()
        near[3, 0] += 1.0  # c1 at +10 deg
        assert float(jnp.max(jnp.abs(_fly(scn, _sched(scn, near), 5.0).alpha - base.alpha))) > 1e-4


def test_gradients_through_the_alpha_schedule_match_central_differences():
    with jax.enable_x64(True):
        scn = _scn(0.6)
        exp = experiment(scn)
        law = scn.law.replace(width=jnp.asarray(0.05))
        Z0 = np.tile(_z(scn), (5, 1)) + 0.1 * np.random.default_rng(1).standard_normal((5, 5))
        ref = step_command(exp.r.shape[-1], scn.T, amplitude=10.0, filtered=True)

        def iae(Z):
            sched = _sched(scn, Z)
            lp = loop_params(law, sched, exp.model, exp.plant, actuator=exp.actuator, coef=loop_coef(exp, law, sched))
            tr = rollout(law, lp, jnp.zeros(2), ref.r, ref.rd, jnp.zeros_like(ref.r), None)
            return jnp.sum(jnp.abs(tr.alpha - ref.r)) * scn.T

        g = jax.grad(iae)(jnp.asarray(Z0))
        for k, j in ((2, 0), (3, 0), (3, 1), (2, 3)):  # c1, c2, eps at the knots the 10 deg step flies through
            h = 1e-5
            dz = np.zeros_like(Z0)
            dz[k, j] = h
            fd = (float(iae(jnp.asarray(Z0 + dz))) - float(iae(jnp.asarray(Z0 - dz)))) / (2 * h)
            assert abs(fd) > 1e-6
            np.testing.assert_allclose(float(g[k, j]), fd, rtol=1e-4)


def test_the_file_form_round_trips_and_bad_files_are_one_error():
    scn = _scn()
    sched = _sched(scn, np.tile(_z(scn), (3, 1)) + 0.1, knots=(-10.0, 0.0, 10.0), variable="alpha_command")
    form = schedule_json(scn.law, sched, scn.T)
    assert form["variable"] == "alpha_command" and form["alpha_knots_deg"] == [-10.0, 0.0, 10.0] and "Q_knots_Pa" not in form
    back = schedule_from_json(json.loads(json.dumps(form)), scn.law, scn.T)
    assert back.variable == "alpha_command"
    np.testing.assert_allclose(back.z, sched.z, atol=1e-5)
    np.testing.assert_array_equal(back.log_q, sched.log_q)
    with pytest.raises(ConfigError, match=r"schedule\.variable = 'beta'"):
        schedule_from_json({**form, "variable": "beta"}, scn.law, scn.T)
    with pytest.raises(ConfigError, match=r"alpha_knots_deg = \[0\.0, -10\.0, 10\.0\]: must be finite and increasing"):
        schedule_from_json({**form, "alpha_knots_deg": [0.0, -10.0, 10.0]}, scn.law, scn.T)
    with pytest.raises(ConfigError, match="missing alpha_knots_deg"):
        schedule_from_json({k: v for k, v in form.items() if k != "alpha_knots_deg"}, scn.law, scn.T)
    with pytest.raises(ConfigError, match="schedule variable = 'q'"):
        GainSchedule(log_q=jnp.zeros(1), z=jnp.zeros((1, 5)), variable="q")


def test_on_the_one_design_model_the_table_is_the_law_prepared_on_it_at_every_knot_and_three_between():
    """The fixed-model missile: the schedule's table every 2.5 deg (5 knots over +-20 deg, four steps
    between each two), each entry the law prepared on the one design model with the schedule's
    gains there; a flat schedule flies as the fixed gains."""
    with jax.enable_x64(True):
        scn = jdsmc.load_scenario("missile").replace(horizon=0.5)
        rng = np.random.default_rng(2)
        Z = _z(scn) + 0.4 * rng.standard_normal((5, 5))
        exp = experiment(scn)
        table = loop_coef(exp, scn.law, _sched(scn, Z))
        np.testing.assert_allclose(table.x, np.arange(-20.0, 20.01, 2.5), atol=1e-12)
        assert table.column == "alpha" and table.trim is None
        for i, x in enumerate(np.asarray(table.x)):
            z = np.array([np.interp(x, [-20.0, -10.0, 0.0, 10.0, 20.0], Z[:, j]) for j in range(5)])
            want = scn.law.prepare(scn.law.from_unconstrained(jnp.asarray(z), scn.T, UP), exp.model)
            for a, b in zip(jax.tree.leaves(jax.tree.map(lambda c: c[i], table.coef)), jax.tree.leaves(want), strict=True):  # noqa: B023
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    flat = fixed_schedule(scn.law, scn.params, alpha_knots(-20, 20, 5), scn.T, UP, variable="alpha")
    seeds = np.arange(2)
    np.testing.assert_allclose(evaluate_cost(problem(scn), flat, scn.key(), seeds)[1], evaluate_cost(problem(scn), scn.params, scn.key(), seeds)[1], rtol=1e-12)


def test_a_schedule_runs_only_where_its_variable_is_read():
    alpha = _scn(0.2)
    with pytest.raises(ConfigError, match="a gain schedule in 'alpha_command' on a design model scheduled on 'alpha'"):
        evaluate_cost(problem(alpha), _sched(alpha, np.tile(_z(alpha), (5, 1)), variable="alpha_command"), alpha.key(), np.arange(2))
    with pytest.raises(ConfigError, match=r"a gain schedule in 'alpha' is read at alpha, not at the dynamic pressure: .* flies with jdsmc simulate,"
                                          r" montecarlo, readiness and export"):
        schedule_params(alpha.law, _sched(alpha, np.tile(_z(alpha), (5, 1))), 5e4, alpha.T)
    q_sched = fixed_schedule(alpha.law, alpha.params, np.log([1e4, 1e5]), alpha.T, UP)
    with pytest.raises(ConfigError, match="a gain schedule in 'log_Q' on a design model scheduled on 'alpha'"):
        evaluate_cost(problem(alpha), q_sched, alpha.key(), np.arange(2))


def test_schedule_knots_over_an_envelope_is_one_line(tmp_path, capsys):
    rc = main(["tune", "--scenario", "missile-envelope", "--schedule-knots", "5", "--out", str(tmp_path / "t")])
    err = capsys.readouterr().err
    assert rc == 2 and "over the envelope, schedule on Q with [envelope] knots" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t" / "gains.json").exists()


@pytest.mark.slow
def test_cli_tunes_a_schedule_in_alpha_and_montecarlo_flies_it(tmp_path, capsys):
    path = tmp_path / "short.toml"
    text = resources.files("jdsmc").joinpath("scenarios", "missile-alpha.toml").read_text(encoding="utf-8")
    path.write_text(text.replace("horizon = 3.0", "horizon = 0.6").replace("steady_start = 2.0", "steady_start = 0.4")
                    .replace('name = "missile-alpha"', 'name = "short-alpha"'), encoding="utf-8")
    out = tmp_path / "tune"
    rc = main(["tune", "--scenario", str(path), "--schedule-knots", "3", "--steps", "3", "--seeds", "2", "--heldout-seeds", "3",
               "--restarts", "1", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    g = json.loads((out / "gains.json").read_text())
    assert g["schedule"]["variable"] == "alpha" and g["schedule"]["alpha_knots_deg"] == [-20.0, 0.0, 20.0]
    rows = g["report"]["rows"]
    assert set(rows) == {"paper", "fixed", "schedule"} and rows["schedule"]["margins"]["alpha_deg"] == [-20.0, 0.0, 20.0]
    assert (out / "schedule.png").stat().st_size > 0 and "schedule knot alpha" in text
    rc = main(["montecarlo", "--scenario", str(path), "--from", str(out / "gains.json"), "--seeds", "3", "--out", str(tmp_path / "mc")])
    mc_out = capsys.readouterr().out
    assert rc == 0 and "gain schedule in alpha" in mc_out
    s = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert s["schedule"]["variable"] == "alpha"
    sched = schedule_from_json(g["schedule"], jdsmc.load_scenario(path).law, 0.005)
    sign = jdsmc.load_scenario(path)
    want = jdsmc.monte_carlo(sign.key(), sign, sched, 3)
    assert s["summary"]["step5"]["metrics"]["iae"]["mean"] == pytest.approx(want.summary["step5"]["metrics"]["iae"]["mean"], rel=1e-12)
    # issue 50: glide passed its dry run and then refused the schedule with a line saying export cannot take it (it can)
    rc = main(["glide", "--scenario", "missile-flight", "--from", str(out / "gains.json"), "--dry-run", "--out", str(tmp_path / "gl")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "its gain schedule is in alpha" in err[0] and "export" in err[0] and "cannot" not in err[0], err


def test_a_schedule_in_alpha_exports_to_c_and_replays_its_golden_run_bit_for_bit(tmp_path, capsys):
    """`jdsmc export --from` a schedule in alpha on the missile: jdsmc_step reads the table of the
    law's coefficients at the measured alpha, as the simulator does; the C replays the golden run
    (the nonlinear missile's 15 deg step for 1 s, through the table's entries) to the last bit in float and
    in double."""
    import shutil
    import subprocess

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler on this machine")  # every machine here has gcc
    scn = jdsmc.load_scenario("missile").replace(horizon=1.0, steady_start=0.5)
    z = np.stack([_z(scn, c1=c) for c in (4.0, 5.0, 6.0, 7.0, 8.0)])
    from jdsmc.output import export_c

    info = export_c(scn, scn.law, scn.params, tmp_path / "c", golden_command=2, schedule=_sched(scn, z))
    assert info.schedule["variable"] == "alpha" and info.schedule["table_entries"] == 17
    g = np.loadtxt(tmp_path / "c" / "golden.csv", delimiter=",", skiprows=1)
    assert g[:, 1].min() < 1.0 and g[:, 1].max() > 10.5  # from 0 to 11.9 deg in the 1 s (prefiltered): 4 entries crossed
    for double in (True, False):
        flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off", *(["-DJDSMC_DOUBLE"] if double else [])]
        subprocess.run([cc, *flags, "golden_check.c", "jdsmc_controller.c", "-lm", "-o", "check"], cwd=tmp_path / "c", check=True)
        res = subprocess.run(["./check"], cwd=tmp_path / "c", capture_output=True, text=True, check=True).stdout
        assert "max |u - u_golden| = 0.000e+00" in res, res
    # and from a gains file, as a user runs it
    gains = tmp_path / "gains.json"
    from jdsmc.sim import schedule_json

    gains.write_text(json.dumps({"scenario": "missile", "law": "improved", "tuned": scn.law.as_dict(scn.params),
                                 "schedule": schedule_json(scn.law, _sched(scn, z), scn.T)}))
    assert main(["export", "--from", str(gains), "--out", str(tmp_path / "cli")]) == 0
    assert "5-knot gain schedule in alpha (jdsmc_step reads its table of 17 entries" in capsys.readouterr().out
    assert json.loads((tmp_path / "cli" / "export.json").read_text())["schedule"]["alpha_knots_deg"] == [-20.0, -10.0, 0.0, 10.0, 20.0]
