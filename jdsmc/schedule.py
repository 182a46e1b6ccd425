r"""Gain schedules (docs/model.md §11): a law's parameters as a function of the dynamic pressure ``Q``.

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
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.errors import ConfigError
from jdsmc.laws import Law

__all__ = ["GainSchedule", "log_q_knots", "fixed_schedule", "schedule_params", "smoothness", "schedule_json", "schedule_from_json",
           "checked"]


@functools.partial(jax.tree_util.register_dataclass, data_fields=["log_q", "z"], meta_fields=["upper"])
@dataclasses.dataclass(frozen=True)
class GainSchedule:
    """``z`` (K, n_free): the law's unconstrained parameters at the knots ``log_q`` (K,), ln(Pa);
    ``upper``: the bijection's upper bounds that replace the law's own, as ``((name, value), ...)``
    (the tuner's ``g < g_max``)."""

    log_q: jax.Array
    z: jax.Array
    upper: tuple = ()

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


def fixed_schedule(law: Law, params, log_q, T, upper: dict | None = None) -> GainSchedule:
    """The schedule that gives ``params`` at every ``Q``: the same ``z`` at each knot."""
    z = law.to_unconstrained(params, T, upper)
    log_q = jnp.asarray(log_q, z.dtype)
    return GainSchedule(log_q=log_q, z=jnp.broadcast_to(z, (log_q.shape[0], z.shape[0])), upper=tuple(sorted((upper or {}).items())))


def _interp(log_q: jax.Array, knots: jax.Array, z: jax.Array) -> jax.Array:
    """``z`` (K, n) interpolated at ``log_q`` (): piecewise linear, clamped at the end knots."""
    if z.shape[0] == 1:
        return z[0]
    x = jnp.clip(log_q, knots[0], knots[-1])
    i = jnp.clip(jnp.searchsorted(knots, x, side="right") - 1, 0, knots.shape[0] - 2)
    w = (x - knots[i]) / (knots[i + 1] - knots[i])
    return (1 - w) * z[i] + w * z[i + 1]


def schedule_params(law: Law, sched: GainSchedule, Q, T):
    """The law's parameters at dynamic pressure ``Q`` (Pa, a scalar; vmap for many)."""
    return law.from_unconstrained(_interp(jnp.log(Q), sched.log_q, sched.z), T, dict(sched.upper))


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
    return {
        "law": law.name,
        "variable": "log_Q",
        "interpolation": "piecewise linear in ln Q of the law's unconstrained parameters (jdsmc.schedule), clamped at the end knots",
        "upper": upper,
        "T": float(T),
        "Q_knots_Pa": [float(v) for v in np.exp(np.asarray(sched.log_q, float))],
        "knots": [law.as_dict(law.from_unconstrained(jnp.asarray(row), T, upper)) for row in z],
    }


def schedule_from_json(data, law: Law, T: float, *, where: str = "schedule") -> GainSchedule:
    """A :class:`GainSchedule` of ``law`` from :func:`schedule_json`'s form; any mismatch is one
    :class:`ConfigError` naming the field."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a table with law, Q_knots_Pa and knots (jdsmc.schedule)")
    missing = [k for k in ("law", "Q_knots_Pa", "knots") if k not in data]
    if missing:
        raise ConfigError(f"{where}: missing {', '.join(missing)} (the form of jdsmc.schedule)")
    if data["law"] != law.name:
        raise ConfigError(f"{where}: a schedule of law {data['law']!r}, not of {law.name!r}; tune {law.name} over the envelope, or run with --law {data['law']}")
    if "T" in data and not math.isclose(float(data["T"]), float(T), rel_tol=1e-9):
        raise ConfigError(f"{where}: made for T = {data['T']} s, the scenario has T = {T} s (the bijection of q depends on T); retune")
    if data.get("variable", "log_Q") != "log_Q":
        raise ConfigError(f"{where}.variable = {data['variable']!r}: schedules are in 'log_Q' (the dynamic pressure) only")
    qk, rows = data["Q_knots_Pa"], data["knots"]
    if not isinstance(qk, list) or not isinstance(rows, list) or len(qk) != len(rows) or not qk:
        raise ConfigError(f"{where}: Q_knots_Pa and knots must be lists of the same length >= 1")
    q = np.asarray(qk, float)
    if not (np.all(np.isfinite(q)) and np.all(q > 0) and np.all(np.diff(q) > 0)):
        raise ConfigError(f"{where}.Q_knots_Pa = {qk}: must be finite, > 0 Pa and increasing")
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
    return GainSchedule(log_q=jnp.asarray(np.log(q)), z=jnp.asarray(np.stack(z)), upper=tuple(sorted((k, float(v)) for k, v in upper.items())))


def checked(law: Law, params, model) -> tuple[Law, object]:
    """``(law, params)`` ready to run over the envelope: fixed parameters checked against ``model``
    and in :meth:`Law.runtime` form; a schedule as it is (it reads its knots through the law's own
    bijection, pins included)."""
    if isinstance(params, GainSchedule):
        return law, params
    law.check(params, model)
    return law.runtime(params)
