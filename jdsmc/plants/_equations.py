r"""A vehicle from its equations (docs/add-a-vehicle.md): give ``f(x, u, p)``, get a whole plant.

    def f(x, u, p):                                # x = (alpha deg, q deg/s), u = fin deg
        return jnp.stack([x[1], p.M_a * x[0] + p.M_q * x[1] + p.M_d * u])

    Airframe = jdsmc.plants.from_equations("my-airframe", f, {"M_a": -5.0, "M_q": -0.5, "M_d": -4.0},
                                           factors={"effectiveness": "M_d"}, alpha_trim=5.0)

``f`` is the continuous pitch dynamics in degrees: ``x = [alpha deg, q deg/s]`` (an array (2,)), the
fin deflection ``u`` deg (a scalar), ``p`` the plant (its parameters as attributes); it returns
``[alphadot deg/s, qdot deg/s^2]``. Everything else comes from ``f``:

* the **operating point**: with ``alpha_trim`` (a ``[plant]`` key, deg), the pitch rate and fin
  ``(q*, u*)`` that make ``f([alpha*, q*], u*) = 0``, by Newton's method on ``f`` (its Jacobian by
  ``jax.jacfwd``); with ``alpha_trim=None``, the origin (``f(0, 0)`` must vanish there);
* the **design model** (:meth:`Plant.linearization`): ``A = df/dx``, ``B = df/du`` at that point
  (``jax.jacfwd`` of the same ``f``), so the controller's ``(G, F)`` is their exact ZOH;
* the **truth** (:meth:`Plant.truth_at`): ``f`` itself, integrated by classical RK4 with ``substeps``
  steps per sample and the fin held (:func:`rk4_held`), with the first-order actuator lag
  ``[actuator] lag_tau`` taken exactly, in deviations from the operating point;
* the **factors**: ``factors={"name": "param"}`` (or a tuple of parameters) makes ``[uncertainty]
  name = p`` draw ``1 + p u`` per seed and multiply those parameters. A true vehicle of the
  uncertainty set keeps the nominal trim inputs, so it starts off its own equilibrium: model error
  the loop must absorb (as the winged-cone does);
* a trajectory column ``alpha_abs`` (deg: alpha itself, where the loop's ``alpha`` is its deviation
  from alpha*), :meth:`Plant.linear` (the margins' stand-in), the ``[plant]`` keys (every parameter, ``alpha_trim``,
  ``substeps``, ``outside``), and with ``validity=(lo, hi)`` the range of ``alpha`` where the model
  holds (a run that leaves it is flagged, or counted as diverged with ``[plant] outside = "diverge"``).

What it does not give: an envelope (``flown_at``), a flight that moves by itself, or a design model
scheduled on alpha: for those, write the protocol's members (the missile and the winged-cone do).
"""

from __future__ import annotations

import dataclasses
import re
import sys
from collections.abc import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import TRACER_ERRORS, ConfigError, concrete, first_line
from jdsmc.common._schema import Key, check_fields, key
from jdsmc.plants._linear import LinearPlant
from jdsmc.plants._protocol import Factor, Plant, check_outside, outside_key, rk4_held
from jdsmc.plants._registry import register as _register

__all__ = ["from_equations", "EquationPlant", "EquationTruth", "BoundedEquationTruth", "NEWTON_STEPS"]

#: Newton steps of the trim (fixed, so a trim is traceable; a concrete trim checks its residual).
NEWTON_STEPS = 40


def _as_pair(v) -> jax.Array:
    out = jnp.asarray(v if not isinstance(v, (tuple, list)) else jnp.stack([jnp.asarray(c) for c in v]))
    return out.reshape(2)


