"""Readiness along the flight (docs/readiness.md): each segment's metrics against NumPy windows of the
full trajectories, the segments' verdicts against the whole flight's, and the CLI's report and resume."""

from __future__ import annotations

import json
import sys
import tomllib

import jax
import numpy as np
import pytest
from interrupts import ctrl_c_once
from scenarios import scenario_toml

from jdsmc.analysis import glide_monte_carlo, glide_trajectories, segment_runs
from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.config import exceedance, load_scenario, parse_scenario
from jdsmc.sim import segment_starts
from tuning.readiness import readiness
from tuning.readiness_flight import PER_SEGMENT, flight_readiness


def _req(name, metric, bound=None) -> str:
    return f'\n[[requirements]]\nname = "{name}"\nmetric = "{metric}"\n' + ("" if bound is None else f"bound = {bound}\n")


REQS = (_req("no divergence", "divergence") + _req("step overshoot", "overshoot", 10.0) + _req("elevator", "peak_u", 6.0)
        + _req("rate", "peak_rate", 400.0) + _req("chattering", "tv_u_per_s", 60.0) + _req("tracking", "steady_rms_error", 0.3)
        + _req("disk", "disk_gain_db", 6.0))


def _toml(horizon=0.6) -> str:
    tables = {"glide": {"start": [45.0, 8.0], "end": [30.0, 5.0]}, "disturbance.slow": {"bias": 0.5}, "disturbance.white": {"sigma": 0.1},
              "uncertainty": {"cma": 0.3, "cmd": 0.2}, "actuator": {"limit": 20.0}}
    return scenario_toml(name="tiny-glide", horizon=horizon, steady_start=0.4, commands=("sine", "step"), tables=tables) + REQS


def _windows(scn, K, seeds, start):
    """Each seed's segment metrics from its full trajectories, in NumPy (S, C, K)."""
    cuts, T = segment_starts(scn.N, K), scn.T
    steady = np.arange(scn.N) * T >= scn.steady_start - 0.5 * T
    out = {m: np.zeros((seeds, len(scn.command_labels), K)) for m in ("max_u", "max_rate", "tv_u_per_s", "rms_e_steady")}
    for i in range(seeds):
        tr, _ = glide_trajectories(scn.key(), scn, seed=start + i, nominal=False)
        for c in range(len(scn.command_labels)):
            u, e = np.asarray(tr.u[c], float), np.asarray(tr.e[c], float)
            du = np.abs(np.diff(u, prepend=u[0]))
            for j, (a, b) in enumerate(zip(cuts[:-1], cuts[1:], strict=True)):
                out["max_u"][i, c, j] = np.abs(u[a:b]).max()
                out["max_rate"][i, c, j] = du[a:b].max() / T
                out["tv_u_per_s"][i, c, j] = du[a:b].sum() / ((b - a) * T)
                m = steady[a:b]
                out["rms_e_steady"][i, c, j] = np.sqrt(np.mean(e[a:b][m] ** 2)) if m.any() else np.nan
    return out


@pytest.mark.parametrize("which", ["glide", "missile-flight"])
def test_each_segments_metrics_are_numpy_windows_of_the_seeds_full_trajectories(which):
    """The in-scan segment sums (one scan with the whole run's metrics) against NumPy over each seed's
    stored trajectories, cut at ``ceil(j N / K)``; the whole run's metrics are glide_monte_carlo's."""
    if which == "glide":
        scn = parse_scenario(tomllib.loads(_toml()))
    else:  # the missile's own coast, cut short
        scn = load_scenario("missile-flight").replace(horizon=0.6, steady_start=0.4)
    K, S, start = 3, 3, 7
    runs = segment_runs(scn.key(), scn, seeds=S, segments=K, start=start, chunk=S)
    ref = _windows(scn, K, S, start)
    # two compiled programs round differently; a run whose elevator grows past 50 deg (the missile's
    # step15 seed here reaches 195 deg) amplifies that rounding, so it is held to 1e-6 and the rest to 1e-9
    calm = ref["max_u"].max(axis=2) < 50.0
    assert calm.mean() >= 0.75
    for m, v in ref.items():
        np.testing.assert_allclose(runs.segments[m][calm], v[calm], rtol=1e-9, atol=1e-12, err_msg=m)
        np.testing.assert_allclose(runs.segments[m], v, rtol=1e-6, atol=1e-12, err_msg=m)
    assert np.isnan(runs.segments["rms_e_steady"][:, :, 0]).all() and np.isfinite(runs.segments["rms_e_steady"][:, :, 2]).all()
    np.testing.assert_allclose(runs.t, segment_starts(scn.N, K) * scn.T)
    whole = glide_monte_carlo(scn.key(), scn, seeds=S, start=start, chunk=S)
    for m, v in whole.metrics.items():
        np.testing.assert_allclose(runs.metrics[m], v, rtol=1e-12, atol=1e-12, err_msg=m)
    np.testing.assert_array_equal(runs.diverged, whole.diverged)


