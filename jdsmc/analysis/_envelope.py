"""Monte Carlo over the flight envelope (docs/model.md §11): points x seeds in one compiled program.

At each operating point ``(h, M)``, or ``(h, M, alpha*)`` for a plant trimmed at a chosen angle of
attack (``Plant.ALPHA_AXIS``: the missile; ``[envelope] alpha_deg``), the true plant is the scenario's plant flown there
(:meth:`jdsmc.plants.Plant.flown_at`: the pitch plant at the ICAO atmosphere's ``V`` and ``rho``,
a vehicle at its own trim there), perturbed per seed by ``[uncertainty]`` as usual, and the
controller's model is either the nominal plant's design model there (``scheduled=True``, the
scheduled model) or the scenario's own model (a fixed design point). The parameters are the same everywhere, or a
:class:`jdsmc.sim.GainSchedule` read at each point's ``Q``. Seeds ``0 .. seeds-1`` of the scenario's key give every point the same disturbances and
plant factors (common random numbers), so the maps differ only by the operating point.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis._experiment import experiment, rollout_seed_metrics, seed_indices, seed_keys
from jdsmc.common._budget import lanes_bytes, require_memory
from jdsmc.common._compile import hot
from jdsmc.common._errors import ConfigError
from jdsmc.common._results import Result, optional
from jdsmc.common._sharding import map_chunks, seed_mesh
from jdsmc.config._arguments import check_count, check_key, law_and_params
from jdsmc.config._scenario import EnvelopeSpec, Scenario
from jdsmc.laws import Law
from jdsmc.plants._flight import flight_points, flown_at
from jdsmc.plants._linear import discretize
from jdsmc.plants._protocol import no_envelope
from jdsmc.sim._schedule import GainSchedule, schedule_params

__all__ = ["scenario_at", "at_q", "dispersed_points", "dispersed_metrics", "FLIGHT_POINT", "check_envelope_size", "envelope_grid", "training_points", "heldout_points", "point_plants", "point_params", "envelope_monte_carlo", "EnvelopeMap", "MAP_METRICS"]

#: What the maps show, per point: means over seeds and commands (bounded runs), and divergences.
MAP_METRICS = ("iae", "tv_u_per_s", "max_u", "frac_saturated")


def envelope_grid(h_km=(30.0, 45.0), mach=(5.0, 8.0), n=(4, 4), alpha_deg=None) -> tuple[np.ndarray, ...]:
    """A grid over the box ``h_km x mach`` with ``n = (n_h, n_M)`` points per axis: ``(h (P,), M (P,))``;
    with ``alpha_deg = (min, max)`` also over alpha* (``n = (n_h, n_M, n_alpha)``, alpha* fastest):
    ``(h, M, alpha*)``."""
    axes = [("h_km", h_km), ("mach", mach)] + ([] if alpha_deg is None else [("alpha_deg", alpha_deg)])
    for name, (lo, hi) in axes:
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ConfigError(f"envelope {name} = [{lo:g}, {hi:g}]: give [min, max] with min <= max")
    if len(n) != len(axes) or any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in n):
        what = "three integers >= 1 (points in h, M and alpha*)" if alpha_deg is not None else "two integers >= 1 (points per axis)"
        raise ConfigError(f"envelope grid = {list(n)}: give {what}")
    grids = np.meshgrid(*(np.linspace(lo, hi, k) for (_, (lo, hi)), k in zip(axes, n, strict=True)), indexing="ij")
    return tuple(g.ravel() for g in grids)


def default_box(envelope: EnvelopeSpec | None, plant) -> tuple[tuple[float, float], tuple[float, float]]:
    """The flight-condition box ``(h_km, mach)`` of a scenario: its ``[envelope]`` table's
    (``envelope``), else its ``plant``'s declared ``ENVELOPE`` (the pitch plant: docs/model.md §11's
    30-45 km x Mach 5-8)."""
    if envelope is not None:
        return tuple(envelope.h_km), tuple(envelope.mach)
    box = type(plant).ENVELOPE
    if box is None:
        raise no_envelope(type(plant))
    return box


def default_grid(envelope: EnvelopeSpec | None, plant, n=(4, 4)) -> tuple[np.ndarray, np.ndarray]:
    """A grid of ``n`` points per axis over :func:`default_box`."""
    h, m = default_box(envelope, plant)
    return envelope_grid(h, m, n)


def _alpha_box(env: EnvelopeSpec):
    return tuple(env.alpha_deg) if env.alpha_deg else None


def training_points(env: EnvelopeSpec) -> tuple[np.ndarray, ...]:
    """The ``[envelope]`` training grid: ``(h (P,), M (P,))``, and ``alpha* (P,)`` with ``alpha_deg``."""
    return envelope_grid(env.h_km, env.mach, env.grid, _alpha_box(env))


def heldout_points(env: EnvelopeSpec) -> tuple[np.ndarray, ...]:
    """``env.heldout_points`` points drawn uniformly inside the box (seeded by ``points_seed``),
    redrawn where one lands on a training-grid point (within 1e-9 of its range in every axis):
    ``(h, M)``, and ``alpha*`` with ``alpha_deg``."""
    box = [env.h_km, env.mach] + ([env.alpha_deg] if env.alpha_deg else [])
    grid = np.stack(training_points(env), 1)
    span = np.array([np.ptp(b) for b in box])
    rng = np.random.default_rng(env.points_seed)
    out = []
    for _ in range(1000 * env.heldout_points):
        if len(out) == env.heldout_points:
            break
        p = np.array([rng.uniform(*b) for b in box])
        if not np.any(np.all(np.abs(grid - p) <= 1e-9 * np.maximum(span, 1.0), axis=1)):
            out.append(p)
    if len(out) < env.heldout_points:
        alpha = f", alpha_deg = {list(env.alpha_deg)}" if env.alpha_deg else ""
        raise ConfigError(
            f"envelope: the box h_km = {list(env.h_km)}, mach = {list(env.mach)}{alpha} is a single grid point, so no held-out point lies off"
            " the grid; give a box with min < max"
        )
    return tuple(np.stack(out).T)


def point_plants(exp, plant, scheduled):
    """One operating point's experiment: the true plant ``plant`` (one point's slice of
    :attr:`FlightPoints.plants`, traced) and the controller's model there (``scheduled``: its
    design model's exact ZOH at the model's ``T``) or ``exp``'s own. ``scheduled`` is a Python
    bool or a traced one (both models built, one kept: one compiled program serves both)."""
    if isinstance(scheduled, bool):
        return exp.replace(plant=plant, model=discretize(plant, exp.model.T) if scheduled else exp.model)
    there = discretize(plant, exp.model.T)
    return exp.replace(plant=plant, model=jax.tree.map(lambda a, b: jnp.where(scheduled, a, b), there, exp.model))


def point_params(law: Law, params, Q, T):
    """The parameters at dynamic pressure ``Q``: ``params`` itself, or a schedule read at ``Q``."""
    return schedule_params(law, params, Q, T) if isinstance(params, GainSchedule) else params


def scenario_at(scn: Scenario, h_km: float, mach: float, alpha_deg: float | None = None, *, scheduled: bool | None = None) -> tuple[Scenario, float]:
    """``scn`` flown at one operating point: its true plant the nominal plant flown at ``(h_km,
    mach)``, trimmed at ``alpha_deg`` where given (:meth:`jdsmc.plants.Plant.flown_at`), the
    controller's model the design model there (``scheduled``; default ``[envelope]
    scheduled_model``, else true) or the scenario's own, and a :class:`GainSchedule` in its
    ``params`` read at the point's ``Q`` (fixed gains there), as :func:`envelope_monte_carlo` flies
    each point. Every command runs on it: readiness per operating point and its replay
    (``jdsmc simulate --at``).

    Returns:
        ``(scenario, Q)``: the scenario at the point and the point's dynamic pressure (Pa).
    """
    if scheduled is None:
        scheduled = True if scn.envelope is None else scn.envelope.scheduled_model
    cond = flown_at(scn.plant, float(h_km), float(mach), None if alpha_deg is None else float(alpha_deg))
    design = None if scheduled else (scn.plant if scn.design_plant is None else scn.design_plant)
    where = f"h {float(h_km):g} km, M {float(mach):g}" + ("" if alpha_deg is None else f", alpha* {float(alpha_deg):g} deg")
    params = at_q(scn.law, scn.params, cond.Q, scn.T)
    return scn.replace(plant=cond.plant, design_plant=design, params=params, description=f"{scn.description} (flown at {where})"), float(cond.Q)


def at_q(law: Law, params, Q: float, T: float):
    """``params``, or a :class:`GainSchedule` read at dynamic pressure ``Q`` (Pa) in the working
    precision (as a compiled program reads it): the fixed parameters at one operating point."""
    if not isinstance(params, GainSchedule):
        return params
    dtype = jnp.result_type(float)
    return jax.tree.map(np.asarray, _read_at(law, params, jnp.asarray(Q, dtype), jnp.asarray(T, dtype)))


@jax.jit
def _read_at(law, params, Q, T):
    return schedule_params(law, params, Q, T)


#: The sub-stream of a seed's key its flight condition is drawn from (0-3: the Monte Carlo's; 4: the glide's Q noise).
FLIGHT_POINT = 5


def dispersed_points(env: EnvelopeSpec, key: jax.Array, seeds) -> tuple[np.ndarray, ...]:
    """Each seed's flight condition drawn uniformly over the ``[envelope]`` box: seed ``i`` from
    ``fold_in(fold_in(key, i), FLIGHT_POINT)``, so it does not depend on which other seeds are drawn
    (``(h_km, M)``, and ``alpha*`` with ``alpha_deg``; each (S,), float64)."""
    box = [env.h_km, env.mach] + ([env.alpha_deg] if env.alpha_deg else [])
    u = np.asarray(jax.vmap(lambda k: jax.random.uniform(jax.random.fold_in(k, FLIGHT_POINT), (len(box),), jnp.float32))(
        seed_keys(key, jnp.asarray(seed_indices(seeds, "envelope seeds")))), np.float64)
    return tuple(lo + (hi - lo) * u[:, i] for i, (lo, hi) in enumerate(box))


@hot(static_argnames=("scheduled",))
def dispersed_metrics(exp, law: Law, params, plants, Q, key, seeds, pos, *, scheduled: bool):
    """The in-scan metrics (each (B, C)) and divergence flags (B, C) of the seeds at positions ``pos``
    (B,) of ``seeds`` (S,), seed ``seeds[j]`` flying its own operating point ``plants[j]`` (leaves
    (S, ...)) at ``Q[j]``: the controller's model there (``scheduled``) or ``exp``'s, and ``params``
    read there where a schedule (readiness over the envelope as a distribution: one program for every
    seed's flight condition)."""

    def one(plant, q, k):
        return rollout_seed_metrics(point_plants(exp, plant, scheduled), law, point_params(law, params, q, exp.model.T), k)

    take = lambda a: a[pos]  # noqa: E731
    return jax.vmap(one)(jax.tree.map(take, plants), take(Q), seed_keys(key, take(seeds)))


@hot
def _points_metrics(exp, law: Law, params, pts, key, seeds, scheduled):
    """In-scan metrics (each (S, P, C): seeds lead, for :func:`map_chunks`) and divergence flags
    at every seed x point: one program (``scheduled`` traced: the same for both models)."""
    keys = seed_keys(key, seeds)

    def point(plant, Q):
        e = point_plants(exp, plant, scheduled)
        p = point_params(law, params, Q, exp.model.T)
        return jax.vmap(lambda k: rollout_seed_metrics(e, law, p, k))(keys)

    return jax.tree.map(lambda a: jnp.swapaxes(a, 0, 1), jax.vmap(point)(*pts))


def check_envelope_size(scn: Scenario, points: int, seeds: int) -> None:
    """Refuse an envelope run whose points x seeds x commands would not fit in memory (one program
    holds them all at once)."""

    C = len(scn.commands)
    require_memory(f"the envelope over {points} points x {seeds} seeds x {C} command(s) at once",
                   lanes_bytes(points * seeds * C, jnp.dtype(jnp.result_type(float)).itemsize),
                   "use fewer points (--grid) or seeds (--seeds)")


@dataclasses.dataclass(frozen=True)
class EnvelopeMap(Result):
    """:func:`envelope_monte_carlo`'s result, per point (arrays of shape (P,)): where (``h_km``,
    ``mach``, ``Q`` Pa, ``V`` m/s), the divergences (``n_diverged`` of ``runs`` = seeds x commands),
    and the means over bounded runs of :data:`MAP_METRICS` (NaN where none); ``scheduled`` (the
    design model read at each point's Q) and ``seeds``; ``alpha_deg`` (P,) each point's trim alpha*
    where the points were given one (absent from its JSON otherwise). Frozen; reads as its dictionary."""

    h_km: np.ndarray
    mach: np.ndarray
    Q: np.ndarray
    V: np.ndarray
    n_diverged: np.ndarray
    runs: int
    scheduled: bool
    seeds: int
    iae: np.ndarray
    tv_u_per_s: np.ndarray
    max_u: np.ndarray
    frac_saturated: np.ndarray
    alpha_deg: np.ndarray | None = optional()


def envelope_monte_carlo(key: jax.Array, scn: Scenario, params=None, h_km=None, mach=None, seeds: int = 64, *,
                         law: Law | None = None, scheduled: bool = True, alpha_deg=None) -> EnvelopeMap:
    """Metrics of ``params`` (a law's parameters, or a :class:`GainSchedule`) at every point
    ``(h_km[i], mach[i])``, trimmed at ``alpha_deg[i]`` where given, over ``seeds`` seeds; seed ``i`` draws from ``fold_in(key, i)``
    (``key``: a PRNG key; ``scn.key()`` is the ``[montecarlo] seed``'s).

    Returns an :class:`EnvelopeMap`: per point (arrays of shape (P,)) ``Q`` (Pa), ``V`` (m/s), the
    means over seeds and commands of :data:`MAP_METRICS` over bounded runs (NaN where none), and
    ``n_diverged`` (runs).
    """
    check_key(key, "envelope_monte_carlo", scn)
    law, params = law_and_params(scn, law, params, "envelope_monte_carlo", schedules=True)
    h_km, mach = default_grid(scn.envelope, scn.plant) if h_km is None else (np.asarray(h_km, float).ravel(), np.asarray(mach, float).ravel())
    if h_km.shape != mach.shape:
        raise ConfigError(f"envelope: h_km has {h_km.size} points, mach {mach.size}; give one Mach per altitude")
    if alpha_deg is not None and np.size(alpha_deg) != h_km.size:
        raise ConfigError(f"envelope: h_km has {h_km.size} points, alpha_deg {np.size(alpha_deg)}; give one alpha* per point")
    fp = flight_points(scn.plant, h_km, mach, alpha_deg)
    check_envelope_size(scn, h_km.size, seeds)
    idx = seed_indices(np.arange(check_count(seeds, "seeds", "envelope_monte_carlo")), "envelope seeds")
    exp = experiment(scn)
    dtype = exp.r.dtype
    pts = fp.arrays(dtype)
    # the seeds split over the devices (of every process in a multi-process run), one chunk
    run = lambda s: _points_metrics(exp, law, params, pts, key, s, jnp.asarray(bool(scheduled)))  # noqa: E731
    metrics, diverged = map_chunks(run, idx, len(idx), mesh=seed_mesh(), unit="seeds at every point")
    metrics = {k: np.swapaxes(v, 0, 1) for k, v in metrics.items()}
    div = np.swapaxes(np.asarray(diverged, bool), 0, 1)  # (P, S, C)
    means = {}
    for m in MAP_METRICS:
        v = np.where(div, np.nan, np.asarray(metrics[m], float))
        with np.errstate(invalid="ignore"):
            means[m] = np.array([np.nanmean(p) if np.any(np.isfinite(p)) else np.nan for p in v])
    return EnvelopeMap(h_km=h_km, mach=mach, Q=fp.Q, V=fp.V, n_diverged=div.sum(axis=(1, 2)), runs=int(div[0].size),
                       scheduled=bool(scheduled), seeds=int(seeds), alpha_deg=fp.alpha, **means)
