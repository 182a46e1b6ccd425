"""The scenario schema language: keys declared once, as dataclass field metadata.

A dataclass that a scenario table fills (``Actuator``, ``TuningSpec``, ...) declares each field with
:func:`key`: its kind, the allowed range (a check and the words for it), the default a scenario
gets when it omits the key, and its unit. :func:`table` reads those declarations back into a
``{name: Key}`` mapping, so the validator (:func:`validate`), the "did you mean" messages and the
generated ``docs/scenarios.md`` (:func:`markdown`) all come from the one declaration. Nothing here
knows about the scenario itself (that is :mod:`jdsmc.scenario`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from jdsmc.errors import ConfigError, suggest

__all__ = ["Key", "key", "table", "validate", "check_value", "markdown", "positive", "nonneg", "number", "MISSING"]

MISSING = dataclasses.MISSING


@dataclasses.dataclass(frozen=True)
class Key:
    """One scenario key: its type, a check on the value, what the check allows, and a default."""

    kind: str  # "float", "int", "str", "bool", "floats", "matrix"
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
):
    """A dataclass field carrying its scenario :class:`Key`. ``toml_default`` is the value a
    scenario gets when the key is omitted, if it differs from the field's own default (e.g. a
    disturbance component is off by default, but its table's sigma defaults to 0.5)."""
    scenario_default = default if toml_default is MISSING else toml_default
    k = Key(kind, allowed, ok, None if scenario_default is MISSING else scenario_default, choices, toml)
    return dataclasses.field(default=default, metadata={"key": k})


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
        return v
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
                lines.append(f"| `{name}` | {v.kind} | {allowed} | {default} |")

    walk(schema, "")
    return "\n".join(lines) + "\n"
