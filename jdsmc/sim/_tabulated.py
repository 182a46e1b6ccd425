"""A law's coefficients tabulated over a flight condition the truth measures (docs/missile.md).

A vehicle whose truth moves through flight conditions by itself (the missile coasting: its Mach
falls by the truth's own dynamics) cannot have its schedule precomputed along a known path, as the
glide of :mod:`jdsmc.analysis` does. Instead the controller carries a table, as an autopilot does: at
``K`` knots ``x_k`` of one of the truth's columns (:attr:`jdsmc.plants.Plant.COLUMNS`, e.g. ``mach``),
the law's prepared coefficients (:meth:`jdsmc.laws.Law.prepare` of the knot's parameters on the
knot's model). At every step :func:`jdsmc.sim.closed_loop_step` reads the table at the truth's
current value of the column (an ideal air-data measurement), piecewise linear between knots and
clamped at the end knots. The table is a pytree of the knots' coefficients, so gradients reach the
gains (or a schedule's knots) through it.

Which controller flies: a gain schedule (:class:`jdsmc.sim.GainSchedule`) runs on a flight with
its scheduled model, both read from the table (the schedule at each knot's ``Q``, the model the short
period of the plant flown at that knot); fixed gains run with the scenario's fixed design model, as
everywhere else (a one-knot schedule, :func:`jdsmc.sim.fixed_schedule`, is fixed gains on the
scheduled model).

Interpolating the prepared coefficients, not re-preparing at every step, keeps the step as cheap as
a fixed-gain one; with knots 0.1 Mach apart the difference from preparing exactly at the measured
value is below 2e-3 relative in every coefficient, and the flown alpha within 3e-3 deg (a 10 deg step over
15 s of the coast) of a run that prepares them exactly at every step (tests/test_flight.py).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp

from jdsmc.plants._flight import flight_points
from jdsmc.plants._linear import discretize
from jdsmc.plants._protocol import COMMANDED_ALPHA, MEASURED_ALPHA
from jdsmc.sim._schedule import GainSchedule, schedule_at, schedule_params

__all__ = ["CoefTable", "Flight", "ModelTable", "ALPHA_TABLE_SUBDIVISIONS", "flight_of", "flight_coef", "model_table_of",
           "model_coef", "alpha_coef",
           "read", "to_knot", "from_knot"]


@functools.partial(jax.tree_util.register_dataclass, data_fields=["x", "coef", "trim", "x2"], meta_fields=["column", "column2"])
@dataclasses.dataclass(frozen=True)
class CoefTable:
    """``coef``: a law's coefficients with a leading axis K, at the ascending knots ``x`` (K,) of
    ``column``: one of the truth's columns (read at the truth's value), or :data:`MEASURED_ALPHA`
    (the controller's measured alpha) or :data:`COMMANDED_ALPHA` (the command ``r``). ``trim``
    (K, 3) or ``None``: where each knot's model was linearised, as its trim's offsets (alpha deg,
    q deg/s, fin deg) from the loop's own trim; the law then runs in deviations from the trim read
    at the knot (:func:`to_knot`, :func:`from_knot`). A table over two variables also has the
    knots ``x2`` (K2,) of ``column2``: ``coef`` and ``trim`` then have leading axes (K, K2), read
    bilinearly."""

    x: jax.Array
    coef: Any
    column: str
    trim: Any = None
    x2: Any = None
    column2: str | None = None

    def at(self, v, v2=None):
        """The coefficients at ``v`` (and ``v2``): piecewise (bi)linear, clamped at the end knots."""
        return _interp(self.x, self.coef, v) if self.x2 is None else _interp2(self.x, self.x2, self.coef, v, v2)

    def trim_at(self, v, v2=None):
        """The trim offsets (3,) at ``v`` (and ``v2``), interpolated as :meth:`at`; ``None`` without trims."""
        if self.trim is None:
            return None
        return _interp(self.x, self.trim, v) if self.x2 is None else _interp2(self.x, self.x2, self.trim, v, v2)


def _interp(knots, values, v):
    if knots.shape[0] == 1:  # one knot (a one-knot schedule's table): its values everywhere
        return jax.tree.map(lambda c: c[0], values)
    i, w = _cell(knots, v)
    return jax.tree.map(lambda c: c[i] + w * (c[i + 1] - c[i]), values)


def _cell(knots, v):
    """The interval ``i`` of ``knots`` that holds ``v`` (clamped) and the weight of its upper end."""
    x = jnp.clip(v, knots[0], knots[-1])
    i = jnp.clip(jnp.searchsorted(knots, x, side="right") - 1, 0, knots.shape[0] - 2)
    return i, (x - knots[i]) / (knots[i + 1] - knots[i])


def _interp2(k1, k2, values, v1, v2):
    i, a = _cell(k1, v1)
    j, b = _cell(k2, v2)
    return jax.tree.map(lambda c: (1 - a) * ((1 - b) * c[i, j] + b * c[i, j + 1]) + a * ((1 - b) * c[i + 1, j] + b * c[i + 1, j + 1]), values)


def _value(column: str, truth, z, measured, R):
    if column == MEASURED_ALPHA:
        return measured[0]
    if column == COMMANDED_ALPHA:
        return R[0]
    return truth.observe(z)[column]


def read(coef, truth, z, measured=None, R=None):
    """The law's coefficients and the trim offsets they were prepared at, at the truth's state
    ``z`` (with the controller's ``measured`` (alpha, omega) and command ``R`` = (r, rd)): ``(coef,
    None)`` for coefficients, a :class:`CoefTable` read at its column's value."""
    if not isinstance(coef, CoefTable):
        return coef, None
    v = _value(coef.column, truth, z, measured, R)
    v2 = None if coef.column2 is None else _value(coef.column2, truth, z, measured, R)
    return coef.at(v, v2), coef.trim_at(v, v2)


def to_knot(trim, measured, R, R_prev, ua_prev):
    """The law's inputs in deviations from the trim ``trim`` (3,) read at this step (``None``:
    unchanged): alpha, q, the commands and the previous fin, each less its trim offset."""
    if trim is None:
        return measured, R, R_prev, ua_prev
    da, dq, du = trim[0], trim[1], trim[2]
    return ((measured[0] - da, measured[1] - dq), (R[0] - da, R[1]), (R_prev[0] - da, R_prev[1]),
            None if ua_prev is None else ua_prev - du)


def from_knot(trim, u):
    """The law's fin command back in the loop's deviations (plus the knot's fin offset)."""
    return u if trim is None else u + trim[2]


@functools.partial(jax.tree_util.register_dataclass, data_fields=["x", "plants", "Q", "V", "h_km", "mach"], meta_fields=["column"])
@dataclasses.dataclass(frozen=True)
class Flight:
    """The flight a truth flies by itself, as a table's knots (:meth:`jdsmc.plants.Plant.flight`):
    ``x`` (K,) the knots of the truth's ``column``, ``plants`` the nominal plant flown at each knot
    (stacked along K), and at each knot its dynamic pressure ``Q`` (Pa), airspeed ``V`` (m/s),
    altitude ``h_km`` and Mach ``mach`` (each (K,))."""

    x: jax.Array
    plants: Any
    Q: jax.Array
    V: jax.Array
    h_km: jax.Array
    mach: jax.Array
    column: str


def flight_of(plant, dtype) -> Flight | None:
    """``plant``'s flight (:meth:`jdsmc.plants.Plant.flight`) flown at every knot, in ``dtype``;
    ``None`` for a truth that stays at its operating point. Concrete: call outside a trace."""
    knots = plant.flight()
    if knots is None:
        return None
    pts = flight_points(plant, knots.h_km, knots.mach)
    plants, Q = pts.arrays(dtype)
    f = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    return Flight(x=f(knots.values), plants=plants, Q=Q, V=f(pts.V), h_km=f(pts.h), mach=f(pts.M), column=knots.column)


def flight_coef(flight: Flight, law, sched, T) -> CoefTable:
    """The table of a gain schedule ``sched`` flown along ``flight``: at each knot the schedule read
    at the knot's ``Q`` on the short period of the plant flown there (traceable in ``sched``)."""
    def one(plant, Q):
        return law.prepare(schedule_params(law, sched, Q, T), discretize(plant, T))

    return CoefTable(x=flight.x, coef=jax.vmap(one)(flight.plants, flight.Q), column=flight.column)


@functools.partial(jax.tree_util.register_dataclass, data_fields=["x", "models", "trim", "x2"], meta_fields=["column", "column2"])
@dataclasses.dataclass(frozen=True)
class ModelTable:
    """A design model scheduled on a variable the controller measures (:meth:`jdsmc.plants.Plant.model_schedule`):
    at the knots ``x`` (K,) of ``column``, the discrete design models ``models`` (a
    :class:`jdsmc.plants.DiscretePlant` stacked along K) and their trims' offsets ``trim`` (K, 3);
    over two variables also the knots ``x2`` (K2,) of ``column2``, the models and trims stacked
    along (K, K2)."""

    x: jax.Array
    models: Any
    trim: jax.Array
    column: str
    x2: Any = None
    column2: str | None = None


@functools.partial(jax.jit, static_argnums=1)
def _discretize_all(plants, T):
    """The ZOH of each of a stack of plants at ``T``: one compiled program per shape (an experiment
    over the alpha x Mach grid is built several times in a tune)."""
    return jax.vmap(lambda p: discretize(p, T))(plants)


def model_table_of(plant, T, dtype) -> ModelTable | None:
    """``plant``'s scheduled design model (:meth:`jdsmc.plants.Plant.model_schedule`) discretised
    at ``T``, in ``dtype``; ``None`` for a controller that keeps one design model. Concrete: call
    outside a trace."""
    knots = plant.model_schedule()
    if knots is None:
        return None
    f = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    if knots.column2 is None:
        models = [discretize(p, T) for p in knots.plants]
        return ModelTable(x=f(knots.values), models=jax.tree.map(lambda *a: f(jnp.stack(a)), *models), trim=f(knots.trims),
                          column=knots.column)
    K, K2 = len(knots.values), len(knots.values2)  # a grid of K x K2 plants, row-major: one batched discretisation
    stacked = jax.tree.map(lambda *a: jnp.stack(a), *knots.plants)
    models = _discretize_all(stacked, float(T))
    return ModelTable(x=f(knots.values), models=jax.tree.map(lambda a: f(a.reshape(K, K2, *a.shape[1:])), models),
                      trim=f(jnp.asarray(knots.trims).reshape(K, K2, 3)), column=knots.column, x2=f(knots.values2), column2=knots.column2)


#: A schedule in alpha on one design model is read from a table of the law prepared at its knots
#: and this many equal steps between each two (5 knots over +-20 deg: every 2.5 deg, the spacing of
#: the missile's scheduled design model).
ALPHA_TABLE_SUBDIVISIONS = 4


def alpha_coef(model, law, sched, T) -> CoefTable:
    """The table of a gain schedule in alpha on one design model ``model``: the law prepared on it
    with the schedule read at its knots and :data:`ALPHA_TABLE_SUBDIVISIONS` steps between each
    two, read at the schedule's variable at every step (traceable in ``sched``, knots included)."""
    xk = sched.log_q
    if xk.shape[0] == 1:
        x = xk
    else:
        m = ALPHA_TABLE_SUBDIVISIONS
        w = jnp.arange(m, dtype=xk.dtype) / m
        x = jnp.concatenate([(xk[:-1, None] + (xk[1:] - xk[:-1])[:, None] * w[None, :]).reshape(-1), xk[-1:]])
    return CoefTable(x=x, coef=jax.vmap(lambda v: law.prepare(schedule_at(law, sched, v, T), model))(x), column=sched.variable)


def model_coef(table: ModelTable, law, params, T=None) -> CoefTable:
    """The table of a law's parameters on a scheduled design model: at each knot the law prepared
    on that knot's model, with fixed gains ``params``, or with a :class:`jdsmc.sim.GainSchedule`
    over the table's own variable read at the knot (``T``: its sampling time; traceable in
    ``params``)."""
    if isinstance(params, GainSchedule):
        one = lambda m, x: law.prepare(schedule_at(law, params, x, T), m)  # noqa: E731
    else:
        one = lambda m, x: law.prepare(params, m)  # noqa: E731
    if table.x2 is None:
        coef = jax.vmap(one)(table.models, table.x)
    else:  # the schedule read at the first variable's knot, along every knot of the second
        coef = jax.vmap(lambda row, x: jax.vmap(lambda m: one(m, x))(row))(table.models, table.x)
    return CoefTable(x=table.x, coef=coef, column=table.column, trim=table.trim, x2=table.x2, column2=table.column2)
