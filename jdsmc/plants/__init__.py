"""Plants as values (docs/add-a-vehicle.md): the protocol and a registry by name, like :mod:`jdsmc.laws`.

    plant = jdsmc.plants.get("winged-cone")      # the class of that kind; jdsmc.plants.names(): every kind
    p = plant.from_table({"V_fps": 15060.0})     # what a scenario's [plant] table builds

A user's vehicle is a frozen dataclass subclassing :class:`Plant` with its declarations (kind,
factors, keys, columns) and methods (linearization, truth, perturbed); :func:`register` makes it
available to scenarios (``[plant] kind = "..."``) and the CLI. The built-in kinds register
themselves in their own modules (:mod:`jdsmc.plant`, :mod:`jdsmc.plants.winged_cone`,
:mod:`jdsmc.plants.missile`), which
:func:`get` and :func:`names` load on first use.
"""

from __future__ import annotations

from jdsmc.errors import ConfigError, suggest
from jdsmc.plants.base import (
    HALF_WIDTH,
    Factor,
    FlightCondition,
    FlightKnots,
    ModelKnots,
    Plant,
    TruePlant,
    check_factors,
    linear_truth,
    rk4_held,
)

__all__ = ["Plant", "Factor", "FlightCondition", "FlightKnots", "ModelKnots", "TruePlant", "linear_truth", "rk4_held", "check_factors", "HALF_WIDTH", "register", "get", "names", "builtin_names", "all_factors"]

_REGISTRY: dict[str, type] = {}


def register(cls: type, *, replace: bool = False) -> type:
    """Make the plant class ``cls`` (a :class:`Plant` subclass with a ``kind``) available by name;
    usable as a class decorator."""
    if not (isinstance(cls, type) and issubclass(cls, Plant)):
        raise ConfigError(f"register: {cls!r} is not a subclass of jdsmc.plants.Plant")
    if not cls.kind or not isinstance(cls.kind, str):
        raise ConfigError(f"register: {cls.__name__} needs a class attribute kind = 'name' (its [plant] kind)")
    if cls.kind in _REGISTRY and _REGISTRY[cls.kind] is not cls and not replace:
        raise ConfigError(f"a plant kind {cls.kind!r} is already registered; pass replace=True to override it")
    clash = [k for k in cls.keys() if k == "kind"]
    if clash:
        raise ConfigError(f"register: {cls.__name__} declares a [plant] key 'kind', which names the plant itself")
    _REGISTRY[cls.kind] = cls
    return cls


def _builtins() -> None:
    import jdsmc.plant  # noqa: F401  (pitch, linear)
    import jdsmc.plants.missile  # noqa: F401
    import jdsmc.plants.winged_cone  # noqa: F401


def get(name: str) -> type:
    """The registered plant class of kind ``name``."""
    _builtins()
    if not isinstance(name, str):
        raise ConfigError(f"plant kind {name!r}: must be a string, one of {', '.join(_REGISTRY)}")
    if name not in _REGISTRY:
        raise ConfigError(f"unknown plant kind {name!r}{suggest(name, _REGISTRY)}; kinds are {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def names() -> tuple[str, ...]:
    _builtins()
    return tuple(_REGISTRY)


def builtin_names() -> tuple[str, ...]:
    """The kinds jdsmc ships (what the generated docs list, whatever else a process registered)."""
    return tuple(n for n in names() if _REGISTRY[n].__module__.startswith("jdsmc."))


def all_factors(kinds: tuple[str, ...] | None = None) -> dict[str, Factor]:
    """Every registered kind's (or ``kinds``') factors by name (the ``[uncertainty]`` keys the schema
    knows); the first declaration of a name gives its words."""
    out: dict[str, Factor] = {}
    for name in names() if kinds is None else kinds:
        for f in _REGISTRY[name].FACTORS:
            out.setdefault(f.name, f)
    return out
