"""The vehicle models and their physics (docs/add-a-vehicle.md): the plant protocol and its registry,
the pitch / linear / discrete plants, the ICAO atmosphere, the truths, operating points, and a
vehicle from its equations or from a python-control system. Each nonlinear vehicle is a subpackage of its own
(:mod:`jdsmc.plants.missile`, :mod:`jdsmc.plants.winged_cone`). Importing any part registers every
built-in kind."""

from __future__ import annotations

from jdsmc.plants._atmosphere import H_RANGE_KM, OperatingPoint, operating_point
from jdsmc.plants._control import from_control
from jdsmc.plants._equations import NEWTON_STEPS, BoundedEquationTruth, EquationPlant, EquationTruth, from_equations
from jdsmc.plants._flight import FlightPoints, check_box, flight_points, flown_at
from jdsmc.plants._linear import (
    LINEAR_FACTORS,
    DiscretePlant,
    LinearPlant,
    PitchPlant,
    discretize,
    expm_small,
    operating_plant,
    perturb,
    zoh,
)
from jdsmc.plants._protocol import (
    ALPHA_MACH,
    COMMANDED_ALPHA,
    HALF_WIDTH,
    MEASURED_ALPHA,
    OUTSIDE,
    Factor,
    FlightCondition,
    FlightKnots,
    ModelKnots,
    Plant,
    TruePlant,
    check_factors,
    check_outside,
    has_lag_model,
    linear_truth,
    no_alpha_axis,
    no_envelope,
    outside_key,
    outside_note,
    rk4_held,
)
from jdsmc.plants._registry import PLANTS, all_factors, builtin_names, get, names, register
from jdsmc.plants._truth import true_plant

# the vehicles register after pitch and linear, the winged-cone first: the registry lists the kinds in that order
# isort: split
from jdsmc.plants import winged_cone

# isort: split
from jdsmc.plants import missile

__all__ = ["Plant", "Factor", "FlightCondition", "FlightKnots", "TruePlant", "linear_truth", "rk4_held", "HALF_WIDTH", "no_envelope", "no_alpha_axis", "ModelKnots", "check_factors", "MEASURED_ALPHA", "COMMANDED_ALPHA", "ALPHA_MACH", "OUTSIDE", "check_outside", "outside_note", "outside_key", "has_lag_model", "PLANTS", "register", "get", "names", "builtin_names", "all_factors", "PitchPlant", "LinearPlant", "DiscretePlant", "discretize", "zoh", "expm_small", "perturb", "LINEAR_FACTORS", "operating_plant", "from_equations", "from_control", "EquationPlant", "EquationTruth", "BoundedEquationTruth", "NEWTON_STEPS", "OperatingPoint", "operating_point", "H_RANGE_KM", "true_plant", "FlightPoints", "flown_at", "flight_points", "check_box", "winged_cone", "missile"]
