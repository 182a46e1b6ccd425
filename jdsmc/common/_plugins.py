"""Plugins: a user's laws and plant kinds, found the way Python plugins are (docs/add-a-vehicle.md).

Three ways in, each loading a module whose import registers its items
(``jdsmc.plants.register``, ``jdsmc.laws.register``, or :func:`jdsmc.plants.from_equations`):

* an installed package's entry point in group ``jdsmc.plants`` or ``jdsmc.laws``
  (``[project.entry-points."jdsmc.plants"] my-plane = "my_pkg.plane"``), loaded on the first
  lookup of a name jdsmc does not know;
* a scenario's top-level ``plugins = ["my_plane.py", "my_pkg.laws"]`` (a path relative to the
  scenario file, or a module name), loaded when the scenario is parsed;
* the CLI's ``--plugin PATH_OR_MODULE`` (repeatable), or the ``JDSMC_PLUGINS`` environment variable
  (entries separated by ``os.pathsep``).

Every plugin a process loads is added to its ``JDSMC_PLUGINS``, so the processes jdsmc starts (the
C export's golden run, the distributed workers) load the same ones. A ``.py`` file is imported under
its file name's stem as module name (as ``python -m`` would), so what it defines pickles by
reference and a child process finds it again.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from importlib import metadata
from pathlib import Path
from types import ModuleType

from jdsmc.common._errors import ConfigError

__all__ = ["ENV", "load_plugin", "load_plugins", "load_env_plugins", "load_entry_points", "loaded_plugins"]

#: The environment variable naming the plugins every jdsmc process loads (``os.pathsep``-separated).
ENV = "JDSMC_PLUGINS"

_LOADED: dict[str, ModuleType] = {}


def _remember(spec: str) -> None:
    names = [s for s in os.environ.get(ENV, "").split(os.pathsep) if s]
    if spec not in names:
        os.environ[ENV] = os.pathsep.join([*names, spec])


def load_plugin(spec: str | os.PathLike, base: str | os.PathLike | None = None) -> ModuleType:
    """Import one plugin: a ``.py`` file or an importable module name.

    Args:
        spec: a path to a ``.py`` file (relative to ``base``, or to the working directory) or a
            module name (``my_pkg.vehicles``).
        base: the folder a relative path is read from (a scenario file's folder).

    Returns:
        The imported module (imported once per process).

    Raises:
        ConfigError: the file does not exist, the module cannot be imported, or its import failed
            (the message carries the plugin's own error).
    """
    text = os.fspath(spec)
    is_file = text.endswith(".py") or os.sep in text or "/" in text
    if is_file:
        path = Path(text).expanduser()
        if not path.is_absolute():
            path = Path(base or ".") / path
        path = path.resolve()
        key = str(path)
        if key in _LOADED:
            return _LOADED[key]
        if not path.is_file():
            raise ConfigError(f"plugin {text!r}: no such file ({path}); give a .py file or an importable module name")
        name = path.stem
        known = sys.modules.get(name)
        if known is not None:
            if Path(getattr(known, "__file__", "") or "").resolve() == path:
                _LOADED[key] = known
                _remember(key)
                return known
            raise ConfigError(f"plugin {text!r}: a module named {name!r} is already imported from elsewhere"
                              f" ({getattr(known, '__file__', None)}); rename the file")
        module_spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[name] = module  # dataclasses and pickle resolve the module's names through sys.modules
        try:
            module_spec.loader.exec_module(module)
        except ConfigError:
            sys.modules.pop(name, None)
            raise
        except Exception as err:
            sys.modules.pop(name, None)
            raise ConfigError(f"plugin {text!r} ({path}) failed to import: {type(err).__name__}: {err}") from err
    else:
        key = text
        if key in _LOADED:
            return _LOADED[key]
        try:
            module = importlib.import_module(text)
        except ModuleNotFoundError as err:
            raise ConfigError(f"plugin {text!r}: no module of that name ({err}); give a .py file or an installed module") from err
        except ConfigError:
            raise
        except Exception as err:
            raise ConfigError(f"plugin {text!r} failed to import: {type(err).__name__}: {err}") from err
    _LOADED[key] = module
    _remember(key)
    return module


def load_plugins(specs, base: str | os.PathLike | None = None) -> list[ModuleType]:
    """:func:`load_plugin` of each of ``specs`` (a list of paths or module names) in order.

    Args:
        specs: the plugins.
        base: the folder relative paths are read from.

    Returns:
        The modules.
    """
    return [load_plugin(s, base) for s in specs]


def load_env_plugins() -> list[ModuleType]:
    """The plugins ``JDSMC_PLUGINS`` names, loaded.

    Returns:
        The modules.
    """
    return load_plugins([s for s in os.environ.get(ENV, "").split(os.pathsep) if s])


def load_entry_points(group: str) -> list[object]:
    """What each installed entry point of ``group`` names, loaded.

    Args:
        group: the entry-point group (``jdsmc.plants``, ``jdsmc.laws``).

    Returns:
        The loaded objects (modules, classes or values), in the installed order.

    Raises:
        ConfigError: an entry point that fails to load (naming its package).
    """
    out = []
    for ep in metadata.entry_points(group=group):
        try:
            out.append(ep.load())
        except Exception as err:
            dist = getattr(ep.dist, "name", "?")
            raise ConfigError(f"entry point {ep.name!r} of group {group!r} (package {dist}) failed to load: {type(err).__name__}: {err}") from err
    return out


def loaded_plugins() -> tuple[str, ...]:
    """The plugins this process has loaded (absolute paths of files, module names).

    Returns:
        Their specs, in load order.
    """
    return tuple(_LOADED)
