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
from jdsmc.output import EXPORTABLE, GOLDEN, GOLDEN32, export_c

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler on this machine")  # every machine here has gcc
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off"]
#: docs/export.md: the C controller's u matches the JAX step to 1e-12 deg in double and 1e-5 deg in float
#: over whole closed-loop runs. Measured (docs/export.md): 0 for fixed gains without tanh, in both.
TOL64, TOL32 = 1e-12, 1e-5
PRECISIONS = ((True, TOL64, np.float64), (False, TOL32, np.float32))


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
    ("improved", {"schedule": 3}, {}),
    ("super_twisting", {"schedule": 2}, {"limit": 2.0}),
    ("pid", {"schedule": 1}, {}),
    ("improved", {"alpha_schedule": ("alpha", 3, 4.0)}, {}),
    ("super_twisting", {"alpha_schedule": ("alpha_command", 3, 1.0)}, {"limit": 2.0}),
    ("pid", {"alpha_schedule": ("alpha", 4, 4.0)}, {"limit": 1.5}),
]
IDS = [f"{c[0]}-{i}" + ("-schedule" if "schedule" in c[1] else "-alpha" if "alpha_schedule" in c[1] else "") for i, c in enumerate(CASES)]


def _case(i):
    """``(scenario, law, params, schedule or None)`` of CASES[i]: a schedule of K knots over 0.5..2 x
    the plant's Q, or over alpha (measured or commanded) over +-a deg (the runs' alpha goes from -3
    to +0.8 deg, the command from -0.5 to 0.5: through several of the table's entries), its
    unconstrained parameters spread +-0.3 about the law's defaults."""
    import jax.numpy as jnp

    from jdsmc.sim import GainSchedule, alpha_knots, fixed_schedule, log_q_knots

    name, options, actuator = CASES[i]
    options = dict(options)
    knots = options.pop("schedule", None)
    variable, alpha_k, a = options.pop("alpha_schedule", (None, None, None))
    scn = _scenario(**actuator)
    law = jdsmc.laws.get(name).replace(**options)
    params = scn.params if name == "improved" else law.params()
    if knots is None and variable is None:
        return scn, law, params, None
    Q = float(scn.plant.Q)
    at = log_q_knots(0.5 * Q, 2.0 * Q, knots) if variable is None else alpha_knots(-a, a, alpha_k)
    s0 = fixed_schedule(law, params, at, scn.T, None if name == "pid" else {"g": 1.0}, variable=variable or "log_Q")
    z = np.asarray(s0.z) + np.linspace(-0.3, 0.3, len(at))[:, None]
    return scn, law, params, GainSchedule(log_q=s0.log_q, z=jnp.asarray(z), upper=s0.upper, variable=s0.variable)


