"""The NASA winged-cone (docs/nonlinear.md): its physics (aerodynamics, trim, short period) and its
plant (``[plant] kind = "winged-cone"``)."""

from __future__ import annotations

from jdsmc.plants.winged_cone._aero import FACTORS, H_FT, NOMINAL, V_FPS, Trim, Vehicle, derivatives, short_period, trim
from jdsmc.plants.winged_cone._plant import SUBSTEPS, TRUTHS, VehicleTruth, WingedCone, vehicle_truth, winged_cone

__all__ = ["Vehicle", "Trim", "NOMINAL", "derivatives", "trim", "short_period", "FACTORS", "V_FPS", "H_FT", "WingedCone", "VehicleTruth", "winged_cone", "vehicle_truth", "SUBSTEPS", "TRUTHS"]
