"""A schedule flown along a vehicle's own flight (issue 32): the coasting missile, its controller's
gains and design model read from a table at the truth's measured Mach inside the run
(jdsmc.sim), against the coefficients prepared exactly at that Mach at every step."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jdsmc
from jdsmc import monte_carlo
from jdsmc.analysis import experiment, flies, glide_monte_carlo, glide_path, glide_trajectories, seed_loop
from jdsmc.common import ConfigError
from jdsmc.plants import discretize
from jdsmc.plants.missile._aero import FT, PSF_TO_PA
from jdsmc.sim import (
    Carry,
    GainSchedule,
    LoopParams,
    StepInputs,
    closed_loop_step,
    flight_coef,
    rollout,
    schedule_params,
)


def _schedule(scn) -> GainSchedule:
    """A schedule that changes c1, q and g by 2x across the coast's Q (knots at Mach 2.3 and 4)."""
    law, T = scn.law, scn.T
    lo = law.to_unconstrained(law.params(c1=4.0, c2=1.0, q=4.0, eps=1.0, g=0.05), T)
    hi = law.to_unconstrained(law.params(c1=8.0, c2=1.0, q=8.0, eps=1.0, g=0.10), T)
    h = float(scn.plant.trim.h) * FT / 1000
    Q = [scn.plant.flown_at(h, m).Q for m in (2.3, 4.0)]
    return GainSchedule(log_q=jnp.log(jnp.asarray(Q)), z=jnp.stack([lo, hi]))


def _exact(scn, law, sched):
    """``coef_at(M)``: the schedule at the Q of Mach M on the short period there (alpha* = 0: the
    trim is delta* = 0, q* = 0 at every Mach), prepared exactly."""
    base = scn.plant.flown_at(float(scn.plant.trim.h) * FT / 1000, 3.0).plant
    P = base.vehicle.P

    def coef_at(M):
        plant = base.replace(trim=dataclasses.replace(base.trim, mach=M))
        return law.prepare(schedule_params(law, sched, 0.7 * P * M**2 * PSF_TO_PA, scn.T), discretize(plant, scn.T))

    return coef_at


def test_the_table_is_exact_at_its_knots_and_close_between_them():
    scn = jdsmc.load_scenario("missile-flight")
    law, sched = scn.law, _schedule(scn)
    exp = experiment(scn)
    table = flight_coef(exp.flight, law, sched, scn.T)
    coef_at = _exact(scn, law, sched)
    assert exp.flight.column == "mach" and float(exp.flight.x[0]) == 1.5 and float(exp.flight.x[-1]) == 5.0
    for M in (2.0, 3.0, 4.0):  # knots: the table holds the exact coefficients
        for a, b in zip(jax.tree.leaves(table.at(jnp.asarray(M))), jax.tree.leaves(coef_at(jnp.asarray(M))), strict=True):
            np.testing.assert_allclose(a, b, rtol=2e-5, atol=1e-7)
    for M in (2.34, 3.05, 3.97):  # between knots: piecewise linear against the exact preparation
        for a, b in zip(jax.tree.leaves(table.at(jnp.asarray(M))), jax.tree.leaves(coef_at(jnp.asarray(M))), strict=True):
            np.testing.assert_allclose(a, b, rtol=2e-3, atol=1e-6)  # measured 1.3e-3 at worst


