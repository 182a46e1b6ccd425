"""A python-control system as a jdsmc plant (docs/add-a-vehicle.md, "From python-control").

    plant = jdsmc.plants.from_control(control.ss(A, B, np.eye(2), 0))           # continuous: LinearPlant
    plant = jdsmc.plants.from_control(P_discrete)                               # dt = T: DiscretePlant
    plant = jdsmc.plants.from_control(nonlinear_sys, kind="my-airframe")        # NonlinearIOSystem: a kind

The state must be jdsmc's: ``x = [alpha deg, q deg/s]`` in that order, one input, the fin ``u`` deg.
jdsmc measures the states; the system's outputs are checked, not used: they must be the states
(``C = I``, ``D = 0``) or alpha alone (``C = [1, 0]``, ``D = 0``), so that a system with its states
in another order or in other units is refused rather than flown wrongly (a check of C, not a proof:
the units are the user's to give).

* A continuous ``StateSpace`` becomes a :class:`~jdsmc.plants.LinearPlant` (exact ZOH at any T; in a
  scenario file, ``kind = "linear"`` with its ``A`` and ``B``).
* A discrete one (``dt`` = the scenario's T) becomes a :class:`~jdsmc.plants.DiscretePlant`: its
  ``(A, B)`` are the design model and the truth, used at that T only (no actuator lag).
* A continuous ``NonlinearIOSystem`` becomes a plant kind of :func:`~jdsmc.plants.from_equations`:
  its ``updfcn(t, x, u, params)`` is ``f`` (at ``t = 0``: a time-varying system is not a plant here),
  its ``params`` are the kind's ``[plant]`` keys, and jdsmc supplies the RK4 truth, the ``jax.jacfwd``
  design model at the trim and the factors. ``updfcn`` runs inside JAX's scan, so it must be
  written in ``jax.numpy`` (NumPy's functions cannot take a traced array: one error says so).
"""

from __future__ import annotations

import types
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError, first_line
from jdsmc.plants._equations import from_equations
from jdsmc.plants._linear import DiscretePlant, LinearPlant

__all__ = ["from_control"]


def _control():
    try:
        import control  # optional at run time: only this conversion needs it
    except ImportError:
        raise ConfigError("from_control needs python-control: pip install control") from None
    return control


def _check_shape(sys, what: str) -> None:
    if (sys.nstates, sys.ninputs) != (2, 1):
        raise ConfigError(f"from_control: the {what} has {sys.nstates} state(s) and {sys.ninputs} input(s); a jdsmc plant has 2 states,"
                          " x = [alpha deg, q deg/s], and 1 input, the fin u deg (reduce the model, or pick the input with sys[:, i])")


def _check_outputs(C, D, what: str) -> None:
    """The outputs must be the states or alpha alone (module docstring)."""
    C, D = np.atleast_2d(np.asarray(C, float)), np.asarray(D, float)
    ok = np.all(D == 0) and (C.shape == (2, 2) and np.array_equal(C, np.eye(2)) or C.shape == (1, 2) and np.array_equal(C, [[1.0, 0.0]]))
    if not ok:
        raise ConfigError(f"from_control: the {what}'s outputs are C = {C.tolist()}, D = {D.tolist()}; jdsmc measures the states"
                          " x = [alpha deg, q deg/s]: give the system with C = I (or C = [1, 0], alpha) and D = 0, its states in that"
                          " order (a similarity transform: control.similarity_transform)")


