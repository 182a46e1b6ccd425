"""examples/: a user's own law, through the public API only, at a small size."""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # subprocesses / several processes / whole notebooks or examples: not in the fast lane


def test_custom_law_example_runs_end_to_end(capsys):
    path = Path(__file__).resolve().parents[1] / "examples" / "custom_law.py"
    spec = importlib.util.spec_from_file_location("custom_law", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    result = mod.main(small=True)
    assert set(result["rows"]) == {"paper", "sat_pd", "pid"}
    assert result["rows"]["sat_pd"]["params"].keys() == {"Kp", "Kd", "umax"}
    assert result["verdict"]["best"] in ("sat_pd", "pid")
    out = capsys.readouterr().out
    assert "simulate:" in out and "monte carlo:" in out and "tuned:" in out


def _own_vehicle():
    import sys

    if "own_vehicle" in sys.modules:  # it registers its plant kind once per process
        return sys.modules["own_vehicle"]
    path = Path(__file__).resolve().parents[1] / "examples" / "own_vehicle.py"
    spec = importlib.util.spec_from_file_location("own_vehicle", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["own_vehicle"] = mod  # dataclasses resolve their module's annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


def test_own_vehicle_example_runs_every_command_from_its_equations(capsys):
    import numpy as np

    import jdsmc

    mod = _own_vehicle()
    assert jdsmc.plants.get("cubic-airframe") is mod.CubicAirframe and "cubic-airframe" in jdsmc.plants.names()
    result = mod.main(small=True)
    out = capsys.readouterr().out
    for what in ("simulate:", "monte carlo:", "tuned:", "margins:", "worst case:"):
        assert what in out, what
    # the vehicle's own column reaches the trajectory, offset by its trim
    (label, traj, _), *_ = result["runs"]
    np.testing.assert_allclose(np.asarray(traj.columns["alpha_abs"]), np.asarray(traj.alpha) + 8.0, rtol=0, atol=1e-4)
    # its factors are sampled: two seeds see two different plants (a spread of IAE over the Monte Carlo)
    assert np.ptp(np.asarray(result["mc"].per_seed["iae"])[:, 0]) > 0
    assert result["margins"].stable and result["worst"].to_json()["worst"]["cost_sign"] > 0
    assert set(result["compare"]["rows"]) >= {"paper", "improved"}
    # the design model is the Jacobian of the truth's own derivative function: against central differences
    p = mod.CubicAirframe(alpha_trim=8.0)
    A, B = p.linearization()
    x, h = np.array([8.0, 0.0]), 1e-3
    f = lambda x, d: np.asarray(mod.derivatives(np.asarray(x), d, p))  # noqa: E731
    d0 = float(p.u_trim)
    A_fd = np.stack([(f(x + h * e, d0) - f(x - h * e, d0)) / (2 * h) for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(np.asarray(A), A_fd, rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(np.asarray(B), (f(x, d0 + h) - f(x, d0 - h)) / (2 * h), rtol=1e-3, atol=1e-4)
    assert abs(f(x, d0)[1]) < 1e-9  # the trim is an equilibrium
    assert len((Path(__file__).resolve().parents[1] / "examples" / "own_vehicle.py").read_text().splitlines()) <= 40


def test_own_cost_term_from_outside_runs_in_tune_reports_and_pareto(capsys):
    """examples/own_cost.py: a CostTerm written outside the package changes what the tuner finds,
    is scored by the held-out report and drives Pareto's rows."""
    import sys

    import numpy as np

    import jdsmc
    import tuning

    path = Path(__file__).resolve().parents[1] / "examples" / "own_cost.py"
    spec = importlib.util.spec_from_file_location("own_cost", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["own_cost"] = mod
    spec.loader.exec_module(mod)
    out = mod.main(small=True)
    assert out["peaks"]["with_term"] < out["peaks"]["plain"]  # the term lowered the peak elevator it penalises
    assert all(np.isfinite(h["peak_elevator"]) for h in out["history"])
    # the report scored the term: the plain tune's held-out cost is higher with it than without it
    rep = out["report"].candidates["plain"]["heldout/sign"]["cost"]
    scn = jdsmc.load_scenario("robust")
    t = scn.tuning
    import dataclasses

    scn = scn.replace(horizon=1.0, steady_start=0.5, tuning=dataclasses.replace(t, heldout_seeds=8))
    params = out["report"].candidates["plain"]["gains"]
    bare = tuning.heldout_report(scn.key(t.seed), scn, {"plain": scn.law.params(**params)}, cells=("heldout/sign",))
    assert rep > bare.candidates["plain"]["heldout/sign"]["cost"]
    assert len(out["front"].methods["gradient"]["rows"]) == 2
    assert "peak_elevator" not in {f.name for f in dataclasses.fields(tuning.objective.Objective)}  # a value, not a field of jdsmc
    with pytest.raises(jdsmc.ConfigError, match="not a tuning.CostTerm"):
        tuning.with_terms(scn, object())
    with pytest.raises(jdsmc.ConfigError, match="minimax"):
        tuning.tune(scn.key(), scn.replace(tuning=dataclasses.replace(t, aggregate="worst")), terms=(mod.PeakElevator(),), steps=1)
