import numpy as np
import pytest

import jdsmc
from jdsmc import Gains, PitchPlant, discretize
from jdsmc.sim import cvar, summarize, trajectory_metrics

T = 0.005


def test_metrics_against_numpy_formulas():
    dp = discretize(PitchPlant(), T)
    N = 2000
    ref = jdsmc.sine(N, T)
    rng = np.random.default_rng(0)
    d = 0.5 + 0.1 * rng.standard_normal(N)
    tr = jdsmc.simulate(dp, Gains(5.0, 1.0, 2.0, 1.0, 0.95), r=ref.r, rd=ref.rd, d=d, x0=[-3.0, 0.0])
    m = {k: float(v) for k, v in trajectory_metrics(tr, T, steady_start=5.0, u_limit=5.0).items()}
    e, u, s = (np.asarray(x) for x in (tr.e, tr.u, tr.s))
    t = np.arange(N) * T
    st = t >= 5.0 - 1e-9
    np.testing.assert_allclose(m["iae"], np.sum(np.abs(e)) * T, rtol=1e-12)
    np.testing.assert_allclose(m["ise"], np.sum(e**2) * T, rtol=1e-12)
    np.testing.assert_allclose(m["itae"], np.sum(t * np.abs(e)) * T, rtol=1e-12)
    np.testing.assert_allclose(m["rms_e_steady"], np.sqrt(np.mean(e[st] ** 2)), rtol=1e-12)
    np.testing.assert_allclose(m["max_e_steady"], np.abs(e[st]).max(), rtol=1e-12)
    np.testing.assert_allclose(m["tv_u"], np.sum(np.abs(np.diff(u))), rtol=1e-12)
    np.testing.assert_allclose(m["tv_u_per_s"], np.sum(np.abs(np.diff(u))) / 10.0, rtol=1e-12)
    np.testing.assert_allclose(m["rms_du_dt"], np.sqrt(np.mean((np.diff(u) / T) ** 2)), rtol=1e-12)
    np.testing.assert_allclose(m["rms_s_steady"], np.sqrt(np.mean(s[st] ** 2)), rtol=1e-12)
    np.testing.assert_allclose(m["effort"], np.sum(u**2) * T, rtol=1e-12)
    np.testing.assert_allclose(m["max_u"], np.abs(u).max(), rtol=1e-12)
    np.testing.assert_allclose(m["frac_saturated"], np.mean(np.abs(u) > 5.0), rtol=1e-12)
    flips = (np.sign(s[1:]) * np.sign(s[:-1]) < 0) & st[1:]
    np.testing.assert_allclose(m["switch_rate_s"], flips.sum() / (st[1:].sum() * T), rtol=1e-12)
    obs = np.asarray(tr.dhat)[1:] - d[:-1]
    np.testing.assert_allclose(m["rms_obs_err"], np.sqrt(np.mean(obs[st[1:]] ** 2)), rtol=1e-12)
    ae = np.abs(e)
    out = np.nonzero(ae > 0.02 * ae[0])[0]
    np.testing.assert_allclose(m["t_settle"], min((out[-1] + 1) * T, 10.0), rtol=1e-12)
    np.testing.assert_allclose(m["t_reach"], t[np.argmax(ae <= 0.1 * ae[0])], rtol=1e-12)


def test_cvar_and_summary_exclude_divergent():
    x = np.arange(10.0)
    assert cvar(x, 0.9) == 9.0
    assert cvar(x, 0.8) == 8.5
    per = {"iae": np.array([1.0, 2.0, 1e9, 3.0])}
    s = summarize(per, np.array([False, False, True, False]))
    assert s["n"] == 4 and s["n_diverged"] == 1
    assert s["metrics"]["iae"]["mean"] == 2.0
    assert s["metrics"]["iae"]["max"] == 3.0
    s_all = summarize(per, np.array([True] * 4))
    assert s_all["metrics"]["iae"]["mean"] is None


def test_a_summary_is_typed_and_reads_as_the_json_it_always_was():
    """``summary.metrics["iae"].mean`` and ``summary["metrics"]["iae"]["mean"]`` are one value; the
    JSON has the keys in the order montecarlo.json always had (``n_outside`` only where the truth
    has a validity range, ``n_nonfinite`` only where a value was not finite); it is read-only."""
    per = {"iae": np.array([1.0, np.nan, 2.0]), "frac_outside": np.array([0.0, 0.5, 0.0])}
    s = summarize(per, np.array([False, False, False]))
    assert s.n == 3 and s.n_outside == 1 and s.metrics["iae"].mean == s["metrics"]["iae"]["mean"] == 1.5
    assert list(s.to_json()) == ["n", "n_diverged", "n_outside", "metrics"]
    assert list(s.to_json()["metrics"]["iae"]) == ["mean", "std", "q05", "q50", "q95", "cvar90", "min", "max", "n_nonfinite"]
    assert s.metrics["iae"].n_nonfinite == 1 and "n_nonfinite" not in s.metrics["frac_outside"]
    plain = summarize({"iae": np.array([1.0, 2.0])}, np.array([False, False]))
    assert "n_outside" not in plain and plain.get("n_outside") is None and plain.n_outside is None
    with pytest.raises(TypeError, match="read-only"):
        s.metrics["iae"] = None
