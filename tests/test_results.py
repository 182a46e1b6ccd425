"""One result convention (docs/design.md, "Results"): what a public function computes is a
:class:`jdsmc.common.Result` (named fields, read-only, and a mapping of its JSON); the other
dataclasses it may return are the inputs and models a caller builds on, named here with why."""

import dataclasses
import importlib
import inspect
import json

import numpy as np
import pytest
from scenarios import scenario

from jdsmc.analysis import MonteCarloResult, linearize, monte_carlo, stability_margins
from jdsmc.common import Result
from jdsmc.output import to_jsonable

PACKAGES = ("jdsmc", "tuning", "jdsmc.sim", "jdsmc.analysis", "jdsmc.config", "jdsmc.output", "jdsmc.plants", "jdsmc.laws", "jdsmc.common")
#: Dataclasses a public function may return that are not results: what a caller passes on (a model,
#: a law, a scenario, a schedule, a sampled actuator, a key), never a report to read.
INPUTS = {"Actuator", "CoefTable", "DiscretePlant", "Experiment", "FlightPoints", "GainSchedule", "Key", "Law", "LinearPlant",
          "OperatingPoint", "PitchPlant", "Scenario"}


def _returned_dataclasses() -> dict[str, type]:
    """``{function: the dataclass its return annotation names}`` over the public functions; an
    annotation is resolved by name against every public class (some are imported for typing only)."""
    public = {(pkg, n): getattr(importlib.import_module(pkg), n) for pkg in PACKAGES for n in importlib.import_module(pkg).__all__}
    classes = {o.__name__: o for o in public.values() if isinstance(o, type)}
    out = {}
    for (pkg, name), f in public.items():
        if inspect.isfunction(f):
            r = inspect.signature(f).return_annotation
            r = classes.get(r) if isinstance(r, str) else r
            if isinstance(r, type) and dataclasses.is_dataclass(r):
                out[f"{pkg}.{name}"] = r
    return out


def test_every_public_function_that_computes_something_returns_a_result():
    returned = _returned_dataclasses()
    assert len(returned) > 20  # the hints are read (a broken walk would pass on nothing)
    assert {f: r.__name__ for f, r in returned.items() if not issubclass(r, Result) and r.__name__ not in INPUTS} == {}
    assert any(issubclass(r, Result) for r in returned.values())


def test_monte_carlo_and_margins_read_as_their_json_and_are_read_only():
    scn = scenario(horizon=0.2)
    mc = monte_carlo(scn.key(), scn, n_seeds=3)
    assert isinstance(mc, MonteCarloResult) and isinstance(mc, Result)
    lab = mc.commands[0]
    assert mc.summary[lab].metrics["iae"].mean == mc["summary"][lab]["metrics"]["iae"]["mean"]
    assert mc.summary["all"].n == 3 * len(mc.commands) and mc.per_seed["iae"].shape == (3, len(mc.commands))
    with pytest.raises(ValueError, match="read-only"):
        mc.per_seed["iae"][0, 0] = 0.0
    back = json.loads(json.dumps(to_jsonable(mc)))
    assert back["summary"][lab]["metrics"]["iae"]["mean"] == pytest.approx(mc.summary[lab].metrics["iae"].mean, rel=1e-15)
    np.testing.assert_array_equal(back["seeds"], mc.seeds)

    m = stability_margins(linearize(scn.law, scn.params, scn.model()))
    assert isinstance(m, Result) and m["gain_db"]["upper"] == m.gain_db_upper and m["disk"]["alpha"] == m.disk_alpha
    assert list(m) == list(m.to_json())[: len(m)] and {"stable", "gain_db", "phase_deg", "delay_ms", "disk", "time_domain"} <= set(m)
    assert json.loads(json.dumps(to_jsonable(m))) == json.loads(json.dumps(to_jsonable(m.to_json())))
