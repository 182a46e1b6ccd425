"""The scenario schema language: keys declared once, as dataclass field metadata.

A dataclass that a scenario table fills (``Actuator``, ``TuningSpec``, ...) declares each field with
:func:`key`: its kind, the allowed range (a check and the words for it), the default a scenario
gets when it omits the key, and its unit. :func:`table` reads those declarations back into a
``{name: Key}`` mapping, so the validator (:func:`validate`), the "did you mean" messages and the
generated ``docs/scenarios.md`` (:func:`markdown`) all come from the one declaration. Nothing here
knows about the scenario itself (that is :mod:`jdsmc.config`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from jdsmc.common._errors import ConfigError, concrete, suggest

__all__ = [
    "Key",
    "key",
    "table",
    "validate",
    "check_value",
    "check_fields",
    "as_number",
    "check_number",
    "real_array",
    "markdown",
    "positive",
    "nonneg",
    "number",
    "MISSING",
]

MISSING = dataclasses.MISSING


@dataclasses.dataclass(frozen=True)
class Key:
    """One scenario key: its type, a check on the value, what the check allows, and a default."""

    kind: str  # "float", "int", "str", "bool", "floats", "matrix", "strs"
    allowed: str = ""
    ok: Callable[[Any], bool] | None = None
    default: Any = None  # what a scenario gets when it omits the key (None: off / required)
    choices: tuple = ()
    toml: str | None = None  # "table.key" where the TOML spelling differs from the field name


def key(
    default=MISSING,
    *,
    kind: str = "float",
    allowed: str = "",
    ok: Callable[[Any], bool] | None = None,
    choices: tuple = (),
    toml_default: Any = MISSING,
    toml: str | None = None,
    static: bool = False,
):
    """A dataclass field carrying its scenario :class:`Key`. ``toml_default`` is the value a
    scenario gets when the key is omitted, if it differs from the field's own default (e.g. a
    disturbance component is off by default, but its table's sigma defaults to 0.5). ``static``:
    a key that changes the program rather than a number in it (an integer count of substeps, a
    string option): a static field of the pytree (``jax.tree_util.register_dataclass`` reads
    ``metadata["static"]``), so each value compiles its own program and none is traced."""
    scenario_default = default if toml_default is MISSING else toml_default
    k = Key(kind, allowed, ok, None if scenario_default is MISSING else scenario_default, choices, toml)
    return dataclasses.field(default=default, metadata={"key": k, **({"static": True} if static else {})})


def positive(default=MISSING, unit: str = "", **kw):
    return key(default, allowed=f"> 0{unit}", ok=lambda v: v > 0, **kw)


def nonneg(default=MISSING, unit: str = "", **kw):
    return key(default, allowed=f">= 0{unit}", ok=lambda v: v >= 0, **kw)


def number(default=MISSING, unit: str = "", **kw):
    return key(default, allowed=f"a number{unit}", ok=None, **kw)


def table(cls) -> dict[str, Any]:
    """``{name: Key}`` of a dataclass's declared fields; fields declared with ``toml="a.b"`` are
    nested as ``{"a": {"b": Key}}``."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        k = f.metadata.get("key")
        if k is None:
            continue
        path = (k.toml or f.name).split(".")
        node = out
        for p in path[:-1]:
            node = node.setdefault(p, {})
        node[path[-1]] = k
    return out


