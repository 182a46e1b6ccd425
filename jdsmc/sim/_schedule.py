r"""Gain schedules (docs/model.md §11): a law's parameters as a function of the dynamic pressure ``Q``
(or of alpha: ``variable``, below).

A schedule holds, at ``K`` knots equally spaced in ``log Q`` across the envelope, the law's free
parameters in its unconstrained space ``z`` (:meth:`jdsmc.laws.Law.from_unconstrained`, with the
tuner's bounds). At a measured ``Q`` the law uses

.. math::

    p(Q) = \mathrm{bijection}\big(\mathrm{interp}(\log Q;\ \log Q_k,\ z_k)\big)

piecewise linear between knots, constant beyond the end knots. Interpolating in ``z`` keeps every
scheduled value feasible (``qT < 1``, ``g < g_max``, ...) between knots, which interpolating the
gains themselves would not guarantee for every law. ``K = 1`` is fixed gains. Why ``log Q``: the
plant's control effectiveness and static stability are proportional to ``Q`` (docs/model.md §2), which
spans 20x over the default envelope; equal steps in ``log Q`` are equal relative changes.

The file form (``gains.json``'s ``schedule`` entry, :func:`schedule_json` / :func:`schedule_from_json`)::

    {"law": "improved", "variable": "log_Q", "upper": {"g": 1.0}, "T": 0.005,
     "Q_knots_Pa": [2610.5, ...], "knots": [{"c1": ..., "c2": ..., ...}, ...]}

the parameters at each knot in their own units; the interpolation is rebuilt from them.

**Schedules in alpha.** ``variable = "alpha"`` (the measured alpha) or ``"alpha_command"`` (the
command ``r``): knots in degrees of alpha from the design point's trim alpha* (the absolute alpha at
alpha* = 0), interpolated in ``z`` piecewise linearly in alpha, clamped at the end knots, read at
every step from a table of the law's prepared coefficients (:mod:`jdsmc.sim`): on the one
design model at the knots and every quarter interval between them (:func:`jdsmc.sim.alpha_coef`),
or, where the design model is itself scheduled on alpha (the missile's ``[plant] design_model``), at
the model's knots with the model there (:func:`jdsmc.sim.model_coef`; the schedule must be in
the model's variable). File form: ``"variable": "alpha"``, ``"alpha_knots_deg"`` in place of
``"Q_knots_Pa"``. Tuned by :func:`tuning.alpha_schedule.tune_alpha_schedule`.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.laws import Law
from jdsmc.plants._protocol import COMMANDED_ALPHA, MEASURED_ALPHA

__all__ = ["GainSchedule", "LOG_Q", "VARIABLES", "log_q_knots", "alpha_knots", "fixed_schedule", "schedule_params", "schedule_at",
           "smoothness", "schedule_json", "schedule_from_json", "checked"]

#: A schedule in the dynamic pressure: knots in ln Q (ln Pa).
LOG_Q = "log_Q"
#: What a schedule can be read at: ``Q`` (ln Q), the measured alpha, the commanded alpha (deg).
VARIABLES = (LOG_Q, MEASURED_ALPHA, COMMANDED_ALPHA)
#: Each variable's knots in the file form, and their unit.
_KNOTS_KEY = {LOG_Q: "Q_knots_Pa", MEASURED_ALPHA: "alpha_knots_deg", COMMANDED_ALPHA: "alpha_knots_deg"}


@functools.partial(jax.tree_util.register_dataclass, data_fields=["log_q", "z"], meta_fields=["upper", "variable"])
@dataclasses.dataclass(frozen=True)
class GainSchedule:
    """``z`` (K, n_free): the law's unconstrained parameters at the knots ``log_q`` (K,) of
    ``variable``: ln(Pa) for :data:`LOG_Q` (the default), alpha in deg from the design point's
    trim for ``"alpha"`` / ``"alpha_command"`` (module docstring; the field keeps its name);
    ``upper``: the bijection's upper bounds that replace the law's own, as ``((name, value), ...)``
    (the tuner's ``g < g_max``)."""

    log_q: jax.Array
    z: jax.Array
    upper: tuple = ()
    variable: str = LOG_Q

    def __post_init__(self):
        if self.variable not in VARIABLES:
            raise ConfigError(f"schedule variable = {self.variable!r}: one of {', '.join(VARIABLES)}")

    @property
    def knots(self) -> int:
        return int(np.shape(self.log_q)[-1])


def log_q_knots(q_min: float, q_max: float, knots: int) -> np.ndarray:
    """``knots`` points equally spaced in ``ln Q`` over ``[q_min, q_max]`` Pa (one knot: the
    geometric mean)."""
    if isinstance(knots, bool) or not isinstance(knots, int) or knots < 1:
        raise ConfigError(f"schedule knots = {knots!r}: give an integer >= 1 (1 = fixed gains)")
    if not (np.isfinite(q_min) and np.isfinite(q_max) and 0 < q_min <= q_max):
        raise ConfigError(f"schedule Q range [{q_min:g}, {q_max:g}] Pa: give 0 < min <= max")
    lo, hi = math.log(q_min), math.log(q_max)
    return np.array([0.5 * (lo + hi)]) if knots == 1 else np.linspace(lo, hi, knots)


def alpha_knots(lo: float, hi: float, knots: int) -> np.ndarray:
    """``knots`` alpha knots (deg) equally spaced over ``[lo, hi]`` (one knot: the midpoint)."""
    if isinstance(knots, bool) or not isinstance(knots, int) or knots < 1:
        raise ConfigError(f"schedule knots = {knots!r}: give an integer >= 1 (1 = fixed gains)")
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ConfigError(f"schedule alpha range [{lo:g}, {hi:g}] deg: give finite min <= max")
    return np.array([0.5 * (lo + hi)]) if knots == 1 else np.linspace(lo, hi, knots)


def fixed_schedule(law: Law, params, log_q, T, upper: dict | None = None, variable: str = LOG_Q) -> GainSchedule:
    """The schedule that gives ``params`` everywhere: the same ``z`` at each knot (``log_q``: the
    knots of ``variable``)."""
    z = law.to_unconstrained(params, T, upper)
    log_q = jnp.asarray(log_q, z.dtype)
    return GainSchedule(log_q=log_q, z=jnp.broadcast_to(z, (log_q.shape[0], z.shape[0])), upper=tuple(sorted((upper or {}).items())),
                        variable=variable)


def _interp(log_q: jax.Array, knots: jax.Array, z: jax.Array) -> jax.Array:
    """``z`` (K, n) interpolated at ``log_q`` (): piecewise linear, clamped at the end knots."""
    if z.shape[0] == 1:
        return z[0]
    x = jnp.clip(log_q, knots[0], knots[-1])
    i = jnp.clip(jnp.searchsorted(knots, x, side="right") - 1, 0, knots.shape[0] - 2)
    w = (x - knots[i]) / (knots[i + 1] - knots[i])
    return (1 - w) * z[i] + w * z[i + 1]


def schedule_at(law: Law, sched: GainSchedule, x, T):
    """The law's parameters at ``x`` (a scalar in the schedule's own variable: ln Q, or alpha in deg)."""
    return law.from_unconstrained(_interp(x, sched.log_q, sched.z), T, dict(sched.upper))


def schedule_params(law: Law, sched: GainSchedule, Q, T):
    """The law's parameters at dynamic pressure ``Q`` (Pa, a scalar; vmap for many)."""
    if sched.variable != LOG_Q:
        raise ConfigError(f"a gain schedule in {sched.variable!r} is read at alpha, not at the dynamic pressure: the envelope and a"
                          " glide read a schedule in Q (tune one with an [envelope]); a schedule in alpha flies with jdsmc simulate,"
                          " montecarlo, readiness and export")
    return schedule_at(law, sched, jnp.log(Q), T)


def smoothness(sched: GainSchedule) -> jax.Array:
    """The schedule's roughness: the mean squared change of ``z`` between neighbouring knots (0 for
    fixed gains). As a penalty it pulls a schedule towards fixed gains where the data do not ask
    for a change."""
    if sched.z.shape[0] == 1:
        return jnp.zeros((), sched.z.dtype)
    return jnp.mean(jnp.diff(sched.z, axis=0) ** 2)


def schedule_json(law: Law, sched: GainSchedule, T: float) -> dict:
    """The documented file form of ``sched`` (module docstring)."""
    z = np.asarray(sched.z, float)
    upper = dict(sched.upper)
    x = np.asarray(sched.log_q, float)
    q = sched.variable == LOG_Q
    return {
        "law": law.name,
        "variable": sched.variable,
        "interpolation": ("piecewise linear in ln Q" if q else f"piecewise linear in {sched.variable} (deg from the design point's alpha*)")
        + " of the law's unconstrained parameters (jdsmc.sim._schedule), clamped at the end knots",
        "upper": upper,
        "T": float(T),
        _KNOTS_KEY[sched.variable]: [float(v) for v in (np.exp(x) if q else x)],
        "knots": [law.as_dict(law.from_unconstrained(jnp.asarray(row), T, upper)) for row in z],
    }


def schedule_from_json(data, law: Law, T: float, *, where: str = "schedule") -> GainSchedule:
    """A :class:`GainSchedule` of ``law`` from :func:`schedule_json`'s form; any mismatch is one
    :class:`ConfigError` naming the field."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a table with law, Q_knots_Pa and knots (jdsmc.sim._schedule)")
    variable = data.get("variable", LOG_Q)
    if variable not in VARIABLES:
        raise ConfigError(f"{where}.variable = {variable!r}: one of {', '.join(map(repr, VARIABLES))} (the dynamic pressure, the measured"
                          " or the commanded alpha)")
    kkey = _KNOTS_KEY[variable]
    missing = [k for k in ("law", kkey, "knots") if k not in data]
    if missing:
        raise ConfigError(f"{where}: missing {', '.join(missing)} (the form of jdsmc.sim._schedule)")
    if data["law"] != law.name:
        raise ConfigError(f"{where}: a schedule of law {data['law']!r}, not of {law.name!r}; tune {law.name} over the envelope, or run with --law {data['law']}")
    if "T" in data and not math.isclose(float(data["T"]), float(T), rel_tol=1e-9):
        raise ConfigError(f"{where}: made for T = {data['T']} s, the scenario has T = {T} s (the bijection of q depends on T); retune")
    qk, rows = data[kkey], data["knots"]
    if not isinstance(qk, list) or not isinstance(rows, list) or len(qk) != len(rows) or not qk:
        raise ConfigError(f"{where}: {kkey} and knots must be lists of the same length >= 1")
    if any(isinstance(v, bool) or not isinstance(v, int | float) for v in qk):
        raise ConfigError(f"{where}.{kkey} = {qk}: must be numbers")
    q = np.asarray(qk, float)
    if variable == LOG_Q and not (np.all(np.isfinite(q)) and np.all(q > 0) and np.all(np.diff(q) > 0)):
        raise ConfigError(f"{where}.Q_knots_Pa = {qk}: must be finite, > 0 Pa and increasing")
    if variable != LOG_Q and not (np.all(np.isfinite(q)) and np.all(np.diff(q) > 0)):
        raise ConfigError(f"{where}.alpha_knots_deg = {qk}: must be finite and increasing")
    upper = data.get("upper", {})
    if not isinstance(upper, dict) or any(k not in law.param_names or not isinstance(v, int | float) for k, v in upper.items()):
        raise ConfigError(f"{where}.upper = {upper!r}: must be a table of upper bounds of {law.name}'s parameters (e.g. {{\"g\": 1.0}})")
    z = []
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ConfigError(f"{where}.knots[{i}]: must be a table of {law.name}'s parameters")
        law.check_table(row, f"{where}.knots[{i}]", lacks=": missing")
        for spec in law.specs:  # a knot outside the feasible set would be clamped silently by the bijection
            if spec.name not in law.free_names:
                continue
            v = row[spec.name]
            why = "must be a number" if isinstance(v, bool) or not isinstance(v, int | float) else spec.check(float(v), T)
            if why is None and spec.name in upper and not float(v) < float(upper[spec.name]):
                why = f"must be < the schedule's upper bound {float(upper[spec.name]):g}"
            if why:
                raise ConfigError(f"{where}.knots[{i}].{spec.name} = {v!r}: {why}")
        z.append(np.asarray(law.to_unconstrained(law.params(**{k: row[k] for k in law.free_names}), T, upper)))
    return GainSchedule(log_q=jnp.asarray(np.log(q) if variable == LOG_Q else q), z=jnp.asarray(np.stack(z)),
                        upper=tuple(sorted((k, float(v)) for k, v in upper.items())), variable=variable)


def checked(law: Law, params, model) -> tuple[Law, object]:
    """``(law, params)`` ready to run over the envelope: fixed parameters checked against ``model``
    and in :meth:`Law.runtime` form; a schedule as it is (it reads its knots through the law's own
    bijection, pins included)."""
    if isinstance(params, GainSchedule):
        return law, params
    law.check(params, model)
    return law.runtime(params)
