"""The envelope over the trim alpha* (issue 32): operating points (h, M, alpha*) of a plant that
declares ``ALPHA_AXIS`` (the missile), each the missile re-trimmed at its own alpha*, mapped and
tuned over all three axes; plants without one refuse the axis in one line."""

import dataclasses
import json

import jax
import numpy as np
import pytest

import jdsmc
from jdsmc.analysis import envelope_grid, envelope_monte_carlo, heldout_points, training_points
from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.config import parse_scenario
from jdsmc.plants import flight_points
from jdsmc.plants.missile._plant import missile

FT_KM = 0.3048e-3
GAINS = {"c1": 5.0, "c2": 1.0, "q": 2.0, "eps": 1.0, "g": 0.95}


def _short(name="missile-envelope-alpha"):
    return jdsmc.load_scenario(name).replace(horizon=0.3, steady_start=0.15)


def test_the_grid_over_alpha_is_the_product_of_the_three_axes_alpha_fastest():
    h, M, a = envelope_grid((3.0, 9.0), (2.0, 4.0), (2, 3, 2), (-5.0, 5.0))
    assert h.size == M.size == a.size == 12
    assert list(a[:4]) == [-5.0, 5.0, -5.0, 5.0] and list(M[:4]) == [2.0, 2.0, 3.0, 3.0] and list(h[:6]) == [3.0] * 6
    grid = {(x, y, z) for x, y, z in zip(h, M, a, strict=True)}
    assert grid == {(x, y, z) for x in (3.0, 9.0) for y in (2.0, 3.0, 4.0) for z in (-5.0, 5.0)}
    assert [v.size for v in envelope_grid((3.0, 9.0), (2.0, 4.0), (2, 3))] == [6, 6]  # no alpha*: two arrays, as before
    with pytest.raises(ConfigError, match=r"envelope grid = \[2, 3\]: give three integers >= 1 \(points in h, M and alpha\*\)"):
        envelope_grid((3.0, 9.0), (2.0, 4.0), (2, 3), (-5.0, 5.0))
    with pytest.raises(ConfigError, match=r"envelope alpha_deg = \[5, -5\]: give \[min, max\]"):
        envelope_grid((3.0, 9.0), (2.0, 4.0), (2, 3, 2), (5.0, -5.0))


def test_an_operating_point_at_alpha_is_the_missile_trimmed_there():
    """flight_points(plant, h, M, alpha) is missile(alpha, M, h) at each point, whatever the plant's
    own alpha*; Q and V do not depend on alpha* (Q = 0.7 P M^2)."""
    plant = missile(0.0, 3.0, 20000.0)
    h = np.array([3.048, 9.144, 6.0])
    M = np.array([2.0, 3.5, 4.0])
    a = np.array([-5.0, 7.5, 12.0])
    fp = flight_points(plant, h, M, a)
    assert list(fp.alpha) == list(a)
    for i in range(3):
        ref = missile(float(a[i]), float(M[i]), h[i] / FT_KM)
        got = jax.tree.map(lambda v, i=i: v[i], fp.plants)
        for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(ref), strict=True):
            assert float(x) == pytest.approx(float(y), rel=1e-12, abs=1e-15)
        assert float(got.trim.delta) != 0.0  # off alpha* = 0 the trim needs fin
    at_own = flight_points(plant, h, M)
    assert fp.Q == pytest.approx(at_own.Q, rel=1e-12) and fp.V == pytest.approx(at_own.V, rel=1e-12)
    assert at_own.alpha is None


def test_the_envelope_over_alpha_equals_each_alpha_flown_as_its_own_envelope():
    """Point (h, M, alpha*) of the one vmapped run is the envelope of the scenario whose plant is
    trimmed at that alpha* (``alpha_trim_deg``), flown at (h, M): the third axis adds nothing but the
    trim; the scheduled model at each point is that trim's short period."""
    scn = _short()
    h, M, a = np.array([3.048, 9.144]), np.array([2.2, 3.6]), np.array([-4.0, 5.0])
    res = envelope_monte_carlo(scn.key(), scn, None, h, M, 2, alpha_deg=a)
    assert list(res["alpha_deg"]) == [-4.0, 5.0] and "alpha_deg" in res.to_json()
    for i in range(2):
        at = scn.replace(plant=missile(float(a[i]), 3.0, 20000.0))
        one = envelope_monte_carlo(scn.key(), at, None, h[i:i + 1], M[i:i + 1], 2)
        for k in ("iae", "tv_u_per_s", "max_u", "frac_saturated"):
            assert res[k][i] == pytest.approx(one[k][0], rel=1e-9), k
    plain = envelope_monte_carlo(scn.key(), scn, None, h, M, 2)
    assert plain.alpha_deg is None and "alpha_deg" not in plain and "alpha_deg" not in plain.to_json()  # no axis: the JSON as before
    assert not np.allclose(res["iae"], plain["iae"])  # alpha* = -4 and 5 fly differently from alpha* = 0


def test_heldout_points_over_alpha_lie_inside_the_box_and_never_on_the_grid():
    env = _short().envelope
    h, M, a = heldout_points(env)
    assert h.size == env.heldout_points == 12
    assert np.all((a >= -5.0) & (a <= 5.0)) and np.all((M >= 2.0) & (M <= 4.0)) and np.all((h >= 3.048) & (h <= 9.144))
    grid = np.stack(training_points(env), 1)
    assert grid.shape == (18, 3)
    assert not any(np.all(np.isclose(grid, p), axis=1).any() for p in np.stack([h, M, a], 1))
    assert len(set(np.round(a, 6))) == 12  # drawn, not a copy of the grid's three values


