"""Readiness over the envelope (docs/readiness.md): each point's verdicts counted again from a plain
Monte Carlo of the scenario flown there and bounded by scipy, the Bonferroni level, each seed's own
flight condition (drawn in the box, independent of the batch) flown as that point's scenario, the
paired margins against one plant at a time, and the CLI's report, maps and exact replays."""

from __future__ import annotations

import json
import math
import tomllib

import jax
import numpy as np
import pytest
import scipy.stats as st
from interrupts import ctrl_c_once
from scenarios import scenario_toml

from jdsmc.analysis import (
    dispersed_metrics,
    dispersed_points,
    experiment,
    monte_carlo,
    paired_margins,
    sampled_margins,
    scenario_at,
)
from jdsmc.cli import main
from jdsmc.common import ConfigError, Interrupted, seeds_needed
from jdsmc.config import exceedance, parse_scenario
from jdsmc.plants import discretize, flight_points
from tuning.readiness_envelope import envelope_readiness, point_confidence

ENVELOPE = {"h_km": [30.0, 45.0], "mach": [5.0, 8.0], "grid": [2, 1], "heldout_points": 1}
N = 24


def _toml(envelope=ENVELOPE) -> str:
    tables = {"disturbance.slow": {"bias": 0.5}, "disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3, "cmd": 0.2},
              "actuator": {"limit": 20.0}}
    if envelope is not None:
        tables["envelope"] = envelope
    text = scenario_toml(name="tiny-envelope", horizon=0.5, tables=tables, gains={"c1": 5.0, "c2": 1.0, "q": 2.0, "eps": 1.0, "g": 0.9})
    return text.replace("= False\n", "= false\n")


def _scn(envelope=ENVELOPE):
    return parse_scenario(tomllib.loads(_toml(envelope)), name="tiny-envelope")


@pytest.fixture(scope="module")
def judged():
    scn = _scn()
    return scn, envelope_readiness(scn.key(), scn, point_seeds=N, dispersed_seeds=N)


def test_each_point_is_the_scenario_flown_there_counted_again_and_bounded_by_scipy(judged):
    scn, rep = judged
    assert [p.kind for p in rep.points] == ["grid", "grid", "heldout"] and rep.adjustment == "bonferroni"
    c = rep.point_confidence
    assert c == pytest.approx(1 - 0.05 / 3) and rep.point_seeds_needed == seeds_needed(0.01, c)
    for p in rep.points:
        at, Q = scenario_at(scn, p.h_km, p.mach)
        cond = scn.plant.flown_at(p.h_km, p.mach)
        assert Q == p.Q == pytest.approx(cond.Q)
        np.testing.assert_array_equal(np.asarray(at.model().G), np.asarray(discretize(cond.plant, scn.T).G))  # the scheduled model
        mc = monte_carlo(scn.key(), at, None, N, start=scn.tuning.heldout_start)
        for r, v in zip(rep.requirements, p.report.candidate("scenario").verdicts, strict=True):
            if r.metric in ("disk_alpha", "disk_gain_db", "disk_phase_deg", "gain_margin", "phase_margin"):
                continue
            k = int(np.sum(exceedance(r, mc.per_seed, mc.diverged, None, scn.command_labels, horizon=scn.horizon) > 0))
            assert v.violations == k and v.n == N, (p.at(), r.name)
            hi = 1.0 if k == N else st.beta.ppf(c, k + 1, N - k)
            assert v.upper == pytest.approx(hi, rel=1e-6) and v.passes == (v.upper < 0.01)
        # a point with too few seeds for its claim can never pass
        assert not p.report.candidate("scenario").passes


def test_the_fixed_design_point_keeps_the_scenarios_model():
    scn = _scn({**ENVELOPE, "scheduled_model": False})
    at, _ = scenario_at(scn, 40.0, 7.0)
    np.testing.assert_array_equal(np.asarray(at.model().G), np.asarray(scn.model().G))
    assert not np.array_equal(np.asarray(discretize(at.plant, scn.T).G), np.asarray(scn.model().G))  # the truth moved, the model did not


def test_bonferroni_makes_the_joint_claim():
    """Passing at every one of K points at 1 - (1 - c) / K: a point whose true probability is the
    allowed one passes with probability at most (1 - c) / K, so some false claim among K at most 1 - c."""
    for K in (1, 3, 14, 100):
        cp = point_confidence(0.95, K)
        n = seeds_needed(0.01, cp)
        assert n == math.ceil(math.log(1 - cp) / math.log(1 - 0.01))
        assert (1 - 0.01) ** n <= (1 - 0.95) / K * (1 + 1e-12)  # the chance that a point at p = allowed shows no violation
    with pytest.raises(ConfigError, match="confidence"):
        point_confidence(1.0, 3)