def check_value(path: str, key: Key, v):
    """``v`` checked against ``key`` (type, finiteness, choices, range); returns it (ints as floats
    for float keys)."""
    if key.kind == "float":
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{path} = {v!r}: must be a number, {key.allowed}")
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f"{path} = {v}: must be finite, {key.allowed}")
    elif key.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{path} = {v!r}: must be an integer, {key.allowed}")
    elif key.kind == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{path} = {v!r}: must be true or false")
    elif key.kind == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{path} = {v!r}: must be a string")
        if key.choices and v not in key.choices:
            raise ConfigError(f"{path} = {v!r}: must be one of {', '.join(map(repr, key.choices))}{suggest(v, key.choices)}")
        if key.ok is not None and not key.ok(v):
            shown = repr(v if len(v) <= 60 else v[:60] + "...")
            raise ConfigError(f"{path} = {shown}{f' ({len(v)} characters)' if len(v) > 60 else ''}: must be {key.allowed}")
        return v
    elif key.kind == "strs":
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ConfigError(f"{path} = {v!r}: must be a list of strings ({key.allowed})")
    elif key.kind in ("floats", "matrix"):
        rows = v if key.kind == "matrix" else [v]
        if not isinstance(v, list) or not all(isinstance(r, list) for r in rows):
            raise ConfigError(f"{path} = {v!r}: must be {key.allowed}")
        for r in rows:
            for x in r:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ConfigError(f"{path} = {v!r}: every entry must be a finite number ({key.allowed})")
    if key.ok is not None and not key.ok(v):
        raise ConfigError(f"{path} = {v!r}: must be {key.allowed}")
    return v


def check_fields(obj, owner: str | None = None) -> None:
    """The constructor side of the one validation layer: every ``float`` field of the dataclass
    ``obj`` declared with :func:`key` is checked the way :func:`check_value` checks a scenario key.

    A field is ``None`` only where its declared default is ``None`` (a feature that is off);
    strings, bytes and booleans are refused; Python ints become floats (so that integer literals
    never start integer arithmetic). Concrete values (NumPy, JAX arrays of any shape: leading axes
    are batch axes under ``vmap``) must be finite and within the declared range; tracers pass
    untouched, so a dataclass can be rebuilt inside ``jit``/``vmap``/``grad``.
    """
    owner = owner or type(obj).__name__
    for f in dataclasses.fields(obj):
        k = f.metadata.get("key")
        if k is None or k.kind != "float":
            continue
        v = getattr(obj, f.name)
        path = f"{owner}.{f.name}"
        if v is None:
            if f.default is None:
                continue
            as_number(path, None, k.allowed)
        object.__setattr__(obj, f.name, check_number(path, v, k.allowed, k.ok))


def check_number(path: str, v, allowed: str = "", ok: Callable[[float], bool] | None = None, *, scalar: bool = False):
    """``v`` checked as a number (:func:`as_number`); if concrete, also finite, within ``ok``
    (element by element) and, with ``scalar``, of shape (). Tracers pass. Returns ``v``."""
    v = as_number(path, v, allowed)
    vals = concrete(v)
    if vals is None:
        return v
    a = vals[0]
    if scalar and a.ndim:
        raise ConfigError(f"{path} has shape {a.shape}: must be a scalar" + (f", {allowed}" if allowed else ""))
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{path} = {_show(a)}: must be finite" + (f", {allowed}" if allowed else ""))
    if ok is not None and not all(ok(float(x)) for x in a.reshape(-1)):
        raise ConfigError(f"{path} = {_show(a)}: must be {allowed}")
    return v


def _jax_placeholder(v) -> bool:
    """A leaf JAX itself puts into a pytree it rebuilds (``jit(f).lower(...)``'s ``ArgInfo``, a
    ``ShapeDtypeStruct``): not a value to check. Checking it would make ``.lower()`` fail."""
    return not hasattr(v, "__array__") and type(v).__module__.split(".")[0] == "jax"


def real_array(path: str, v, allowed: str = "an array of real numbers"):
    """``v`` as a real NumPy array (lists converted; NumPy/JAX arrays of a real dtype and tracers
    returned as they are), else a :class:`ConfigError` naming ``path``: ``None``, strings,
    booleans, complex numbers and objects are refused here, not inside the scan."""
    if isinstance(v, jax.core.Tracer) or _jax_placeholder(v):
        return v
    bad = ConfigError(f"{path} = {v!r}: must be {allowed}")
    if v is None or isinstance(v, (str, bytes, bool)):
        raise bad
    try:
        a = np.asarray(v)
    except (TypeError, ValueError):
        raise bad from None
    if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise bad
    return v if hasattr(v, "dtype") and not np.issubdtype(a.dtype, np.integer) else a.astype(float)