def test_the_flight_reads_the_table_at_the_truth_mach_as_an_exact_reading_would():
    """The coast from Mach 4 (15 s, a 10 deg step, no disturbance, the nominal missile): the loop
    with the table against a scan that prepares the coefficients exactly at the truth's Mach at
    every step."""
    with jax.enable_x64(True):
        scn = jdsmc.load_scenario("missile-flight").replace(horizon=15.0)
        law, sched = scn.law, _schedule(scn)
        exp = experiment(scn).replace(uncertain=False)
        c = scn.command_labels.index("step10")
        r, rd = exp.r[c], exp.rd[c]
        d = jnp.zeros_like(r)
        lp = seed_loop(exp, law, sched, jax.random.PRNGKey(0))
        tab = rollout(law, lp, exp.x0, r, rd, d, None)

        coef_at = _exact(scn, law, sched)
        truth = lp.plant
        z0 = truth.initial((exp.x0[0], exp.x0[1]))
        zero = jnp.zeros((), r.dtype)
        carry0 = Carry(z=z0, ctrl=law.init(coef_at(truth.observe(z0)["mach"]), (r[0], rd[0])), R_prev=(r[0], rd[0]), u_prev=zero,
                       diverged=jnp.zeros((), bool), delay=())

        def step(carry, xs):
            at = LoopParams(coef=coef_at(truth.observe(carry.z)["mach"]), plant=truth, actuator=lp.actuator, T=lp.T, div_limit=lp.div_limit)
            return closed_loop_step(law, at, carry, StepInputs(R=(xs[0], xs[1]), d=xs[2], noise=None))

        _, out = jax.lax.scan(step, carry0, (r, rd, d))
        mach = np.asarray(tab.columns["mach"])
        assert mach[0] == 4.0 and 2.85 < mach[-1] < 3.0  # 4 -> 2.91: across 11 of the table's knots
        assert not bool(tab.diverged)
        np.testing.assert_allclose(tab.alpha, out.alpha, atol=5e-3)  # measured 2.7e-3 deg
        np.testing.assert_allclose(tab.u, out.u, atol=2e-2)
        # and the schedule matters: fixed gains (its value at Mach 4) on the fixed model fly otherwise
        fixed = rollout(law, seed_loop(exp, law, law.from_unconstrained(sched.z[1], scn.T), jax.random.PRNGKey(0)), exp.x0, r, rd, d, None)
        assert np.max(np.abs(np.asarray(fixed.u) - np.asarray(tab.u))) > 0.1


def test_fixed_gains_fly_as_the_ordinary_monte_carlo():
    scn = jdsmc.load_scenario("missile-flight").replace(horizon=2.0, steady_start=1.0)
    assert flies(scn) and not flies(jdsmc.load_scenario("missile"))
    g = glide_monte_carlo(scn.key(), scn, None, 3)
    mc = monte_carlo(scn.key(), scn, None, 3)
    for i, lab in enumerate(mc.commands):
        assert np.mean(g.metrics["iae"][:, i]) == pytest.approx(mc.summary[lab]["metrics"]["iae"]["mean"], rel=1e-6)
    path = glide_path(scn)
    assert path.M[0] == 4.0 and np.all(np.diff(path.M) < 0) and np.all(path.h == path.h[0])
    K_a = scn.plant.vehicle.K_a  # the open-loop coast in closed form: 1/M(t) = 1/M0 - K_a C_x t
    np.testing.assert_allclose(path.M, 1 / (1 / 4.0 - K_a * -0.3 * path.t), rtol=1e-4)
    traj, _ = glide_trajectories(scn.key(), scn, _schedule(scn), 0)
    assert traj.columns["mach"].shape == (len(mc.commands), scn.N)


def test_gradient_through_the_table_matches_finite_differences():
    with jax.enable_x64(True):
        scn = jdsmc.load_scenario("missile-flight").replace(horizon=2.0, steady_start=1.0)
        law = scn.law.replace(switching="tanh")
        sched = _schedule(scn)
        exp = experiment(scn).replace(uncertain=False)
        r, rd = exp.r[1], exp.rd[1]

        @jax.jit  # one compile for the gradient's primal and one for the six differences
        def iae(z):
            lp = seed_loop(exp, law, dataclasses.replace(sched, z=z), jax.random.PRNGKey(0))
            return jnp.sum(jnp.abs(rollout(law, lp, exp.x0, r, rd, jnp.zeros_like(r), None).e)) * scn.T

        g = jax.grad(iae)(sched.z)
        h = 1e-5
        for i, j in ((1, 0), (1, 4), (0, 0)):
            e = jnp.zeros_like(sched.z).at[i, j].set(h)
            fd = (iae(sched.z + e) - iae(sched.z - e)) / (2 * h)
            assert float(g[i, j]) == pytest.approx(float(fd), rel=1e-4, abs=1e-9)


