"""jdsmc: a JAX differentiable simulator and gain tuner for the improved discrete-time sliding
mode controller with disturbance observer of a lift-type aircraft's pitch channel.

    import jax, jdsmc
    dp = jdsmc.discretize(jdsmc.PitchPlant(), 0.005)
    ref = jdsmc.sine(2000, 0.005)
    traj = jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, r=ref.r, rd=ref.rd, x0=[-3.0, 0.0])
    scn = jdsmc.load_scenario("robust")
    mc = jdsmc.monte_carlo(jax.random.key(0), scn, n_seeds=256)
    law = jdsmc.laws.get("traditional")
"""

from jdsmc import _startup

_startup.hold()  # a Ctrl-C during the imports below is honoured once they are done (jdsmc/_startup.py)

from importlib import metadata as _metadata  # noqa: E402

from jdsmc import _xla_guard  # noqa: E402

_xla_guard.apply()  # before any array exists: XLA reads XLA_FLAGS when JAX starts its backend

from jdsmc import laws, plants  # noqa: E402
from jdsmc.analysis import MonteCarloResult, monte_carlo, run_seed, seed_trajectories  # noqa: E402
from jdsmc.common import ConfigError  # noqa: E402
from jdsmc.config import Scenario, load_scenario  # noqa: E402
from jdsmc.laws import PAPER_IMPROVED, PAPER_TRADITIONAL, Gains, Law, check_feasible, switch  # noqa: E402
from jdsmc.plants import (  # noqa: E402
    DiscretePlant,
    LinearPlant,
    OperatingPoint,
    PitchPlant,
    discretize,
    operating_plant,
    operating_point,
    perturb,
)
from jdsmc.sim import (  # noqa: E402
    Actuator,
    Disturbance,
    Reference,
    SensorNoise,
    Trajectory,
    Uncertainty,
    from_arrays,
    prefilter,
    sample_disturbance,
    sample_plant,
    simulate,
    sine,
    step_command,
)

try:
    __version__ = _metadata.version("jdsmc")
except _metadata.PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "OperatingPoint",
    "operating_point",
    "operating_plant",
    "Actuator",
    "ConfigError",
    "DiscretePlant",
    "Disturbance",
    "Gains",
    "Law",
    "LinearPlant",
    "MonteCarloResult",
    "PAPER_IMPROVED",
    "PAPER_TRADITIONAL",
    "PitchPlant",
    "Reference",
    "Scenario",
    "SensorNoise",
    "Trajectory",
    "Uncertainty",
    "check_feasible",
    "discretize",
    "from_arrays",
    "laws",
    "plants",
    "load_scenario",
    "monte_carlo",
    "perturb",
    "prefilter",
    "run_seed",
    "sample_disturbance",
    "sample_plant",
    "seed_trajectories",
    "simulate",
    "sine",
    "step_command",
    "switch",
    "__version__",
]

_startup.release()  # the imports are done: a Ctrl-C held during them is raised now (the jdsmc command: in its main)