def as_number(path: str, v, allowed: str = ""):
    """``v`` if it is a number, a numeric array or a tracer (a Python int becomes a float), else a
    :class:`ConfigError` naming ``path``. Ranges are the caller's (they may need the model)."""
    dtype = np.dtype(type(v)) if isinstance(v, (int, float, np.number)) and not isinstance(v, bool) else getattr(v, "dtype", None)
    real = dtype is not None and (np.issubdtype(dtype, np.integer) or np.issubdtype(dtype, np.floating))
    if isinstance(v, (str, bytes)) or not real:  # also refuses booleans and complex numbers
        what = allowed if allowed.startswith("a number") else "a number" + (f", {allowed}" if allowed else "")
        raise ConfigError(f"{path} = {v!r}: must be {what}")
    # Python ints and NumPy scalars become Python floats: weakly typed, like a literal, so that they
    # never decide the dtype of a computation (and never start integer arithmetic).
    return float(v) if isinstance(v, (int, np.number)) else v


def _show(a: np.ndarray) -> str:
    return f"{a.item()!r}" if a.ndim == 0 else f"array of shape {a.shape} with {a.reshape(-1)[:3].tolist()}..."


def validate(data: dict, schema: dict, path: str = "") -> dict:
    """Check a parsed TOML table against a schema (nested dicts of :class:`Key`; a one-element
    list is an array of tables). Unknown keys get a "did you mean"."""
    out = {}
    for k, v in data.items():
        where = f"{path}.{k}" if path else k
        if k not in schema:
            raise ConfigError(f"unknown key {where!r}{suggest(k, schema)}; allowed here: {', '.join(schema)}")
        sub = schema[k]
        if isinstance(sub, dict):
            if not isinstance(v, dict):
                raise ConfigError(f"{where} must be a table [{where}]")
            out[k] = validate(v, sub, where)
        elif isinstance(sub, list):
            items = v if isinstance(v, list) else [v]
            if not all(isinstance(i, dict) for i in items):
                raise ConfigError(f"{where} must be an array of tables [[{where}]]")
            out[k] = [validate(i, sub[0], f"{where}[{n}]") for n, i in enumerate(items)]
        else:
            out[k] = check_value(where, sub, v)
    return out


def fill(cls, values: dict, **extra):
    """Build ``cls`` from a validated table keyed by field name: the given values, the declared
    scenario defaults for the omitted ones, and ``extra``."""
    kw = {}
    for f in dataclasses.fields(cls):
        k = f.metadata.get("key")
        if k is None:
            continue
        kw[f.name] = values.get(f.name, k.default)
    return cls(**kw, **extra)


def markdown(schema: dict, header: list[str]) -> str:
    """A Markdown table of every key: ``header`` lines, then ``| key | type | allowed | default |``."""
    lines = [*header, "", "| key | type | allowed | default |", "| --- | --- | --- | --- |"]

    def walk(node, prefix):
        for k, v in node.items():
            name = f"{prefix}{k}"
            if isinstance(v, dict):
                walk(v, f"{name}.")
            elif isinstance(v, list):
                walk(v[0], f"{name}[].")
            else:
                allowed = v.allowed
                if v.choices and not allowed:
                    allowed = "one of " + ", ".join(f"`{c}`" for c in v.choices)
                default = "" if v.default is None else f"`{v.default}`"
                allowed = allowed.replace("|", "\\|")  # a | inside a cell would split it (GitHub and MyST tables)
                lines.append(f"| `{name}` | {v.kind} | {allowed} | {default} |")

    walk(schema, "")
    return "\n".join(lines) + "\n"
