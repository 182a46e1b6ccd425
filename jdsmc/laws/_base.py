r"""The control-law interface (docs/model.md §10): what every law is, and what the simulator gives it.

A :class:`Law` is one small value. Its static part (name, parameter type, switching kind, observer
options, the functions) decides the compiled graph and lives in the pytree's treedef; its traced
part (the smoothing ``width``) is a leaf, so annealing it never recompiles. Passing a law to a
jitted function therefore needs no ``static_argnames``: the law *is* the static key plus one number.

A law is three pure functions, all scan-shaped::

    coef          = prepare(law, params, model)        # once per run, outside the scan
    state         = init(law, coef, R0)                # before step 0
    state, u, sig = step(law, coef, state, LawInput)   # one sample

``LawInput`` carries the measured state ``x = (alpha, omega)``, the command ``R(k) = (r, rd)``, the
previous command ``R(k-1)`` (``R(-1) := R(0)``) and ``u_applied(k-1)``, the deflection command the
flight software's own rate/position limiter let through at the previous step (a controller knows
its limiter's output; it does not know the lag state of the actuator behind it), or ``None`` when
there is no limiter (what was commanded was applied). ``sig`` is a
:class:`Signals` (the sliding variable, the disturbance estimate and the integral state; a law
without one of them returns zeros), which the simulator stores or folds into metrics.

Parameters are a registered dataclass pytree whose class carries :data:`PARAMS`-style metadata: a
tuple of :class:`Param` (name, feasible interval, default, unit). The tuner's bijections
(:meth:`Law.from_unconstrained`) are derived from those intervals, so a user's law is tunable
without any tuning code of its own.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError, concrete, suggest
from jdsmc.common._schema import as_number
from jdsmc.laws._params import Param

__all__ = ["Law", "LawInput", "Signals", "SWITCHING", "OBSERVER_INPUTS", "INTEGRAL_MODES", "OPTIONS", "switch"]

#: Switching functions of docs/model.md §6; ``sign`` is the deployed law, the others are smooth (``width``).
SWITCHING = ("sign", "sat", "tanh", "frac")
#: What the SMC observer subtracts from its innovation: ``commanded`` (the paper) or the
#: limiter's ``applied`` output.
OBSERVER_INPUTS = ("commanded", "applied")
#: ``always`` integrate the error (the paper); ``conditional``: not while the limiter is active.
INTEGRAL_MODES = ("always", "conditional")
#: The static controller options a law may declare, and their allowed values (gains.json's
#: ``controller`` table, a scenario's ``[controller]``): the one list every reader and writer of them
#: uses. A law has only those it declares (:attr:`Law.settings`): the SMC laws both, PID ``integral``.
OPTIONS = {"observer_input": OBSERVER_INPUTS, "integral": INTEGRAL_MODES}


def switch(s: jax.Array, kind: str, width) -> jax.Array:
    """The switching function ``sw(s)``.

    Args:
        s: the sliding variable (any shape).
        kind: ``sign`` (the deployed law), ``sat`` (``sat(s / width)``), ``tanh`` (``tanh(s / width)``)
            or ``frac`` (``s / (|s| + width)``); static: it changes the graph.
        width: the boundary-layer width (units of ``s``); a traced value.

    Returns:
        ``sw(s)``, the shape of ``s``.
    """
    if kind == "sign":
        return jnp.sign(s)
    if kind == "sat":
        return jnp.clip(s / width, -1.0, 1.0)
    if kind == "tanh":
        return jnp.tanh(s / width)
    if kind == "frac":
        return s / (jnp.abs(s) + width)
    raise ConfigError(f"switching = {kind!r}: must be one of {', '.join(SWITCHING)}{suggest(kind, SWITCHING)}")


class LawInput(NamedTuple):
    """What the simulator hands a law at step ``k`` (tuples of scalars: see :func:`jdsmc.common.dot`)."""

    x: tuple  # measured (alpha, omega)
    R: tuple  # (r(k), rd(k))
    R_prev: tuple  # (r(k-1), rd(k-1)); R(-1) = R(0)
    u_applied_prev: jax.Array | None  # what the limiter let through at k-1 (0 before step 0); None: no limiter


class Signals(NamedTuple):
    """Per-step internal signals a law reports (zeros where a law has no such thing)."""

    s: jax.Array  # sliding variable (or the tracking error for a law without a surface)
    dhat: jax.Array  # disturbance estimate
    theta: jax.Array  # integral state


def _context(law: Law, params, model):
    """Default ``prepare``: hand the step the parameters and the model as they are."""
    return (params, model)


@dataclasses.dataclass(frozen=True, eq=False)
class Law:
    """A control law (see the module docstring). Build variants with :meth:`replace`.

    ``name``, ``params_type``, ``init_fn``, ``step_fn``, ``prepare_fn``, ``fixed``, ``switching``,
    ``settings``, ``doc`` and ``switches`` (whether the step uses a switching function at all) are
    static; ``width`` (switching width, units of ``s``) is traced. ``fixed`` names parameters the law
    pins (the traditional law fixes ``c2 = 0, g = 0``); they are not tuned and may not be given other
    values. ``settings`` are the controller options the law has (:data:`OPTIONS`' names) and their
    values, ``(("integral", "conditional"),)`` for PID: :meth:`replace` sets one by name
    (``IMPROVED.replace(observer_input="applied")``) and refuses one the law does not have.
    """

    name: str
    params_type: type
    init_fn: Callable
    step_fn: Callable
    prepare_fn: Callable = _context
    fixed: tuple[tuple[str, float], ...] = ()
    check_fn: Callable | None = None  # (law, params, model) -> None, raises ConfigError
    switching: str = "sign"
    settings: tuple[tuple[str, str], ...] = ()
    doc: str = ""
    switches: bool = True  # the step uses sw(s) (switching and width matter); False for a law without one (PID)
    width: Any = 0.05

    def __post_init__(self):
        if self.switching not in SWITCHING:
            raise ConfigError(f"switching = {self.switching!r}: must be one of {', '.join(SWITCHING)}{suggest(self.switching, SWITCHING)}")
        for k, v in self.settings:
            if k not in OPTIONS:
                raise ConfigError(f"law {self.name!r}: option {k!r} is not a controller option ({', '.join(OPTIONS)}){suggest(k, OPTIONS)}")
            if v not in OPTIONS[k]:
                raise ConfigError(f"{k} = {v!r}: must be one of {', '.join(OPTIONS[k])}{suggest(v, OPTIONS[k])}")
        object.__setattr__(self, "width", as_number("width", self.width, "the switching width, > 0"))
        vals = concrete(self.width)
        if vals is not None and not (np.all(np.isfinite(vals[0])) and np.all(vals[0] > 0)):
            raise ConfigError(f"width = {vals[0]}: the switching width must be > 0 (and finite)")
        if not hasattr(self.params_type, "PARAMS"):
            raise ConfigError(f"law {self.name!r}: params_type {self.params_type.__name__} needs a PARAMS tuple of jdsmc.laws.Param")

    # --- parameters ---------------------------------------------------------------------------

    @property
    def specs(self) -> tuple[Param, ...]:
        return tuple(self.params_type.PARAMS)

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.specs)

    @property
    def free_names(self) -> tuple[str, ...]:
        """The parameters the tuner moves (all but :attr:`fixed`)."""
        pinned = dict(self.fixed)
        return tuple(n for n in self.param_names if n not in pinned)

    def table_names(self, table) -> tuple[list[str], list[str]]:
        """For a table of this law's parameters read from a file (a gains.json, a schedule's knot):
        ``(unknown, missing)``, the names that are not its parameters (sorted) and the free
        parameters it lacks."""
        return sorted(set(table) - set(self.param_names)), [k for k in self.free_names if k not in table]

    def check_table(self, table, where: str, lacks: str = " lacks") -> None:
        """One :class:`ConfigError` for a table of parameters read from a file (``where`` names it)
        that holds a name that is not this law's parameter, or lacks a free one."""
        unknown, missing = self.table_names(table)
        if unknown:
            raise ConfigError(f"{where}: {', '.join(unknown)} are not parameters of law {self.name} ({', '.join(self.param_names)})")
        if missing:
            raise ConfigError(f"{where}{lacks} {', '.join(missing)}; give every free parameter of law {self.name}"
                              f" ({', '.join(self.free_names)})")

    def params(self, **values):
        """The law's parameter pytree from keyword values (defaults for the rest; fixed ones pinned).

        Unknown names get a "did you mean"; a value for a pinned parameter other than its pin is
        refused (use the law that frees it)."""
        names, pinned = self.param_names, dict(self.fixed)
        for k, v in values.items():
            if k not in names:
                raise ConfigError(f"law {self.name}: unknown parameter {k!r}{suggest(k, names)}; its parameters are {', '.join(names)}")
            if k in pinned and concrete(v) is not None and float(np.asarray(v)) != pinned[k]:
                raise ConfigError(f"law {self.name}: {k} is fixed at {pinned[k]:g}; use law 'improved' to set it")
        full = {p.name: p.default for p in self.specs}
        full.update(pinned)
        full.update({k: v for k, v in values.items() if k not in pinned})
        return self.params_type(**full)

    def as_dict(self, params) -> dict[str, float]:
        return {n: float(getattr(params, n)) for n in self.param_names}

    def check_type(self, params, what: str) -> None:
        """Raise :class:`ConfigError` unless ``params`` are this law's parameter type (another law's
        parameters, a dict or a tuple are named, with the fix)."""
        if not isinstance(params, self.params_type):
            raise ConfigError(
                f"{what}: params is a {type(params).__name__}, not law {self.name}'s {self.params_type.__name__}; give"
                f" jdsmc.laws.get({self.name!r}).params(...), or pass law= the law these parameters belong to"
            )

    def check(self, params, model=None) -> None:
        """Raise :class:`ConfigError` unless ``params`` are feasible (concrete values only)."""
        for p in self.specs:
            vals = concrete(getattr(params, p.name))
            if vals is not None and vals[0].ndim:
                raise ConfigError(
                    f"{self.name} parameter {p.name} has shape {vals[0].shape}: one run takes scalar parameters;"
                    " for a batch, jax.vmap over the call (the parameters are a pytree)"
                )
        if self.check_fn is not None and model is not None:
            self.check_fn(self, params, model)  # the law's own messages first (e.g. qT, CeF)
        T = None if model is None else float(np.asarray(model.T))
        for p in self.specs:
            vals = concrete(getattr(params, p.name))
            if vals is None:
                return
            for v in np.atleast_1d(vals[0]).reshape(-1):
                why = p.check(float(v), T)
                if why:
                    raise ConfigError(f"{self.name} parameter {p.name} = {float(v):g}: {why}")

    # --- the tuner's bijection ------------------------------------------------------------------

    def from_unconstrained(self, z: jax.Array, T, upper: dict[str, float] | None = None):
        """``z`` (n_free,) -> parameters strictly inside the feasible set. ``upper`` overrides
        upper bounds for tuning (e.g. ``{"g": 1.0}``: the paper's proof range)."""
        upper = upper or {}
        pinned = dict(self.fixed)
        vals, i = {}, 0
        for p in self.specs:
            if p.name in pinned:
                vals[p.name] = jnp.asarray(pinned[p.name], z.dtype)
            else:
                vals[p.name] = p.forward(z[i], T, upper.get(p.name))
                i += 1
        return self.params_type(**vals)

    def to_unconstrained(self, params, T, upper: dict[str, float] | None = None) -> jax.Array:
        """Inverse of :meth:`from_unconstrained` (values outside its range are clipped into it)."""
        upper = upper or {}
        return jnp.stack([p.inverse(getattr(params, p.name), T, upper.get(p.name)) for p in self.specs if p.name in self.free_names])

    # --- the three pure functions -----------------------------------------------------------------

    def prepare(self, params, model):
        return self.prepare_fn(self, params, model)

    def init(self, coef, R0):
        return self.init_fn(self, coef, R0)

    def step(self, coef, state, inp: LawInput):
        return self.step_fn(self, coef, state, inp)

    def switch(self, s):
        """This law's switching function of ``s`` (its kind and width)."""
        return switch(s, self.switching, self.width)

    def replace(self, **changes) -> Law:
        """A copy with fields changed; a controller option (:data:`OPTIONS`) by its name.

        Raises:
            ConfigError: an option this law does not have (PID has no ``observer_input``).
        """
        opts = {k: changes.pop(k) for k in list(changes) if k in OPTIONS}
        if opts:
            has = dict(changes.get("settings", self.settings))
            if lacks := [k for k in opts if k not in has]:
                raise self.lacks_option(lacks, has=has)
            changes["settings"] = tuple((k, opts.get(k, v)) for k, v in has.items())
        return dataclasses.replace(self, **changes)

    def lacks_option(self, names, where: str = "", has=None) -> ConfigError:
        """The one error for options (of :data:`OPTIONS`) this law does not have (its options:
        ``has``, default :meth:`options`), after ``where`` (the key or flag that set them)."""
        has = self.options() if has is None else has
        return ConfigError(f"{where}law {self.name} has no {' or '.join(names)} option"
                           f" ({'its options: ' + ', '.join(has) if has else 'it has no controller options'}); drop it")

    def options(self) -> dict[str, str]:
        """The law's controller options (those of :data:`OPTIONS` it has) as ``{name: value}``."""
        return dict(self.settings)

    @property
    def observer_input(self) -> str | None:
        """What the observer subtracts (:data:`OBSERVER_INPUTS`); ``None`` for a law without an observer."""
        return self.options().get("observer_input")

    @property
    def integral(self) -> str | None:
        """How the integral state integrates (:data:`INTEGRAL_MODES`); ``None`` for a law without one."""
        return self.options().get("integral")

    def runtime(self, params) -> tuple[Law, Any]:
        """``(law, params)`` as a simulation runs them, so that equal computations share one
        compiled program: ``name``, ``fixed`` and ``doc`` blanked (they never change a step;
        ``fixed`` only shapes the tuner's bijection: ``traditional`` runs as ``improved`` with
        ``c2 = g = 0``), and the width and every parameter an array of the default float dtype (a
        Python float is weakly typed, a tuned value is not: the same program would compile twice)."""
        f = lambda v: jnp.asarray(v, jnp.result_type(float))  # noqa: E731
        return dataclasses.replace(self, name="", fixed=(), doc="", width=f(self.width)), jax.tree.map(f, params)

    def __repr__(self) -> str:
        opts = f"switching={self.switching!r}"
        if self.switching != "sign":
            opts += f", width={self.width}"
        opts += "".join(f", {k}={v!r}" for k, v in self.settings if v != OPTIONS[k][0])
        return f"Law({self.name!r}, {opts})"


