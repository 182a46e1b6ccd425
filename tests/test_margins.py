"""Stability margins (docs/model.md §14): closed forms, python-control, eigenvalues at the margin
gains, width independence, gradients of the soft disk margin, bad input, the CLI."""

import json
import math
import warnings

import control  # python-control, in the [test] extra: the margins are checked against it in CI too
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jdsmc
import tuning
from jdsmc.analysis import alpha_for, design_loop, linearize, soft_disk_margin, stability_margins
from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.laws import Law, Param, Signals, make_params_type

T = 0.005


@make_params_type
class StaticParams:
    PARAMS = (Param("k", 0.8, lower=0.0, lower_open=True),)
    k: jax.Array


def _static_step(law, coef, state, inp):
    u = -coef * inp.x[0]
    z = jnp.zeros_like(u)
    return state, u, Signals(s=z, dhat=z, theta=z)


STATIC = Law(name="static", params_type=StaticParams, init_fn=lambda law, c, R0: (), step_fn=_static_step,
             prepare_fn=lambda law, p, model: p.k)
# x(k+1) = 0.5 x(k) + u: with u = -k alpha the loop transfer is L(z) = k / (z - 0.5)
FIRST_ORDER = jdsmc.DiscretePlant(G=np.array([[0.5, 0.0], [0.0, 0.0]]), F=np.array([1.0, 0.0]), T=T)


def test_closed_form_static_gain_loop():
    k = 0.8
    m = stability_margins(linearize(STATIC, StaticParams(k=k), FIRST_ORDER))
    assert m.stable
    # the pole 0.5 - gamma k leaves the unit circle at gamma k = 1.5: GM = 1.5 / k, at z = -1 (Nyquist)
    assert m.gain_db_upper == pytest.approx(20 * math.log10(1.5 / k), rel=1e-9)
    assert m.gain_db_lower is None
    assert "gain_db.lower" in m.to_json()["unbounded"]  # its null means infinite: no crossing below 1
    assert m.frequencies_rad_s["phase_crossover_upper"] == pytest.approx(math.pi / T)
    bad = stability_margins(linearize(STATIC, StaticParams(k=2.0), FIRST_ORDER))  # gamma k beyond 1.5: unstable
    assert not bad.stable and bad.to_json()["unbounded"] == [] and set(bad.frequencies_rad_s) == set(m.frequencies_rad_s)
    # |L| = 1 where |e^{j th} - 0.5| = k: cos th = (1.25 - k^2) / 1
    th = math.acos(1.25 - k**2)
    pm = 180.0 - math.degrees(math.atan2(math.sin(th), math.cos(th) - 0.5))
    assert m.phase_deg == pytest.approx(pm, rel=1e-9)
    assert m.delay_samples == pytest.approx(math.radians(pm) / th, rel=1e-9)
    # |S - 1/2| = |z - 1.3| / (2 |z + 0.3|), largest at z = -1: alpha = 2 * 0.7 / 2.3
    assert m.disk_alpha == pytest.approx(1.4 / 2.3, rel=1e-9)
    assert m.disk_phase_deg == pytest.approx(math.degrees(2 * math.atan(m.disk_alpha / 2)), rel=1e-12)


def _pc_loop(loop):
    A, B, C = (np.asarray(a) for a in loop.open_loop())
    return control.ss(A, B[:, None], -C[None, :], 0, dt=T)


CANDIDATES = [
    ("improved", jdsmc.PAPER_IMPROVED),  # the other laws: the full suite (9 s each)
    pytest.param("traditional", jdsmc.PAPER_TRADITIONAL, marks=pytest.mark.slow),
    pytest.param("pid", None, marks=pytest.mark.slow),
    pytest.param("power_rate", None, marks=pytest.mark.slow),
    pytest.param("super_twisting", None, marks=pytest.mark.slow),
]


