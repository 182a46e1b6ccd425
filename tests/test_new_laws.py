"""The laws of docs/model.md §10 beyond the paper: power_rate, super_twisting, pid.

Each against a plain-NumPy loop written from docs/model.md §10 (float64, 1e-9), a finite-difference gradient
check, and a property test of its defining fact.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jdsmc
from jdsmc import laws

T = 0.005
DP = jdsmc.discretize(jdsmc.PitchPlant(), T)
G, F = np.asarray(DP.G), np.asarray(DP.F)
N = 400


def _signals(seed=0):
    rng = np.random.default_rng(seed)
    ref = jdsmc.sine(N, T)
    return np.asarray(ref.r), np.asarray(ref.rd), 0.3 * rng.standard_normal(N)


def _reach_numpy(name, p, s, v):
    """docs/model.md §10's reaching laws: the target s(k+1) and the next v."""
    pw = lambda s, a: np.abs(s) ** a * np.sign(s)  # noqa: E731
    if name == "power_rate":
        return (1 - p["q"] * T) * s - p["k"] * T * pw(s, p["p"]), v
    if name == "super_twisting":
        return s - p["k1"] * T * pw(s, 0.5) + T * v, v - p["k2"] * T * np.sign(s)
    raise AssertionError(name)


def smc_numpy(name, p, r, rd, d, x0=(-3.0, 0.0)):
    """docs/model.md §3's surface, equivalent control and observer with docs/model.md §10's reaching law ``name``."""
    Ce = np.array([p["c1"], 1.0])
    CeF = Ce @ F
    x = np.array(x0, float)
    theta = e_prev = dhat = v = 0.0
    target_prev = None
    R_prev = np.array([r[0], rd[0]])
    us = np.zeros(N)
    for k in range(N):
        R = np.array([r[k], rd[k]])
        R1 = 2 * R - R_prev
        e = r[k] - x[0]
        theta += p["c2"] * T * e_prev
        s = Ce @ (R - x) + theta
        if k >= 1:
            dhat += p["g"] / CeF * (target_prev - s)
        target, v_next = _reach_numpy(name, p, s, v)
        u = -dhat + (Ce @ R1 - Ce @ G @ x - target + theta + p["c2"] * T * e) / CeF
        us[k] = u
        x = G @ x + F * (u + d[k])
        e_prev, target_prev, R_prev, v = e, target, R, v_next
    return us


def pid_numpy(p, r, rd, d, x0=(-3.0, 0.0), limit=None):
    sb = np.sign(F[1])
    x = np.array(x0, float)
    integral = e_prev = 0.0
    us = np.zeros(N)
    held = False
    for k in range(N):
        e = r[k] - x[0]
        if not held:
            integral += T * e_prev
        u = sb * (p["Kp"] * e + p["Ki"] * integral + p["Kd"] * (rd[k] - x[1]))
        ua = u if limit is None else float(np.clip(u, -limit, limit))
        held = ua != u
        us[k] = ua
        x = G @ x + F * (ua + d[k])
        e_prev = e
    return us


PARAMS = {
    "power_rate": dict(c1=5.0, c2=1.0, q=2.0, k=1.5, p=0.5, g=0.9),
    "super_twisting": dict(c1=5.0, c2=1.0, k1=3.0, k2=2.0, g=0.9),
}


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_smc_laws_match_a_numpy_loop(name):
    r, rd, d = _signals()
    law = laws.get(name)
    tr = jdsmc.simulate(DP, law.params(**PARAMS[name]), r=r, rd=rd, d=d, x0=[-3.0, 0.0], law=law)
    np.testing.assert_allclose(np.asarray(tr.u), smc_numpy(name, PARAMS[name], r, rd, d), rtol=0, atol=1e-9)


@pytest.mark.parametrize("limit", [None, 4.0])
def test_pid_matches_a_numpy_loop_with_and_without_the_limiter(limit):
    r, rd, d = _signals(1)
    p = dict(Kp=4.0, Ki=3.0, Kd=1.5)
    act = None if limit is None else jdsmc.Actuator(limit=limit)
    tr = jdsmc.simulate(DP, laws.PID.params(**p), r=r, rd=rd, d=d, x0=[-3.0, 0.0], law=laws.PID, actuator=act)
    np.testing.assert_allclose(np.asarray(tr.u_applied), pid_numpy(p, r, rd, d, limit=limit), rtol=0, atol=1e-9)


def _fd_check(law, params, names, smooth=True):
    r, rd, d = _signals(2)
    law = law.replace(switching="tanh", width=0.1) if smooth else law

    def cost(vals):
        p = law.params(**{**law.as_dict(params), **dict(zip(names, vals, strict=True))})
        tr = jdsmc.simulate(DP, p, r=r, rd=rd, d=d, x0=[-3.0, 0.0], law=law)
        return jnp.sum(tr.e**2) * T + 1e-3 * jnp.sum(jnp.diff(tr.u) ** 2)

    v0 = jnp.asarray([float(getattr(params, n)) for n in names])
    g = jax.grad(cost)(v0)
    for i in range(len(names)):
        h = 1e-6 * max(1.0, abs(float(v0[i])))
        fd = (cost(v0.at[i].add(h)) - cost(v0.at[i].add(-h))) / (2 * h)
        np.testing.assert_allclose(float(g[i]), float(fd), rtol=1e-5, atol=1e-9, err_msg=names[i])


