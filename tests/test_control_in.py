"""python-control systems in (docs/add-a-vehicle.md, "From python-control"): a StateSpace and a
NonlinearIOSystem become jdsmc plants, round-trip with to_statespace, fly as the same vehicle
written natively, and run from the CLI as a scenario's plant; bad systems get one clear error."""

import json

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scenarios import scenario_toml

import jdsmc
from jdsmc import ConfigError
from jdsmc.cli import main as cli
from jdsmc.plants import DiscretePlant, LinearPlant, discretize, from_control, from_equations

T = 0.005
PARAMS = {"M_a": -5.0, "M_a3": 0.004, "M_q": -0.5, "M_d": -4.0}


def f_native(x, u, p):  # x = [alpha deg, q deg/s], u deg
    return jnp.stack([x[1], p.M_a * x[0] + p.M_a3 * x[0] ** 3 + p.M_q * x[1] + p.M_d * u])


def updfcn(t, x, u, params):  # python-control's signature, written in jax.numpy
    return jnp.stack([x[1], params["M_a"] * x[0] + params["M_a3"] * x[0] ** 3 + params["M_q"] * x[1] + params["M_d"] * u[0]])


def test_the_papers_plant_to_python_control_and_back_is_the_same_design_model():
    from jdsmc.output import to_statespace
    from tuning.margins import loop_of

    scn = jdsmc.load_scenario("paper-fig7")
    with jax.enable_x64(True):
        ref = discretize(jdsmc.PitchPlant(), T)
        P = to_statespace(loop_of(scn, scn.law, scn.params)).plant  # discrete, dt = T
        back = from_control(P)
        assert isinstance(back, DiscretePlant)
        G, F = back.design(T)
        np.testing.assert_allclose(np.asarray(G), np.asarray(ref.G), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(F), np.asarray(ref.F), rtol=0, atol=1e-12)
        # continuous: A, B of the pitch plant, discretised by jdsmc at T
        pp = jdsmc.PitchPlant()
        cont = from_control(control.ss(np.asarray(pp.A), np.asarray(pp.B).reshape(2, 1), np.eye(2), np.zeros((2, 1))))
        assert isinstance(cont, LinearPlant)
        d = discretize(cont, T)
        np.testing.assert_allclose(np.asarray(d.G), np.asarray(ref.G), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(d.F), np.asarray(ref.F), rtol=0, atol=1e-12)
        # alpha alone as the output is accepted too
        from_control(control.ss(np.asarray(pp.A), np.asarray(pp.B).reshape(2, 1), [[1.0, 0.0]], 0))


def test_a_nonlinear_io_system_flies_as_the_same_vehicle_written_natively():
    sys = control.nlsys(updfcn, None, states=2, inputs=1, outputs=2, params=PARAMS, name="cubic")
    plant = from_control(sys, kind="pc-cubic", alpha_trim=8.0, factors={"effectiveness": "M_d"})
    native = from_equations("native-cubic", f_native, PARAMS, factors={"effectiveness": "M_d"}, alpha_trim=8.0)()
    assert type(plant).kind == "pc-cubic" and jdsmc.plants.get("pc-cubic") is type(plant)
    # the kind is this module's, not jdsmc's: the generated docs (builtin_names) do not list it
    assert type(plant).__module__ == __name__ and "pc-cubic" not in jdsmc.plants.builtin_names()
    assert plant.M_a3 == 0.004
    ref = jdsmc.sine(200, T)
    runs = []
    for p in (plant, native):
        dp = discretize(p, T)
        runs.append(jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, r=ref.r, rd=ref.rd, x0=[-1.0, 0.0], plant=p))
    np.testing.assert_array_equal(np.asarray(runs[0].alpha), np.asarray(runs[1].alpha))
    np.testing.assert_array_equal(np.asarray(runs[0].omega), np.asarray(runs[1].omega))
    np.testing.assert_array_equal(np.asarray(runs[0].u), np.asarray(runs[1].u))
    np.testing.assert_array_equal(np.asarray(discretize(plant, T).G), np.asarray(discretize(native, T).G))
    # the design model is python-control's own linearisation at the trim, discretised
    with jax.enable_x64(True):
        lin = control.linearize(sys, [8.0, 0.0], [float(plant.u_trim)], params=PARAMS)
    np.testing.assert_allclose(np.asarray(plant.linear().A, float), lin.A, rtol=1e-6, atol=1e-9)


