"""The glide (docs/model.md §11): time-varying plant, model and gains, against scipy and a NumPy loop."""

from __future__ import annotations

import dataclasses
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from jdsmc.analysis import (
    experiment,
    glide_loop,
    glide_monte_carlo,
    glide_path,
    glide_trajectories,
    monte_carlo,
    zoh_bound,
)
from jdsmc.common import ConfigError
from jdsmc.config import parse_scenario
from jdsmc.plants import PitchPlant
from jdsmc.sim import GainSchedule, log_q_knots, schedule_params
from tests.reference_loop import simulate_numpy
from tests.scenarios import PAPER, scenario_toml


def _glide(start=(45.0, 8.0), end=(30.0, 5.0), horizon=0.5, tables=None, **glide):
    t = {"glide": {"start": list(start), "end": list(end), **glide}, **(tables or {})}
    return parse_scenario(tomllib.loads(scenario_toml(horizon=horizon, commands=("sine",), tables=t)))


def _zoh_scipy(V, rho, T, factors=(1.0, 1.0, 1.0), tau=None):
    """The exact ZOH of the pitch plant at (V, rho), its Cma, Cmw, Cmd entries scaled by
    ``factors``, with a first-order actuator lag ``tau`` (state delta), by scipy's expm:
    ``(G, Fu, Fd)``."""
    p = PitchPlant(V=V, rho=rho)
    A, B = np.array(p.A), np.array(p.B)
    A[1, 0] *= factors[0]
    A[1, 1] *= factors[1]
    B[1] *= factors[2]
    if tau is None:
        Aa, Ba = A, np.stack([B, B], axis=1)
    else:
        Aa = np.zeros((3, 3))
        Aa[:2, :2], Aa[:2, 2], Aa[2, 2] = A, B, -1.0 / tau
        Ba = np.zeros((3, 2))
        Ba[2, 0], Ba[:2, 1] = 1.0 / tau, B
    n = Aa.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n:] = Aa, Ba
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], E[:n, n], E[:n, n + 1]


@pytest.mark.parametrize("tables", [{}, {"uncertainty": {"cma": 0.4, "cmw": 0.6, "cmd": 0.3}}, {"actuator": {"lag_tau": 0.002}}],
                         ids=["nominal", "uncertain", "lag"])