@pytest.mark.parametrize("name,params", CANDIDATES)
def test_margins_agree_with_python_control_and_eigenvalues(name, params):
    law = jdsmc.laws.get(name)
    params = law.params() if params is None else params
    dp = jdsmc.discretize(jdsmc.PitchPlant(), T)
    loop = linearize(law, params, dp, width=0.05)
    m = stability_margins(loop)
    assert m.stable
    sys = _pc_loop(loop)
    # the frequency response, 1e-6 relative
    w = np.geomspace(1e-3, math.pi / T, 400)
    with jax.enable_x64(True):
        ours = np.asarray(loop.response(jnp.asarray(w * T)))
    theirs = np.squeeze(sys(np.exp(1j * w * T)))
    np.testing.assert_allclose(ours, theirs, rtol=1e-6)
    # python-control's frequency-response route on a dense grid (its polynomial route can be wrong
    # near z = 1 at this small T); it skips the Nyquist point, where our upper gain margins sit
    wd = np.geomspace(1e-4, math.pi / T, 20001)[:-1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(sys, wd))
        dm, dgm, dpm = control.disk_margins(sys, wd)
    assert m.phase_deg == pytest.approx(pm, rel=1e-3)
    assert m.frequencies_rad_s["gain_crossover"] == pytest.approx(wgc, rel=1e-3)
    assert m.disk_alpha == pytest.approx(dm, rel=1e-3)
    assert m.disk_gain_db[1] == pytest.approx(dgm, rel=1e-3)
    assert m.disk_phase_deg == pytest.approx(dpm, rel=1e-3)
    if m.gain_db_lower is not None:
        assert 20 * math.log10(gm) == pytest.approx(m.gain_db_lower, rel=1e-3)
    # gain margins: at the margin gain the closed loop sits on the unit circle; inside below, outside above
    with jax.enable_x64(True):
        rho = lambda k: float(np.max(np.abs(np.linalg.eigvals(np.asarray(loop.closed_loop(k))))))  # noqa: E731
        for gdb, inward in ((m.gain_db_upper, 1), (m.gain_db_lower, -1)):
            if gdb is None:
                continue
            k = 10 ** (gdb / 20)
            assert rho(k) == pytest.approx(1.0, abs=1e-6)
            assert rho(k * (1 - inward * 1e-3)) < 1.0 < rho(k * (1 + inward * 1e-3))


def test_unforced_observer_is_not_mistaken_for_instability():
    """g = 0: the observer state keeps its value (eigenvalue 1) but nothing drives it."""
    dp = jdsmc.discretize(jdsmc.PitchPlant(), T)
    m = stability_margins(linearize(jdsmc.laws.IMPROVED, jdsmc.PAPER_IMPROVED.replace(g=0.0, c2=0.0), dp, width=0.05))
    assert m.stable and m.spectral_radius < 1


def test_pid_margins_do_not_depend_on_width():
    pid = jdsmc.laws.get("pid")
    dp = jdsmc.discretize(jdsmc.PitchPlant(), T)
    a, b = (stability_margins(linearize(pid, pid.params(), dp, width=w)) for w in (0.01, 1.0))
    assert a.phase_deg == pytest.approx(b.phase_deg, rel=1e-12) and a.gain_db_upper == pytest.approx(b.gain_db_upper, rel=1e-12)
    assert a.disk_alpha == pytest.approx(b.disk_alpha, rel=1e-12)


def test_soft_disk_margin_gradient_matches_finite_differences():
    dp = jdsmc.discretize(jdsmc.PitchPlant(), T)
    theta = jnp.geomspace(1e-3, jnp.pi, 256)
    law = jdsmc.laws.IMPROVED

    def f(v):
        return soft_disk_margin(design_loop(law, jdsmc.Gains(*v), dp, jnp.asarray(0.05)), theta)

    v = jnp.asarray([5.0, 1.0, 2.0, 1.0, 0.5])
    g = np.asarray(jax.grad(f)(v))
    fd = np.array([(float(f(v + e)) - float(f(v - e))) / 2e-6 for e in np.eye(5) * 1e-6])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-8)
    # a lower bound on the dense disk margin (log-sum-exp over 256 points adds at most log(256) / 200 to the peak), within 5 %
    dense = stability_margins(linearize(law, jdsmc.Gains(*v), dp, width=0.05)).disk_alpha
    assert float(f(v)) <= dense * (1 + 1e-9) and float(f(v)) > 0.95 * dense


def test_alpha_for_goals():
    assert alpha_for(6.0) == pytest.approx(2 * (10**0.3 - 1) / (10**0.3 + 1))
    assert alpha_for(phase_deg=45.0) == pytest.approx(2 * math.tan(math.radians(22.5)))
    assert alpha_for() == 0.0