def test_each_seed_draws_its_own_flight_condition_in_the_box_whatever_the_batch():
    scn = _scn()
    h, m = dispersed_points(scn.envelope, scn.key(), np.arange(2000))
    assert h.min() >= 30.0 and h.max() <= 45.0 and m.min() >= 5.0 and m.max() <= 8.0
    assert st.kstest((h - 30.0) / 15.0, "uniform").pvalue > 1e-3 and st.kstest((m - 5.0) / 3.0, "uniform").pvalue > 1e-3
    assert abs(np.corrcoef(h, m)[0, 1]) < 0.1
    h2, m2 = dispersed_points(scn.envelope, scn.key(), np.arange(1500, 1510))
    np.testing.assert_array_equal(h2, h[1500:1510])
    np.testing.assert_array_equal(m2, m[1500:1510])
    from jdsmc.config import load_scenario

    alpha = load_scenario("missile-envelope-alpha").envelope
    pts = dispersed_points(alpha, scn.key(), np.arange(50))
    assert len(pts) == 3 and alpha.alpha_deg[0] <= pts[2].min() and pts[2].max() <= alpha.alpha_deg[1]


def test_a_dispersed_seed_flies_its_point_as_that_points_scenario():
    scn = _scn()
    seeds = np.arange(100, 108, dtype=np.uint32)
    where = dispersed_points(scn.envelope, scn.key(), seeds)
    fp = flight_points(scn.plant, *where)
    exp = experiment(scn)
    plants, Q = fp.arrays(exp.r.dtype)
    mets, div = dispersed_metrics(exp, scn.law, scn.params, plants, Q, scn.key(), jax.numpy.asarray(seeds), jax.numpy.arange(8), scheduled=True)
    for j in (0, 5):
        at, _ = scenario_at(scn, where[0][j], where[1][j])
        mc = monte_carlo(scn.key(), at, None, 1, start=int(seeds[j]))
        for k in ("iae", "max_u", "tv_u_per_s"):
            np.testing.assert_allclose(np.asarray(mets[k])[j], mc.per_seed[k][0], rtol=2e-5, err_msg=k)
        assert not np.any(np.asarray(div)[j])


def test_paired_margins_equal_one_plant_at_a_time():
    scn = _scn()
    fp = flight_points(scn.plant, [31.0, 38.0, 44.0], [5.5, 6.5, 7.9])
    plants = jax.tree.map(np.asarray, fp.plants)
    G = np.stack([np.asarray(discretize(jax.tree.map(lambda a, i=i: a[i], plants), scn.T).G) for i in range(3)])
    F = np.stack([np.asarray(discretize(jax.tree.map(lambda a, i=i: a[i], plants), scn.T).F) for i in range(3)])
    c1 = (3.0, 5.0, 8.0)  # a controller of its own per plant: its model and its gains
    params = scn.params.replace(c1=np.array(c1), **{k: np.full(3, v) for k, v in scn.law.as_dict(scn.params).items() if k != "c1"})
    got = paired_margins(scn.law, params, G, F, scn.T, plants, 0.02)
    for i in range(3):
        one = jax.tree.map(lambda a, i=i: a[i : i + 1], plants)
        model = discretize(jax.tree.map(lambda a, i=i: a[i], plants), scn.T)
        ref = sampled_margins(scn.law, scn.params.replace(c1=c1[i]), model, one, 0.02)
        for k in ("stable", "disk_alpha", "gain_db_upper", "gain_db_lower", "phase_deg"):
            np.testing.assert_allclose(got[k][i], ref[k][0], rtol=1e-9, err_msg=k)
    assert np.ptp(got["disk_alpha"]) > 0  # three controllers, three different loops


