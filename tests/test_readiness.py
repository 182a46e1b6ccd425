"""The flight-readiness report (docs/readiness.md): exact binomial bounds against scipy, the step-response
metrics on constructed trajectories, verdicts that cannot pass silently, the worst seed replayed bit
for bit, the chance term's gradient, and bad requirements as one line."""

from __future__ import annotations

import json
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats as st
from interrupts import ctrl_c_once
from scenarios import scenario_toml, tuning_toml

import jdsmc
from jdsmc.cli import main
from jdsmc.common import ConfigError, Interrupted, clopper_pearson, seeds_needed, upper_bound
from jdsmc.config import parse_scenario
from tuning.readiness import _drivers, readiness


def _req(name, metric, bound=None, commands=None, weight=None) -> str:
    s = f'\n[[requirements]]\nname = "{name}"\nmetric = "{metric}"\n'
    s += "" if bound is None else f"bound = {bound}\n"
    s += "" if commands is None else "commands = [" + ", ".join(f'"{c}"' for c in commands) + "]\n"
    return s + ("" if weight is None else f"weight = {weight}\n")


REQS = (_req("no divergence", "divergence") + _req("step overshoot", "overshoot", 10.0, ["step"]) + _req("fin", "peak_u", 8.0)
        + _req("chattering", "tv_u_per_s", 100.0) + _req("disk", "disk_gain_db", 6.0))


def _tiny(tmp_path, reqs: str = REQS, **tuning) -> str:
    p = tmp_path / "tiny.toml"
    p.write_text(tuning_toml(horizon=0.4, **tuning) + reqs)
    return str(p)


