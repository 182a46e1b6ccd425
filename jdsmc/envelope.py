"""Monte Carlo over the flight envelope (docs/model.md §11): points x seeds in one compiled program.

At each operating point ``(h, M)``, or ``(h, M, alpha*)`` for a plant trimmed at a chosen angle of
attack (``Plant.ALPHA_AXIS``: the missile; ``[envelope] alpha_deg``), the true plant is the scenario's plant flown there
(:meth:`jdsmc.plants.Plant.flown_at`: the pitch plant at the ICAO atmosphere's ``V`` and ``rho``,
a vehicle at its own trim there), perturbed per seed by ``[uncertainty]`` as usual, and the
controller's model is either the nominal plant's design model there (``scheduled=True``, the
scheduled model) or the scenario's own model (a fixed design point). The parameters are the same everywhere, or a
:class:`jdsmc.schedule.GainSchedule` read at each point's ``Q``. Seeds ``0 .. seeds-1`` of the scenario's key give every point the same disturbances and
plant factors (common random numbers), so the maps differ only by the operating point.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.arguments import check_count, check_key, law_and_params
from jdsmc.errors import ConfigError
from jdsmc.laws import Law
from jdsmc.montecarlo import experiment, rollout_seed_metrics, seed_indices, seed_keys
from jdsmc.plant import discretize
from jdsmc.results import Result, optional
from jdsmc.scenario import EnvelopeSpec, Scenario
from jdsmc.schedule import GainSchedule, schedule_params
from jdsmc.sharding import map_chunks, seed_mesh

__all__ = ["check_box", "check_envelope_size", "envelope_grid", "training_points", "heldout_points", "FlightPoints", "flown_at", "flight_points", "point_plants", "point_params", "envelope_monte_carlo", "EnvelopeMap", "MAP_METRICS"]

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


def default_box(scn: Scenario) -> tuple[tuple[float, float], tuple[float, float]]:
    """The flight-condition box ``(h_km, mach)`` of ``scn``: its ``[envelope]`` table's, else its
    plant's declared ``ENVELOPE`` (the pitch plant: docs/model.md §11's 30-45 km x Mach 5-8)."""
    if scn.envelope is not None:
        return tuple(scn.envelope.h_km), tuple(scn.envelope.mach)
    box = type(scn.plant).ENVELOPE
    if box is None:
        from jdsmc.plants.base import no_envelope

        raise no_envelope(type(scn.plant))
    return box


def default_grid(scn: Scenario, n=(4, 4)) -> tuple[np.ndarray, np.ndarray]:
    """A grid of ``n`` points per axis over :func:`default_box`."""
    h, m = default_box(scn)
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


@dataclasses.dataclass(frozen=True)
class FlightPoints:
    """Operating points: ``h`` (km), ``M``, ``Q`` (Pa), ``V`` (m/s), each (P,), ``alpha`` (P,) the
    trim alpha* (deg) where the points were given one (else ``None``: each at the plant's own), and
    ``plants``: the nominal plant flown at each (:meth:`jdsmc.plants.Plant.flown_at`), stacked along
    a leading axis P (what a compiled program vmaps over)."""

    h: np.ndarray
    M: np.ndarray
    Q: np.ndarray
    V: np.ndarray
    plants: object
    alpha: np.ndarray | None = None

    def arrays(self, dtype) -> tuple:
        """``(plants, Q)`` in ``dtype``, for a compiled program."""
        return jax.tree.map(lambda a: jnp.asarray(a, dtype), self.plants), jnp.asarray(self.Q, dtype)


def _require_alpha_axis(plant) -> None:
    if type(plant).ALPHA_AXIS is None:
        from jdsmc.plants.base import no_alpha_axis

        raise no_alpha_axis(type(plant))


def flown_at(plant, h_km: float, mach: float, alpha_deg: float | None = None):
    """``plant.flown_at(h_km, mach)``, or trimmed at ``alpha_deg`` where given (a plant without
    ``ALPHA_AXIS`` refuses that in one line): one operating point's
    :class:`jdsmc.plants.FlightCondition`."""
    if alpha_deg is None:
        return plant.flown_at(h_km, mach)
    _require_alpha_axis(plant)
    return plant.flown_at(h_km, mach, alpha_deg=alpha_deg)


def flight_points(plant, h_km, mach, alpha_deg=None) -> FlightPoints:
    """``plant`` flown at every ``(h_km[i], mach[i])``, trimmed at ``alpha_deg[i]`` where given
    (:meth:`jdsmc.plants.Plant.flown_at`; a plant that cannot be flown elsewhere, or trimmed at a
    chosen alpha*, or a point outside its model, is one :class:`ConfigError`)."""
    cols = [np.asarray(h_km, float).ravel(), np.asarray(mach, float).ravel()]
    if alpha_deg is not None:
        _require_alpha_axis(plant)
        cols.append(np.asarray(alpha_deg, float).ravel())
    cols = np.broadcast_arrays(*cols)
    if not all(np.all(np.isfinite(c)) for c in cols):
        raise ConfigError("envelope points: " + ", ".join(f"{n} = {c.tolist()}" for n, c in zip(("h_km", "mach", "alpha_deg")[:len(cols)], cols, strict=True))
                          + ": must be finite numbers")
    h, m = cols[0], cols[1]
    alpha = cols[2] if alpha_deg is not None else None
    conds = [flown_at(plant, float(a), float(b), None if alpha is None else float(alpha[i])) for i, (a, b) in enumerate(zip(h, m, strict=True))]
    stacked = jax.tree.map(lambda *leaves: np.stack([np.asarray(v, float) for v in leaves]), *[c.plant for c in conds])
    return FlightPoints(h=h, M=m, Q=np.array([c.Q for c in conds], float), V=np.array([c.V for c in conds], float), plants=stacked,
                        alpha=alpha)


def check_box(plant, h_km, mach, alpha_deg=None) -> None:
    """Every corner of the envelope box ``h_km x mach (x alpha_deg)`` (pairs ``[lo, hi]``) inside
    ``plant``'s model, or one :class:`ConfigError` naming the box and the plant's own reason
    (a point outside its model, a trim needing more fin than the limit, a plant that cannot be flown there)."""
    corners = [(h, m, a) for h in h_km for m in mach for a in (alpha_deg if alpha_deg is not None else (None,))]
    h, m, a = zip(*corners, strict=True)
    try:
        flight_points(plant, h, m, None if alpha_deg is None else a)
    except ConfigError as err:
        box = "" if alpha_deg is None else f", alpha_deg = {list(alpha_deg)}"
        raise ConfigError(f"envelope: the box h_km = {list(h_km)}, mach = {list(mach)}{box} leaves the {type(plant).kind or type(plant).__name__} model: {err}") from None


def point_plants(exp, plant, scheduled: bool):
    """One operating point's experiment: the true plant ``plant`` (one point's slice of
    :attr:`FlightPoints.plants`, traced) and the controller's model there (``scheduled``: its
    design model's exact ZOH at the model's ``T``) or ``exp``'s own."""
    return exp.replace(plant=plant, model=discretize(plant, exp.model.T) if scheduled else exp.model)