def test_bad_systems_are_one_clear_error():
    A, B = [[0.0, 1.0], [-5.0, -0.5]], [[0.0], [-4.0]]
    with pytest.raises(ConfigError, match="3 state.*a jdsmc plant has 2 states"):
        from_control(control.ss(np.eye(3), np.ones((3, 1)), np.eye(3), 0))
    with pytest.raises(ConfigError, match=r"C = \[\[0.0, 1.0\], \[1.0, 0.0\]\].*in that order"):
        from_control(control.ss(A, B, [[0.0, 1.0], [1.0, 0.0]], 0))
    with pytest.raises(ConfigError, match="kind = 'x' is for a NonlinearIOSystem"):
        from_control(control.ss(A, B, np.eye(2), 0), kind="x")
    with pytest.raises(ConfigError, match="TransferFunction is not a control.StateSpace"):
        from_control(control.tf([1.0], [1.0, 1.0, 1.0]))
    with pytest.raises(ConfigError, match="needs kind"):
        from_control(control.nlsys(updfcn, None, states=2, inputs=1, outputs=2, params=PARAMS))
    with pytest.raises(ConfigError, match="discrete NonlinearIOSystem"):
        from_control(control.nlsys(updfcn, None, states=2, inputs=1, outputs=2, params=PARAMS, dt=T), kind="pc-discrete")

    def numpy_updfcn(t, x, u, params):
        return np.array([x[1], params["M_a"] * np.sin(x[0]) + params["M_d"] * u[0]])

    with pytest.raises(ConfigError, match="cannot run on JAX arrays.*write it with jax.numpy"):
        from_control(control.nlsys(numpy_updfcn, None, states=2, inputs=1, outputs=2, params=PARAMS), kind="pc-numpy")
    with pytest.raises(ConfigError, match=r"params\['M_a'\] = 'stiff'.*must be a number"):
        from_control(control.nlsys(updfcn, None, states=2, inputs=1, outputs=2, params={**PARAMS, "M_a": "stiff"}), kind="pc-str")


PLUGIN = '''
import control
import jax.numpy as jnp
import jdsmc

def updfcn(t, x, u, params):
    return jnp.stack([x[1], params["M_a"] * x[0] + params["M_q"] * x[1] + params["M_d"] * u[0]])

sys = control.nlsys(updfcn, None, states=2, inputs=1, outputs=2, params={"M_a": -5.0, "M_q": -0.6, "M_d": -4.0})
plant = jdsmc.plants.from_control(sys, kind="pc-plane", alpha_trim=3.0, factors={"power": "M_d"}, name="PcPlane")
PcPlane = type(plant)
'''

SCENARIO = 'plugins = ["pc_plane.py"]\n' + scenario_toml(
    name="pc-plane-step", horizon=0.5, steady_start=0.25, commands=("step",),
    tables={"plant": {"kind": "pc-plane", "M_q": -0.7}, "uncertainty": {"power": 0.2}, "montecarlo": {"seeds": 4}})


def test_the_cli_runs_a_python_control_system_as_a_scenarios_plant(tmp_path):
    (tmp_path / "pc_plane.py").write_text(PLUGIN)
    (tmp_path / "pc_plane.toml").write_text(SCENARIO)
    assert cli(["simulate", "--scenario", str(tmp_path / "pc_plane.toml"), "--out", str(tmp_path / "sim")]) == 0
    metrics = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert metrics["scenario"] == "pc-plane-step" and np.isfinite(metrics["metrics"]["step"]["iae"])
    assert cli(["montecarlo", "--scenario", str(tmp_path / "pc_plane.toml"), "--out", str(tmp_path / "mc"), "--seeds", "4"]) == 0
    scn = jdsmc.load_scenario(tmp_path / "pc_plane.toml")
    assert type(scn.plant).kind == "pc-plane" and float(scn.plant.M_q) == -0.7  # its params are [plant] keys
