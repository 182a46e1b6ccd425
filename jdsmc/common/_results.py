"""Typed results: frozen dataclasses that are also read-only mappings of their JSON.

The reports of :func:`tuning.heldout_report`, :func:`tuning.worst_case`, :func:`tuning.compare`,
:func:`tuning.pareto` and :func:`tuning.envelope_report` are :class:`Result` subclasses: named
fields (``report.candidates``, ``front.methods``) and :meth:`Result.to_json`, which is exactly the
JSON the CLI writes (the keys of docs/design.md, in their order). They also read as the
dictionaries they used to be (``report["candidates"]``, ``"grid_max" in worst``, ``**result``), so
scripts written against the dictionaries keep working. A field whose value is ``None`` and that is
marked ``optional`` is left out of the JSON (a key that only some runs have).

They are frozen all the way down: the nested tables are :class:`FrozenDict` and :class:`FrozenList`
(a ``dict`` and a ``list`` that refuse every change, so they still compare equal to plain ones and
``json.dumps`` them), arrays read-only copies; ``report.candidates["paper"]["heldout/sign"]["cost"]
= -1.0`` is a ``TypeError``. :meth:`Result.to_json` returns plain, fresh copies, and
``dataclasses.replace`` (or :meth:`Result.replace`) makes a changed result.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from typing import Any

__all__ = ["Result", "optional", "flattened", "FrozenDict", "FrozenList", "freeze", "thaw"]


def _refuse(self, *a, **k):
    raise TypeError(f"a {type(self).__name__} of a typed result is read-only: change a copy (result.to_json()) or use"
                    " dataclasses.replace(result, field=...)")


class FrozenDict(dict):
    """A ``dict`` that refuses every change (a typed result's nested table)."""

    __setitem__ = __delitem__ = update = pop = popitem = setdefault = clear = __ior__ = _refuse

    def __reduce__(self):
        return (FrozenDict, (dict(self),))


class FrozenList(list):
    """A ``list`` that refuses every change (a typed result's nested list)."""

    __setitem__ = __delitem__ = append = extend = insert = pop = remove = clear = sort = reverse = __iadd__ = __imul__ = _refuse

    def __reduce__(self):
        return (FrozenList, (list(self),))


def freeze(v):
    """``v`` with every dict, list and array inside it made read-only (copies)."""
    import numpy as np

    if isinstance(v, Result):
        return v
    if isinstance(v, Mapping):
        return FrozenDict({k: freeze(x) for k, x in v.items()})
    if isinstance(v, (list, tuple)) and not hasattr(v, "_fields"):  # a NamedTuple stays what it is
        return FrozenList(freeze(x) for x in v) if isinstance(v, list) else tuple(freeze(x) for x in v)
    if isinstance(v, np.ndarray):
        a = v.copy()
        a.setflags(write=False)
        return a
    return v


def thaw(v):
    """Plain, fresh ``dict`` and ``list`` copies of a frozen value (the JSON); a law's parameters
    (a dataclass) as the table of its fields, arrays as (nested) lists."""
    if isinstance(v, Result):
        return v.to_json()
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: thaw(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if hasattr(v, "__array__") and not isinstance(v, (str, bytes)):
        import numpy as np

        a = np.asarray(v)
        return a.item() if a.ndim == 0 else a.tolist()
    if isinstance(v, Mapping):
        return {k: thaw(x) for k, x in v.items()}
    if isinstance(v, list):
        return [thaw(x) for x in v]
    if isinstance(v, tuple) and not hasattr(v, "_fields"):
        return tuple(thaw(x) for x in v)
    return v


def optional(json: str | None = None) -> Any:
    """A field that only some runs fill: ``None`` by default, and then not in the JSON. ``json``:
    its key in the JSON where that is not a Python name (``"lag_range_x1.5"``)."""
    return dataclasses.field(default=None, metadata={"optional": True, **({"json": json} if json else {})})


def flattened(**field_kwargs) -> Any:
    """A field whose value (a mapping, or another :class:`Result`) is spliced into its result's
    JSON at its place: its keys are the result's keys (``report.candidates[name]["heldout/sign"]``
    is the ``cells`` field's ``"heldout/sign"``), as the JSON always had them."""
    return dataclasses.field(metadata={"flatten": True}, **field_kwargs)


class Result(Mapping):
    """Base class of the typed results (module docstring); subclasses are frozen dataclasses."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, freeze(getattr(self, f.name)))

    def replace(self, **changes):
        """A copy with some fields changed (frozen again)."""
        return dataclasses.replace(self, **changes)

    def _items(self) -> Iterator[tuple[str, Any]]:
        """``(JSON key, value)`` in the JSON's order: a field under its ``json`` name, a flattened
        field's own items in its place, an unset optional field not at all."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.metadata.get("optional") and v is None:
                continue
            if f.metadata.get("flatten"):  # a mapping, or a record with its own to_json (jdsmc.analysis.Margins)
                yield from (v.items() if isinstance(v, Mapping) else v.to_json().items())
            else:
                yield f.metadata.get("json", f.name), v

    def _keys(self) -> list[str]:
        return [k for k, _ in self._items()]

    def to_json(self) -> dict:
        """The result as the JSON-shaped dictionary written to its ``.json`` file (plain, fresh copies)."""
        return {k: thaw(v) for k, v in self._items()}

    def __setitem__(self, key, value):
        raise TypeError(f"a {type(self).__name__} is a read-only typed result: change a copy (result.to_json()) or use"
                        " dataclasses.replace(result, field=...)")

    __delitem__ = __setitem__

    def __getitem__(self, key: str):
        for k, v in self._items():
            if k == key:
                return v
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())