def test_a_peak_is_violated_over_the_flight_exactly_where_some_segment_violates_it():
    """Per seed: the whole flight violates a peak or divergence requirement iff one of its segments
    does (the segments cover the run); the verdicts' counts are those seeds'."""
    scn = parse_scenario(tomllib.loads(_toml()))
    K, n = 3, 24
    rep = flight_readiness(scn.key(), scn, segments=K, n_seeds=n, start=0, chunk=24)
    runs = segment_runs(scn.key(), scn, seeds=n, segments=K, start=0, chunk=24)
    labels = scn.command_labels
    for r in scn.requirements:
        if r.metric not in ("peak_u", "peak_rate", "divergence"):
            continue
        whole = exceedance(r, runs.metrics, runs.diverged, None, labels) > 0
        segs = [exceedance(r, {k: v[:, :, j] for k, v in runs.segments.items()}, runs.segments["diverged"][:, :, j], None, labels) > 0
                for j in range(K)]
        np.testing.assert_array_equal(whole, np.any(segs, axis=0), err_msg=r.name)
        assert rep.candidate("scenario").verdicts[[v.requirement for v in rep.whole[0].verdicts].index(r.name)].violations == whole.sum()
        for j in range(K):
            assert next(v for v in rep.segments[j].candidates[0].verdicts if v.requirement == r.name).violations == segs[j].sum()
    # the step response is the whole flight's, the margins the design point's; the steady window is in the last segment only
    assert all("step overshoot" not in s.requirements and "disk" not in s.requirements for s in rep.segments)
    assert ["tracking" in s.requirements for s in rep.segments] == [False, False, True]
    assert rep.design_point_only == ("disk",) and set(PER_SEGMENT) >= {scn.requirements[i].metric for i in (0, 2, 3, 4, 5)}


def test_on_the_missiles_own_flight_the_whole_flight_is_the_design_points_report():
    """missile-flight's truth coasts in every run: the flight's whole-run verdicts are the design
    point's (the same runs, the same seeds), requirement by requirement, margins aside."""
    scn = load_scenario("missile-flight").replace(horizon=1.0, steady_start=0.6)
    flight = flight_readiness(scn.key(), scn, segments=2, n_seeds=12, chunk=12)
    design = readiness(scn.key(), scn, n_seeds=12, chunk=12)
    got = {v.requirement: v.to_json() for v in flight.whole[0].verdicts}
    want = {v.requirement: v.to_json() for v in design.candidates[0].verdicts if v.requirement in got}
    assert got == want and set(want) == {r.name for r in scn.requirements} - set(flight.design_point_only)


def test_the_cli_judges_the_flight_by_segment_and_resumes_it_after_ctrl_c(tmp_path, monkeypatch, capsys):
    """``jdsmc readiness`` on a glide: readiness.json's ``flight`` (whole flight and 2 segments), the
    printed line, the markdown section; Ctrl-C in the flight keeps the design point (its resume runs
    the flight only, counted) and the resumed report is the uninterrupted one; --segments on a plant
    that does not move is one line before anything runs."""
    import tuning.readiness_flight as trf

    path = tmp_path / "tiny-glide.toml"
    path.write_text(_toml())
    args = ["readiness", "--scenario", str(path), "--seeds", "16", "--envelope", "off", "--segments", "2", "--no-paper"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main([*args, "--out", str(whole)]) == 0
    printed = capsys.readouterr().out
    assert "along the flight, scenario:" in printed and "segments pass" in printed
    data = json.loads((whole / "readiness.json").read_text())
    fl = data["flight"]
    assert fl["flight"] == "glide" and len(fl["segments"]) == 2 and fl["segments"][1]["t"] == [0.3, 0.6]
    assert fl["segments"][0]["mach"][0] == pytest.approx(8.0) and fl["design_point_only"] == ["disk"]
    assert set(fl["rows"]["scenario"]) == set(data["rows"]["scenario"]) - {"disk"}
    assert "# Along the flight: tiny-glide" in (whole / "readiness.md").read_text()

    real, calls, ctrl_c = trf.segment_runs, [], ctrl_c_once()

    def counted(key, scn, params, n, *, progress=None, **kw):
        calls.append(n)
        return real(key, scn, params, n, progress=ctrl_c(progress), **kw)

    monkeypatch.setattr(trf, "segment_runs", counted)
    tr = sys.modules["tuning.readiness"]  # the module (tuning.readiness is also the function's name)
    design_calls = []
    real_mc = tr.monte_carlo
    monkeypatch.setattr(tr, "monte_carlo", lambda *a, **k: design_calls.append(1) or real_mc(*a, **k))
    assert main([*args, "--chunk", "8", "--out", str(cut)]) == 130
    assert "continue with: jdsmc readiness" in capsys.readouterr().err
    calls.clear(), design_calls.clear()
    assert main([*args, "--chunk", "8", "--out", str(cut), "--resume"]) == 0
    assert calls == [16] and design_calls == []  # the design point is kept; the flight runs again whole
    a, b = (json.loads((d / "readiness.json").read_text()) for d in (whole, cut))
    for d in (a, b):
        d.pop("wall_s"), d["flight"].pop("wall_s")
    assert a == b
    assert main([*args[:-3], "--segments", "0", "--no-paper", "--out", str(tmp_path / "off")]) == 0
    assert "flight" not in json.loads((tmp_path / "off" / "readiness.json").read_text())
    assert main(["readiness", "--scenario", "robust", "--segments", "2", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "--segments" in err and "flies one flight condition" in err and not (tmp_path / "bad" / "readiness.json").exists()
    with pytest.raises(ConfigError, match="segments"):
        segment_runs(jax.random.key(0), parse_scenario(tomllib.loads(_toml())), seeds=1, segments=10_000)
