"""Gain tuning for jdsmc: bijections, objective, optax loop, gradient-free baselines, report.

    from jdsmc.scenario import load_scenario
    import tuning
    result = tuning.tune(load_scenario("robust"))
    report = tuning.heldout_report(scn, {"tuned": result.gains, **tuning.reference_candidates()})
"""

from tuning.baselines import BaselineResult, cma_es, random_search
from tuning.optimize import TuneInterrupted, TuneResult, tune
from tuning.params import from_unconstrained, to_unconstrained
from tuning.report import heldout_report, reference_candidates, robustness_condition

__all__ = [
    "BaselineResult",
    "TuneInterrupted",
    "TuneResult",
    "cma_es",
    "from_unconstrained",
    "heldout_report",
    "random_search",
    "reference_candidates",
    "robustness_condition",
    "to_unconstrained",
    "tune",
]