class EquationPlant(Plant):
    """The base of a plant made by :func:`from_equations` (its class sets ``f`` and the declarations)."""

    f: Callable  # the user's f(x, u, p), a class attribute
    TRIMMED: bool = True
    VALID: tuple[float, float] | None = None

    def __post_init__(self):
        check_fields(self)
        if hasattr(self, "outside"):
            check_outside(self.outside)
        if self.u_trim is None:
            q, u = self._trim()
            object.__setattr__(self, "q_trim", q)
            object.__setattr__(self, "u_trim", u)

    # --- the operating point -------------------------------------------------------------------

    def rhs(self, x, u) -> jax.Array:
        """``f(x, u, self)`` as an array (2,) [deg/s, deg/s^2]."""
        return _as_pair(type(self).f(x, u, self))

    def _alpha0(self):
        return jnp.asarray(self.alpha_trim if self.TRIMMED else 0.0, jnp.result_type(float))

    def _trim(self):
        a = self._alpha0()
        if not self.TRIMMED:
            zero = jnp.zeros_like(a)
            res = concrete(self.rhs(jnp.stack([a, zero]), zero))
            if res is not None and not np.allclose(res[0], 0.0, atol=1e-9):
                raise ConfigError(f"plant kind {self.kind!r}: f(0, 0) = {res[0].tolist()} is not an equilibrium; give alpha_trim= to"
                                  " from_equations so that the operating point is trimmed")
            return zero, zero
        g = lambda y: self.rhs(jnp.stack([a, y[0]]), y[1])  # noqa: E731
        y = jnp.zeros(2, a.dtype)
        for _ in range(NEWTON_STEPS):
            J = jax.jacfwd(g)(y)
            r = g(y)
            det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
            step = jnp.stack([J[1, 1] * r[0] - J[0, 1] * r[1], J[0, 0] * r[1] - J[1, 0] * r[0]]) / det
            y = y - jnp.where(jnp.isfinite(step), step, 0.0)
            done = concrete(step)
            if done is not None and np.all(np.abs(done[0]) <= 1e-12 * (1.0 + np.abs(concrete(y)[0]))):
                break  # concrete and converged: a traced trim runs every step
        res = concrete(g(y), y)
        if res is not None:
            r, yv = res
            scale = 1.0 + float(np.max(np.abs(concrete(jax.jacfwd(g)(y))[0])))
            if not (np.all(np.isfinite(yv)) and np.max(np.abs(r)) <= 1e-6 * scale):
                raise ConfigError(f"plant kind {self.kind!r}: no trim at alpha_trim = {float(a):g} deg (Newton on f = 0 left"
                                  f" |f| = {np.max(np.abs(r)):.3g} at q = {yv[0]:.4g} deg/s, fin = {yv[1]:.4g} deg): choose an"
                                  " alpha_trim the fin can hold")
        return y[0], y[1]

    @property
    def x_trim(self) -> jax.Array:
        """The operating point's state ``[alpha* deg, q* deg/s]``."""
        return jnp.stack([self._alpha0(), jnp.asarray(self.q_trim, self._alpha0().dtype)])

    # --- what the protocol asks ----------------------------------------------------------------

    def linearization(self):
        x, u = self.x_trim, jnp.asarray(self.u_trim, self.x_trim.dtype)
        return jax.jacfwd(lambda x: self.rhs(x, u))(x), jax.jacfwd(lambda u: self.rhs(x, u))(u)

    def truth_at(self, T, lag_tau=None, *, norm_bound=None):
        dtype = jnp.result_type(float)
        inv_tau = None if lag_tau is None else 1.0 / jnp.asarray(lag_tau, dtype)
        truth = EquationTruth if self.VALID is None else BoundedEquationTruth
        return truth(plant=self, T=jnp.asarray(T, dtype), inv_tau=inv_tau, substeps=self.substeps,
                             outside_diverges=getattr(self, "outside", "flag") == "diverge")

    def perturbed(self, factors):
        changes = {}
        for f in self.FACTORS:
            for p in type(self).SCALES[f.name]:
                changes[p] = changes.get(p, getattr(self, p)) * factors[f.name]
        return dataclasses.replace(self, **changes)

    def linear(self):
        A, B = self.linearization()
        return LinearPlant(A=A, B=B)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EquationTruth:
    """The truth of an :class:`EquationPlant`: ``z = (alpha - alpha*, q - q*)`` (and the fin's lag
    state), ``f`` integrated by RK4 with the fin ``u* + u + d`` held over a sample."""

    plant: EquationPlant
    T: jax.Array
    inv_tau: jax.Array | None = None
    substeps: int = dataclasses.field(default=4, metadata={"static": True})
    outside_diverges: bool = dataclasses.field(default=False, metadata={"static": True})

    def initial(self, x0) -> tuple:
        zero = jnp.zeros_like(x0[0])
        return (x0[0], x0[1]) + ((zero,) if self.inv_tau is not None else ())

    def advance(self, z, u, d) -> tuple:
        p = self.plant
        x0, u0 = p.x_trim, p.u_trim

        def rhs(x, fin):
            out = p.rhs(jnp.stack([x[0] + x0[0], x[1] + x0[1]]), u0 + fin)
            return (out[0], out[1])

        return rk4_held(rhs, z, u, d, self.T / self.substeps, self.substeps, 2, self.inv_tau)

    def observe(self, z):
        return {"alpha_abs": z[0] + self.plant.x_trim[0]} if self.plant.TRIMMED else None



