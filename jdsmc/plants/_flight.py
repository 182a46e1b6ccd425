"""A plant flown at operating points (:meth:`jdsmc.plants.Plant.flown_at`), stacked for one compiled
program: what the envelope, a flight's table (:mod:`jdsmc.sim`) and a scenario's box check share."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.plants._protocol import no_alpha_axis

__all__ = ["FlightPoints", "flown_at", "flight_points", "check_box"]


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
        raise no_alpha_axis(type(plant))


def flown_at(plant, h_km: float, mach: float, alpha_deg: float | None = None):
    """``plant.flown_at(h_km, mach)``, or trimmed at ``alpha_deg`` where given (a plant without
    ``ALPHA_AXIS`` refuses that in one line): one operating point's
    :class:`jdsmc.plants.FlightCondition`."""
    if alpha_deg is None:
        return plant.flown_at(h_km, mach)
    _require_alpha_axis(plant)
    return plant.flown_at(h_km, mach, alpha_deg=alpha_deg)


def flight_points(plant, h_km, mach, alpha_deg=None, *, at_once: bool = False) -> FlightPoints:
    """``plant`` flown at every ``(h_km[i], mach[i])``, trimmed at ``alpha_deg[i]`` where given
    (:meth:`jdsmc.plants.Plant.flown_at`; a plant that cannot be flown elsewhere, or trimmed at a
    chosen alpha*, or a point outside its model, is one :class:`ConfigError`). A plant may build many
    points at once (an optional ``flown_at_many(h_km, mach, alpha_deg)`` returning ``(stacked plants,
    Q, V)``; the missile does), used with ``at_once``: thousands of dispersed points, each a trim, with
    the same numbers in float32 (in float64 batched operations may round a trim's last bit otherwise).
    The grids of the envelope and its tune build theirs one at a time."""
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
    many = getattr(plant, "flown_at_many", None)
    if at_once and many is not None and h.size > 1:  # a plant that builds its points as arrays (the missile)
        plants, Q, V = many(h, m, alpha)
        return FlightPoints(h=h, M=m, Q=Q, V=V, plants=jax.tree.map(lambda v: np.asarray(v, float), plants), alpha=alpha)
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