def test_unstable_loop_reports_no_margins():
    m = stability_margins(linearize(STATIC, StaticParams(k=2.0), FIRST_ORDER))  # pole at 0.5 - 2 = -1.5
    assert not m.stable and m.gain_db_upper is None and m.phase_deg is None and not m.meets()
    assert m.to_json()["stable"] is False


def test_law_that_does_not_settle_at_rest_is_refused():
    def drifting(law, coef, state, inp):
        z = jnp.zeros_like(inp.x[0])
        return state + 1.0, z, Signals(s=z, dhat=z, theta=z)

    law = Law(name="drift", params_type=StaticParams, init_fn=lambda law, c, R0: jnp.zeros(()), step_fn=drifting,
              prepare_fn=lambda law, p, model: p.k)
    with pytest.raises(ConfigError, match="does not settle at rest"):
        linearize(law, StaticParams(k=1.0), FIRST_ORDER)


def test_margins_api_and_cli(tmp_path, capsys):
    scn = jdsmc.load_scenario("robust").replace(horizon=1.0, steady_start=0.5)
    m = tuning.margins(scn)
    assert m.stable and m.boundary_layer and m.width == 0.05 and not m.meets()  # the paper's gains: 5.85 dB < 6 dB
    assert m.gain_db_upper == pytest.approx(5.85, abs=0.01) and m.phase_deg == pytest.approx(53.2, abs=0.1)
    p = tmp_path / "s.toml"
    p.write_text('T = 0.005\nhorizon = 0.5\nsteady_start = 0.25\n[[command]]\nkind = "step"\n'
                 '[gains]\nc1 = 5.0\nc2 = 1.0\nq = 2.0\neps = 1.0\ng = 0.95\n')
    out = tmp_path / "m"
    assert main(["margins", "--scenario", str(p), "--seeds", "4", "--out", str(out)]) == 0
    data = json.loads((out / "margins.json").read_text())
    for k in ("stable", "gain_db", "phase_deg", "delay_ms", "disk", "time_domain"):
        assert k in data
    assert set(data["gain_db"]) == {"upper", "lower"} and set(data["disk"]) == {"alpha", "gain_db", "phase_deg"}
    assert {"gain_upper", "gain_lower", "delay_samples"} <= set(data["time_domain"])
    assert (out / "margins.png").stat().st_size > 0
    text = capsys.readouterr().out
    assert "inside the boundary layer" in text and "MIL-F-9490D" in text


