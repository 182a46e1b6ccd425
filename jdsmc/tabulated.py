"""A law's coefficients tabulated over a flight condition the truth measures (docs/missile.md).

A vehicle whose truth moves through flight conditions by itself (the missile coasting: its Mach
falls by the truth's own dynamics) cannot have its schedule precomputed along a known path, as the
glide of :mod:`jdsmc.glide` does. Instead the controller carries a table, as an autopilot does: at
``K`` knots ``x_k`` of one of the truth's columns (:attr:`jdsmc.plants.Plant.COLUMNS`, e.g. ``mach``),
the law's prepared coefficients (:meth:`jdsmc.laws.Law.prepare` of the knot's parameters on the
knot's model). At every step :func:`jdsmc.simulate.closed_loop_step` reads the table at the truth's
current value of the column (an ideal air-data measurement), piecewise linear between knots and
clamped at the end knots. The table is a pytree of the knots' coefficients, so gradients reach the
gains (or a schedule's knots) through it.

Which controller flies: a gain schedule (:class:`jdsmc.schedule.GainSchedule`) runs on a flight with
its scheduled model, both read from the table (the schedule at each knot's ``Q``, the model the short
period of the plant flown at that knot); fixed gains run with the scenario's fixed design model, as
everywhere else (a one-knot schedule, :func:`jdsmc.schedule.fixed_schedule`, is fixed gains on the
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

__all__ = ["CoefTable", "Flight", "flight_of", "flight_coef", "read"]


@functools.partial(jax.tree_util.register_dataclass, data_fields=["x", "coef"], meta_fields=["column"])
@dataclasses.dataclass(frozen=True)
class CoefTable:
    """``coef``: a law's coefficients with a leading axis K, at the ascending knots ``x`` (K,) of the
    truth's column ``column``."""

    x: jax.Array
    coef: Any
    column: str

    def at(self, v):
        """The coefficients at ``v`` (a scalar): piecewise linear in ``v``, clamped at the end knots."""
        x = jnp.clip(v, self.x[0], self.x[-1])
        i = jnp.clip(jnp.searchsorted(self.x, x, side="right") - 1, 0, self.x.shape[0] - 2)
        w = (x - self.x[i]) / (self.x[i + 1] - self.x[i])
        return jax.tree.map(lambda c: c[i] + w * (c[i + 1] - c[i]), self.coef)


def read(coef, truth, z):
    """The law's coefficients at the truth's state ``z``: ``coef`` itself, or a :class:`CoefTable`
    read at the truth's value of its column (``truth.observe(z)``)."""
    return coef.at(truth.observe(z)[coef.column]) if isinstance(coef, CoefTable) else coef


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
    from jdsmc.envelope import flight_points  # the envelope's stacking of flown plants (imports the Monte Carlo)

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
    from jdsmc.plant import discretize
    from jdsmc.schedule import schedule_params

    def one(plant, Q):
        return law.prepare(schedule_params(law, sched, Q, T), discretize(plant, T))

    return CoefTable(x=flight.x, coef=jax.vmap(one)(flight.plants, flight.Q), column=flight.column)
