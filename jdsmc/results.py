"""Typed results: frozen dataclasses that are also read-only mappings of their JSON.

The reports of :func:`tuning.heldout_report`, :func:`tuning.worst_case`, :func:`tuning.compare`,
:func:`tuning.pareto` and :func:`tuning.envelope_report` are :class:`Result` subclasses: named
fields (``report.candidates``, ``front.methods``) and :meth:`Result.to_json`, which is exactly the
JSON the CLI writes (the keys of docs/design.md, in their order). They also read as the
dictionaries they used to be (``report["candidates"]``, ``"grid_max" in worst``, ``**result``), so
scripts written against the dictionaries keep working. A field whose value is ``None`` and that is
marked ``optional`` is left out of the JSON (a key that only some runs have).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from typing import Any

__all__ = ["Result", "optional"]


def optional() -> Any:
    """A field that only some runs fill: ``None`` by default, and then not in the JSON."""
    return dataclasses.field(default=None, metadata={"optional": True})


class Result(Mapping):
    """Base class of the typed results (module docstring); subclasses are frozen dataclasses."""

    def _keys(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self) if not (f.metadata.get("optional") and getattr(self, f.name) is None)]

    def to_json(self) -> dict:
        """The result as the JSON-shaped dictionary written to its ``.json`` file."""
        return {k: getattr(self, k) for k in self._keys()}

    def __getitem__(self, key: str):
        if key not in self._keys():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())