@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BoundedEquationTruth(EquationTruth):
    """An :class:`EquationTruth` whose model holds only for alpha in the plant's ``validity``."""

    def inside(self, z) -> jax.Array:
        """Whether alpha is inside the model's validity range."""
        lo, hi = type(self.plant).VALID
        a = z[0] + self.plant.x_trim[0]
        return (a >= lo) & (a <= hi)


def _class_name(kind: str) -> str:
    return "".join(w.capitalize() for w in re.split(r"[^0-9A-Za-z]+", kind) if w) or "Vehicle"


#: The factories that make a class for their caller (``from_control`` calls :func:`from_equations`).
_FACTORIES = ("jdsmc.plants._equations", "jdsmc.plants._control")


def _caller() -> str:
    """The module that asked for the class: the first frame outside :data:`_FACTORIES` (so that a
    kind made by ``from_control`` in a user's script or test is that module's, not jdsmc's:
    :func:`~jdsmc.plants.builtin_names` tells jdsmc's own kinds by their module)."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_globals.get("__name__") in _FACTORIES:
        frame = frame.f_back
    return __name__ if frame is None else frame.f_globals.get("__name__", __name__)


def from_equations(kind: str, f: Callable, params: Mapping[str, float | tuple[float, str]], *,
                   factors: Mapping[str, str | tuple[str, ...]] | None = None, alpha_trim: float | None = 0.0,
                   alpha_range: tuple[float, float] = (-90.0, 90.0), validity: tuple[float, float] | None = None,
                   substeps: int = 4, name: str | None = None, doc: str = "", register: bool = True) -> type[EquationPlant]:
    """A plant kind from its continuous pitch dynamics ``f(x, u, p)`` (module docstring).

    Args:
        kind: its ``[plant] kind``.
        f: ``f(x, u, p) -> xdot``: ``x = [alpha deg, q deg/s]`` (an array (2,)), the fin ``u`` deg,
            ``p`` the plant (its parameters as attributes); returns ``[deg/s, deg/s^2]`` (an array (2,)
            or a pair). Written in ``jax.numpy``, differentiable.
        params: each parameter's default, or ``(default, "unit and meaning")``; each is a ``[plant]`` key.
        factors: uncertainty factors: ``{name: parameter}`` or ``{name: (parameter, ...)}``.
        alpha_trim: the default trim alpha* in deg (a ``[plant]`` key); ``None``: fly at the origin.
        alpha_range: the ``alpha_trim`` a scenario may ask for, deg.
        validity: ``(lo, hi)`` deg of alpha where the model holds, or ``None`` (everywhere).
        substeps: RK4 steps per sample (a ``[plant]`` key).
        name: the class's name (default: from ``kind``; give the variable's name where it differs, so
            that the class pickles by reference).
        doc: the class's docstring (what the vehicle is).
        register: register the kind (:func:`jdsmc.plants.register`).

    Returns:
        The plant class (a frozen, registered dataclass pytree subclassing :class:`Plant`).

    Raises:
        ConfigError: a parameter, factor or option that does not fit, or an ``f`` whose output at the
            defaults is not two finite numbers.
    """
    if not isinstance(kind, str) or not kind:
        raise ConfigError(f"from_equations: kind = {kind!r}: give the [plant] kind, a non-empty string")
    if not callable(f):
        raise ConfigError(f"from_equations({kind!r}): f = {f!r} is not a function f(x, u, p)")
    factors = dict(factors or {})
    reserved = {"kind", "alpha_trim", "substeps", "outside", "q_trim", "u_trim"}
    fields, defaults = [], {}
    for pname, spec in params.items():
        default, unit = (spec if isinstance(spec, tuple) else (spec, ""))
        if pname in reserved or not pname.isidentifier():
            raise ConfigError(f"from_equations({kind!r}): parameter {pname!r} must be an identifier other than {', '.join(sorted(reserved))}")
        if isinstance(default, bool) or not isinstance(default, (int, float)) or not np.isfinite(default):
            raise ConfigError(f"from_equations({kind!r}): params[{pname!r}] = {default!r}: the default must be a finite number")
        defaults[pname] = float(default)
        fields.append((pname, jax.Array, key(float(default), allowed=f"a number{f' ({unit})' if unit else ''}")))
    scales = {}
    for fname, ps in factors.items():
        ps = (ps,) if isinstance(ps, str) else tuple(ps)
        bad = [p for p in ps if p not in params]
        if bad or not ps:
            raise ConfigError(f"from_equations({kind!r}): factor {fname!r} scales {bad or ps}, not parameters of it ({', '.join(params)})")
        scales[fname] = ps
    lo, hi = map(float, alpha_range)
    if alpha_trim is not None:
        if not lo <= float(alpha_trim) <= hi:
            raise ConfigError(f"from_equations({kind!r}): alpha_trim = {alpha_trim} outside alpha_range = {alpha_range}")
        fields.append(("alpha_trim", jax.Array, key(float(alpha_trim), allowed=f"in [{lo:g}, {hi:g}] deg (the trim angle of attack)",
                                                     ok=lambda v: lo <= v <= hi)))
    if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= 64:
        raise ConfigError(f"from_equations({kind!r}): substeps = {substeps!r}: must be an integer in [1, 64]")
    fields.append(("substeps", int, dataclasses.field(default=substeps, metadata={
        "static": True, "key": Key("int", "in [1, 64] (RK4 steps per sample of the truth)", lambda v: 1 <= v <= 64, substeps)})))
    if validity is not None:
        fields.append(("outside", str, dataclasses.field(default="flag", metadata={"static": True, "key": outside_key()})))
    fields += [("q_trim", jax.Array, dataclasses.field(default=None)), ("u_trim", jax.Array, dataclasses.field(default=None))]
    namespace = {
        "kind": kind,
        "f": staticmethod(f),
        "FACTORS": tuple(Factor(n, f"{', '.join(ps)} of {kind}") for n, ps in scales.items()),
        "SCALES": scales,
        "TRIMMED": alpha_trim is not None,
        "VALID": None if validity is None else tuple(map(float, validity)),
        "COLUMNS": (("alpha_abs", "deg"),) if alpha_trim is not None else (),
        "VALIDITY": "" if validity is None else f"{validity[0]:g} <= alpha <= {validity[1]:g} deg",
        "__doc__": doc or f"The {kind} vehicle, from its equations (:func:`jdsmc.plants.from_equations`).",
    }
    cls = dataclasses.make_dataclass(name or _class_name(kind), fields, bases=(EquationPlant,), frozen=True, namespace=namespace)
    cls.__module__ = _caller()  # pickles by reference from the module that made it
    cls = jax.tree_util.register_dataclass(cls)
    try:
        nominal = cls()
        out = concrete(nominal.rhs(nominal.x_trim, nominal.u_trim))
    except ConfigError:
        raise
    except Exception as err:
        if isinstance(err, TRACER_ERRORS):
            raise _traced_error(kind, err) from None
        raise ConfigError(f"from_equations({kind!r}): f(x, u, p) failed at the defaults: {type(err).__name__}: {first_line(err)}"
                          " (x is an array (2,) [alpha deg, q deg/s], u the fin deg, p the plant)") from err
    if out is None or not np.all(np.isfinite(out[0])):
        raise ConfigError(f"from_equations({kind!r}): f at the defaults' trim is {out and out[0].tolist()}: must be finite")
    try:  # as the scan traces it: a Python `if` on x or u, or a NumPy function, fails here and not at run time
        spec = jax.ShapeDtypeStruct((2,), jnp.float32), jax.ShapeDtypeStruct((), jnp.float32)
        traced = jax.eval_shape(lambda x, u: nominal.rhs(x, u), *spec)
    except Exception as err:  # noqa: BLE001 - the user's f: any error is theirs, named with the fix
        raise _traced_error(kind, err) from None
    if jnp.shape(jax.tree.leaves(traced)[0]) != (2,):
        raise ConfigError(f"from_equations({kind!r}): f(x, u, p) returns shape {jnp.shape(jax.tree.leaves(traced)[0])} on traced"
                          " inputs; it must return [alpha_dot deg/s, q_dot deg/s^2], an array (2,) or a pair")
    if register:
        _register(cls)
    return cls


def _traced_error(kind: str, err: BaseException) -> ConfigError:
    """One line for an ``f`` that cannot be traced, with the fix."""
    return ConfigError(f"from_equations({kind!r}): f(x, u, p) cannot run on JAX's traced arrays ({type(err).__name__}: {first_line(err)});"
                       " write it with jax.numpy (jnp.sin, jnp.stack, ...), and a branch on x or u as jnp.where(...) or"
                       " jax.lax.cond, not a Python if: f runs inside jdsmc's scan")