def test_the_scenario_refuses_an_alpha_axis_it_cannot_fly_in_one_line():
    base = {"plant": {"kind": "missile"}, "gains": GAINS}
    box = {"h_km": [3.048, 9.144], "mach": [2.0, 4.0]}
    with pytest.raises(ConfigError, match=r"envelope.grid = \[2, 3\]: give three counts, \[points in h, points in M, points in alpha\*\]"):
        parse_scenario({**base, "envelope": {**box, "alpha_deg": [-5.0, 5.0], "grid": [2, 3]}}, name="x")
    with pytest.raises(ConfigError, match=r"envelope.grid = \[2, 3, 3\]: give \[points in h, points in M\] \(no alpha_deg is given\)"):
        parse_scenario({**base, "envelope": {**box, "grid": [2, 3, 3]}}, name="x")
    with pytest.raises(ConfigError, match="plant kind 'pitch' has no trim angle of attack to choose"):
        parse_scenario({"gains": GAINS, "envelope": {"alpha_deg": [-5.0, 5.0], "grid": [2, 2, 2]}}, name="x")
    with pytest.raises(ConfigError, match=r"alpha_deg = \[-5.0, 25.0\] leaves the missile model: .*25"):
        parse_scenario({**base, "envelope": {**box, "alpha_deg": [-5.0, 25.0], "grid": [2, 2, 2]}}, name="x")
    # 20 deg at Mach 1.5 needs more fin than the 30 deg limit: a corner of the box, named
    with pytest.raises(ConfigError, match=r"leaves the missile model: .*fin"):
        parse_scenario({**base, "envelope": {"h_km": [3.048, 9.144], "mach": [1.5, 2.0], "alpha_deg": [0.0, 20.0], "grid": [2, 2, 2]}},
                       name="x")
    pitch = parse_scenario({"gains": GAINS}, name="p")
    with pytest.raises(ConfigError, match="plant kind 'pitch' has no trim angle of attack"):
        envelope_monte_carlo(pitch.key(), pitch, None, [30.0], [6.0], 1, alpha_deg=[2.0])
    scn = _short()
    with pytest.raises(ConfigError, match="h_km has 2 points, alpha_deg 1; give one alpha\\* per point"):
        envelope_monte_carlo(scn.key(), scn, None, [3.0, 4.0], [2.0, 3.0], 1, alpha_deg=[2.0])


def test_cli_envelope_over_alpha_maps_one_row_per_alpha(tmp_path, capsys):
    out = tmp_path / "e"
    argv = ["envelope", "--scenario", "missile", "--alpha=-5,5", "--alpha-grid", "2", "--grid", "2", "--seeds", "1", "--out", str(out)]
    assert main(argv) == 0
    res = json.loads((out / "envelope.json").read_text())
    assert res["alpha_deg"] == [-5.0, 5.0] * 4 and len(res["margins"]["disk_alpha"]) == 8 and all(np.isfinite(res["iae"]))
    printed = capsys.readouterr().out
    assert "8 points" in printed and "alpha* " in printed
    from PIL import Image

    w, hgt = Image.open(out / "envelope.png").size
    w2, h2 = Image.open(out / "margins.png").size
    assert hgt > 1.6 * 340 and h2 > 1.6 * 340  # two rows of maps (3.4 in tall each, at the figures' dpi >= 100)
    assert main(["envelope", "--scenario", "robust", "--alpha=-5,5", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plant kind 'pitch' has no trim angle of attack" in err[0] and not (tmp_path / "x").exists()


@pytest.mark.slow
def test_the_envelope_tuner_trains_and_judges_over_alpha():
    """The envelope tuner on missile-envelope-alpha (a few steps): fixed gains and a schedule whose
    knots span the box's Q, its training points at the grid's alpha*, judged on held-out points
    whose alpha* (and the worst one's) the report and its table name; every candidate is finite.
    (The missile's envelope tune without the axis is this one with one alpha* less: the tuner is
    the pitch plant's, tests/test_envelope_tune.py.)"""
    from tuning.envelope import envelope_report, envelope_table, q_range, tune_envelope

    scn = _short()
    scn = scn.replace(tuning=dataclasses.replace(scn.tuning, restarts=1, train_seeds=1, heldout_seeds=2),
                      envelope=dataclasses.replace(scn.envelope, grid=(1, 2, 2), heldout_points=2, knots=2))
    res = tune_envelope(scn.key(0), scn, steps=2)
    assert list(res.training.alpha) == [-5.0, 5.0, -5.0, 5.0]
    lo, hi = q_range(scn.envelope, scn.plant)
    assert np.exp(np.asarray(res.schedule.log_q)) == pytest.approx([lo, hi], rel=1e-9)
    assert lo == pytest.approx(flight_points(scn.plant, [9.144], [2.0]).Q[0], rel=1e-12)
    rep = envelope_report(scn.key(0), scn, {"fixed": res.fixed, "schedule": res.schedule})
    assert set(rep.rows) == {"fixed/scheduled_model", "fixed/fixed_model", "schedule/scheduled_model", "schedule/fixed_model"}
    assert all(np.isfinite(r.cost) for r in rep.rows.values())
    pts = rep.to_json()["points"]
    assert len(pts["alpha_deg"]) == 2 and all(-5.0 <= a <= 5.0 for a in pts["alpha_deg"])
    worst = rep.rows["fixed/scheduled_model"].worst_point
    assert worst.alpha_deg in pts["alpha_deg"]
    table = envelope_table(json.loads(json.dumps(rep.to_json())))
    assert "alpha*" in table.splitlines()[0] and f"{worst.alpha_deg:.1f}" in table
