"""The improved law through the law interface equals main from before it (stored arrays, float64).

``tests/data/golden_pre_law_interface.npz`` was written by the code of the commit it records
(``commit``), before the law interface existed; these tests recompute the same runs through today's
API. Trajectories must agree to 1e-12, Monte Carlo metrics and per-seed costs to 1e-12 relative.
"""

from pathlib import Path

import jax
import numpy as np
import pytest

import jdsmc
from jdsmc import Actuator, Gains, PitchPlant, discretize
from tuning.objective import evaluate_cost, problem

pytestmark = pytest.mark.xla_defaults  # stored bits of XLA's default compile, to 1e-12
G = np.load(Path(__file__).parent / "data" / "golden_pre_law_interface.npz")
T, N = 0.005, 2000
DP = discretize(PitchPlant(), T)
SIGNALS = ("alpha", "omega", "u", "u_applied", "s", "dhat", "theta", "e")


def _assert_signals(traj, prefix, names=SIGNALS):
    for k in names:
        np.testing.assert_allclose(np.asarray(getattr(traj, k)), G[f"{prefix}_{k}"], rtol=0, atol=1e-12, err_msg=k)


def test_nominal_sine_with_disturbance():
    ref = jdsmc.sine(N, T)
    traj = jdsmc.simulate(DP, jdsmc.PAPER_IMPROVED, r=ref.r, rd=ref.rd, d=G["d_a"], x0=[-3.0, 0.0])
    _assert_signals(traj, "a")


def test_full_actuator_model_error_sensor_noise_tanh():
    ref = jdsmc.step_command(N, T)
    true = jdsmc.perturb(PitchPlant(), a21=1.2, a22=0.7, b2=0.9)
    traj = jdsmc.simulate(
        DP, Gains(c1=7.0, c2=2.0, q=5.0, eps=0.5, g=0.6), r=ref.r, rd=ref.rd, d=0.3 * np.ones(N), x0=[-3.0, 0.0],
        plant=true, switching="tanh", width=0.1, actuator=Actuator(limit=20.0, rate_limit=150.0, lag_tau=0.01), noise=G["noise_b"],
    )
    _assert_signals(traj, "b")


@pytest.fixture(scope="module")
def robust():
    return jdsmc.load_scenario("robust")


def test_seed_trajectories_robust(robust):
    tr = jdsmc.seed_trajectories(jax.random.key(0), robust, jdsmc.PAPER_IMPROVED, seeds=[0, 3, 17])
    _assert_signals(tr, "c", ("alpha", "u", "s", "dhat", "d"))


def test_monte_carlo_metrics_and_costs(robust):
    mc = jdsmc.monte_carlo(jax.random.key(0), robust, jdsmc.PAPER_IMPROVED, 24)
    np.testing.assert_array_equal(mc.diverged, G["mc_diverged"])
    recorded = [f[3:] for f in G.files if f.startswith("mc_") and f != "mc_diverged"]
    assert set(recorded) <= set(mc.per_seed) and len(recorded) >= 19  # metrics added later are checked in tests/test_readiness.py
    for k in recorded:
        np.testing.assert_allclose(mc.per_seed[k], G[f"mc_{k}"], rtol=1e-12, atol=1e-12, err_msg=k)
    law = robust.law.replace(switching="tanh", width=0.01)
    _, per_seed = evaluate_cost(problem(robust), Gains(c1=6.5, c2=0.2, q=6.6, eps=0.05, g=0.03), jax.random.key(0), np.arange(20), law=law)
    np.testing.assert_allclose(per_seed, G["cost_per_seed"], rtol=1e-12)
