"""A glide through the flight envelope (docs/model.md §11): the operating point moves during the run.

``(h, M)`` follows the ``[glide]`` line from ``start`` at ``t = 0`` to ``end`` at ``t = horizon``;
at every sample ``k`` the true plant is the (per-seed perturbed) pitch plant at ``(h_k, M_k)``,
exactly ZOH-discretised at that step's ``V``, ``rho`` (:func:`jdsmc.common.zoh`, the same
Taylor-scaling-squaring as every other discretisation; the test compares it with scipy's ``expm``
on the path), and the law runs on the model and the parameters (fixed, or a
:class:`jdsmc.sim.GainSchedule`) at the *measured* ``Q_m = Q (1 + q_noise n_k)``, ``n_k ~
N(0, 1)`` per step (sub-stream 4 of the seed's key).

The time-varying loop is a :class:`jdsmc.sim.LoopParams` whose ``coef`` and ``plant`` carry a
leading time axis, scanned with the inputs. Everything per step is computed before the scan, not
in it: the model and the law's coefficients once for all seeds when ``q_noise = 0`` (they depend
only on the shared path), the true plants per seed (their aero factors differ), vectorised over
the N steps. Memory: about ``N x (the law's coefficients + the plant's ZOH)`` floats per seed in a
batch (~30 x 8 bytes x N), which the chunked Monte Carlo bounds.

A vehicle whose truth flies by itself (:meth:`jdsmc.plants.Plant.flight`: the missile coasting
from Mach 4, ``missile-flight``) needs no ``[glide]`` line: its flight is the truth's own, and a
schedule is read from a table at the truth's measured Mach inside the run (:mod:`jdsmc.sim`),
with its scheduled model; fixed gains fly with the scenario's design model. The path reported is
the nominal truth's, open loop (trimmed, the fin held at trim).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis._envelope import MAP_METRICS, point_params
from jdsmc.analysis._experiment import (
    ACTUATOR,
    PLANT,
    Experiment,
    experiment,
    rollout_seed,
    rollout_seed_metrics,
    seed_indices,
    seed_keys,
)
from jdsmc.analysis._montecarlo import batch_metrics
from jdsmc.common._compile import hot
from jdsmc.common._errors import ConfigError
from jdsmc.common._results import Result
from jdsmc.common._sharding import map_chunks, seed_mesh
from jdsmc.config._arguments import check_count, check_key, law_and_params
from jdsmc.config._scenario import Scenario
from jdsmc.laws import Law
from jdsmc.plants._atmosphere import operating_point
from jdsmc.plants._linear import discretize
from jdsmc.plants._truth import true_plant
from jdsmc.sim._actuator import LAG_MIN, sample_actuator
from jdsmc.sim._disturbance import plant_at, plant_point
from jdsmc.sim._loop import LoopParams

__all__ = ["GlidePath", "flies", "glide_path", "zoh_bound", "glide_control", "glide_loop", "glide_monte_carlo", "GlideRuns", "glide_trajectories", "Q_NOISE"]

Q_NOISE = 4  # the seed's sub-stream of the measured-Q noise (montecarlo.py uses 0-3)


@dataclasses.dataclass(frozen=True)
class GlidePath(Result):
    """The operating point at every sample: ``t`` (s), ``h`` (km), ``M``, ``V`` (m/s), ``rho``, ``Q`` (Pa), each (N,)."""

    t: np.ndarray
    h: np.ndarray
    M: np.ndarray
    V: np.ndarray
    rho: np.ndarray
    Q: np.ndarray


def flies(scn: Scenario) -> bool:
    """Whether ``scn`` is a vehicle's own flight (no ``[glide]``; its truth flies by itself)."""
    return scn.glide is None and experiment(scn).flight is not None


