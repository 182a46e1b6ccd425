"""Gain tuning for jdsmc: bijections, objective, optax loop, gradient-free baselines, report.

    A session::

        import jdsmc, tuning
        scn = jdsmc.load_scenario("robust")
        key = scn.key(scn.tuning.seed)
        result = tuning.tune(key, scn)
        report = tuning.heldout_report(key, scn, {"tuned": result.params, **tuning.reference_candidates(scn)})
"""

from tuning.baselines import BaselineResult, cma_es, random_search
from tuning.compare import Comparison, compare, comparison_markdown, law_scenario
from tuning.margins import margins
from tuning.optimize import NoBoundedRunError, TuneInterrupted, TuneResult, tune
from tuning.params import from_unconstrained, to_unconstrained
from tuning.pareto import ParetoFront, pareto
from tuning.pipeline import EnvelopeTuneRun, TuneRun, tune_and_judge
from tuning.readiness import Readiness, readiness
from tuning.readiness_envelope import EnvelopeReadiness, envelope_readiness
from tuning.readiness_flight import FlightReadiness, flight_readiness
from tuning.report import (
    CandidateReport,
    Cell,
    HeldoutReport,
    heldout_report,
    reference_candidates,
    robustness_condition,
)
from tuning.simulated_margins import lag_margin, time_domain_margins
from tuning.terms import CostTerm, Rollouts, with_terms
from tuning.worst import worst_case
from tuning.worst_records import WorstCase

__all__ = [
    "BaselineResult",
    "CostTerm",
    "Rollouts",
    "Comparison",
    "HeldoutReport",
    "CandidateReport",
    "Cell",
    "ParetoFront",
    "Readiness",
    "EnvelopeReadiness",
    "FlightReadiness",
    "WorstCase",
    "NoBoundedRunError",
    "TuneInterrupted",
    "TuneResult",
    "TuneRun",
    "EnvelopeTuneRun",
    "cma_es",
    "compare",
    "comparison_markdown",
    "law_scenario",
    "from_unconstrained",
    "heldout_report",
    "lag_margin",
    "margins",
    "pareto",
    "time_domain_margins",
    "random_search",
    "readiness",
    "envelope_readiness",
    "flight_readiness",
    "reference_candidates",
    "robustness_condition",
    "to_unconstrained",
    "tune",
    "tune_and_judge",
    "with_terms",
    "worst_case",
]
