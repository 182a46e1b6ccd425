r"""The truth plant: what the simulator integrates between samples, one pluggable piece.

The controller always runs on its design model ``(G, F)``; the truth is separate. A truth is a
pytree with three pure methods, which :func:`jdsmc.sim.closed_loop_step` calls and nothing
else (so simulate, Monte Carlo, the tuner's forward and reverse gradients, the worst case, the lag
margin and the distributed path run on every truth unchanged):

* ``initial(x0) -> z``: the truth's state (a tuple of scalars) for the loop's initial
  ``x0 = (alpha, omega)``; ``z[:2]`` is always what the sensor sees, ``(alpha, omega)`` in deg, deg/s;
* ``advance(z, u, d) -> z``: one sample ``T`` with the deflection command ``u`` (after the actuator's
  limits) and the matched disturbance ``d`` (deg) held;
* ``observe(z)``: the truth's extra outputs per step (``None``, or ``{name: value}``: ``V``, ``gamma``, ``h`` of a vehicle).

Each plant builds its own truth (:meth:`jdsmc.plants.Plant.truth_at`); two kinds ship:

* :class:`TruePlant` -- linear, exact ZOH: ``z(k+1) = G z(k) + Fu u(k) + Fd d(k)``, ``z = x`` or
  ``[x, delta]`` with actuator lag (the augmented state's exact ZOH), in :mod:`jdsmc.plants`;
* :class:`VehicleTruth` -- a nonlinear vehicle (:mod:`jdsmc.plants.winged_cone`), all five
  states integrated by classical RK4 with ``substeps`` steps per sample and the elevator held,
  in deviations from trim (see the class for why).

:func:`true_plant` is the one entry point: the truth of any plant a scenario or a caller names.
"""

from __future__ import annotations

import jax

from jdsmc.common._errors import ConfigError
from jdsmc.plants._protocol import Plant

__all__ = ["true_plant"]


def true_plant(plant, T, lag_tau=None, *, norm_bound: float | None = None):
    """The truth of ``plant`` at sampling time ``T`` (:meth:`jdsmc.plants.Plant.truth_at`): a
    :class:`~jdsmc.DiscretePlant` as it is (no lag); a continuous linear plant by exact ZOH, with
    the actuator lag ``lag_tau`` as a third state; a nonlinear vehicle by its own integrator.
    ``norm_bound``: a static bound on the ZOH's ``||[A B]||_1 T`` (:func:`jdsmc.common.zoh`)."""
    if not isinstance(plant, Plant):
        raise ConfigError(f"true plant of type {type(plant).__name__}: give a plant of jdsmc.plants (PitchPlant, LinearPlant,"
                          " DiscretePlant, a registered vehicle or a subclass of jdsmc.plants.Plant)")
    truth = plant.truth_at(T, lag_tau, norm_bound=norm_bound)
    _check_columns(plant, truth)
    return truth


def _check_columns(plant: Plant, truth) -> None:
    """Every name ``truth.observe`` returns must be one of the plant's declared ``COLUMNS`` (a schedule,
    a plot and the CSV read a column by its declared name and unit): checked on the shapes only
    (``jax.eval_shape``, nothing runs), once per truth a loop is built with. A truth may return fewer
    (the missile's linear stand-in, ``[plant] truth = "linear"``, returns none of them)."""
    declared = [name for name, _ in type(plant).COLUMNS]
    shapes = jax.eval_shape(lambda: truth.observe(truth.initial((0.0, 0.0))))
    extra = sorted(set(shapes or {}) - set(declared))
    if extra:
        raise ConfigError(f"{type(plant).__name__}: its truth's observe() returns {', '.join(extra)}, not declared in COLUMNS"
                          f" ({declared or '()'}): declare every column observe returns as COLUMNS = ((name, unit), ...) on the plant class")