def test_per_step_discretisation_is_exact_against_scipy_expm(tables):
    """Every step's true plant (the seed's aero factors, the lag) against scipy's expm: 1e-9."""
    from jdsmc.analysis._experiment import PLANT
    from jdsmc.sim import plant_point

    scn = _glide(horizon=1.0, tables=tables)
    path = glide_path(scn)
    exp = experiment(scn)
    key = jax.random.key(0)
    V, rho, Q = (jnp.asarray(v) for v in (path.V, path.rho, path.Q))
    bound = zoh_bound(scn, path)  # sized statically: no squarings, a short Taylor polynomial here
    lp = glide_loop(exp, scn.law, scn.params, key, (V, rho, Q), 0.0, True, norm_bound=bound)
    G = np.asarray(lp.plant.G)
    n = 3 if "actuator" in tables else 2
    assert G.shape == (scn.N, n, n)
    factors = (1.0, 1.0, 1.0)
    if "uncertainty" in tables:
        u = np.asarray(plant_point(jax.random.fold_in(key, PLANT)))
        factors = tuple(1.0 + np.array([0.4, 0.6, 0.3]) * u)
    for k in (0, 57, scn.N // 2, scn.N - 1):
        Gs, Fu, Fd = _zoh_scipy(path.V[k], path.rho[k], scn.T, factors, tables.get("actuator", {}).get("lag_tau"))
        np.testing.assert_allclose(G[k], Gs, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.asarray(lp.plant.Fu)[k], Fu, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.asarray(lp.plant.Fd)[k], Fd, rtol=0, atol=1e-9)
    # the path itself: the line from start to end over the horizon
    assert path.h[0] == 45.0 and path.M[0] == 8.0
    np.testing.assert_allclose([path.h[-1], path.M[-1]], [45 - 15 * (scn.N - 1) / scn.N, 8 - 3 * (scn.N - 1) / scn.N])


def test_scheduled_glide_matches_an_independent_time_varying_numpy_loop():
    """Nominal plant, no disturbance, sign switching, a 3-knot schedule: every step's model, true
    plant and gains change; jdsmc's scan equals a plain loop over scipy's ZOH to 1e-9."""
    scn = _glide(horizon=0.6)
    law = scn.law.replace(switching="sign")
    rng = np.random.default_rng(3)
    lq = log_q_knots(2.6e3, 53.6e3, 3)
    z0 = np.asarray(law.to_unconstrained(scn.params, scn.T, {"g": 1.0}))
    sched = GainSchedule(log_q=jnp.asarray(lq), z=jnp.asarray(z0 + 0.3 * rng.standard_normal((3, z0.size))), upper=(("g", 1.0),))
    traj, path = glide_trajectories(scn.key(), scn, sched, 0, law=law)
    gains = [law.as_dict(schedule_params(law, sched, q, scn.T)) for q in path.Q]
    G, F, _ = zip(*(_zoh_scipy(v, r, scn.T) for v, r in zip(path.V, path.rho, strict=True)), strict=True)
    G, F = np.stack(G), np.stack(F)
    col = lambda n: np.array([g[n] for g in gains])  # noqa: E731
    assert np.ptp(col("c1")) > 0.01 and np.ptp(col("q")) > 0.01  # the gains do change along the path
    ref = simulate_numpy(G, F, G, F, scn.T, col("c1"), col("c2"), col("q"), col("eps"), col("g"),
                         np.asarray(traj.r[0]), np.asarray(traj.rd[0]), np.zeros(scn.N), scn.x0)
    for name in ("alpha", "omega", "u", "s", "dhat"):
        np.testing.assert_allclose(np.asarray(getattr(traj, name)[0]), ref[name], rtol=0, atol=1e-9, err_msg=name)


def test_a_glide_that_stands_still_is_the_monte_carlo_at_that_point():
    """start = end = the scenario's own operating point: the same seeds (plant samples,
    disturbances) give the same metrics as monte_carlo, to rounding."""
    from jdsmc.plants import operating_point

    a35 = float(operating_point(35.0, 1.0).a)
    tables = {"disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3, "cmd": 0.2, "cmw": 0.5}, "actuator": {"limit": 20.0}}
    scn = _glide(start=(35.0, 1950.0 / a35), end=(35.0, 1950.0 / a35), horizon=0.5, tables=tables)
    op = operating_point(35.0, 1950.0 / a35)
    scn = scn.replace(plant=dataclasses.replace(scn.plant, V=float(op.V), rho=float(op.rho)))
    g = glide_monte_carlo(scn.key(), scn, seeds=4)
    mc = monte_carlo(jax.random.key(scn.seed), scn, n_seeds=4)
    for m in ("iae", "tv_u_per_s", "max_u"):
        np.testing.assert_allclose(g["metrics"][m], mc.per_seed[m], rtol=1e-9, err_msg=m)


def test_measured_q_noise_changes_the_run_and_stays_bounded():
    quiet = glide_monte_carlo(jax.random.key(0), _glide(), PAPER_GAINS(), seeds=2)
    noisy = glide_monte_carlo(jax.random.key(0), _glide(q_noise=0.2), PAPER_GAINS(), seeds=2)
    assert not np.allclose(quiet["metrics"]["iae"], noisy["metrics"]["iae"])
    assert not noisy["diverged"].any()


def PAPER_GAINS():
    from jdsmc.laws import Gains

    return Gains(**PAPER)


@pytest.mark.parametrize("glide, match", [
    ({"start": [90.0, 8.0]}, "glide.start"),
    ({"end": [30.0, 0.0]}, "glide.end"),
    ({"q_noise": -0.1}, "glide.q_noise"),
])
def test_bad_glide_tables_name_the_key(glide, match):
    text = scenario_toml(horizon=0.5, commands=("sine",), tables={"glide": glide})
    with pytest.raises(ConfigError, match=match):
        parse_scenario(tomllib.loads(text))


def test_no_glide_table_is_one_clear_error():
    scn = parse_scenario(tomllib.loads(scenario_toml(horizon=0.5)))
    with pytest.raises(ConfigError, match=r"no \[glide\] table"):
        glide_path(scn)