@pytest.mark.parametrize("n", [1, 10, 299, 1000])
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_clopper_pearson_against_scipy_beta(n, confidence):
    k = np.unique(np.array([0, 1, min(3, n), n // 2, n - 1, n]).clip(0, n))
    lo, hi = clopper_pearson(k, np.full_like(k, n), confidence)
    up = upper_bound(k, np.full_like(k, n), confidence)
    a = 1 - confidence
    ref_lo = np.where(k == 0, 0.0, st.beta.ppf(a / 2, np.maximum(k, 1), n - k + 1))
    ref_hi = np.where(k == n, 1.0, st.beta.ppf(1 - a / 2, k + 1, np.maximum(n - k, 1)))
    ref_up = np.where(k == n, 1.0, st.beta.ppf(confidence, k + 1, np.maximum(n - k, 1)))
    np.testing.assert_allclose(lo, ref_lo, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(hi, ref_hi, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(up, ref_up, rtol=1e-9, atol=1e-14)
    assert np.all(lo <= k / n) and np.all(k / n <= hi)


def test_sample_size_rule():
    assert seeds_needed(0.01, 0.95) == 299  # ln(0.05) / ln(0.99) = 298.07
    assert upper_bound(0, 299) < 0.01 <= upper_bound(0, 298)
    assert seeds_needed(0.05, 0.95) == 59 and seeds_needed(0.001, 0.99) == 4603
    with pytest.raises(ConfigError, match="strictly between 0 and 1"):
        seeds_needed(1.0, 0.95)
    # a confidence so low that the rule rounds to no seed at all (issue 50: 1e-300 divided by zero): one seed,
    # and the claim it makes holds (its exact bound is below the allowed probability)
    for c in (1e-300, 1e-15, 1e-3):
        n = seeds_needed(0.01, c)
        assert n >= 1 and upper_bound(0, n, c) < 0.01


def test_step_metrics_on_a_constructed_trajectory():
    """Known overshoot (20 %), settling time (2 % band of the net change), steady error, peaks; the
    in-scan accumulator (monte_carlo's path) gives the same values."""
    from jdsmc.sim import StepInputs, StepOutput, Trajectory, running_metrics, trajectory_metrics

    N, T = 600, 0.01
    k = np.arange(N)
    alpha = np.where(k < 100, 1.2 * k / 99, np.where(k < 300, 1.1, 1.01))  # peak 1.2 at k = 99, inside 2 % from k = 300
    alpha[0] = 0.0
    r = np.ones(N)
    u = np.zeros(N)
    u[400] = 5.0  # one pulse: peak 5, rate 500 deg/s, TV 10
    z = np.zeros(N)
    tr = Trajectory(*(jnp.asarray(v) for v in (k * T, r, z, z, alpha, z, u, u, z, z, z, r - alpha)), diverged=jnp.asarray(False))
    m = {n: float(v) for n, v in trajectory_metrics(tr, T, steady_start=4.0).items()}
    assert m["overshoot_pct"] == pytest.approx(20.0, rel=1e-12)
    assert m["t_settle_final"] == pytest.approx(3.0, rel=1e-12)
    assert m["rms_e_steady"] == pytest.approx(0.01, rel=1e-9)
    assert (m["max_u"], m["max_rate"], m["tv_u_per_s"]) == pytest.approx((5.0, 500.0, 10.0 / (N * T)), rel=1e-12)
    acc0, update, finish = running_metrics(N, T, steady_start=4.0)

    def step(acc, i):
        out = StepOutput(tr.alpha[i], tr.omega[i], tr.u[i], tr.u[i], tr.s[i], tr.dhat[i], tr.theta[i], tr.e[i], jnp.asarray(False))
        return update(acc, i, out, StepInputs((tr.r[i], tr.rd[i]), tr.d[i], None)), None

    acc, _ = jax.lax.scan(step, acc0(jnp.float64, tr.r[-1]), jnp.arange(N))
    run = {n: float(v) for n, v in finish(acc).items()}
    for name in ("overshoot_pct", "t_settle_final", "max_rate", "rms_e_steady", "max_u"):
        assert run[name] == pytest.approx(m[name], rel=1e-12), name
    # a command with no net change has no step response: NaN (and a requirement on it is refused at load)
    flat = tr._replace(r=jnp.zeros(N), alpha=jnp.zeros(N))
    assert np.isnan(float(trajectory_metrics(flat, T)["overshoot_pct"]))


def test_a_requirement_that_cannot_be_met_fails(tmp_path):
    """Eight seeds cannot show P < 1 % even with no violation (upper bound 1 - 0.05^(1/8)); a bound no
    run meets is 8/8; neither passes, and the report says so."""
    reqs = _req("loose", "peak_u", 1e6) + _req("impossible", "peak_u", 0.0)
    scn = jdsmc.load_scenario(_tiny(tmp_path, reqs))
    rep = readiness(scn.key(), scn, n_seeds=8)
    loose, impossible = rep.candidates[0].verdicts
    assert (loose.violations, loose.passes) == (0, False) and loose.upper == pytest.approx(1 - 0.05 ** (1 / 8), rel=1e-12)
    assert (impossible.violations, impossible.upper, impossible.passes) == (8, 1.0, False)
    assert rep.seeds_needed == 299 and not rep.candidates[0].passes
    from tuning.readiness_page import readiness_markdown

    assert "cannot show it even with no violation" in readiness_markdown(rep)


def test_cli_report_and_exact_replay_of_the_worst_seed(tmp_path, capsys):
    """readiness.json has docs/design.md's keys; the worst seed of a requirement, replayed by
    ``simulate --seed N --sampled``, gives its metric bit for bit."""
    scn_path = _tiny(tmp_path)
    out = tmp_path / "rd"
    assert main(["readiness", "--scenario", scn_path, "--seeds", "12", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "readiness of scenario:" in printed and "requirements pass" in printed
    d = json.loads((out / "readiness.json").read_text())
    assert {"confidence", "allowed", "n_seeds", "rows", "requirements"} <= set(d) and d["n_seeds"] == 12
    cell = d["rows"]["scenario"]["fin"]
    assert {"violations", "n", "p_hat", "ci", "upper", "passes", "worst_seed"} <= set(cell)
    assert set(d["requirements"]["step overshoot"]) >= {"metric", "bound", "commands"} and d["requirements"]["step overshoot"]["commands"] == ["step"]
    assert (out / "readiness.md").read_text().startswith("# Flight readiness")
    assert (out / "readiness.png").stat().st_size > 10_000
    for req, metric in (("fin", "max_u"), ("chattering", "tv_u_per_s"), ("step overshoot", "overshoot_pct")):
        seed = d["rows"]["scenario"][req]["worst_seed"]
        rp = tmp_path / f"replay-{req.replace(' ', '_')}"
        assert main(["simulate", "--scenario", scn_path, "--seed", str(seed), "--sampled", "--out", str(rp)]) == 0
        m = json.loads((rp / "metrics.json").read_text())["metrics"]
        cmds = d["requirements"][req]["commands"] or list(m)
        assert max(m[c][metric] for c in cmds) == d["rows"]["scenario"][req]["worst_value"], req


def test_plan_prints_the_seeds_a_claim_needs(capsys):
    assert main(["readiness", "--plan"]) == 0
    out = capsys.readouterr().out
    assert "299 seeds with no violation" in out and "473 seeds with at most 1 violation" in out and "628 seeds with at most 2" in out


def test_drivers_rank_the_factor_that_decides():
    rng = np.random.default_rng(0)
    f = {"cma": rng.uniform(0.7, 1.3, 400), "cmd": rng.uniform(0.8, 1.2, 400)}
    violated = f["cmd"] > np.quantile(f["cmd"], 0.75)  # decided by cmd alone: its top quartile
    top = _drivers(violated, f, 4)[0]
    assert top.factor == "cmd" and top.rates[0] == 0.0 and top.rates[-1] == 1.0 and top.spread == 1.0
    assert all(d.spread == 0 and max(d.rates) == 0 for d in _drivers(np.zeros(400, bool), f, 4))


def test_interrupted_readiness_keeps_the_finished_candidates(tmp_path):
    from jdsmc.common import LANES

    scn = jdsmc.load_scenario(_tiny(tmp_path))
    calls = [0]

    def progress(*_):
        calls[0] += 1
        if calls[0] >= 2:
            raise KeyboardInterrupt

    cands = {"a": scn.params, "b": scn.params}
    with pytest.raises(Interrupted) as err:
        readiness(scn.key(), scn, cands, n_seeds=LANES, chunk=LANES, progress=progress)
    assert set(err.value.partial["finished"]) == {"a"} and err.value.partial["interrupted_in"] == "b"
    assert "()" not in str(err.value)
    # Ctrl-C after a candidate's Monte Carlo (in its plants' margins) keeps the finished ones too (issue 50: nothing was kept)
    import sys

    tr = sys.modules["tuning.readiness"]  # the module (tuning.readiness is also the function's name)
    real, seen = tr._plant_margins, [0]

    def margins_then_ctrl_c(*a, **k):
        seen[0] += 1
        if seen[0] >= 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    try:
        tr._plant_margins = margins_then_ctrl_c
        with pytest.raises(Interrupted, match=r"in candidate 'b' \(Ctrl-C\); 1 candidate\(s\) finished") as err:
            readiness(scn.key(), scn, cands, n_seeds=LANES, chunk=LANES)
    finally:
        tr._plant_margins = real
    assert set(err.value.partial["finished"]) == {"a"}


def test_chance_term_gradient_against_finite_differences(tmp_path):
    """The smoothed probability of violation, differentiated through the scan (float64)."""
    import dataclasses

    from jdsmc.analysis import experiment
    from tuning.objective import batch_cost, objective
    from tuning.params import from_unconstrained, to_unconstrained

    scn = jdsmc.load_scenario(_tiny(tmp_path))
    scn = scn.replace(tuning=dataclasses.replace(scn.tuning, w_chance=1.0, w_track=0.0, w_chat=0.0, w_limit=0.0))
    exp, obj = experiment(scn), objective(scn, 2).replace(aggregate="mean", tail=None)
    assert obj.terms[0].chance.names == ("step overshoot", "fin", "chattering")  # divergence and the margins cannot enter
    law = scn.law.replace(switching="tanh", width=0.05)
    seeds = jnp.arange(2, dtype=jnp.uint32)
    f = lambda z: batch_cost(exp, obj, law, from_unconstrained(z, scn.T, 1.0), jax.random.key(0), seeds)[0]  # noqa: E731
    z = to_unconstrained(jdsmc.PAPER_IMPROVED, scn.T, 1.0)
    assert 0.0 < float(f(z)) < 3.0
    g = jax.grad(f)(z)
    h = 1e-6
    fd = np.array([(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(z.shape[0])])
    np.testing.assert_allclose(np.asarray(g), fd, rtol=1e-5, atol=1e-9)
    assert np.abs(np.asarray(g)).max() > 1e-4  # not trivially flat


@pytest.mark.parametrize(("reqs", "match"), [
    (_req("a", "overshot", 10.0), "must be one of"),
    (_req("a", "peak_u") + "bound = nan\n", "must be finite"),
    (_req("a", "peak_u", 10.0, ["stpe"]), "'stpe' is not a command of this scenario"),
    (_req("a", "peak_u"), "bound is missing"),
    (_req("a", "peak_u", 1.0) + _req("a", "peak_u", 2.0), "is used twice"),
    (_req("a", "disk_alpha", 0.5, ["step"]), "remove commands"),
    (_req("a", "divergence", 3.0), "bound 0"),
    (_req("a", "overshoot", -1.0), "overshoot is never negative, so every run would violate it"),
    ('\n[[requirements]]\nmetric = "peak_u"\nbound = 1.0\n', "name is missing"),
    (_req("a", "peak_u", 1.0) + "boundd = 2.0\n", "did you mean 'bound'"),
])
def test_bad_requirements_are_one_line(tmp_path, capsys, reqs, match):
    p = _tiny(tmp_path, reqs)
    rc = main(["readiness", "--scenario", p, "--seeds", "2", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and match in err[0], (rc, err)


def test_chance_without_a_smooth_requirement_and_step_metric_on_a_flat_command_are_refused():
    with pytest.raises(ConfigError, match="none of the scenario's requirements"):
        from tuning.objective import objective

        scn = parse_scenario(tomllib.loads(tuning_toml(w_chance=1.0) + _req("d", "divergence")))
        objective(scn)
    text = scenario_toml(commands=("step",)).replace("T = 0.005", "T = 0.005\nx0 = [1.0, 0.0]") + _req("o", "overshoot", 10.0)  # 1 deg to 1 deg
    with pytest.raises(ConfigError, match="no net change"):
        parse_scenario(tomllib.loads(text))


def test_sampled_margins_equal_the_per_plant_analysis():
    """The batched margins of many sampled plants (one controller) against jdsmc.analysis'
    one-loop analysis: the disk margin to 1e-9, the interpolated classical margins to 0.01 dB / 0.05 deg."""
    from jdsmc.analysis import linearize, sampled_margins, stability_margins
    from jdsmc.sim import sample_plant

    scn = jdsmc.load_scenario("robust")
    plants = jax.vmap(lambda k: sample_plant(k, scn.plant, scn.uncertainty))(jax.random.split(jax.random.key(3), 4))
    stable = []
    for lag in (None, 0.02):
        out = sampled_margins(scn.law, scn.params, scn.model(), plants, lag)
        stable += list(out["stable"])
        for i in range(4):
            p = jax.tree.map(lambda v, i=i: v[i], plants)
            m = stability_margins(linearize(scn.law, scn.params, scn.model(), p, lag_tau=lag))
            assert bool(out["stable"][i]) == m.stable
            assert out["disk_alpha"][i] == pytest.approx(m.disk_alpha, rel=1e-9)
            if not m.stable:  # a 20 ms lag destabilises some of the paper's loops: no classical margins
                assert all(np.isnan(out[k][i]) for k in ("gain_db_upper", "gain_db_lower", "phase_deg"))
                continue
            for k, tol in (("gain_db_upper", 0.01), ("gain_db_lower", 0.01), ("phase_deg", 0.05)):
                ref = getattr(m, k)
                ref = {"gain_db_upper": np.inf, "gain_db_lower": -np.inf, "phase_deg": np.inf}[k] if ref is None else ref
                assert out[k][i] == pytest.approx(ref, abs=tol), (k, lag, i)
    assert sum(stable) >= 5  # the comparison is mostly of stable loops


def test_a_scenario_without_uncertainty_judges_its_plant_on_every_seed(tmp_path):
    p = tmp_path / "nom.toml"
    p.write_text(scenario_toml(horizon=0.3, commands=("step",)) + _req("gm", "gain_margin", 3.0) + _req("disk", "disk_gain_db", 60.0))
    scn = jdsmc.load_scenario(str(p))
    gm, disk = readiness(scn.key(), scn, n_seeds=6).candidates[0].verdicts
    assert (gm.n, gm.violations, disk.n, disk.violations) == (6, 0, 6, 6)


def test_requirements_that_cannot_judge_anything_are_refused_when_the_scenario_is_read():
    """issue 50: requirements = [] passed the checks and failed at the end; a line break in why broke readiness.md's
    table; an overshoot bound on a sine that ends 0.008 deg from its start reported 12 710 %."""
    base = {"name": "r", "horizon": 2.0, "steady_start": 1.0, "x0": [0.0, 0.0], "gains": dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95), "command": [{"kind": "sine"}, {"kind": "step", "amplitude": 1.0}]}
    with pytest.raises(ConfigError, match=r"requirements = \[\]: a readiness report with nothing to judge"):
        parse_scenario({**base, "requirements": []})
    with pytest.raises(ConfigError, match=r"requirements\[0\].why: one line of text"):
        parse_scenario({**base, "requirements": [{"name": "fin", "metric": "peak_u", "bound": 8.0, "why": "MIL\nspec"}]})
    with pytest.raises(ConfigError, match=r"overshoot on command 'sine', whose net change -0.00785 deg is under 10 % of its excursion 0.5 deg"):
        parse_scenario({**base, "requirements": [{"name": "o", "metric": "overshoot", "bound": 10.0}]})
    ok = parse_scenario({**base, "requirements": [{"name": "o", "metric": "overshoot", "bound": 10.0, "commands": ["step"]},
                                                  {"name": "t", "metric": "settling_time", "bound": 1.9, "commands": ["step"]}]})
    assert [r.name for r in ok.requirements] == ["o", "t"]


def test_a_probability_is_never_printed_as_certainty_unless_it_is_one():
    """issue 50: 0.999999999999 printed as '100 %'."""
    from jdsmc.common import percent

    assert percent(0.00997) == "0.997 %" and percent(0.95, 6) == "95 %" and percent(1.0) == "100 %" and percent(0.0) == "0 %"
    assert percent(0.999999999999) == "99.9999999999 %" and percent(0.9996) == "99.96 %" and percent(0.99999) == "99.999 %"
    for p in (0.9995, 1 - 1e-9, 1 - 1e-15):
        assert float(percent(p).split()[0]) < 100.0


@pytest.mark.parametrize(("n_seeds", "match"), [("3", r"seeds = '3': must be an integer >= 1"), (0, r"seeds = 0: must be an integer >= 1"),
                                                (2**40, r"seeds .* (2\^32|uint32)")])
def test_readiness_refuses_a_bad_seed_count_before_any_work(tmp_path, n_seeds, match):
    """issue 50: readiness(n_seeds='3') was a raw JAX error, n_seeds=2**40 an 8 TiB MemoryError."""
    scn = jdsmc.load_scenario(_tiny(tmp_path))
    from tuning.readiness import readiness

    with pytest.raises(ConfigError, match=match):
        readiness(scn.key(), scn, n_seeds=n_seeds)


def test_every_candidates_replay_command_flies_the_law_it_was_judged_with(tmp_path, capsys):
    """issue 50: the paper candidate's replay dropped --switching / --width, so it flew another law than the one
    judged (38.0 vs 101.6 deg/s); each printed replay now gives the judged worst value bit for bit."""
    import shlex

    scn_path = _tiny(tmp_path)
    out = tmp_path / "rd"
    assert main(["readiness", "--scenario", scn_path, "--seeds", "8", "--switching", "tanh", "--width", "0.05", "--out", str(out)]) == 0
    capsys.readouterr()
    d = json.loads((out / "readiness.json").read_text())
    assert set(d["replay"]) == {"scenario", "paper"}
    for cand in ("scenario", "paper"):
        cmd = d["replay"][cand]["chattering"].replace("runs/", f"{tmp_path}/")
        assert "--switching tanh --width 0.05" in cmd, cmd
        assert main(shlex.split(cmd)[1:]) == 0
        m = json.loads((tmp_path / f"replay-{d['rows'][cand]['chattering']['worst_seed']}" / "metrics.json").read_text())["metrics"]
        assert max(v["tv_u_per_s"] for v in m.values()) == d["rows"][cand]["chattering"]["worst_value"], cand


def test_no_driver_from_a_factor_that_does_not_vary_or_from_empty_bins():
    """issue 50: readiness named a driving factor from empty quartile bins or from a factor that does not vary."""
    rng = np.random.default_rng(1)
    violated = rng.uniform(size=400) < 0.3  # violations unrelated to any factor
    const = {"lag": np.full(400, 0.02)}
    assert _drivers(violated, const, 4) == ()  # a constant is no factor
    few = {"cmd": np.repeat([0.9, 1.1], 200)}  # two values: the equal-count bins cannot all be filled
    d = _drivers(np.r_[np.zeros(200, bool), np.ones(200, bool)], few, 4)[0]
    assert sum(np.isnan(d.rates)) >= 1 and d.spread == 1.0  # the empty bins have no rate; the filled ones decide
    assert all(r is None or 0.0 <= r <= 1.0 for r in d.to_json()["rates"]) and None in d.to_json()["rates"]


def test_a_run_that_never_settles_violates_a_settling_time_bound_at_or_past_the_horizon():
    """issue 50: an unsettled run's settling time is the horizon, so a bound at or beyond it passed runs that never settle."""
    from jdsmc.config import Requirement, exceedance

    horizon = 2.0
    per_seed = {"t_settle_final": np.array([[0.5], [1.9], [2.0]])}  # settled, settled late, never settled
    div = np.zeros((3, 1), bool)
    for bound in (1.0, 2.0, 5.0):
        req = Requirement(name="t", metric="settling_time", bound=bound, commands=("step",))
        ex = exceedance(req, per_seed, div, None, ("step",), horizon=horizon)
        assert ex[2] > 0 and np.isfinite(ex[2])  # never settled: a violation, with a finite worst value
        assert (ex[0] > 0) == (0.5 > bound) and (ex[1] > 0) == (1.9 > bound)
    assert exceedance(Requirement(name="t", metric="settling_time", bound=5.0, commands=("step",)), per_seed, div, None, ("step",))[2] <= 0


@pytest.mark.parametrize("B, chunk", [(1, 64), (130, 64), (2100, 1024), (2100, 10**6), (4096, 2048), (29_956, 1024)])
def test_margin_chunks_cover_every_plant_in_equal_chunks_no_larger_than_asked(B, chunk):
    from tuning.readiness_margins import MARGIN_CHUNK, margin_chunks

    chunks = margin_chunks(B, chunk)
    sizes = {hi - lo for lo, hi in chunks}
    assert len(sizes) == 1 and sizes.pop() <= min(chunk, MARGIN_CHUNK)  # one program serves every chunk
    assert len(chunks) == -(-B // min(chunk, MARGIN_CHUNK))  # as few as the size allows
    covered = np.zeros(B, bool)
    for lo, hi in chunks:
        covered[lo:hi] = True
    assert chunks[0][0] == 0 and chunks[-1][1] == B and covered.all()


def test_the_chunk_bounds_the_margins_batch_and_changes_no_verdict(tmp_path, capsys):
    """``jdsmc readiness --chunk N``: the Monte Carlo and the sampled plants' margins in batches of N
    seeds (memory), the same report as in one batch."""
    scn_path = _tiny(tmp_path)
    for name, extra in (("one", []), ("chunked", ["--chunk", "8"])):
        assert main(["readiness", "--scenario", scn_path, "--seeds", "20", "--no-paper", "--out", str(tmp_path / name), *extra]) == 0
    a, b = (json.loads((tmp_path / n / "readiness.json").read_text()) for n in ("one", "chunked"))
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b and a["rows"]["scenario"]["disk"]["n"] == 20  # the margins requirement judged every seed
    assert main(["readiness", "--scenario", scn_path, "--chunk", "0", "--out", str(tmp_path / "bad")]) == 2
    assert "--chunk" in capsys.readouterr().err


def test_ctrl_c_in_a_candidates_monte_carlo_keeps_its_seeds_and_resume_runs_the_rest(tmp_path, monkeypatch, capsys):
    """Ctrl-C after the first chunk of the design point's Monte Carlo (16 of 48 seeds in --chunk 16, one
    SIMD lane batch): the checkpoint keeps those seeds' metrics, the printed --resume runs seeds 16 .. 47
    only (counted), and its readiness.json is the uninterrupted run's; both checkpoint files go once the
    run is whole."""
    import sys

    tr = sys.modules["tuning.readiness"]
    scn_path = _tiny(tmp_path)
    args = ["readiness", "--scenario", scn_path, "--seeds", "48", "--chunk", "16", "--no-paper"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main([*args, "--out", str(whole)]) == 0
    real, calls, ctrl_c = tr.monte_carlo, [], ctrl_c_once()  # one Ctrl-C, in the first run's first chunk

    def monte_carlo(key, scn, params, n, *, start, progress=None, **kw):
        calls.append((start, n))

        return real(key, scn, params, n, start=start, progress=ctrl_c(progress), **kw)

    monkeypatch.setattr(tr, "monte_carlo", monte_carlo)
    assert main([*args, "--out", str(cut)]) == 130
    err = capsys.readouterr().err
    assert "its first 16 of 48 seeds kept" in err and "continue with: jdsmc readiness" in err, err
    assert (cut / "readiness_checkpoint_seeds.npz").exists() and (cut / "readiness_checkpoint.json").exists()
    start = calls[0][0]
    calls.clear()
    assert main([*args, "--out", str(cut), "--resume"]) == 0
    assert calls == [(start + 16, 32)]  # the kept seeds are not run again
    a, b = (json.loads((d / "readiness.json").read_text()) for d in (whole, cut))
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b
    assert not (cut / "readiness_checkpoint_seeds.npz").exists() and not (cut / "readiness_checkpoint.json").exists()