def point_params(law: Law, params, Q, T):
    """The parameters at dynamic pressure ``Q``: ``params`` itself, or a schedule read at ``Q``."""
    return schedule_params(law, params, Q, T) if isinstance(params, GainSchedule) else params


@functools.partial(jax.jit, static_argnames=("scheduled",))
def _points_metrics(exp, law: Law, params, pts, key, seeds, *, scheduled: bool):
    """In-scan metrics (each (S, P, C): seeds lead, for :func:`map_chunks`) and divergence flags
    at every seed x point: one program."""
    keys = seed_keys(key, seeds)

    def point(plant, Q):
        e = point_plants(exp, plant, scheduled)
        p = point_params(law, params, Q, exp.model.T)
        return jax.vmap(lambda k: rollout_seed_metrics(e, law, p, k))(keys)

    return jax.tree.map(lambda a: jnp.swapaxes(a, 0, 1), jax.vmap(point)(*pts))


def check_envelope_size(scn: Scenario, points: int, seeds: int) -> None:
    """Refuse an envelope run whose points x seeds x commands would not fit in memory (one program
    holds them all at once)."""
    from jdsmc.budget import lanes_bytes, require_memory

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
    h_km, mach = default_grid(scn) if h_km is None else (np.asarray(h_km, float).ravel(), np.asarray(mach, float).ravel())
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
    run = lambda s: _points_metrics(exp, law, params, pts, key, s, scheduled=scheduled)  # noqa: E731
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