CHILD = r"""
import sys, json, numpy as np, jax, jax.numpy as jnp
sys.path.insert(0, sys.argv[1])
import test_export as t
from jdsmc.common import enable_compilation_cache
from jdsmc.output import export_c
enable_compilation_cache()  # as `jdsmc export` and its golden child: a rerun loads the programs this one compiled
from jdsmc.plants import true_plant
from pathlib import Path
for i in range(len(t.CASES)):
    scn, law, params, sched = t._case(i)
    out = Path(sys.argv[2]) / str(i)
    info = export_c(scn, law, params, out, schedule=sched)
    truth = {}
    for name, dt in (("float64", np.float64), ("float32", np.float32)):
        with jax.enable_x64(dt == np.float64):
            tp = true_plant(jax.tree.map(lambda v: jnp.asarray(v, dt), scn.plant), jnp.asarray(scn.T, dt))
            truth[name] = {k: np.asarray(v).tolist() for k, v in tp._asdict().items()}
    (out / "truth.json").write_text(json.dumps({"export": info.to_json(), "truth": truth}))
"""


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Every case exported once, in one process started as jdsmc.output starts its child (XLA
    without FMA: the golden runs are computed in it, not in a grandchild), with the truth's
    matrices as that process computes them."""
    import json
    import os
    import sys
    from pathlib import Path

    from jdsmc.output._golden import NO_FMA

    root = tmp_path_factory.mktemp("export")
    env = dict(os.environ, XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} {NO_FMA}".strip(), JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", CHILD, str(Path(__file__).parent), str(root)], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    return {i: (root / str(i), json.loads((root / str(i) / "truth.json").read_text())) for i in range(len(CASES))}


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


def _lib(path, double: bool, scheduled: bool):
    real = ctypes.c_double if double else ctypes.c_float
    lib = ctypes.CDLL(str(path))
    step = lib.jdsmc_step_scheduled if scheduled else lib.jdsmc_step
    step.restype = real
    step.argtypes = [ctypes.c_void_p, real, real, real, real, *([real] if scheduled else [])]
    lib.jdsmc_applied.restype = real
    lib.jdsmc_applied.argtypes = [ctypes.c_void_p]
    lib.jdsmc_init.argtypes = [ctypes.c_void_p]
    return lib, step


def _closed_loop(lib, step, truth: dict, x0, r, rd, q, dt):
    """The C law in the loop with the truth ``z(k+1) = G z(k) + Fu u(k) + Fd d(k)`` (d = 0), in
    ``dt`` scalar arithmetic in the order of jdsmc.plants.TruePlant.advance."""
    G = [[dt(v) for v in row] for row in truth["G"]]
    Fu, Fd = [dt(v) for v in truth["Fu"]], [dt(v) for v in truth["Fd"]]
    state = ctypes.create_string_buffer(256)
    lib.jdsmc_init(state)
    z = [dt(x0[0]), dt(x0[1])]
    zero = dt(0)
    u, alpha = np.empty(len(r)), np.empty(len(r))
    for k in range(len(r)):
        alpha[k] = z[0]
        u[k] = step(state, z[0], z[1], r[k], rd[k], *([] if q is None else [q[k]]))
        ua = dt(lib.jdsmc_applied(state))
        z = [(G[i][0] * z[0] + G[i][1] * z[1]) + Fu[i] * ua + Fd[i] * zero for i in range(2)]
    return u, alpha


@pytest.mark.parametrize("i", range(len(CASES)), ids=IDS)
def test_the_c_controller_replays_its_golden_vectors_and_flies_the_closed_loop(exported, i):
    out, info = exported[i]
    name, options, actuator = CASES[i]
    scheduled = "schedule" in options
    assert set(info["export"]["files"]) <= {p.name for p in out.iterdir()}
    assert "without FMA" in info["export"]["golden_rounding"]
    for double, tol, dt in PRECISIONS:
        # 1. the harness beside the code, on its own golden file
        res = subprocess.run([str(_build(out, double))], cwd=out, capture_output=True, text=True, check=True).stdout
        assert float(res.split("=")[-1].split()[0]) <= tol, res
        # 2. closed loop through ctypes: the C law drives the truth, against the JAX run of the same loop
        g = np.loadtxt(out / (GOLDEN if double else GOLDEN32), delimiter=",", skiprows=1)
        lib, step = _lib(_build(out, double, shared=True), double, scheduled)
        x0 = (g[0, 1], g[0, 2])
        u, alpha = _closed_loop(lib, step, info["truth"]["float64" if double else "float32"], x0, g[:, 3], g[:, 4],
                                g[:, 6] if scheduled else None, dt)
        # tanh in float: XLA's float32 tanh and the C library's tanhf differ by an ulp or two, which the
        # closed loop carries to 3.4e-5 deg (measured; the replay stays at 4e-7): docs/export.md
        loop_tol = 1e-4 if (options.get("switching") == "tanh" and not double) else tol
        np.testing.assert_allclose(u, g[:, 5], rtol=0, atol=loop_tol)
        np.testing.assert_allclose(alpha, g[:, 1], rtol=0, atol=loop_tol)
    if options.get("switching", "sign") == "sign" and name != "pid" and not actuator:  # the run switches: the band is crossed
        scn, law, params, sched = _case(i)
        ref = scn.references()
        with jax.enable_x64(True):
            from jdsmc.plants import discretize

            tr = jdsmc.simulate(discretize(scn.plant, scn.T), params, r=ref.r[0], rd=ref.rd[0], x0=list(scn.x0), law=law,
                                plant=scn.plant, actuator=scn.actuator)
        s = np.asarray(tr.s)[scn.N // 2:]
        assert np.any(s > 0) and np.any(s < 0)
    if actuator and not scheduled:
        g = np.loadtxt(out / GOLDEN, delimiter=",", skiprows=1)
        assert np.max(np.abs(g[:, 5])) > actuator["limit"]  # the limiter acted, and the C one matched the loop
    if "alpha_schedule" in options:  # the table is read at every step: the run crosses its entries, and it is not the fixed gains
        g = np.loadtxt(out / GOLDEN, delimiter=",", skiprows=1)
        sched = info["export"]["schedule"]
        assert sched["variable"] == options["alpha_schedule"][0] and sched["table_entries"] == 4 * (options["alpha_schedule"][1] - 1) + 1
        read = g[:, 1] if sched["variable"] == "alpha" else g[:, 3]
        entries = np.linspace(-options["alpha_schedule"][2], options["alpha_schedule"][2], sched["table_entries"])
        assert np.sum((entries > read.min()) & (entries < read.max())) >= 2
        assert "jd_table(&c" in (out / "jdsmc_controller.c").read_text()
        scn, law, params, _ = _case(i)
        ref = scn.references()
        with jax.enable_x64(True):
            from jdsmc.plants import discretize

            fixed = jdsmc.simulate(discretize(scn.plant, scn.T), params, r=ref.r[0], rd=ref.rd[0], x0=list(scn.x0), law=law,
                                   plant=scn.plant, actuator=scn.actuator)
        assert np.max(np.abs(np.asarray(fixed.u) - g[:, 5])) > 1e-3  # the same law at fixed gains flies otherwise
    if scheduled:
        g = np.loadtxt(out / GOLDEN, delimiter=",", skiprows=1)
        knots = np.asarray(info["export"]["schedule"]["Q_knots_Pa"])
        assert g[0, 6] < knots[0] and g[-1, 6] > knots[-1]  # the run crosses every knot and both clamped ends
        assert "jdsmc_step_scheduled" in (out / "jdsmc_controller.h").read_text()


def test_the_harness_fails_on_a_controller_output_that_is_not_finite_and_on_an_empty_file(exported):
    """issue 50: golden_check.c reported 'max |u - u_golden| = 0.000e+00', exit 0, when the controller returned NaN
    from step 9 on (NaN > worst is false), and passed a header-only file with 0 steps. A NaN difference now fails."""
    out, _ = exported[0]
    harness = _build(out, True)
    lines = (out / GOLDEN).read_text().splitlines()
    # a golden u that is not finite (the controller holds a bad input sample itself: the next test)
    bad = [lines[0], *lines[1:10], *(",".join([*ln.split(",")[:5], "nan", *ln.split(",")[6:]]) for ln in lines[10:20])]
    (out / "nan.csv").write_text("\n".join(bad) + "\n")
    r = subprocess.run([str(harness), "nan.csv"], cwd=out, capture_output=True, text=True)
    assert r.returncode == 1 and "NOT finite from step k = 9" in r.stdout, (r.returncode, r.stdout)
    (out / "empty.csv").write_text(lines[0] + "\n")
    r = subprocess.run([str(harness), "empty.csv"], cwd=out, capture_output=True, text=True)
    assert r.returncode == 1 and "no steps after the header" in r.stderr, (r.returncode, r.stderr)
    assert subprocess.run([str(harness)], cwd=out, capture_output=True, text=True).returncode == 0  # its own golden file passes


@pytest.mark.parametrize("i", [5, 9, 11], ids=[IDS[5], IDS[9], IDS[11]])  # a limiter, a Q schedule, an alpha table
def test_a_bad_sample_is_held_and_the_next_good_one_continues_as_if_it_never_came(exported, i):
    """issue 50: NaN or infinite inputs went through the limiter (jdsmc_applied() NaN past the limit) and left dhat
    and theta NaN until jdsmc_init. Now such a sample is held: the state is untouched, the last output returned,
    the actuator keeps its command, the sample counted; the run after it equals the run without it, bit for bit."""
    out, _ = exported[i]
    scheduled = "schedule" in CASES[i][1]
    g = np.loadtxt(out / GOLDEN, delimiter=",", skiprows=1)
    lib, step = _lib(_build(out, True, shared=True), True, scheduled)
    lib.jdsmc_held.restype = ctypes.c_ulong
    lib.jdsmc_held.argtypes = [ctypes.c_void_p]

    def fly(bad_at=None, bad=None):
        state = ctypes.create_string_buffer(256)
        lib.jdsmc_init(state)
        u, applied = [], []
        for k in range(len(g)):
            if k == bad_at:
                before = lib.jdsmc_applied(state)
                held = step(state, *bad, *([float("nan")] if scheduled else []))
                assert held == (u[-1] if u else 0.0) and lib.jdsmc_applied(state) == before and lib.jdsmc_held(state) == 1
            u.append(step(state, *g[k, 1:5], *([g[k, 6]] if scheduled else [])))
            applied.append(lib.jdsmc_applied(state))
        return np.array(u), np.array(applied), lib.jdsmc_held(state)

    clean, clean_applied, none = fly()
    assert none == 0
    for bad in ([float("nan"), 0.0, 0.0, 0.0], [0.0, float("inf"), 0.0, 0.0], [0.0, 0.0, float("-inf"), float("nan")]):
        u, applied, n_held = fly(40, bad)
        assert n_held == 1 and np.array_equal(u, clean) and np.array_equal(applied, clean_applied) and np.all(np.isfinite(applied))


def test_the_golden_runs_are_the_same_computed_op_by_op_or_compiled_without_fma():
    """Two independent ways to round every operation once agree bit for bit; XLA's own compiled,
    FMA-contracted run differs (which is why the golden runs are not that one)."""
    import jax.numpy as jnp

    import jdsmc.output._golden as golden

    scn = _scenario().replace(horizon=0.5, steady_start=0.2)
    law, params = jdsmc.laws.IMPROVED, scn.params
    child, how = golden.golden_runs(scn, law, params)
    assert "child process" in how
    req = golden._request(scn, law, params, 0, None)
    with jax.disable_jit():
        eager = golden._run(req, np.float32)
    np.testing.assert_array_equal(child["float32"]["u"], eager["u"])
    with jax.enable_x64(True):
        jit64 = golden._run(req, np.float64)  # in this process: FMA-contracted where XLA chooses
    assert np.max(np.abs(jit64["u"] - child["float64"]["u"])) < 1e-9
    assert jnp.asarray(child["float32"]["u"]).dtype == jnp.float32


def test_every_built_in_law_exports_and_a_users_own_law_says_it_cannot(tmp_path):
    assert set(EXPORTABLE) == set(jdsmc.laws.names()) - {n for n in jdsmc.laws.names() if n not in EXPORTABLE}
    mine = jdsmc.laws.IMPROVED.replace(name="mine")
    with pytest.raises(jdsmc.ConfigError, match="law 'mine' has no C form"):
        export_c(_scenario(), mine, jdsmc.PAPER_IMPROVED, tmp_path)
    scn = _scenario()  # issue 50: a golden command that is not one of the scenario's was exported as command 1, silently
    for bad in (len(scn.commands), -1, 0.0, True):
        with pytest.raises(jdsmc.ConfigError, match=rf"golden_command = {bad!r}: must be an integer in 0 \.\. {len(scn.commands) - 1}"):
            export_c(scn, jdsmc.laws.IMPROVED, jdsmc.PAPER_IMPROVED, tmp_path, golden_command=bad)
    with pytest.raises(jdsmc.ConfigError, match="export_c: params is a PidParams, not law improved's"):  # was an AttributeError
        export_c(scn, jdsmc.laws.IMPROVED, jdsmc.laws.get("pid").params(), tmp_path)
    assert not any(tmp_path.iterdir())  # refused before anything was written
    (tmp_path / GOLDEN).write_text("mine\n")  # issue 50: export_c replaced a user's golden.csv
    with pytest.raises(jdsmc.ConfigError, match=rf"export_c: {tmp_path / GOLDEN} exists; pass overwrite=True"):
        export_c(scn, jdsmc.laws.IMPROVED, jdsmc.PAPER_IMPROVED, tmp_path)
    assert (tmp_path / GOLDEN).read_text() == "mine\n" and sorted(p.name for p in tmp_path.iterdir()) == [GOLDEN]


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


def test_jdsmc_export_of_an_envelope_tunes_gains_file_exports_its_schedule_and_with_fixed_its_fixed_gains(tmp_path, capsys):
    import json

    from jdsmc.cli import main
    from jdsmc.sim import fixed_schedule, log_q_knots, schedule_json

    scn = jdsmc.load_scenario("envelope")
    law = scn.law
    sched = fixed_schedule(law, scn.params, log_q_knots(3e3, 6e4, 3), scn.T, {"g": 1.0})
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps({"scenario": "envelope", "law": law.name, "tuned": law.as_dict(scn.params),
                                 "schedule": schedule_json(law, sched, scn.T), "envelope": {"scheduled_model": True}}))
    out = tmp_path / "C"
    assert main(["export", "--from", str(gains), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "3-knot gain schedule" in text and "note: the schedule was tuned with the design model scheduled" in text
    assert "jdsmc_step_scheduled" in (out / "jdsmc_controller.h").read_text()
    info = json.loads((out / "export.json").read_text())
    assert info["schedule"]["knots"] == 3 and "fixed" in info["schedule"]["design_model"] and "note" in info
    assert open(out / "golden.csv").readline().strip() == "k,alpha,omega,r,rd,u,q_pa"
    res = subprocess.run([CC, *FLAGS, "-DJDSMC_DOUBLE", "golden_check.c", "jdsmc_controller.c", "-lm", "-o", "gc"], cwd=out,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert float(subprocess.run(["./gc"], cwd=out, capture_output=True, text=True, check=True).stdout.split("=")[-1].split()[0]) <= TOL64
    assert main(["export", "--from", str(gains), "--out", str(tmp_path / "F"), "--fixed"]) == 0
    assert "jdsmc_step(" in (tmp_path / "F" / "jdsmc_controller.h").read_text()
    assert "#define JDSMC_SCHEDULED 0" in (tmp_path / "F" / "jdsmc_controller.h").read_text()


TWO = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "pitch_a_controller.h"
#include "pitch_b_controller.h"
/* both controllers in one program, each fed its own golden inputs: prints each one's max |u - golden u| */
static double run(const char *file, int which) {
    FILE *f = fopen(file, "r"); char line[512]; double worst = 0;
    pitch_a_state a; pitch_b_state b; pitch_a_init(&a); pitch_b_init(&b);
    if (!f || !fgets(line, sizeof line, f)) return 1e9;
    while (fgets(line, sizeof line, f)) {
        double k, al, om, r, rd, u, got;
        if (sscanf(line, "%lf,%lf,%lf,%lf,%lf,%lf", &k, &al, &om, &r, &rd, &u) != 6) return 1e9;
        got = which ? (double)pitch_b_step(&b, al, om, r, rd) : (double)pitch_a_step(&a, al, om, r, rd);
        if (fabs(got - u) > worst) worst = fabs(got - u);
    }
    fclose(f);
    return worst;
}
int main(int argc, char **argv) { (void)argc; printf("%.3g %.3g\n", run(argv[1], 0), run(argv[2], 1)); return 0; }
"""