@pytest.mark.parametrize("extra,match", [
    ("[tuning]\nmargin_gan_db = 6.0\n", "did you mean 'margin_gain_db'"),
    ("[tuning]\nmargin_gain_db = -6.0\n", "margin_gain_db = -6.0"),
    ("[tuning]\nmargin_phase_deg = 95.0\n", "margin_phase_deg = 95.0"),
])
def test_bad_margin_goals_exit_2(tmp_path, capsys, extra, match):
    p = tmp_path / "s.toml"
    p.write_text('T = 0.005\nhorizon = 0.5\nsteady_start = 0.25\n' + extra + '[gains]\nc1 = 5.0\nc2 = 1.0\nq = 2.0\neps = 1.0\ng = 0.95\n')
    assert main(["margins", "--scenario", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


def test_margin_goal_penalty_is_zero_when_met_and_positive_when_not():
    from tuning.losses import margin_goal

    scn = jdsmc.load_scenario("robust")
    assert margin_goal(scn.law, scn.tuning) is None
    import dataclasses

    goal = scn.replace(tuning=dataclasses.replace(scn.tuning, margin_gain_db=6.0, margin_phase_deg=45.0))
    pen = margin_goal(goal.law, goal.tuning).penalty
    model = scn.model()
    assert float(pen(jdsmc.PAPER_IMPROVED, model)) > 0  # alpha 0.65 < 0.83
    assert float(pen(jdsmc.PAPER_TRADITIONAL, model)) == 0.0  # alpha 1.57



def test_envelope_margins_fixed_and_scheduled_model():
    """At the design point both equal the design loop's; with the scheduled model the paper's law
    (which inverts its model) keeps them nearly constant, with the fixed model they move with Q."""
    from tuning.margins import envelope_margins

    scn = jdsmc.load_scenario("robust")
    design = tuning.margins(scn).disk_alpha
    op_h, op_m = 35.0, 1950.0 / float(jdsmc.operating_point(35.0, 1.0).a)
    h, M = np.array([op_h, 30.0, 45.0]), np.array([op_m, 8.0, 5.0])
    sched = envelope_margins(scn, None, h, M, scheduled=True)
    fixed = envelope_margins(scn, None, h, M, scheduled=False)
    assert sched["disk_alpha"][0] == pytest.approx(design, rel=1e-3) and fixed["disk_alpha"][0] == pytest.approx(design, rel=1e-3)
    assert np.ptp(sched["disk_alpha"]) < 0.01
    assert not fixed["stable"][1] and fixed["stable"][2] and fixed["disk_alpha"][2] > design  # 53.6 kPa: unstable; 2.6 kPa: more margin


def test_a_law_without_switching_gets_no_switching_width_line(tmp_path, capsys):
    """issue 35: `margins --law pid` printed a switching-width line for a law without switching."""
    import json

    from jdsmc.cli import main

    assert not jdsmc.laws.get("pid").switches and jdsmc.laws.get("improved").switches
    assert main(["margins", "--law", "pid", "--seeds", "0", "--out", str(tmp_path / "m")]) == 0
    out = capsys.readouterr().out
    assert "the law has no switching function" in out and "switching smooth at width" not in out
    m = json.loads((tmp_path / "m" / "margins.json").read_text())
    assert m["width"] is None and m["boundary_layer"] is False


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7])
def test_solve_small_solves_as_lapack_does_with_pivoting(n):
    """The batched margins' solve (no LAPACK call) against NumPy's LAPACK solve, real and complex,
    including matrices that need a row exchange (a zero or tiny leading entry)."""
    from jdsmc.analysis._linear_loop import solve_small

    rng = np.random.default_rng(n)
    with jax.enable_x64(True):
        for trial in range(30):
            M = rng.normal(size=(n, n)) + (1j * rng.normal(size=(n, n)) if trial % 2 else 0)
            if trial % 3 == 0 and n > 1:
                M[0, 0] = 0.0 if trial % 2 else 1e-14  # only pivoting solves this accurately
            b = rng.normal(size=n) + 1j * rng.normal(size=n)
            M = M.astype(complex)
            x = np.asarray(solve_small(jnp.asarray(M), jnp.asarray(b)))
            ref = np.linalg.solve(M, b)
            assert np.max(np.abs(x - ref)) <= 1e-13 * np.linalg.cond(M) * np.max(np.abs(ref))


def test_the_batched_margins_program_holds_no_lapack_call():
    """A batched LAPACK solve over a few million frequency points sometimes never returned on XLA:CPU
    (every thread idle, seen at 29 956 plants x 1 000 frequencies); the batched program solves by
    solve_small instead. Lowered, it has no LAPACK custom call, while the per-loop response still does."""
    from jdsmc.analysis import frequency_grid
    from jdsmc.analysis._linear_loop import loop_response
    from jdsmc.analysis._margins import _sampled, minimal_controller64
    from jdsmc.sim import sample_plant

    scn = jdsmc.load_scenario("robust")
    with jax.enable_x64(True):
        plants = jax.vmap(lambda k: sample_plant(k, scn.plant, scn.uncertainty))(jax.random.split(jax.random.key(3), 2))
        plants = jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), plants)
        _, ctrl = minimal_controller64(scn.law, scn.params, scn.model(), None)
        ctrl = tuple(jnp.broadcast_to(jnp.asarray(a, jnp.float64), (2, *jnp.shape(a))) for a in ctrl)  # one per plant
        hlo = _sampled.lower(ctrl, plants, None, jnp.asarray(scn.T), frequency_grid(16, jnp.float64)).as_text()
        A, B, C = jnp.eye(3) * 0.5, jnp.ones(3), jnp.ones(3)
        one = loop_response.lower(A, B, C, jnp.linspace(0.1, 1.0, 4)).as_text()
    assert "lapack" in one.lower()  # the check can see a LAPACK call where there is one
    assert "lapack" not in hlo.lower()