def from_control(sys, *, kind: str | None = None, alpha_trim: float | None = 0.0, factors: Mapping[str, str | tuple[str, ...]] | None = None,
                 validity: tuple[float, float] | None = None, alpha_range: tuple[float, float] = (-90.0, 90.0), name: str | None = None):
    """The python-control system ``sys`` as a jdsmc plant (module docstring).

    Args:
        sys: a ``control.StateSpace`` (continuous, or discrete at the scenario's T) or a continuous
            ``control.NonlinearIOSystem``, 2 states ``[alpha deg, q deg/s]`` and 1 input (fin, deg).
        kind: for a ``NonlinearIOSystem``: the plant kind to register (a scenario's ``[plant] kind``);
            not for a ``StateSpace`` (its kind is ``linear``).
        alpha_trim, factors, validity, alpha_range, name: for a ``NonlinearIOSystem``, as
            :func:`~jdsmc.plants.from_equations` takes them (``factors`` scale its ``params``).

    Returns:
        A plant instance: :class:`~jdsmc.plants.LinearPlant`, :class:`~jdsmc.plants.DiscretePlant`,
        or the registered kind's plant at its defaults (``type(plant)`` is the class).

    Raises:
        ConfigError: python-control missing; not a 2-state, 1-input system; outputs that are not
            the states; a ``kind`` for a ``StateSpace`` or none for a ``NonlinearIOSystem``; a
            discrete ``NonlinearIOSystem``; an ``updfcn`` that is not JAX-traceable or gives no
            two finite numbers; a ``params`` value that is not a number.
    """
    control = _control()
    if isinstance(sys, control.StateSpace):
        _check_shape(sys, "StateSpace")
        _check_outputs(sys.C, sys.D, "StateSpace")
        if kind is not None:
            raise ConfigError(f"from_control: kind = {kind!r} is for a NonlinearIOSystem; a StateSpace is plant.kind = 'linear'"
                              " (a scenario file gives its A and B), or use the plant this returns")
        A, B = np.asarray(sys.A, float), np.asarray(sys.B, float).reshape(2)
        if sys.isdtime(strict=True):
            return DiscretePlant(G=A, F=B, T=float(sys.dt))
        if sys.dt is True:
            raise ConfigError("from_control: the StateSpace is discrete with an unspecified sample time (dt = True); give dt = the scenario's T")
        return LinearPlant(A=A, B=B)
    if not isinstance(sys, control.NonlinearIOSystem):
        raise ConfigError(f"from_control: {type(sys).__name__} is not a control.StateSpace or control.NonlinearIOSystem"
                          " (a transfer function: control.ss(tf) first, with the states [alpha deg, q deg/s])")
    _check_shape(sys, "NonlinearIOSystem")
    if sys.isdtime(strict=True) or sys.dt is True:
        raise ConfigError("from_control: a discrete NonlinearIOSystem (dt > 0) has no continuous dynamics to integrate; give the continuous"
                          " system (dt = 0): jdsmc discretises it at the scenario's T")
    if not isinstance(kind, str) or not kind:
        raise ConfigError("from_control: a NonlinearIOSystem needs kind = '...', the plant kind a scenario names ([plant] kind)")
    params = dict(getattr(sys, "params", None) or {})
    for k, v in params.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise ConfigError(f"from_control({kind!r}): params[{k!r}] = {v!r}: each parameter must be a number (it becomes a [plant] key)")
    update = sys.updfcn
    names = tuple(params)

    def f(x, u, p):
        return update(0.0, x, jnp.reshape(u, (1,)), {k: getattr(p, k) for k in names})

    try:  # traced as the scan will trace it
        defaults = types.SimpleNamespace(**{k: jnp.asarray(float(v)) for k, v in params.items()})
        jax.eval_shape(lambda x, u: f(x, u, defaults), jax.ShapeDtypeStruct((2,), jnp.float32), jax.ShapeDtypeStruct((), jnp.float32))
    except Exception as err:  # noqa: BLE001 - a user's function: any error is theirs, reported with the fix
        raise ConfigError(f"from_control({kind!r}): updfcn(t, x, u, params) cannot run on JAX arrays ({type(err).__name__}: "
                          f"{first_line(err)}); write it with jax.numpy (import jax.numpy as jnp;"
                          " jnp.sin, jnp.stack, ...) so that it runs inside jdsmc's scan") from None
    cls = from_equations(kind, f, {k: float(v) for k, v in params.items()}, factors=factors, alpha_trim=alpha_trim,
                         alpha_range=alpha_range, validity=validity, name=name,
                         doc=f"python-control NonlinearIOSystem {getattr(sys, 'name', '')!r} as plant kind {kind!r} (jdsmc.plants.from_control)")
    return cls()
