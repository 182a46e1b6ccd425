"""Operating points of the flight envelope (docs/model.md §11): ICAO standard atmosphere, ``(h, M) -> Q, V``.

``rho(h)`` and the speed of sound ``a(h)`` come from the ``ambiance`` package (ICAO 1993 standard
atmosphere, valid from -5 km to 81 km geometric altitude); then ``V = M a(h)``, ``Q = rho V^2 / 2``,
and the plant there is :class:`jdsmc.plants.PitchPlant` with that ``V`` and ``rho``: its ``A(Q, V)``
and ``B(Q)`` stay differentiable in ``V`` and ``rho`` (the atmosphere itself is a table lookup in
NumPy, evaluated once per operating point, not inside a trace). At 35 km: ``rho = 8.46333e-3``
kg/m^3, ``a = 308.299`` m/s, so 1950 m/s is Mach 6.325 and ``Q = 16 090.9`` Pa (docs/model.md §2's point).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jdsmc.common._errors import ConfigError

__all__ = ["OperatingPoint", "operating_point", "H_RANGE_KM"]

#: Geometric altitudes the atmosphere model covers, km.
H_RANGE_KM = (-5.0, 81.0)


@dataclasses.dataclass(frozen=True)
class OperatingPoint:
    """A point ``(h, M)`` with its air data: arrays of the broadcast shape of ``h_km`` and ``mach``."""

    h_km: np.ndarray
    mach: np.ndarray
    rho: np.ndarray  # kg/m^3
    a: np.ndarray  # m/s, speed of sound
    V: np.ndarray  # m/s
    Q: np.ndarray  # Pa, dynamic pressure


def operating_point(h_km, mach) -> OperatingPoint:
    """Air data of the ICAO standard atmosphere at a flight condition (docs/model.md §11).

    Args:
        h_km: altitude [km], 0-81; a scalar or an array.
        mach: Mach number; a scalar or an array broadcast against ``h_km``.

    Returns:
        An :class:`OperatingPoint` with ``rho`` [kg/m^3], ``a`` (speed of sound) [m/s], ``V`` [m/s]
        and ``Q`` (dynamic pressure) [Pa], each of the broadcast shape.
    """
    from ambiance import Atmosphere

    h, M = np.broadcast_arrays(np.asarray(h_km, dtype=float), np.asarray(mach, dtype=float))
    lo, hi = H_RANGE_KM
    if not np.all(np.isfinite(h)) or np.any(h < lo) or np.any(h > hi):
        bad = h[~(np.isfinite(h) & (h >= lo) & (h <= hi))].ravel()[0]
        raise ConfigError(f"altitude h = {bad:g} km: must be finite and in [{lo:g}, {hi:g}] km, the standard atmosphere's range")
    if not np.all(np.isfinite(M)) or np.any(M <= 0):
        bad = M[~(np.isfinite(M) & (M > 0))].ravel()[0]
        raise ConfigError(f"Mach M = {bad:g}: must be finite and > 0")
    atm = Atmosphere(1e3 * h.ravel())
    rho = np.asarray(atm.density, dtype=float).reshape(h.shape)
    a = np.asarray(atm.speed_of_sound, dtype=float).reshape(h.shape)
    V = M * a
    return OperatingPoint(h_km=h, mach=M, rho=rho, a=a, V=V, Q=0.5 * rho * V**2)