def test_two_controllers_exported_with_prefixes_link_into_one_program(tmp_path):
    """export_c(prefix=...): the public names and the files under a prefix, so that two exported
    controllers (here the improved law and PID) compile and link into one program, each matching
    its own golden run; a bad prefix is one line."""
    scn = _scenario()
    a = export_c(scn, jdsmc.laws.IMPROVED, scn.params, tmp_path / "a", prefix="pitch_a")
    b = export_c(scn, jdsmc.laws.get("pid"), jdsmc.laws.get("pid").params(), tmp_path / "b", prefix="pitch_b")
    assert b.law == "pid" and b.files[1] == "pitch_b_controller.c"
    assert a.files[:2] == ("pitch_a_controller.h", "pitch_a_controller.c") and a.to_json()["prefix"] == "pitch_a"
    for d, name in ((tmp_path / "a", "pitch_a"), (tmp_path / "b", "pitch_b")):
        text = (d / f"{name}_controller.h").read_text() + (d / f"{name}_controller.c").read_text() + (d / "golden_check.c").read_text()
        assert "jdsmc_" not in text and f"{name.upper()}_CONTROLLER_H" in text
        r = subprocess.run([CC, *FLAGS, "-DJDSMC_DOUBLE", "golden_check.c", f"{name}_controller.c", "-lm", "-o", "check"], cwd=d,
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        out = subprocess.run(["./check"], cwd=d, capture_output=True, text=True, check=True).stdout
        assert float(out.split("=")[-1].split()[0]) <= TOL64, out
    (tmp_path / "two.c").write_text(TWO)
    r = subprocess.run([CC, *FLAGS, "-DJDSMC_DOUBLE", "-Ia", "-Ib", "two.c", "a/pitch_a_controller.c", "b/pitch_b_controller.c", "-lm", "-o", "two"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr  # no duplicate symbol, no include-guard clash
    out = subprocess.run(["./two", "a/golden.csv", "b/golden.csv"], cwd=tmp_path, capture_output=True, text=True, check=True).stdout
    assert max(float(v) for v in out.split()) <= TOL64, out  # measured: 0 and 0
    for bad in ("Pitch", "jd", "jd_x", "a-b", "x_", ""):
        with pytest.raises(jdsmc.ConfigError, match=f"prefix = {bad!r}: must be a lower-case C identifier"):
            export_c(scn, jdsmc.laws.IMPROVED, scn.params, tmp_path / "c", prefix=bad)
