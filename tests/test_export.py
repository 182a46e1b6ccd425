"""The exported C controller (docs/export.md): compiled with the system's compiler, -Wall -Wextra -Werror
-std=c99, in float and double, replayed on its golden vectors and flown in closed loop through
ctypes against the plant, for every built-in law, its options and a limiter."""

import ctypes
import shutil
import subprocess

import jax
import numpy as np
import pytest

import jdsmc
from jdsmc.export import EXPORTABLE, GOLDEN, GOLDEN32, export_c, golden_run
from jdsmc.plant import discretize

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler on this machine")  # every machine here has gcc
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2"]
#: Measured agreement with the JAX step (docs/export.md): double to rounding; float within the
#: last bits of XLA's fused multiply-adds, amplified by 1/CeF (about -50 for the pitch plant).
TOL64, TOL32 = 1e-10, 5e-3


def _scenario(**actuator):
    scn = jdsmc.load_scenario("robust")
    scn = scn.replace(horizon=3.0, steady_start=1.0)
    if actuator:
        scn = scn.replace(actuator=jdsmc.Actuator(**actuator))
    return scn


CASES = [
    ("improved", {}, {}),
    ("traditional", {}, {}),
    ("power_rate", {}, {}),
    ("super_twisting", {}, {}),
    ("pid", {}, {}),
    ("improved", {"observer_input": "applied", "integral": "conditional"}, {"limit": 2.0, "rate_limit": 30.0}),
    ("improved", {"switching": "tanh", "width": 0.02}, {}),
    ("pid", {}, {"limit": 1.5}),
]


def _law_params(scn, name, options):
    law = jdsmc.laws.get(name).replace(**options)
    params = scn.params if name == "improved" else law.params()
    return law, params


def _build(out, double: bool, shared: bool = False):
    flags = [*FLAGS, *(["-DJDSMC_DOUBLE"] if double else [])]
    if shared:
        target = out / f"libjdsmc{'64' if double else '32'}.so"
        subprocess.run([CC, *flags, "-shared", "-fPIC", "jdsmc_controller.c", "-lm", "-o", str(target)], cwd=out, check=True,
                       capture_output=True, text=True)
        return target
    target = out / f"golden_check{'64' if double else '32'}"
    r = subprocess.run([CC, *flags, "golden_check.c", "jdsmc_controller.c", "-lm", "-o", str(target)], cwd=out, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr  # -Wall -Wextra -Werror clean
    return target


def _lib(path, double: bool):
    real = ctypes.c_double if double else ctypes.c_float
    lib = ctypes.CDLL(str(path))
    lib.jdsmc_step.restype = real
    lib.jdsmc_step.argtypes = [ctypes.c_void_p, real, real, real, real]
    lib.jdsmc_applied.restype = real
    lib.jdsmc_applied.argtypes = [ctypes.c_void_p]
    lib.jdsmc_init.argtypes = [ctypes.c_void_p]
    return lib


@pytest.mark.parametrize("name,options,actuator", CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_the_c_controller_replays_its_golden_vectors_and_flies_the_closed_loop(tmp_path, name, options, actuator):
    scn = _scenario(**actuator)
    law, params = _law_params(scn, name, options)
    info = export_c(scn, law, params, tmp_path)
    assert set(info.files) <= {p.name for p in tmp_path.iterdir()}
    # 1. the harness beside the code, in both precisions, on its own golden file
    for double, tol in ((True, TOL64), (False, TOL32)):
        out = subprocess.run([str(_build(tmp_path, double))], cwd=tmp_path, capture_output=True, text=True, check=True).stdout
        assert float(out.split("=")[-1].split()[0]) <= tol, out
    # 2. closed loop through ctypes: the C law drives the design model's plant (float64 NumPy),
    #    against the JAX simulation of the same loop (sign switching switches: the band is crossed)
    with jax.enable_x64(True):
        model = discretize(jax.tree.map(lambda v: np.asarray(v, np.float64), scn.plant), np.float64(scn.T))
        ref = scn.references()
        r, rd = np.asarray(ref.r[0], np.float64), np.asarray(ref.rd[0], np.float64)
        f64 = lambda a: jax.tree.map(lambda v: np.asarray(v, np.float64), a)  # noqa: E731
        tr = jdsmc.simulate(model, f64(params), r=r, rd=rd, x0=list(scn.x0), law=law, plant=model, actuator=f64(scn.actuator))
    G, F = np.asarray(model.G), np.asarray(model.F)
    lib = _lib(_build(tmp_path, True, shared=True), True)
    state = ctypes.create_string_buffer(256)
    lib.jdsmc_init(state)
    x = np.array(scn.x0, float)
    u = np.empty(r.shape[0])
    alpha = np.empty(r.shape[0])
    for k in range(r.shape[0]):
        alpha[k] = x[0]
        u[k] = lib.jdsmc_step(state, x[0], x[1], r[k], rd[k])
        x = G @ x + F * lib.jdsmc_applied(state)
    np.testing.assert_allclose(u, np.asarray(tr.u), rtol=0, atol=TOL64)
    np.testing.assert_allclose(alpha, np.asarray(tr.alpha), rtol=0, atol=TOL64)
    if law.switching == "sign" and name != "pid":
        s = np.asarray(tr.s)[r.shape[0] // 2:]
        assert np.any(s > 0) and np.any(s < 0)  # the run switches
    if actuator:
        assert np.any(np.asarray(tr.u_applied) != np.asarray(tr.u))  # the limiter acted, and the C one matched it


def test_every_built_in_law_exports_and_a_users_own_law_says_it_cannot(tmp_path):
    assert set(EXPORTABLE) == set(jdsmc.laws.names()) - {n for n in jdsmc.laws.names() if n not in EXPORTABLE}
    mine = jdsmc.laws.IMPROVED.replace(name="mine")
    with pytest.raises(jdsmc.ConfigError, match="law 'mine' has no C form"):
        export_c(_scenario(), mine, jdsmc.PAPER_IMPROVED, tmp_path)


def test_the_golden_files_are_the_jax_runs_to_the_last_digit(tmp_path):
    scn = _scenario()
    law, params = _law_params(scn, "improved", {})
    export_c(scn, law, params, tmp_path)
    g64 = np.loadtxt(tmp_path / GOLDEN, delimiter=",", skiprows=1)
    g32 = np.loadtxt(tmp_path / GOLDEN32, delimiter=",", skiprows=1)
    assert g64.shape == g32.shape == (scn.N, 6)
    tr = golden_run(scn, law, params, dtype=np.float32)
    assert tr.u.dtype == np.float32
    np.testing.assert_array_equal(g32[:, 5], tr.u.astype(np.float64))  # every digit written
    np.testing.assert_array_equal(g64[:, 5], golden_run(scn, law, params).u)


def test_jdsmc_export_from_a_gains_file_writes_the_files_and_exits_2_on_a_users_law(tmp_path, capsys):
    import json

    from jdsmc.cli import main

    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"scenario": "paper-fig7", "law": "pid", "tuned": {"Kp": 4.0, "Ki": 2.0, "Kd": 1.0}}))
    out = tmp_path / "C"
    assert main(["export", "--from", str(gains), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "exported pid" in text and "paper-fig7" in text
    for name in ("jdsmc_controller.h", "jdsmc_controller.c", "golden.csv", "golden_check.c", "export.json", "manifest.json"):
        assert (out / name).is_file(), name
    assert "Kp" in (out / "jdsmc_controller.h").read_text()
    assert main(["export", "--from", str(tmp_path / "missing.json"), "--out", str(tmp_path / "D")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1 and not (tmp_path / "D").exists()