def glide_path(scn: Scenario) -> GlidePath:
    """The ``[glide]`` line sampled at ``t_k = k T``, ``k = 0 .. N-1``; for a vehicle's own flight
    (:func:`flies`), the nominal truth's path, open loop, at every sample."""
    if flies(scn):
        return _flight_path(scn)
    if scn.glide is None:
        raise ConfigError(f"scenario {scn.name} has no [glide] table and its truth does not fly by itself; use --scenario glide"
                          " or missile-flight, or add [glide] start/end to it")
    g = scn.glide
    t = np.arange(scn.N) * scn.T
    f = t / scn.horizon
    h = g.start[0] + (g.end[0] - g.start[0]) * f
    M = g.start[1] + (g.end[1] - g.start[1]) * f
    op = operating_point(h, M)
    return GlidePath(t=t, h=h, M=M, V=op.V, rho=op.rho, Q=op.Q)


@functools.partial(jax.jit, static_argnames=("column", "n"))
def _open_loop_column(truth, x0, column: str, n: int):
    def step(z, _):
        return truth.advance(z, jnp.zeros_like(x0[0]), jnp.zeros_like(x0[0])), truth.observe(z)[column]

    return jax.lax.scan(step, truth.initial((x0[0], x0[1])), None, length=n)[1]


def _flight_path(scn: Scenario) -> GlidePath:
    """The nominal truth flown open loop from the scenario's ``x0``: its flight column at every
    sample, and ``h``, ``M``, ``Q``, ``V`` there (interpolated between the flight's knots)."""
    exp = experiment(scn)
    fl = exp.flight
    x = np.asarray(_open_loop_column(exp.plant.truth_at(scn.T), exp.x0, fl.column, scn.N), float)
    at = lambda v: np.interp(x, np.asarray(fl.x, float), np.asarray(v, float))  # noqa: E731
    Q, V = at(fl.Q), at(fl.V)
    return GlidePath(t=np.arange(scn.N) * scn.T, h=at(fl.h_km), M=at(fl.mach), V=V, rho=2 * Q / V**2, Q=Q)


def glide_control(exp: Experiment, law: Law, params, V, rho, Q, Qm, scheduled: bool):
    """The law's coefficients at every step (leading axis N): the model at the measured ``Qm``
    (the nominal plant there, or ``exp``'s own when not ``scheduled``) and the parameters there."""
    T = exp.model.T

    def one(V, rho, Q, Qm):
        model = discretize(dataclasses.replace(exp.plant, V=V, rho=rho * Qm / Q), T) if scheduled else exp.model
        return law.prepare(point_params(law, params, Qm, T), model)

    return jax.vmap(one)(V, rho, Q, Qm)


def _measured_q(key, Q, q_noise):
    n = jax.random.normal(jax.random.fold_in(key, Q_NOISE), Q.shape, Q.dtype)
    return jnp.maximum(Q * (1.0 + q_noise * n), 1e-3 * Q)


def zoh_bound(scn: Scenario, path: GlidePath) -> float:
    """A bound on ``||[A B]||_1 T`` of every true plant of the glide (any seed: the aero factors at
    their largest, the shortest lag), so the per-step ZOH is sized before tracing
    (:func:`jdsmc.common.expm_bounded`)."""
    unc = scn.uncertainty
    grow = 1.0 + max(float(unc.cma), float(unc.cmw), float(unc.cmd))
    worst = 0.0
    for V, rho in ((path.V[0], path.rho[0]), (path.V[-1], path.rho[-1]), (path.V[np.argmax(path.Q)], path.rho[np.argmax(path.Q)])):
        p = dataclasses.replace(scn.plant, V=float(V), rho=float(rho))
        M = np.abs(np.concatenate([np.asarray(p.A), np.asarray(p.B)[:, None]], axis=1))
        worst = max(worst, float(np.max(M.sum(axis=0))))  # columns of [A B]
    # A(Q, V), B(Q) are monotone along a straight path in Q and V: its ends and the max-Q step bound it
    taus = [max(float(t), LAG_MIN) for t in (scn.actuator.lag_tau, *(unc.lag_tau or ())) if t is not None]
    lag = 2.0 / min(taus) if taus else 0.0  # the lag's column and row of the augmented plant
    return 1.05 * scn.T * (grow * worst + lag)


