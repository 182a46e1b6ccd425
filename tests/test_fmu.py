"""The exported controller as an FMI 2.0 co-simulation FMU (docs/export.md), checked by fmpy, an FMI
runtime nobody here wrote: its validation, its simulate_fmu on the golden inputs, a closed loop that
fmpy steps against the plant, bad inputs, bad steps, reset and two instances in one process."""

import json
import shutil

import fmpy  # the fmu extra, part of the test extra: a missing fmpy fails here, it is not skipped
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

import jdsmc
from jdsmc.cli import main as cli
from jdsmc.output import FMU_DOUBLE, FMU_FLOAT, GOLDEN, GOLDEN32, export_fmu

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
#: docs/export.md: u to 1e-12 deg in double and 1e-5 deg in float, as the C export
TUNED = {"c1": 6.0, "c2": 1.5, "q": 2.5, "eps": 0.8, "g": 0.9}
TOLS = {FMU_DOUBLE: (1e-12, np.float64, GOLDEN), FMU_FLOAT: (1e-5, np.float32, GOLDEN32)}


@pytest.fixture(scope="module")
def fixed(tmp_path_factory):
    """``jdsmc export --fmu --from gains.json``: an improved law tuned on the robust scenario (limiter
    20 deg), through the CLI."""
    root = tmp_path_factory.mktemp("fmu")
    gains = root / "gains.json"
    gains.write_text(json.dumps({"scenario": "robust", "law": "improved", "tuned": TUNED}))
    out = root / "export"
    assert cli(["export", "--fmu", "--from", str(gains), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def scheduled(tmp_path_factory):
    """A 3-knot gain schedule in Q through the API, with a 2 deg limiter: the FMU has the input q_pa."""
    from jdsmc.sim import GainSchedule, fixed_schedule, log_q_knots

    scn = jdsmc.load_scenario("robust").replace(horizon=2.0, steady_start=1.0, actuator=jdsmc.Actuator(limit=2.0))
    Q = float(scn.plant.Q)
    s0 = fixed_schedule(scn.law, scn.params, log_q_knots(0.5 * Q, 2.0 * Q, 3), scn.T, {"g": 1.0})
    sched = GainSchedule(log_q=s0.log_q, z=jnp.asarray(np.asarray(s0.z) + np.linspace(-0.3, 0.3, 3)[:, None]), upper=s0.upper,
                         variable=s0.variable)
    out = tmp_path_factory.mktemp("fmu") / "scheduled"
    info = export_fmu(scn, scn.law, scn.params, out, schedule=sched)
    return out, info


def _golden(out, name):
    tol, dt, file = TOLS[name]
    return tol, dt, np.loadtxt(out / file, delimiter=",", skiprows=1)


class _Slave:
    """One fmpy instance of an FMU, initialised, with its log messages kept."""

    def __init__(self, path, name="a"):
        self.md = fmpy.read_model_description(str(path))
        self.dir = fmpy.extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log = []
        self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName=name)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: self.log.append((status, msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.cb = cb  # kept alive as long as the instance
        self.s.instantiate(callbacks=cb)
        self.start()

    def start(self):
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.s.exitInitializationMode()

    def step(self, k, T, alpha, omega, r, rd, *q):
        self.s.setReal([self.vr[n] for n in ("alpha", "omega", "r", "rd", *(["q_pa"] if q else []))], [alpha, omega, r, rd, *q])
        status = self.s.fmi2DoStep(self.s.component, k * T, T, 1)  # the FMI call itself: its status (fmpy's doStep drops it)
        u, ua = self.s.getReal([self.vr["u"], self.vr["u_applied"]])
        return u, ua, status

    def held(self):
        return self.s.getInteger([self.vr["held"]])[0]

    def free(self):
        self.s.terminate()
        self.s.freeInstance()


@pytest.mark.parametrize("name", [FMU_FLOAT, FMU_DOUBLE])
def test_fmpy_validates_the_fmu_and_simulates_it_to_the_golden_vectors(fixed, name):
    from fmpy.validation import validate_fmu

    fmu = fixed / f"{name}.fmu"
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    assert md.fmiVersion == "2.0" and md.coSimulation.modelIdentifier == name
    T = float(md.defaultExperiment.stepSize)
    assert T == 0.005
    v = {x.name: x for x in md.modelVariables}
    assert [n for n, x in v.items() if x.causality == "input"] == ["alpha", "omega", "r", "rd"]
    assert (v["alpha"].unit, v["omega"].unit, v["u"].unit, v["T"].unit) == ("deg", "deg/s", "deg", "s")
    gains = json.loads((fixed / "export.json").read_text())["params"]
    assert gains == TUNED and {n: float(v[n].start) for n in gains} == gains and all(v[n].causality == "parameter" for n in gains)
    tol, _, g = _golden(fixed, name)
    N = len(g)
    table = np.array(list(zip(np.arange(N) * T, *g[:, 1:5].T, strict=True)), dtype=[("time", float)] + [(n, float) for n in ("alpha", "omega", "r", "rd")])
    res = fmpy.simulate_fmu(str(fmu), start_time=0.0, stop_time=N * T, step_size=T, output_interval=T, input=table,
                            output=["u", "u_applied", "held"])
    # the output after the step from t_k is sample k's command (the first row is before any step)
    assert len(res) == N + 1
    np.testing.assert_allclose(res["u"][1:], g[:, 5], rtol=0, atol=tol)
    assert res["held"][-1] == 0


@pytest.mark.parametrize("name", [FMU_FLOAT, FMU_DOUBLE])
def test_a_closed_loop_that_fmpy_steps_against_the_plant_is_jdsmcs_own(fixed, name):
    from jdsmc.plants import true_plant

    tol, dt, g = _golden(fixed, name)
    scn = jdsmc.load_scenario("robust")
    with jax.enable_x64(dt == np.float64):
        tp = true_plant(jax.tree.map(lambda v: jnp.asarray(v, dt), scn.plant), jnp.asarray(scn.T, dt))
    G, Fu = np.asarray(tp.G, dt), np.asarray(tp.Fu, dt)
    a = _Slave(fixed / f"{name}.fmu")
    z = np.asarray(g[0, 1:3], dt)
    u, alpha = np.empty(len(g)), np.empty(len(g))
    for k in range(len(g)):
        alpha[k] = z[0]
        u[k], ua, status = a.step(k, scn.T, float(z[0]), float(z[1]), g[k, 3], g[k, 4])
        assert status == 0
        ua = dt(ua)
        z = np.array([(G[i, 0] * z[0] + G[i, 1] * z[1]) + Fu[i] * ua for i in range(2)], dt)  # the truth without disturbance
    a.free()
    np.testing.assert_allclose(u, g[:, 5], rtol=0, atol=tol)
    np.testing.assert_allclose(alpha, g[:, 1], rtol=0, atol=tol)


def test_a_scheduled_fmu_reads_q_pa_and_replays_its_golden_run(scheduled):
    from fmpy.validation import validate_fmu

    out, info = scheduled
    assert info.fmus == (f"{FMU_FLOAT}.fmu", f"{FMU_DOUBLE}.fmu") and info.c.schedule["variable"] == "q_pa"
    for name in (FMU_FLOAT, FMU_DOUBLE):
        fmu = out / f"{name}.fmu"
        assert validate_fmu(str(fmu)) == []
        a = _Slave(fmu)
        assert "q_pa" in a.vr and "knot2.c1" in a.vr
        tol, _, g = _golden(out, name)
        u, ua, _ = np.array([a.step(k, 0.005, *g[k, [1, 2, 3, 4, 6]]) for k in range(len(g))], float).T
        np.testing.assert_allclose(u, g[:, 5], rtol=0, atol=tol)
        assert np.max(np.abs(u)) > 2.5 and np.max(np.abs(ua)) == pytest.approx(2.0)  # the limiter acted, inside the FMU
        a.free()


def test_a_step_that_is_not_whole_samples_is_refused_with_a_logged_reason(fixed):
    a = _Slave(fixed / f"{FMU_DOUBLE}.fmu")
    a.s.setReal([a.vr["alpha"]], [-3.0])
    with pytest.raises(FMICallException):
        a.s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.0075)
    assert a.log and a.log[-1][0] == 3 and "whole number of the controller's samples" in a.log[-1][1] and "h / T = 1.5" in a.log[-1][1]
    assert a.s.getReal([a.vr["u"]]) == [0.0]  # nothing ran
    a.s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.015)  # 3 samples: accepted, and 3 controller steps run
    b = _Slave(fixed / f"{FMU_DOUBLE}.fmu", "b")
    for k in range(3):
        u3 = b.step(k, 0.005, -3.0, 0.0, 0.0, 0.0)[0]  # the same held inputs, one sample at a time
    assert a.s.getReal([a.vr["u"]]) == [u3] and u3 != 0.0
    b.free()
    with pytest.raises(FMICallException):
        a.s.setReal([a.vr["c1"]], [7.0])
    assert "compiled in" in a.log[-1][1] and "jdsmc export --fmu" in a.log[-1][1]
    a.s.setReal([a.vr["c1"]], [TUNED["c1"]])  # its own value: accepted (importers set every start value)
    a.free()


def test_a_non_finite_input_is_held_and_announced_and_the_next_sample_continues(fixed):
    tol, _, g = _golden(fixed, FMU_DOUBLE)
    a, b = _Slave(fixed / f"{FMU_DOUBLE}.fmu", "a"), _Slave(fixed / f"{FMU_DOUBLE}.fmu", "b")
    for k in range(50):
        ua, _, _ = a.step(k, 0.005, *g[k, 1:5])
    for bad in (np.nan, np.inf):
        u, _, status = a.step(50, 0.005, bad, g[50, 2], g[50, 3], g[50, 4])
        assert status == 1 and np.isfinite(u) and u == ua  # fmi2Warning, the last command held
        assert "held" in a.log[-1][1] and a.log[-1][0] == 1
    assert a.held() == 2
    # the next good sample continues as if the bad ones never came: instance b, a fresh run, never saw them
    for k in range(50, 80):
        assert a.step(k, 0.005, *g[k, 1:5])[0] == pytest.approx(g[k, 5], abs=tol)
    for k in range(80):
        b.step(k, 0.005, *g[k, 1:5])
    assert b.held() == 0  # two instances, two states
    a.s.reset()  # reset: a fresh run again
    a.start()
    assert a.held() == 0
    u = [a.step(k, 0.005, *g[k, 1:5])[0] for k in range(10)]
    np.testing.assert_allclose(u, g[:10, 5], rtol=0, atol=tol)
    a.free()
    b.free()
    c = _Slave(fixed / f"{FMU_DOUBLE}.fmu", "c")  # re-instantiated after a free
    assert c.step(0, 0.005, *g[0, 1:5])[0] == pytest.approx(g[0, 5], abs=tol)
    c.free()


def test_the_fmu_refuses_another_builds_guid(fixed):
    md = fmpy.read_model_description(str(fixed / f"{FMU_DOUBLE}.fmu"))
    s = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=fmpy.extract(str(fixed / f"{FMU_DOUBLE}.fmu")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    with pytest.raises(Exception, match="instantiate"):
        s.instantiate()
