"""The missile's design model scheduled on the measured or commanded alpha ([plant] design_model,
jdsmc.sim): the knots against the trim's closed form, the law running in deviations from
the trim it reads against a loop trimmed there, the column each reads, gradients, refusals."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jdsmc
import jdsmc.plants.missile._aero as ms
from jdsmc.analysis import experiment, seed_loop
from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.plants import discretize
from jdsmc.plants.missile._plant import MODEL_KNOT_STEP_DEG, missile
from jdsmc.sim import CoefTable, fixed_schedule, loop_params, read, rollout, step_command

LAWS = {"improved": jdsmc.PAPER_IMPROVED, "traditional": jdsmc.PAPER_TRADITIONAL, "super_twisting": None, "pid": None, "power_rate": None}


def test_the_knots_are_the_trims_and_their_short_periods():
    with jax.enable_x64(True):
        plant = jdsmc.load_scenario("missile-alpha").plant
        knots = plant.model_schedule()
        assert knots.column == "alpha" and np.all(np.diff(knots.values) == MODEL_KNOT_STEP_DEG)
        assert knots.values[0] == -ms.ALPHA_RANGE_DEG and knots.values[-1] == ms.ALPHA_RANGE_DEG  # at Mach 3 every knot trims
        for a, p, (da, dq, dd) in zip(knots.values, knots.plants, knots.trims, strict=True):
            x = jnp.asarray([a, dq, 3.0])  # the design point's trim is alpha* = 0: delta* = 0, q* = 0
            f = ms.derivatives(x, jnp.asarray(dd), None, ms.at_altitude(ms.H_FT))
            assert abs(float(f[0])) < 1e-9 and abs(float(f[1])) < 1e-9  # a trim: alphadot = qdot = 0 there
            assert da == a
            A, B = ms.short_period(ms.trim(float(a), 3.0, ms.H_FT))
            np.testing.assert_allclose(p.linearization()[0], A, rtol=1e-12)
            np.testing.assert_allclose(p.linearization()[1], B, rtol=1e-12)
        assert jdsmc.load_scenario("missile").plant.model_schedule() is None


def test_each_table_reads_its_own_column():
    table = CoefTable(x=jnp.array([0.0, 10.0]), coef=jnp.array([0.0, 1.0]), column="alpha", trim=jnp.array([[0.0, 0, 0], [10.0, 2, 4]]))

    class Truth:
        def observe(self, z):
            return {"mach": z[2]}

    z, measured, R = (1.0, 0.0, 3.0), (2.5, 0.0), (7.0, 0.0)  # true alpha 1, measured 2.5, commanded 7
    coef, trim = read(table, Truth(), z, measured, R)
    assert float(coef) == pytest.approx(0.25) and np.allclose(trim, [2.5, 0.5, 1.0])
    coef, _ = read(dataclasses.replace(table, column="alpha_command"), Truth(), z, measured, R)
    assert float(coef) == pytest.approx(0.7)
    coef, trim = read(dataclasses.replace(table, column="mach", trim=None), Truth(), z, measured, R)
    assert float(coef) == pytest.approx(0.3) and trim is None


@pytest.mark.parametrize("name", sorted(LAWS))
def test_the_law_in_the_deviations_of_the_trim_it_reads_flies_as_a_loop_trimmed_there(name):
    """A table whose every knot is the alpha* = 10 deg trim, on the loop trimmed at alpha* = 0 and
    started at 10 deg, is the loop trimmed at 10 deg: alpha shifted by 10 deg, the fin by its trim
    (no limiter or lag, which act on the loop's own deviations)."""
    with jax.enable_x64(True):
        T, N = 0.005, 400
        p0, p10 = missile(0.0, 3.0), missile(10.0, 3.0)
        law = jdsmc.laws.get(name)
        params = LAWS[name] or law.params()
        m10 = discretize(p10, T)
        c10 = law.prepare(params, m10)
        trim = jnp.array([10.0, float(p10.trim.q - p0.trim.q), float(p10.trim.delta - p0.trim.delta)])
        table = CoefTable(x=jnp.array([-1.0, 1.0]), coef=jax.tree.map(lambda c: jnp.stack([c, c]), c10), column="alpha",
                          trim=jnp.stack([trim, trim]))
        ref = step_command(N, T, amplitude=2.0, filtered=True)
        d = 0.3 * jnp.sin(jnp.arange(N, dtype=float) * (3.0 * T))
        there = rollout(law, loop_params(law, params, m10, p10), jnp.zeros(2), ref.r, ref.rd, d, None)
        here = rollout(law, loop_params(law, params, m10, p0, coef=table), trim[:2], ref.r + 10.0, ref.rd, d, None)
        assert float(jnp.max(jnp.abs(there.alpha))) > 1.0  # it moved
        np.testing.assert_allclose(here.alpha - 10.0, there.alpha, atol=1e-9)
        np.testing.assert_allclose(here.omega - trim[1], there.omega, atol=1e-9)
        np.testing.assert_allclose(here.u - trim[2], there.u, atol=1e-9)


def test_the_paper_gains_track_the_15_deg_step_better_with_a_model_scheduled_on_alpha():
    with jax.enable_x64(True):
        scn = jdsmc.load_scenario("missile").replace(horizon=1.0, steady_start=0.5)
        mc = lambda s: jdsmc.monte_carlo(s.key(), s, n_seeds=4).per_seed["iae"]  # noqa: E731
        fixed = mc(scn)
        alpha = mc(scn.replace(plant=scn.plant.replace(design_model="alpha")))
        command = mc(scn.replace(plant=scn.plant.replace(design_model="alpha_command")))
        # the paper's gains track the 15 deg step better with the model of where they fly (docs/missile.md)
        assert np.mean(alpha[:, 2]) < 0.5 * np.mean(fixed[:, 2]) and np.mean(command[:, 2]) < 0.5 * np.mean(fixed[:, 2])
        assert not np.allclose(alpha, command)


def test_gradient_through_the_alpha_table_matches_finite_differences():
    with jax.enable_x64(True):
        scn = jdsmc.load_scenario("missile-alpha").replace(horizon=1.0, steady_start=0.5)
        law = scn.law.replace(switching="tanh")
        exp = experiment(scn).replace(uncertain=False)
        r, rd = exp.r[2], exp.rd[2]  # the 15 deg step: it crosses six knots

        @jax.jit
        def iae(v):
            lp = seed_loop(exp, law, dataclasses.replace(scn.params, c1=v[0], g=v[1]), jax.random.PRNGKey(0))
            return jnp.sum(jnp.abs(rollout(law, lp, exp.x0, r, rd, jnp.zeros_like(r), None).e)) * scn.T

        v = jnp.array([5.0, 0.9])
        g = jax.grad(iae)(v)
        h = 1e-5
        for i in range(2):
            e = jnp.zeros(2).at[i].set(h)
            fd = (iae(v + e) - iae(v - e)) / (2 * h)
            assert float(g[i]) == pytest.approx(float(fd), rel=1e-4, abs=1e-9)


def test_what_a_scheduled_model_refuses(tmp_path, capsys):
    scn = jdsmc.load_scenario("missile-alpha")
    sched = fixed_schedule(scn.law, scn.params, [10.0, 12.0], scn.T)
    with pytest.raises(ConfigError, match="design_model"):
        seed_loop(experiment(scn), scn.law, sched, scn.key())
    with pytest.raises(ConfigError, match="one of fixed, alpha, alpha_command"):
        missile(design_model="alfa")
    out = tmp_path / "o"
    assert main(["envelope", "--scenario", "missile-alpha", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "design_model" in err[0], err
    assert not out.exists()
    assert main(["export", "--scenario", "missile-alpha", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C form" in err[0], err
    assert not out.exists()
    path = tmp_path / "typo.toml"
    from importlib import resources

    path.write_text(resources.files("jdsmc").joinpath("scenarios/missile-alpha.toml").read_text().replace('design_model = "alpha"', 'design_model = "alfa"'))
    assert main(["simulate", "--scenario", str(path), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "design_model" in err[0] and "alpha_command" in err[0], err


def test_the_alpha_mach_table_is_the_trim_grid_and_is_read_bilinearly_at_alpha_and_the_truths_mach():
    """design_model = "alpha_mach": every (alpha*, M) knot is the short period of the trim there (a
    cell beyond the fin limit holds the trim nearest in alpha at its Mach); the table is read
    bilinearly at the measured alpha and the truth's Mach, clamped at the ends; at Mach 3 held it
    flies as the alpha table (1e-9 in float64)."""
    from jdsmc.plants.missile._plant import MODEL_MACH_STEP

    with jax.enable_x64(True):
        plant = missile(design_model="alpha_mach")
        knots = plant.model_schedule()
        K, K2 = len(knots.values), len(knots.values2)
        assert (knots.column, knots.column2) == ("alpha", "mach") and K == 17 and np.all(np.diff(knots.values2) == MODEL_MACH_STEP)
        for i, j in ((8, 6), (0, 14), (16, 0), (15, 0)):  # (0 deg, M 3), (-20 deg, M 5), (20 deg, M 1.5) and (17.5 deg, M 1.5): beyond the fin
            p, (da, _, dd) = knots.plants[i * K2 + j], knots.trims[i * K2 + j]
            a, M = float(knots.values[i]), float(knots.values2[j])
            try:
                want = ms.trim(a, M, ms.H_FT)
            except ConfigError:  # the trim nearest in alpha at this Mach
                want = ms.trim(15.0 * np.sign(a), M, ms.H_FT)
                assert abs(a) > 15.0 and M < 2.6
            assert float(p.trim.alpha) == pytest.approx(float(want.alpha)) and float(p.trim.mach) == M and da == float(want.alpha)
            assert dd == pytest.approx(float(want.delta), abs=1e-9)
            A, B = ms.short_period(want)
            np.testing.assert_allclose(p.linearization()[0], A, rtol=1e-12)
        table = CoefTable(x=jnp.array([0.0, 10.0]), coef=jnp.array([[0.0, 1.0], [2.0, 5.0]]), column="alpha", x2=jnp.array([2.0, 4.0]),
                          column2="mach", trim=jnp.zeros((2, 2, 3)))

        class Truth:
            def observe(self, z):
                return {"mach": z[2]}

        for (alpha, mach), want in (((2.5, 3.0), 0.75 * 0.5 + 0.25 * 3.5), ((-1.0, 1.0), 0.0), ((30.0, 9.0), 5.0), ((10.0, 3.5), 4.25)):
            coef, _ = read(table, Truth(), (0.0, 0.0, mach), (alpha, 0.0), (0.0, 0.0))
            assert float(coef) == pytest.approx(want)
        a = jdsmc.load_scenario("missile-alpha").replace(horizon=1.0)
        b = a.replace(plant=a.plant.replace(design_model="alpha_mach"))
        from tuning.objective import evaluate_cost, problem

        seeds = np.arange(3)
        np.testing.assert_allclose(evaluate_cost(problem(b), b.params, b.key(), seeds)[1], evaluate_cost(problem(a), a.params, a.key(), seeds)[1], rtol=1e-9)