def test_cli_reports_maps_and_replays_the_worst_point_bit_for_bit(tmp_path, capsys):
    path = tmp_path / "tiny-envelope.toml"
    path.write_text(_toml())
    out = tmp_path / "rd"
    assert main(["readiness", "--scenario", str(path), "--seeds", "12", "--point-seeds", "12", "--dispersed-seeds", "12", "--no-paper",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "over the envelope, scenario:" in printed and "the envelope as a distribution, scenario:" in printed
    assert "12 seeds per point cannot make it even with no violation: it needs" in printed
    d = json.loads((out / "readiness.json").read_text())
    assert {"rows", "n_seeds"} <= set(d)  # the design point's report, as before
    e = d["envelope"]
    assert {"points", "dispersed", "point_confidence", "adjustment", "every_point", "replay"} <= set(e)
    assert len(e["points"]) == 3 and e["dispersed"]["n_seeds"] == 12 and e["every_point"] == {"scenario": False}
    assert (out / "readiness_envelope_scenario.png").stat().st_size > 20_000
    assert "# Over the envelope" in (out / "readiness.md").read_text()
    # the worst seed at the worst point of the elevator reserve, replayed by simulate --at
    line = e["replay"]["scenario"]["points"]["elevator reserve"].split()
    at = line[line.index("--at") + 1]
    seed = line[line.index("--seed") + 1]
    p = next(p for p in e["points"] if p["at"] == at)
    rp = tmp_path / "replay"
    assert main(["simulate", "--scenario", str(path), "--at", at, "--seed", seed, "--sampled", "--out", str(rp)]) == 0
    m = json.loads((rp / "metrics.json").read_text())["metrics"]
    assert max(c["max_u"] for c in m.values()) == p["rows"]["scenario"]["elevator reserve"]["worst_value"]


def test_bad_envelope_options_are_one_line(tmp_path, capsys):
    flat = tmp_path / "flat.toml"
    flat.write_text(_toml(None))
    assert main(["readiness", "--scenario", str(flat), "--envelope", "points", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "has no [envelope] table" in err and len(err.strip().splitlines()) == 1
    assert main(["simulate", "--scenario", str(flat), "--at", "30", "--out", str(tmp_path / "y")]) == 2
    assert "give H_KM,MACH" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="no \\[envelope\\]"):
        envelope_readiness(_scn(None).key(), _scn(None))


def test_an_interrupt_keeps_the_finished_points(monkeypatch):
    import tuning.readiness_envelope as tre

    calls = [0]
    real = tre.readiness

    def second_interrupts(*a, **k):
        calls[0] += 1
        if calls[0] == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(tre, "readiness", second_interrupts)
    scn = _scn()
    with pytest.raises(Interrupted, match="after 1 of 3 point") as err:
        envelope_readiness(scn.key(), scn, point_seeds=8, claims=("points",))
    assert len(err.value.partial["points"]) == 1 and err.value.partial["points"][0]["kind"] == "grid"


def test_a_flat_schedule_is_judged_as_its_fixed_gains(judged):
    """A GainSchedule is read at each point's (each seed's) Q, in the runs and in the margins: one
    whose knots all hold the fixed gains gets their verdicts."""
    from jdsmc.sim import fixed_schedule, log_q_knots
    from tuning.envelope import q_range

    scn, rep = judged
    sched = fixed_schedule(scn.law, scn.params, log_q_knots(*q_range(scn.envelope, scn.plant), 3), scn.T)
    got = envelope_readiness(scn.key(), scn, {"scenario": sched}, point_seeds=N, dispersed_seeds=N)
    pairs = [(a.report.candidate("scenario").verdicts, b.report.candidate("scenario").verdicts) for a, b in zip(rep.points, got.points, strict=True)]
    pairs.append((rep.dispersed.candidates[0].verdicts, got.dispersed.candidates[0].verdicts))
    for want, have in pairs:
        for v, w in zip(want, have, strict=True):
            assert (v.violations, v.worst_seed) == (w.violations, w.worst_seed), v.requirement
            assert w.worst_value == pytest.approx(v.worst_value, rel=1e-4, abs=1e-6), v.requirement
    assert got.dispersed.candidates[0].params == ()  # a schedule has no one set of gains


def test_the_chance_term_over_the_envelope_is_the_points_mean_and_descends():
    """``[tuning] w_chance`` in an envelope tune: the smoothed violation rate averaged over the
    operating points (each point's as a plain tune of the scenario flown there computes it), with a
    finite, non-zero gradient in the schedule's knots."""
    import jax.numpy as jnp

    from jdsmc.plants import flight_points
    from jdsmc.sim import fixed_schedule, log_q_knots
    from tuning.envelope import envelope_loss, q_range
    from tuning.objective import objective, seed_costs
    from tuning.params import tuning_bounds

    text = _toml().replace("[envelope]", "[tuning]\nw_chance = 1.0\nchance_width = 1.0\n\n[envelope]")
    scn = parse_scenario(tomllib.loads(text), name="tiny-envelope")
    h, m = np.array([31.0, 44.0]), np.array([5.5, 7.5])
    upper = tuning_bounds(scn.law, scn.tuning.g_max)
    log_q = log_q_knots(*q_range(scn.envelope, scn.plant), 2)
    z = jnp.asarray(fixed_schedule(scn.law, scn.params, log_q, scn.T, upper).z).reshape(-1)
    obj, seeds = objective(scn, 2 * 4), jnp.arange(4, dtype=jnp.uint32)
    loss = envelope_loss(scn.T, flight_points(scn.plant, h, m), log_q, True, 0.0, upper)
    _, terms = loss(z, scn.law, experiment(scn), obj, scn.key(), seeds)
    keys = jax.vmap(jax.random.fold_in, (None, 0))(scn.key(), seeds)
    per_point = [float(seed_costs(experiment(at), obj, scn.law, at.params, keys)[1]["chance"]) for at in (scenario_at(scn, a, b)[0] for a, b in zip(h, m, strict=True))]
    assert 0.01 < np.mean(per_point) < 0.99  # a term that is neither 0 nor 1 here
    np.testing.assert_allclose(float(terms["chance"]), np.mean(per_point), rtol=1e-4)
    g = jax.grad(lambda z: loss(z, scn.law, experiment(scn), obj, scn.key(), seeds)[1]["chance"])(z)
    assert np.all(np.isfinite(g)) and np.any(np.abs(g) > 1e-6)


@pytest.mark.parametrize("name", ["missile-envelope", "winged-cone"])
def test_a_schedule_from_file_on_a_vehicle_is_read_at_its_design_points_q(name, tmp_path):
    """``--from`` a gains.json holding a schedule in Q, on a vehicle (was an AttributeError: the
    vehicles had no ``Q``): read at the design point's Q, the Q its own flight condition has."""
    from jdsmc.cli.overrides import scenario_from_args
    from jdsmc.config import gains_header, load_scenario
    from jdsmc.sim import fixed_schedule, schedule_json

    scn = load_scenario(name)
    h, m = scn.plant.ENVELOPE
    cond = scn.plant.flown_at(0.5 * sum(h), 0.5 * sum(m))
    assert cond.plant.Q == pytest.approx(cond.Q, rel=1e-6)
    sched = fixed_schedule(scn.law, scn.params.replace(c1=4.0), np.log([5e4, 5e5]), scn.T)
    f = tmp_path / "gains.json"
    f.write_text(json.dumps({**gains_header(scn, scn.law, scn.params), "schedule": schedule_json(scn.law, sched, scn.T)}))

    class Args:
        scenario, law, params, from_file, switching, width, observer_input = name, None, None, str(f), None, None, None

    got = scenario_from_args(Args())
    assert float(got.params.c1) == pytest.approx(4.0, rel=1e-5)


def test_ctrl_c_in_the_dispersed_claim_keeps_its_finished_seeds_and_resume_runs_the_rest(tmp_path, monkeypatch, capsys):
    """Ctrl-C after the first chunk of the envelope-as-a-distribution claim (16 of 48 seeds in --chunk 16):
    the resume runs its seeds 16 .. 47 only (counted) and writes the uninterrupted run's readiness.json."""
    import tuning.readiness_envelope as tre

    path = tmp_path / "tiny-envelope.toml"
    path.write_text(_toml())
    args = ["readiness", "--scenario", str(path), "--seeds", "8", "--envelope", "dispersed", "--dispersed-seeds", "48", "--chunk", "16", "--no-paper"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main([*args, "--out", str(whole)]) == 0
    real, calls, ctrl_c = tre.map_chunks, [], ctrl_c_once()  # one Ctrl-C, in the first run's first chunk

    def map_chunks(fn, items, chunk, *, progress=None, **kw):
        calls.append((int(items[0]), len(items)))

        return real(fn, items, chunk, progress=ctrl_c(progress), **kw)

    monkeypatch.setattr(tre, "map_chunks", map_chunks)
    assert main([*args, "--out", str(cut)]) == 130
    err = capsys.readouterr().err
    assert "its first 16 of 48 seeds kept" in err and "continue with: jdsmc readiness" in err, err
    calls.clear()
    assert main([*args, "--out", str(cut), "--resume"]) == 0
    assert calls == [(16, 32)]  # the kept seeds are not run again, nor the design point
    a, b = (json.loads((d / "readiness.json").read_text()) for d in (whole, cut))
    for d in (a, b):
        d.pop("wall_s"), d["envelope"].pop("wall_s")
    assert a == b and a["envelope"]["dispersed"]["n_seeds"] == 48
    assert not (cut / "readiness_checkpoint_seeds.npz").exists()


def test_ctrl_c_keeps_the_finished_units_and_resume_gives_the_whole_run(tmp_path, monkeypatch, capsys):
    """Ctrl-C in the second point: the design point and the first point are in the checkpoint; the
    printed ``--resume`` judges only what is left (counted), and its readiness.json is the
    uninterrupted run's; a resume with other settings, or with nothing to resume, is one line."""
    import tuning.readiness_envelope as tre

    path = tmp_path / "tiny-envelope.toml"
    path.write_text(_toml())
    args = ["readiness", "--scenario", str(path), "--seeds", "8", "--point-seeds", "8", "--dispersed-seeds", "8", "--no-paper"]
    whole = tmp_path / "whole"
    assert main([*args, "--out", str(whole)]) == 0
    assert not (whole / "readiness_checkpoint.json").exists()
    real, calls = tre.readiness, []

    def counted(*a, **k):
        calls.append(1)
        if len(calls) == 2 and not getattr(counted, "resuming", False):
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(tre, "readiness", counted)
    out = tmp_path / "cut"
    assert main([*args, "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "continue with: jdsmc readiness" in err and "--resume" in err
    units = json.loads((out / "readiness_checkpoint.json").read_text())["units"]
    assert set(units) == {"design/scenario", "point/0"}
    assert main([*args, "--out", str(out), "--resume", "--point-seeds", "9"]) == 2
    assert "other settings (point_seeds)" in capsys.readouterr().err
    calls.clear()
    counted.resuming = True
    assert main([*args, "--out", str(out), "--resume"]) == 0
    assert len(calls) == 2  # points 1 and 2: point 0 and the design point were kept
    a, b = (json.loads((d / "readiness.json").read_text()) for d in (whole, out))
    for d in (a, b):
        d.pop("wall_s"), d["envelope"].pop("wall_s")
    assert a == b
    assert not (out / "readiness_checkpoint.json").exists()
    assert main([*args, "--out", str(out), "--resume"]) == 2
    assert "nothing of a readiness run was interrupted there" in capsys.readouterr().err


def test_the_missiles_points_built_at_once_are_its_points_one_at_a_time():
    """``flown_at_many`` (thousands of dispersed trims in a second) against :meth:`flown_at` point by
    point: every leaf, Q and V equal, with and without an alpha* axis; a point outside the fits is
    flown_at's own refusal."""
    from jdsmc.config import load_scenario
    from jdsmc.plants import flown_at

    for name in ("missile-envelope", "missile-envelope-alpha"):
        scn = load_scenario(name)
        where = dispersed_points(scn.envelope, scn.key(), np.arange(24))
        fp = flight_points(scn.plant, *where, at_once=True)
        conds = [flown_at(scn.plant, *(float(c[i]) for c in where)) for i in range(24)]
        ref = jax.tree.map(lambda *leaves: np.stack([np.asarray(v, float) for v in leaves]), *[c.plant for c in conds])
        assert jax.tree.structure(fp.plants) == jax.tree.structure(ref)
        # float32 (the default): the same numbers; float64: batched float64 operations may round the
        # trim's last bit otherwise (measured: 1 ulp)
        exact = jax.numpy.result_type(float) == jax.numpy.float32
        same = np.testing.assert_array_equal if exact else (lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14))
        for a, b in zip(jax.tree.leaves(fp.plants), jax.tree.leaves(ref), strict=True):
            same(a, b)
        same(fp.Q, [c.Q for c in conds])
        same(fp.V, [c.V for c in conds])
    with pytest.raises(ConfigError, match="plant.mach = 6: outside"):
        flight_points(scn.plant, [5.0, 5.0], [3.0, 6.0], at_once=True)
    # and in float32, the precision every run uses: bit for bit
    import os
    import subprocess
    import sys

    code = """
import jax, numpy as np
from jdsmc.config import load_scenario
from jdsmc.plants import flight_points, flown_at
from jdsmc.analysis import dispersed_points
scn = load_scenario("missile-envelope")
where = dispersed_points(scn.envelope, scn.key(), np.arange(24))
fp = flight_points(scn.plant, *where, at_once=True)
conds = [flown_at(scn.plant, *(float(c[i]) for c in where)) for i in range(24)]
ref = jax.tree.map(lambda *l: np.stack([np.asarray(v, float) for v in l]), *[c.plant for c in conds])
assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(fp.plants), jax.tree.leaves(ref), strict=True))
assert np.array_equal(fp.Q, [c.Q for c in conds]) and np.array_equal(fp.V, [c.V for c in conds])
print("same")
"""
    env = {**os.environ, "JAX_ENABLE_X64": "0"}
    got = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert got.stdout.strip() == "same", got.stderr[-2000:]