def glide_loop(exp: Experiment, law: Law, params, key, path_arrays, q_noise: float, scheduled: bool, coef=None,
               norm_bound: float | None = None) -> LoopParams:
    """One seed's time-varying loop: its true plant at every step of the path (its aero factors
    and actuator sampled as :func:`jdsmc.analysis.seed_loop` samples them, when ``exp.uncertain``)
    and the law's per-step coefficients (``coef`` when shared by all seeds, else computed here at
    the seed's measured ``Q``)."""
    V, rho, Q = path_arrays
    T = exp.model.T
    act = exp.actuator
    u = plant_point(jax.random.fold_in(key, PLANT)) if exp.uncertain else None
    if exp.uncertain and exp.uncertainty.actuator:
        act = sample_actuator(jax.random.fold_in(key, ACTUATOR), act, exp.uncertainty)

    def truth(V, rho):
        p = dataclasses.replace(exp.plant, V=V, rho=rho)
        return true_plant(p if u is None else plant_at(p, exp.uncertainty, u), T, act.lag_tau, norm_bound=norm_bound)

    if coef is None:
        coef = glide_control(exp, law, params, V, rho, Q, _measured_q(key, Q, q_noise), scheduled)
    return LoopParams(coef=coef, plant=jax.vmap(truth)(V, rho), actuator=act, T=jnp.asarray(T, V.dtype), div_limit=exp.div_limit)


def _setup(scn: Scenario, law: Law | None, params, uncertainty_scale: float, what: str = "glide_monte_carlo"):
    law, params = law_and_params(scn, law, params, what, schedules=True)
    if not (np.isfinite(uncertainty_scale) and uncertainty_scale >= 0):
        raise ConfigError(f"uncertainty_scale = {uncertainty_scale}: must be finite and >= 0")
    path = glide_path(scn)
    exp = experiment(scn)
    if uncertainty_scale != 1.0:
        u = exp.uncertainty
        exp = exp.replace(uncertainty=dataclasses.replace(u, cma=u.cma * uncertainty_scale, cmw=u.cmw * uncertainty_scale, cmd=u.cmd * uncertainty_scale))
    dtype = exp.r.dtype
    arrays = tuple(jnp.asarray(v, dtype) for v in (path.V, path.rho, path.Q))
    return law, params, path, exp, arrays


@hot(static_argnames=("scheduled", "bound"))
def _glide_batch(exp, law, params, arrays, key, seeds, q_noise, scheduled, bound):
    shared = None
    if q_noise is None:  # the path alone sets the model and the gains: once for every seed
        shared = glide_control(exp, law, params, *arrays, arrays[2], scheduled)

    def one(k):
        lp = glide_loop(exp, law, params, k, arrays, 0.0 if q_noise is None else q_noise, scheduled, coef=shared, norm_bound=bound)
        return rollout_seed_metrics(exp, law, params, k, lp=lp)

    return jax.vmap(one)(seed_keys(key, seeds))


@dataclasses.dataclass(frozen=True)
class GlideRuns(Result):
    """:func:`glide_monte_carlo`'s result: per seed and command (S, C), ``metrics`` (each of
    :data:`jdsmc.analysis.MAP_METRICS` and ``rms_e_steady``) and ``diverged``; the ``path`` flown
    and the ``uncertainty_scale``. Frozen; reads as its dictionary."""

    metrics: dict
    diverged: np.ndarray
    path: object
    uncertainty_scale: float