_STATIC = [f.name for f in dataclasses.fields(Law) if f.name != "width"]
jax.tree_util.register_dataclass(Law, data_fields=["width"], meta_fields=_STATIC)


@dataclasses.dataclass(frozen=True, eq=False)
class Candidate:
    """A law and its parameters: what the reports, compare, margins, worst case and the files
    judge. It unpacks as the pair, ``law, params = cand``, so a ``(law, params)`` tuple and a
    Candidate are interchangeable wherever a candidate is taken."""

    law: Law
    params: Any

    def __post_init__(self):
        if not isinstance(self.law, Law):
            raise ConfigError(f"Candidate: law = {self.law!r}: must be a jdsmc.laws.Law, e.g. jdsmc.laws.get('pid')")
        self.law.check_type(self.params, "Candidate")

    def __iter__(self):
        return iter((self.law, self.params))

    @classmethod
    def of(cls, law: Law, cand, what: str = "candidate") -> Candidate:
        """``cand`` as a Candidate: one as it is, a ``(law, params)`` pair, or parameters of ``law``
        (the scenario's); anything else is one :class:`ConfigError` naming ``what``."""
        if isinstance(cand, Candidate):
            return cand
        if isinstance(cand, tuple) and len(cand) == 2 and isinstance(cand[0], Law):
            law, cand = cand
        law.check_type(cand, what)
        return cls(law, cand)

    def to_json(self) -> dict:
        """``{"law", "controller", "params"}``, as gains.json writes a candidate."""
        return {"law": self.law.name, "controller": self.law.options(), "params": self.law.as_dict(self.params)}


def split_candidate(law: Law | None, params, what: str) -> tuple[Law | None, Any]:
    """``(law, params)`` of a call that takes ``params=`` and ``law=``: a :class:`Candidate` given
    as ``params`` brings its law (``law=`` too is one :class:`ConfigError`, unless it is the same)."""
    if not isinstance(params, Candidate):
        return law, params
    if law is not None and law is not params.law:
        raise ConfigError(f"{what}: params is a Candidate of law {params.law.name} and law= is given too: give the law once")
    return params.law, params.params
