"""jdsmc: a JAX differentiable simulator and gain tuner for the improved discrete-time sliding
mode controller with disturbance observer of a lift-type aircraft's pitch channel."""

from jdsmc.actuator import Actuator, SensorNoise
from jdsmc.control import PAPER_IMPROVED, PAPER_TRADITIONAL, Gains, check_feasible, switch
from jdsmc.disturbance import Disturbance, Uncertainty, sample_disturbance, sample_plant
from jdsmc.errors import ConfigError
from jdsmc.plant import DiscretePlant, LinearPlant, PitchPlant, discretize, perturb
from jdsmc.reference import Reference, from_arrays, prefilter, sine, step
from jdsmc.simulate import Trajectory, simulate

__version__ = "0.1.0"

__all__ = [
    "Actuator",
    "ConfigError",
    "DiscretePlant",
    "Disturbance",
    "Gains",
    "LinearPlant",
    "PAPER_IMPROVED",
    "PAPER_TRADITIONAL",
    "PitchPlant",
    "Reference",
    "SensorNoise",
    "Trajectory",
    "Uncertainty",
    "check_feasible",
    "discretize",
    "from_arrays",
    "perturb",
    "prefilter",
    "sample_disturbance",
    "sample_plant",
    "simulate",
    "sine",
    "step",
    "switch",
]
