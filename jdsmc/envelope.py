"""Monte Carlo over the flight envelope (SPEC §11): points x seeds in one compiled program.

At each operating point ``(h, M)`` (:mod:`jdsmc.atmosphere`) the true plant is the scenario's
pitch plant flown there (perturbed per seed by ``[uncertainty]`` as usual), and the controller's
model is either the nominal plant there (``scheduled=True``, the scheduled model) or the scenario's
own model (a fixed design point). The same parameters run everywhere (a gain schedule is issue 14's
next step). Seeds ``0 .. seeds-1`` of the scenario's key give every point the same disturbances and
plant factors (common random numbers), so the maps differ only by the operating point.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.atmosphere import operating_point
from jdsmc.errors import ConfigError
from jdsmc.laws import Law
from jdsmc.montecarlo import experiment, rollout_seed_metrics, seed_indices, seed_keys
from jdsmc.plant import PitchPlant, discretize
from jdsmc.scenario import Scenario

__all__ = ["envelope_grid", "envelope_monte_carlo", "MAP_METRICS"]

#: What the maps show, per point: means over seeds and commands (bounded runs), and divergences.
MAP_METRICS = ("iae", "tv_u_per_s", "max_u", "frac_saturated")


def envelope_grid(h_km=(30.0, 45.0), mach=(5.0, 8.0), n=(4, 4)) -> tuple[np.ndarray, np.ndarray]:
    """A grid over the box ``h_km x mach`` with ``n = (n_h, n_M)`` points per axis: ``(h (P,), M (P,))``."""
    for name, (lo, hi) in (("h_km", h_km), ("mach", mach)):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ConfigError(f"envelope {name} = [{lo:g}, {hi:g}]: give [min, max] with min <= max")
    if any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in n):
        raise ConfigError(f"envelope grid = {n}: give two integers >= 1 (points per axis)")
    H, M = np.meshgrid(np.linspace(*h_km, n[0]), np.linspace(*mach, n[1]), indexing="ij")
    return H.ravel(), M.ravel()


def envelope_monte_carlo(scn: Scenario, params=None, h_km=None, mach=None, seeds: int = 64, *, law: Law | None = None,
                         scheduled: bool = True) -> dict:
    """Metrics of ``params`` at every point ``(h_km[i], mach[i])`` over ``seeds`` seeds.

    Returns per point (arrays of shape (P,)): ``Q`` (Pa), ``V`` (m/s), the means over seeds and
    commands of :data:`MAP_METRICS` over bounded runs (NaN where none), and ``n_diverged`` (runs).
    """
    law = scn.law if law is None else law
    params = scn.params if params is None else params
    if not isinstance(scn.plant, PitchPlant):
        raise ConfigError(f"envelope of {scn.name}: its [plant] is not the pitch plant (kind = \"pitch\"); an operating point needs Q and V")
    h_km, mach = envelope_grid() if h_km is None else (np.asarray(h_km, float).ravel(), np.asarray(mach, float).ravel())
    if h_km.shape != mach.shape:
        raise ConfigError(f"envelope: h_km has {h_km.size} points, mach {mach.size}; give one Mach per altitude")
    op = operating_point(h_km, mach)
    law.check(params, scn.model())
    idx = seed_indices(np.arange(seeds), "envelope seeds")
    exp = experiment(scn)
    dtype = exp.r.dtype
    keys = seed_keys(jax.random.key(scn.seed), jnp.asarray(idx))

    def point(V, rho):
        plant = dataclasses.replace(scn.plant, V=V, rho=rho)
        model = discretize(plant, scn.T) if scheduled else exp.model
        e = exp.replace(plant=plant, model=model)
        return jax.vmap(lambda k: rollout_seed_metrics(e, law, params, k))(keys)  # metrics (S, C), diverged (S, C)

    metrics, diverged = jax.device_get(jax.jit(jax.vmap(point))(jnp.asarray(op.V, dtype), jnp.asarray(op.rho, dtype)))
    div = np.asarray(diverged, bool)  # (P, S, C)
    out = {"h_km": h_km, "mach": mach, "Q": op.Q, "V": op.V, "n_diverged": div.sum(axis=(1, 2)), "runs": div[0].size,
           "scheduled": scheduled, "seeds": seeds}
    for m in MAP_METRICS:
        v = np.where(div, np.nan, np.asarray(metrics[m], float))
        with np.errstate(invalid="ignore"):
            out[m] = np.array([np.nanmean(p) if np.any(np.isfinite(p)) else np.nan for p in v])
    return out
