"""One registry type for everything a scenario names (a law, a plant kind): register by name, look up
with a "did you mean", and find what installed packages and plugins provide.

A lookup that misses loads the plugins first (:mod:`jdsmc.common._plugins`: the ``JDSMC_PLUGINS``
environment variable and the registry's entry-point group, e.g. ``jdsmc.plants``), then tries again,
so a user's vehicle in an installed package or a ``.py`` file is found by every command without an
import of its own.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

from jdsmc.common._errors import ConfigError, suggest
from jdsmc.common._plugins import load_entry_points, load_env_plugins

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """Items of one kind by name.

    Args:
        what: the item's name in messages ("law", "plant kind").
        group: the entry-point group whose entries are loaded on a miss (``jdsmc.laws``).
        name_of: an item's registered name (a law's ``name``, a plant class's ``kind``).
        check: refuses what is not an item of this registry (raises :class:`ConfigError`).
    """

    def __init__(self, what: str, group: str, name_of: Callable[[T], str], check: Callable[[object], None]):
        self.what, self.group, self._name_of, self._check = what, group, name_of, check
        self._items: dict[str, T] = {}
        self._plugins_loaded = False

    def register(self, item: T, *, replace: bool = False) -> T:
        """Make ``item`` available by its name; usable as a class decorator.

        Args:
            item: what to register.
            replace: allow a different item of the same name to take its place.

        Returns:
            ``item`` itself.

        Raises:
            ConfigError: not an item of this registry, or its name is taken (and ``replace`` is false).
        """
        self._check(item)
        name = self._name_of(item)
        if name in self._items and self._items[name] is not item and not replace:
            raise ConfigError(f"a {self.what} {name!r} is already registered; pass replace=True to override it")
        self._items[name] = item
        return item

    def load_plugins(self) -> None:
        """Load ``JDSMC_PLUGINS`` and this registry's entry points (once per process); an entry point
        that names an item registers it, one that names a module registers what the module does."""
        if self._plugins_loaded:
            return
        self._plugins_loaded = True
        load_env_plugins()
        for obj in load_entry_points(self.group):
            try:
                self._check(obj)
            except ConfigError:
                continue  # a module: importing it registered its items
            if self._items.get(self._name_of(obj)) is not obj:
                self.register(obj)

    def get(self, name: str) -> T:
        """The item called ``name``.

        Args:
            name: its registered name.

        Returns:
            The item.

        Raises:
            ConfigError: ``name`` is not a string, or no item has it (the message lists the names).
        """
        if not isinstance(name, str):
            raise ConfigError(f"{self.what} {name!r}: must be a string, one of {', '.join(self.names())}")
        if name not in self._items:
            self.load_plugins()
        if name not in self._items:
            hint = (f"; {self.what}s are {', '.join(self._items)} (a plugin of your own: pip install it with an entry point in"
                    f" group {self.group!r}, name its module or .py file in the scenario's plugins = [...], or pass --plugin)")
            raise ConfigError(f"unknown {self.what} {name!r}{suggest(name, self._items)}{hint}")
        return self._items[name]

    def names(self) -> tuple[str, ...]:
        """Every registered name, plugins included."""
        self.load_plugins()
        return tuple(self._items)

    def registered(self) -> dict[str, T]:
        """The items registered so far, by name (no plugin is loaded)."""
        return dict(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items
