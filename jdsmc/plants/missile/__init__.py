"""The tail-controlled missile (docs/missile.md): its physics (aerodynamics, trim, short period) and
its plant (``[plant] kind = "missile"``)."""

from __future__ import annotations

from jdsmc.plants.missile._aero import (
    ALPHA_RANGE_DEG,
    FACTORS,
    FIN_LIMIT_DEG,
    FIN_RATE_DPS,
    H_FT,
    H_RANGE_FT,
    MACH_RANGE,
    MACH_STABILITY,
    NOMINAL,
    Missile,
    Trim,
    air_data,
    at_altitude,
    coast_mach,
    derivatives,
    short_period,
    trim,
)
from jdsmc.plants.missile._plant import SUBSTEPS, TRUTHS, MissilePlant, MissileTruth, missile

__all__ = ["Missile", "Trim", "NOMINAL", "derivatives", "trim", "short_period", "air_data", "coast_mach", "FACTORS", "at_altitude", "MACH_RANGE", "ALPHA_RANGE_DEG", "H_RANGE_FT", "MACH_STABILITY", "FIN_LIMIT_DEG", "FIN_RATE_DPS", "H_FT", "MissilePlant", "MissileTruth", "missile", "SUBSTEPS", "TRUTHS"]