def test_a_schedule_needs_a_flight():
    held = jdsmc.load_scenario("missile").replace(horizon=0.3, steady_start=0.15)
    with pytest.raises(ConfigError, match="has none"):
        seed_loop(experiment(held), held.law, _schedule(jdsmc.load_scenario("missile-flight")), held.key())
    with pytest.raises(ConfigError, match="does not fly by itself"):
        glide_monte_carlo(held.key(), held, None, 2)
    scn = jdsmc.load_scenario("missile-flight")
    with pytest.raises(ConfigError, match="uncertainty_scale"):
        glide_monte_carlo(scn.key(), scn, None, 2, uncertainty_scale=2.0)
    at5 = scn.replace(plant=scn.plant.replace(trim=dataclasses.replace(scn.plant.trim, alpha=jnp.asarray(5.0))))
    assert at5.plant.flight() is None  # a coast at alpha* = 5 deg: its trim moves with Mach, no table to read


@pytest.mark.slow
def test_the_design_gap_judges_a_schedule_along_the_flight():
    """design_gap with a schedule: its row on the held-Mach missile (read at the design point's Q)
    and along the coast (the table), and every candidate's margins at Mach numbers of the coast."""
    from tuning.gap import design_gap, flight_cell, flight_margins, gap_markdown

    def small(name, horizon):
        s = jdsmc.load_scenario(name)
        t = dataclasses.replace(s.tuning, train_seeds=2, heldout_seeds=3, restarts=1, design_fraction=0.0)
        return s.replace(horizon=horizon, steady_start=horizon / 2, tuning=t)

    nl, li, fl = small("missile", 0.4), small("missile-linear", 0.4), small("missile-flight", 0.8)
    sched = _schedule(fl)
    res = design_gap(nl.key(), nl, li, ("improved",), steps=2, long_scenario=fl, schedules={"improved": (nl.law, sched)},
                     margin_mach=(4.0, 3.0))
    row = res["rows"]["improved/schedule"]
    assert row["tuned_on"] == "schedule" and row["schedule"]["law"] == "improved"
    assert row["nonlinear_long"] == flight_cell(nl.key(), fl, nl.law, sched)
    assert set(res["rows"]) == {"paper", "improved/linear", "improved/nonlinear", "improved/schedule"}
    for r in res["rows"].values():
        assert r["margins_flight"]["mach"] == [4.0, 3.0] and len(r["margins_flight"]["disk_alpha"]) == 2
    # at the design point (Mach 3) the schedule on its scheduled model is the fixed design loop of its gains there
    assert row["margins_flight"]["disk_alpha"][1] == pytest.approx(
        flight_margins(fl, nl.law, nl.law.params(**row["params"]), (3.0,))["disk_alpha"][0], rel=1e-4)
    md = gap_markdown(res)
    assert "improved/schedule | schedule |" in md and "Peak commanded fin" in md and "min disk margin" in md


def test_jdsmc_glide_flies_a_tuned_schedule_along_the_coast(tmp_path, capsys):
    """jdsmc glide --scenario <a coast> --from gains.json: the paper's gains, the file's fixed gains
    and its schedule, each a row of glide.json, with a figure per command."""
    import json
    from importlib import resources

    from jdsmc.cli import main
    from jdsmc.config import gains_header
    from jdsmc.sim import schedule_json

    text = resources.files("jdsmc.scenarios").joinpath("missile-flight.toml").read_text()
    toml = tmp_path / "coast.toml"
    toml.write_text(text.replace("horizon = 30.0", "horizon = 1.0").replace("steady_start = 20.0", "steady_start = 0.5"))
    scn = jdsmc.load_scenario(toml)
    sched = _schedule(scn)
    fixed = scn.law.params(c1=6.0, c2=1.0, q=6.0, eps=1.0, g=0.07)
    (tmp_path / "gains.json").write_text(json.dumps({**gains_header(scn, scn.law, fixed), "schedule": schedule_json(scn.law, sched, scn.T)}))
    out = tmp_path / "coast"
    assert main(["glide", "--scenario", str(toml), "--from", str(tmp_path / "gains.json"), "--seeds", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "flight (the truth's own; a schedule read at its measured Mach)" in printed and "M 4 -> 3.9" in printed
    res = json.loads((out / "glide.json").read_text())
    assert set(res["rows"]) == {"paper", "fixed", "schedule"} and res["q_noise"] is None
    assert res["rows"]["schedule"]["schedule"]["variable"] == "log_Q" and res["path"]["mach"][0] == 4.0
    assert res["rows"]["fixed"]["params"]["c1"] == 6.0
    assert sorted(p.name for p in out.glob("glide_*.png")) == [f"glide_{c}.png" for c in sorted(scn.command_labels)]
