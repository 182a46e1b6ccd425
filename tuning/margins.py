"""Stability margins of a candidate on a scenario (docs/model.md §14): the linear margins of its loop
(:mod:`jdsmc.analysis`) and, optionally, the deployed law's time-domain margins by simulation
(:func:`tuning.simulated_margins.time_domain_margins`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from jdsmc.analysis import Margins, linearize, point_params, stability_margins
from jdsmc.analysis._envelope import default_grid
from jdsmc.common import ConfigError
from jdsmc.config import Scenario
from jdsmc.laws import Law, split_candidate
from jdsmc.plants import discretize, flown_at
from jdsmc.sim import checked
from tuning.simulated_margins import time_domain_margins

__all__ = ["margins", "loop_of", "envelope_margins", "PLANTS"]

#: Which plant the loop is closed through: the controller's design model, or the scenario's nominal
#: truth with its actuator lag (for the winged-cone vehicle, its short-period linearisation).
PLANTS = ("design", "truth")


def loop_of(scn: Scenario, law: Law, params, *, width=None, plant: str = "design"):
    """The :class:`jdsmc.analysis.LinearLoop` of ``(law, params)`` on ``scn``."""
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
    """Stability margins (docs/model.md §14): the loop broken at the actuator input, linearised at rest
    with the switching function smooth at ``width``.

    Args:
        scn: the scenario.
        params: the law's parameters (default the scenario's).
        law: the law (default the scenario's).
        width: the switching width of the linearisation (default the scenario's).
        plant: what closes the loop: ``"design"`` (the controller's model), ``"truth"`` (the nominal
            true plant, with an actuator lag as a state) (:data:`PLANTS`).
        time_domain: also the deployed law's margins by simulation (:func:`time_domain_margins`).
        seeds: held-out seeds for ``time_domain``.

    Returns:
        A :class:`~jdsmc.analysis.Margins`: ``stable``, ``gain_db_upper``/``gain_db_lower`` [dB],
        ``phase_deg``, ``delay_ms``, ``disk_alpha``, the crossing frequencies [rad/s]; ``to_json()`` is
        ``margins.json``.
    """
    if not isinstance(scn, Scenario):
        raise ConfigError(f"margins: scn is a {type(scn).__name__}: must be a jdsmc.Scenario (jdsmc.load_scenario(name)), margins(scn, params)")
    law, params = split_candidate(law, params, "margins")
    law = scn.law if law is None else law
    params = scn.params if params is None else params
    law.check_type(params, "margins")
    law.check(params, scn.model())
    w = float(scn.law.width if width is None else width)
    if not (np.isfinite(w) and w > 0):
        raise ConfigError(f"margins: width = {w}: must be finite and > 0 (units of s)")
    m = stability_margins(loop_of(scn, law, params, width=w, plant=plant))
    m = dataclasses.replace(m, width=w if law.switches else None, boundary_layer=law.switches and law.switching == "sign")
    if time_domain:
        t = scn.tuning
        held = t.heldout_start + np.arange(seeds)
        m = dataclasses.replace(m, time_domain=time_domain_margins(scn.key(t.seed), scn, law, params, held))
    return m


def envelope_margins(scn: Scenario, params=None, h_km=None, mach=None, *, law: Law | None = None, scheduled: bool = True,
                     alpha_deg=None) -> dict:
    """The design loop's margins at every operating point ``(h_km[i], mach[i])``, trimmed at
    ``alpha_deg[i]`` where given (docs/model.md §11, §14): the scenario's plant flown there (:meth:`jdsmc.plants.Plant.flown_at`), the controller's model there (``scheduled``) or
    the scenario's own (a fixed design point, so the loop is the model's controller on the point's
    plant), and the parameters ``params`` or a :class:`jdsmc.sim.GainSchedule` read at the
    point's ``Q``. Returns arrays (P,): ``stable``, ``disk_alpha``, ``gain_db_min`` (the smaller
    of the two gain margins' sizes), ``phase_deg``, ``meets_mil``."""

    law = scn.law if law is None else law
    params = scn.params if params is None else params
    law, params = checked(law, params, scn.model())
    h_km, mach = default_grid(scn.envelope, scn.plant) if h_km is None else (np.asarray(h_km, float).ravel(), np.asarray(mach, float).ravel())
    out = {k: [] for k in ("stable", "disk_alpha", "gain_db_min", "phase_deg", "meets_mil")}
    alphas = [None] * h_km.size if alpha_deg is None else np.broadcast_to(np.asarray(alpha_deg, float).ravel(), h_km.shape)
    for h, M, a in zip(h_km, mach, alphas, strict=True):
        plant, Q, _ = flown_at(scn.plant, float(h), float(M), a)
        model = discretize(plant, scn.T) if scheduled else scn.model()
        p = point_params(law, params, float(Q), scn.T)
        m = stability_margins(linearize(law, p, model, plant, width=scn.law.width))
        gms = [abs(v) for v in (m.gain_db_upper, m.gain_db_lower) if v is not None]
        out["stable"].append(m.stable)
        out["disk_alpha"].append(m.disk_alpha if m.stable else 0.0)
        out["gain_db_min"].append((min(gms) if gms else np.inf) if m.stable else np.nan)
        out["phase_deg"].append((np.inf if m.phase_deg is None else m.phase_deg) if m.stable else np.nan)
        out["meets_mil"].append(m.meets())
    return {k: np.asarray(v) for k, v in out.items()}
