"""Stability margins of a candidate on a scenario (docs/model.md §14): the linear margins of its loop
(:mod:`jdsmc.margins`) and, optionally, the deployed law's time-domain margins by simulation
(:func:`tuning.margin.time_domain_margins`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from jdsmc.errors import ConfigError
from jdsmc.laws import Law
from jdsmc.margins import Margins, linearize, stability_margins
from jdsmc.scenario import Scenario
from tuning.margin import time_domain_margins

__all__ = ["margins", "loop_of", "PLANTS"]

#: Which plant the loop is closed through: the controller's design model, or the scenario's nominal
#: truth with its actuator lag (for the winged-cone vehicle, its short-period linearisation).
PLANTS = ("design", "truth")


def loop_of(scn: Scenario, law: Law, params, *, width=None, plant: str = "design"):
    """The :class:`jdsmc.margins.LinearLoop` of ``(law, params)`` on ``scn``."""
    if plant not in PLANTS:
        raise ConfigError(f"margins: plant = {plant!r}: must be one of {', '.join(PLANTS)}")
    width = scn.law.width if width is None else width
    if plant == "design":
        return linearize(law, params, scn.model(), width=width)
    lag = scn.actuator.lag_tau
    if lag is None and scn.uncertainty.lag_tau is not None:
        lag = 0.5 * (scn.uncertainty.lag_tau[0] + scn.uncertainty.lag_tau[1])  # the middle of the declared range
    return linearize(law, params, scn.model(), scn.plant, width=width, lag_tau=lag)


def margins(
    scn: Scenario,
    params=None,
    *,
    law: Law | None = None,
    width=None,
    plant: str = "design",
    time_domain: bool = False,
    seeds: int = 64,
) -> Margins:
    """The margins of ``params`` (default: the scenario's) of ``law`` (default: the scenario's) on
    ``scn``: the loop broken at the actuator input, closed through ``plant`` (:data:`PLANTS`), the
    switching function smooth at ``width`` (default: the scenario's ``width``); with
    ``time_domain``, also the deployed law's margins on ``seeds`` held-out seeds."""
    law = scn.law if law is None else law
    params = scn.params if params is None else params
    law.check(params, scn.model())
    w = float(scn.law.width if width is None else width)
    if not (np.isfinite(w) and w > 0):
        raise ConfigError(f"margins: width = {w}: must be finite and > 0 (units of s)")
    m = stability_margins(loop_of(scn, law, params, width=w, plant=plant))
    m = dataclasses.replace(m, width=w, boundary_layer=law.switching == "sign")
    if time_domain:
        t = scn.tuning
        held = t.heldout_start + np.arange(seeds)
        m = dataclasses.replace(m, time_domain=time_domain_margins(scn, law, params, held, key=scn.key(t.seed)))
    return m
