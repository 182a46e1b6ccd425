"""Settings and scenarios: the TOML tables' dataclasses, their schema, requirements, gains files and
the argument checks of the public entry points."""

from __future__ import annotations

from jdsmc.config._arguments import check_count, check_key, law_and_params
from jdsmc.config._gains import gains_header, read_gains
from jdsmc.config._load import builtin_scenarios, load_scenario, schema_markdown
from jdsmc.config._requirements import (
    PLANT_METRICS,
    REQUIREMENT_METRICS,
    Requirement,
    RequirementMetric,
    default_requirements,
    disk_metrics,
    exceedance,
    parse_requirements,
    requirement_keys,
    values,
)
from jdsmc.config._scenario import Scenario, parse_scenario, schema
from jdsmc.config._scenario_schema import param_keys, top_keys
from jdsmc.config._specs import EnvelopeSpec, GlideSpec, LawSpec, MonteCarloSpec, SweepSpec, TuningSpec, check_banks

__all__ = ["LawSpec", "MonteCarloSpec", "TuningSpec", "check_banks", "SweepSpec", "EnvelopeSpec", "GlideSpec", "Requirement", "RequirementMetric", "REQUIREMENT_METRICS", "parse_requirements", "default_requirements", "requirement_keys", "values", "exceedance", "disk_metrics", "PLANT_METRICS", "Scenario", "parse_scenario", "schema", "param_keys", "top_keys", "load_scenario", "builtin_scenarios", "schema_markdown", "check_key", "check_count", "law_and_params", "gains_header", "read_gains"]