def glide_monte_carlo(key: jax.Array, scn: Scenario, params=None, seeds: int = 64, *, law: Law | None = None,
                      uncertainty_scale: float = 1.0, chunk: int = 64, start: int = 0) -> GlideRuns:
    """Metrics of ``params`` (or a schedule) over seeds ``start .. start+seeds-1`` of the glide (or
    of a vehicle's own flight, module docstring): per seed and command (S, C) each of
    :data:`jdsmc.analysis.MAP_METRICS`, ``rms_e_steady`` (and ``max_rate`` on a flight) and
    ``diverged``; the plant uncertainty optionally widened by ``uncertainty_scale``. Seed ``i``
    draws from ``fold_in(key, i)`` (``key``: a PRNG key; ``scn.key()`` is the ``[montecarlo] seed``'s)."""
    check_key(key, "glide_monte_carlo", scn)
    idx = seed_indices(start + np.arange(check_count(seeds, "seeds", "glide_monte_carlo")), "glide seeds")
    if flies(scn):
        return _flight_monte_carlo(key, scn, params, idx, law, uncertainty_scale, chunk)
    law, params, path, exp, arrays = _setup(scn, law, params, uncertainty_scale)
    g = scn.glide
    q_noise = None if g.q_noise == 0 else jnp.asarray(g.q_noise, exp.r.dtype)
    scheduled = True if scn.envelope is None else scn.envelope.scheduled_model
    bound = zoh_bound(scn, path)
    run = lambda s: _glide_batch(exp, law, params, arrays, key, s, q_noise, scheduled=scheduled, bound=bound)  # noqa: E731
    metrics, diverged = map_chunks(run, idx, chunk, mesh=None)
    return GlideRuns(metrics={m: np.asarray(metrics[m]) for m in (*MAP_METRICS, "rms_e_steady")}, diverged=np.asarray(diverged, bool),
                     path=path, uncertainty_scale=float(uncertainty_scale))


def _flight_setup(scn: Scenario, law, params, uncertainty_scale: float, what: str):
    if uncertainty_scale != 1.0:
        raise ConfigError(f"{what}: uncertainty_scale = {uncertainty_scale} is for the pitch plant's [glide]; on {scn.name}'s own flight"
                          " widen its [uncertainty] instead")
    law, params = law_and_params(scn, law, params, what, schedules=True)
    return law, params, experiment(scn)


def _flight_monte_carlo(key, scn: Scenario, params, idx, law, uncertainty_scale, chunk) -> GlideRuns:
    law, params, exp = _flight_setup(scn, law, params, uncertainty_scale, "glide_monte_carlo")
    run = lambda s: batch_metrics(exp, law, params, key, s)  # noqa: E731
    metrics, diverged = map_chunks(run, idx, chunk, mesh=seed_mesh())
    return GlideRuns(metrics={m: np.asarray(metrics[m]) for m in (*MAP_METRICS, "rms_e_steady", "max_rate")},
                     diverged=np.asarray(diverged, bool), path=glide_path(scn), uncertainty_scale=1.0)


_flight_traj = jax.jit(rollout_seed)


@functools.partial(jax.jit, static_argnames=("scheduled", "bound"))
def _glide_traj(exp, law, params, arrays, key, q_noise, scheduled, bound):
    lp = glide_loop(exp, law, params, key, arrays, q_noise, scheduled, norm_bound=bound)
    return rollout_seed(exp, law, params, key, lp=lp)


def glide_trajectories(key: jax.Array, scn: Scenario, params=None, seed: int = 0, *, law: Law | None = None,
                       nominal: bool = True):
    """One seed's full trajectories along the glide (signals (C, N)), seed ``seed`` drawing from
    ``fold_in(key, seed)``; ``nominal`` keeps the nominal true plant (no plant sample), as a
    response plot shows. Returns ``(trajectory, path)``."""
    check_key(key, "glide_trajectories", scn)
    if flies(scn):
        law, params, exp = _flight_setup(scn, law, params, 1.0, "glide_trajectories")
        exp = exp.replace(uncertain=False) if nominal else exp
        return jax.device_get(_flight_traj(exp, law, params, jax.random.fold_in(key, seed_indices([seed], "seed")[0]))), glide_path(scn)
    law, params, path, exp, arrays = _setup(scn, law, params, 1.0, "glide_trajectories")
    if nominal:
        exp = exp.replace(uncertain=False)
    key = jax.random.fold_in(key, seed_indices([seed], "seed")[0])
    scheduled = True if scn.envelope is None else scn.envelope.scheduled_model
    return jax.device_get(_glide_traj(exp, law, params, arrays, key, jnp.asarray(scn.glide.q_noise, exp.r.dtype), scheduled=scheduled,
                                      bound=zoh_bound(scn, path))), path
