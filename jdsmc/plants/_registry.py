"""The registry of plant kinds by name (docs/add-a-vehicle.md), the same :class:`~jdsmc.common.Registry`
as :mod:`jdsmc.laws`'s.

    plant = jdsmc.plants.get("winged-cone")      # the class of that kind; jdsmc.plants.names(): every kind
    p = plant.from_table({"V_fps": 15060.0})     # what a scenario's [plant] table builds

A user's vehicle is :func:`jdsmc.plants.from_equations` of its equations, or a frozen dataclass
subclassing :class:`Plant` with its declarations and methods; :func:`register` makes it available to
scenarios (``[plant] kind = "..."``) and the CLI, and so does an installed package's entry point in
group ``jdsmc.plants`` (:mod:`jdsmc.common._plugins`). The built-in kinds register themselves in
their own modules, which :mod:`jdsmc.plants` imports (importing any part of ``jdsmc.plants``
registers every built-in kind).
"""

from __future__ import annotations

import jax

from jdsmc.common._errors import ConfigError
from jdsmc.common._registry import Registry
from jdsmc.plants._protocol import Factor, Plant

__all__ = ["PLANTS", "register", "get", "names", "builtin_names", "all_factors"]


def _check(cls) -> None:
    if not (isinstance(cls, type) and issubclass(cls, Plant)):
        raise ConfigError(f"register: {cls!r} is not a subclass of jdsmc.plants.Plant")
    if not cls.kind or not isinstance(cls.kind, str):
        raise ConfigError(f"register: {cls.__name__} needs a class attribute kind = 'name' (its [plant] kind)")
    if "kind" in cls.keys():
        raise ConfigError(f"register: {cls.__name__} declares a [plant] key 'kind', which names the plant itself")
    if not _is_pytree(cls):
        raise ConfigError(f"register: {cls.__name__} is not a JAX pytree, so no compiled program can take it: decorate the class with"
                          " @jax.tree_util.register_dataclass above @dataclasses.dataclass(frozen=True) (its numbers as fields, its"
                          " static choices with field(metadata=dict(static=True))), or build it with jdsmc.plants.from_equations")


def _is_pytree(cls) -> bool:
    """Whether JAX flattens instances of ``cls`` into their fields (a registered pytree node) rather
    than taking one as a leaf: probed on an instance whose ``__init__`` never ran (flattening a
    registered dataclass reads its fields, which may then be missing: that too says registered)."""
    probe = object.__new__(cls)
    try:
        leaves = jax.tree.leaves(probe)
        return not (len(leaves) == 1 and leaves[0] is probe)  # a leaf of its own: JAX does not know the class
    except Exception:  # noqa: BLE001 - the flattening read a field the probe lacks: it is a node
        return True


#: Every plant kind by name.
PLANTS: Registry[type] = Registry("plant kind", "jdsmc.plants", lambda cls: cls.kind, _check)


def register(cls: type, *, replace: bool = False) -> type:
    """Make the plant class ``cls`` available by its ``kind``; usable as a class decorator.

    Args:
        cls: a :class:`Plant` subclass with a ``kind``.
        replace: allow it to take the place of another class of the same kind.

    Returns:
        ``cls``.
    """
    return PLANTS.register(cls, replace=replace)


def get(name: str) -> type:
    """The registered plant class of kind ``name`` (plugins are loaded on a miss).

    Args:
        name: the kind (``[plant] kind``).

    Returns:
        The class.
    """
    return PLANTS.get(name)


def names() -> tuple[str, ...]:
    """Every registered kind, plugins included.

    Returns:
        The kinds.
    """
    return PLANTS.names()


def builtin_names() -> tuple[str, ...]:
    """The kinds jdsmc ships (what the generated docs list, whatever else a process registered).

    Returns:
        The kinds.
    """
    return tuple(n for n, cls in PLANTS.registered().items() if cls.__module__.startswith("jdsmc."))


def all_factors(kinds: tuple[str, ...] | None = None) -> dict[str, Factor]:
    """Every registered kind's (or ``kinds``') factors by name (the ``[uncertainty]`` keys the schema
    knows); the first declaration of a name gives its words.

    Args:
        kinds: the kinds to read (default: every registered one).

    Returns:
        ``{name: Factor}``.
    """
    out: dict[str, Factor] = {}
    for name in names() if kinds is None else kinds:
        for f in get(name).FACTORS:
            out.setdefault(f.name, f)
    return out