def test_power_rate_gradients_match_finite_differences():
    law = laws.get("power_rate")
    _fd_check(law, law.params(**PARAMS["power_rate"]), ["c1", "q", "k", "p", "g"])


def test_super_twisting_gradients_match_finite_differences():
    law = laws.get("super_twisting")
    _fd_check(law, law.params(**PARAMS["super_twisting"]), ["c1", "c2", "k1", "k2", "g"])


def test_pid_gradients_match_finite_differences():
    _fd_check(laws.PID, laws.PID.params(Kp=4.0, Ki=3.0, Kd=1.5), ["Kp", "Ki", "Kd"], smooth=False)


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_without_disturbance_and_with_exact_preview_the_reaching_law_holds_exactly(name):
    """d = 0, model = plant and a command whose extrapolation is exact (a ramp, from k = 1 on: R(-1)
    is taken as R(0)): s(k+1) equals the reaching law's target from s(k) at every step (g = 0)."""
    law = laws.get(name)
    p = dict(PARAMS[name], g=0.0, c2=0.0)
    k = np.arange(N) * T
    r, rd = 0.2 * k, np.full(N, 0.2)
    tr = jdsmc.simulate(DP, law.params(**p), r=r, rd=rd, x0=[-3.0, 0.0], law=law)
    s = np.asarray(tr.s)
    _, v = _reach_numpy(name, p, s[0], 0.0)
    for i in range(1, N - 1):
        target, v = _reach_numpy(name, p, s[i], v)
        assert abs(s[i + 1] - target) < 1e-9 * max(1.0, abs(s[i])), (i, s[i + 1], target)


def test_pid_without_integral_decays_as_the_closed_loop_matrix():
    """Ki = 0, nominal plant, r = 0, d = 0: x(k+1) = (G + F K) x(k), K = -sign(F[1]) [Kp, Kd]."""
    Kp, Kd = 4.0, 1.5
    tr = jdsmc.simulate(DP, laws.PID.params(Kp=Kp, Ki=0.0, Kd=Kd), r=np.zeros(N), rd=np.zeros(N), x0=[-3.0, 2.0], law=laws.PID)
    K = -np.sign(F[1]) * np.array([Kp, Kd])
    A = G + np.outer(F, K)
    x = np.array([-3.0, 2.0])
    for i in range(N):
        np.testing.assert_allclose([tr.alpha[i], tr.omega[i]], x, rtol=0, atol=1e-10)
        x = A @ x


def test_pid_anti_windup_prevents_windup_at_the_elevator_limit():
    """A 6 deg step with the elevator at +-5 deg: without anti-windup the integrator winds up while
    saturated and the response overshoots far more; conditional integration keeps it small."""
    k = np.arange(2000) * T
    r, rd = np.where(k >= 0, 6.0, 0.0), np.zeros(2000)
    act = jdsmc.Actuator(limit=5.0)
    p = laws.PID.params(Kp=4.0, Ki=8.0, Kd=1.5)

    def overshoot(law):
        tr = jdsmc.simulate(DP, p, r=r, rd=rd, x0=[0.0, 0.0], law=law, actuator=act)
        return float(np.max(np.asarray(tr.alpha)) - 6.0)

    aware, wound = overshoot(laws.PID), overshoot(laws.PID.replace(integral="always"))
    assert aware < 0.5 * wound and wound > 0.5, (aware, wound)


@pytest.mark.parametrize(
    "argv,match",
    [
        (["simulate", "--law", "pid", "--params", "c1=3", "--out", "x"], r"unknown parameter 'c1' of law pid; its parameters are Kp, Ki, Kd"),
        (["simulate", "--law", "power_rate", "--params", "p=1.5", "--out", "x"], r"power_rate parameter p = 1.5: must be in \(0, 1\)"),
        (["simulate", "--law", "super_twisting", "--params", "k3=1", "--out", "x"], r"unknown parameter 'k3' of law super_twisting \(did you mean 'k2'\?\)"),
        (["simulate", "--law", "pdi", "--out", "x"], r"did you mean 'pid'"),
    ],
)
def test_new_laws_on_the_command_line_give_one_line(argv, match, capsys):
    import re

    from jdsmc.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err), err


def test_a_pid_scenario_with_a_params_table(tmp_path, capsys):
    from jdsmc.cli import main

    p = tmp_path / "pid.toml"
    p.write_text('law = "pid"\nhorizon = 0.5\nsteady_start = 0.25\n[[command]]\nkind = "step"\n[params]\nKp = 5.0\nKi = 4.0\nKd = 2.0\n')
    assert main(["simulate", "--scenario", str(p), "--out", str(tmp_path / "o")]) == 0
    p.write_text(p.read_text().replace("Kd = 2.0", "Kdd = 2.0"))
    assert main(["simulate", "--scenario", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "unknown key 'params.Kdd' (did you mean 'Kd'?)" in capsys.readouterr().err
