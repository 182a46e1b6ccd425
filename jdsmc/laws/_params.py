"""A law's parameters as declarations (docs/laws.md): each :class:`Param` with its interval, default and
unit, the tuner's bijection onto it, and the parameter type a law builds from them."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.common._schema import as_number

__all__ = ["Param", "FLOOR", "make_params_type"]


#: Margin that keeps a bijected parameter strictly inside an open bound, even in float32.
FLOOR = 1e-4


@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter of a law: its feasible interval, default, unit and meaning.

    The interval is ``lower <(=) value <(=) upper``; ``per_T`` makes the upper bound apply to
    ``value * T`` (e.g. ``qT < 1``). ``upper = None`` is unbounded. The tuner maps an unconstrained
    real onto it: ``lower (+ FLOOR) + softplus(z)`` when unbounded, otherwise
    ``(lower + (upper - lower) squash(z)) [/ T]`` with ``squash`` a sigmoid kept ``FLOOR`` inside.
    """

    name: str
    default: float
    lower: float = 0.0
    upper: float | None = None
    lower_open: bool = False
    upper_open: bool = True
    per_T: bool = False
    unit: str = ""
    doc: str = ""

    def allowed(self) -> str:
        """The interval in words (``> 0``, ``in [0, 2)``, ``> 0, with qT < 1``), for messages and docs."""
        if self.upper is None:
            return f"{'>' if self.lower_open else '>='} {self.lower:g}"
        if self.per_T:
            return f"{'>' if self.lower_open else '>='} {self.lower:g}, with {self.name}T {'<' if self.upper_open else '<='} {self.upper:g}"
        return f"in {'(' if self.lower_open else '['}{self.lower:g}, {self.upper:g}{')' if self.upper_open else ']'}"

    def check(self, v: float, T: float | None = None) -> str | None:
        """``None`` if ``v`` is feasible, else why not."""
        if not math.isfinite(v):
            return "must be finite"
        if abs(v) > 1e30:  # beyond float32 (3.4e38) once it meets the plant's numbers: inf inside the scan
            return f"must be at most 1e30 in size (float32 runs), {self.allowed()}"
        if v < self.lower or (self.lower_open and v == self.lower):
            return f"must be {self.allowed()}"
        if self.upper is not None and (not self.per_T or T is not None):
            y = v * T if self.per_T else v
            if y > self.upper or (self.upper_open and y == self.upper):
                extra = f" (T = {T:g}: {self.name}T = {y:g})" if self.per_T else ""
                fix = f"; use {self.name} < {self.upper / T:g}" if self.per_T else ""
                return f"must be {self.allowed()}{extra}{fix}"
        return None

    # --- the tuner's bijection (see the class docstring) -----------------------------------------

    def forward(self, z, T, upper=None):
        upper = self.upper if upper is None else upper
        if upper is None:
            lo = self.lower + FLOOR if self.lower_open else self.lower
            return lo + jax.nn.softplus(z)
        y = self.lower + (upper - self.lower) * _squash(z)
        return y / T if self.per_T else y

    def inverse(self, v, T, upper=None):
        upper = self.upper if upper is None else upper
        v = jnp.asarray(v, dtype=jnp.result_type(float))
        if upper is None:
            lo = self.lower + FLOOR if self.lower_open else self.lower
            return _softplus_inv(jnp.maximum(v - lo, FLOOR))
        y = v * T if self.per_T else v
        return _unsquash((y - self.lower) / (upper - self.lower))


def _softplus_inv(y):
    return y + jnp.log(-jnp.expm1(-y))  # log(expm1(y)), accurate for small and large y


def _squash(z):
    # a sigmoid mapped into [FLOOR, 1 - FLOOR]: saturation (|z| large, or float32) stays feasible
    return FLOOR + (1.0 - 2.0 * FLOOR) * jax.nn.sigmoid(z)


def _unsquash(y):
    p = (jnp.clip(y, FLOOR * (1 + 1e-6), 1 - FLOOR * (1 + 1e-6)) - FLOOR) / (1.0 - 2.0 * FLOOR)
    return jnp.log(p) - jnp.log1p(-p)


def _number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(float(v))


def make_params_type(cls):
    """Class decorator for a law's parameter type: a frozen dataclass pytree whose fields are the
    names of ``cls.PARAMS``. Python ints become floats; range checks need the model (``qT < 1``),
    so they live in :meth:`Law.check`, run at every public boundary."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    if names != [p.name for p in cls.PARAMS]:
        raise TypeError(f"{cls.__name__}: fields {names} must match PARAMS {[p.name for p in cls.PARAMS]}")
    original = getattr(cls, "__post_init__", None)

    def post_init(self):
        typed = {n: getattr(self, n) for n in names}
        for n in names:
            object.__setattr__(self, n, as_number(f"{cls.__name__}.{n}", getattr(self, n)))
        if original is None:
            return
        try:
            original(self)
        except ConfigError as err:  # a value the working precision changed (1e-50 -> 0 in float32): say what was typed
            changed = [f"{n} = {typed[n]!r} as typed is {float(np.asarray(getattr(self, n)))!r} in {np.asarray(getattr(self, n)).dtype}"
                       for n in names if _number(typed[n]) and float(typed[n]) != float(np.asarray(getattr(self, n)))]
            if not changed:
                raise
            raise ConfigError(f"{err} ({'; '.join(changed)})") from None

    cls.__post_init__ = post_init
    return jax.tree_util.register_dataclass(cls)
