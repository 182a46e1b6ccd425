"""Scenarios by name or file: the built-in scenarios shipped in jdsmc/scenarios/, a TOML file read and
parsed with its plugins, and the generated scenario reference (docs/scenarios.md)."""

from __future__ import annotations

import dataclasses
import hashlib
import tomllib
from importlib import resources
from pathlib import Path

from jdsmc import plants
from jdsmc.common._errors import ConfigError, suggest
from jdsmc.common._schema import markdown
from jdsmc.config._scenario import Scenario, parse_scenario
from jdsmc.config._scenario_schema import schema

__all__ = ["load_scenario", "builtin_scenarios", "schema_markdown"]


_PACKAGE_DIR = "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (``paper-fig1`` ... ``paper-fig7``, ``robust``)."""
    files = resources.files("jdsmc").joinpath(_PACKAGE_DIR).iterdir()
    return sorted(f.name[: -len(".toml")] for f in files if f.name.endswith(".toml"))


def schema_markdown() -> str:
    """docs/scenarios.md, generated from :func:`schema` (a test keeps the file in step)."""
    return markdown(
        schema(plants.builtin_names()),
        [
            "# Scenario files",
            "",
            "A scenario is a TOML file (or a built-in name: " + ", ".join(f"`{n}`" for n in builtin_scenarios()) + ").",
            "Every key below is optional unless said; an unknown key, a wrong type or an infeasible value is one",
            "error naming the key. `[gains]` (or `[params]`) must give every free parameter of the law: the table",
            "below lists the SMC laws' five; with `law = \"pid\"` it is `Kp, Ki, Kd`, and each law's names come from",
            "its parameter type (docs/laws.md). `[[command]]` may repeat",
            "(default: one sine). A `[disturbance.*]` table switches its component on. Generated from",
            "`jdsmc.config.schema()`, which reads the declarations of the dataclasses each table fills.",
        ],
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario.

    Args:
        name_or_path: a built-in name (:func:`builtin_scenarios`: ``robust``, ``paper-fig1`` ...) or
            the path of a TOML file (keys: docs/scenarios.md).

    Returns:
        A :class:`Scenario`.

    Raises:
        ConfigError: an unknown name, a missing file, or any bad key (named, with the fix).
    """
    if not isinstance(name_or_path, (str, Path)):
        raise ConfigError(f"load_scenario({name_or_path!r}): give a built-in name ({', '.join(builtin_scenarios())}) or a path to a .toml file")
    path = Path(name_or_path)
    # a built-in name wins over a directory of the same name (e.g. an --out called "robust")
    if path.suffix == ".toml" or path.is_file() or (path.exists() and str(name_or_path) not in builtin_scenarios()):
        if not path.is_file():
            why = " (it is a directory)" if path.is_dir() else (" (it is not a regular file: a device, a pipe or a socket)" if path.exists() else "")
            raise ConfigError(f"scenario file {str(path)!r} " + ("not found" if not path.exists() or path.is_dir() else "cannot be read") + why)
        label, default_name, source = str(path), path.stem, path
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as err:
            raise ConfigError(f"scenario file {label!r}: not UTF-8 text ({err.reason} at byte {err.start}); save it as UTF-8 TOML") from None
        except OSError as err:
            raise ConfigError(f"scenario file {label!r}: cannot be read ({err.strerror})") from None
    else:
        names = builtin_scenarios()
        if str(name_or_path) not in names:
            raise ConfigError(
                f"unknown scenario {str(name_or_path)!r}{suggest(str(name_or_path), names)};"
                f" built-ins: {', '.join(names)}, or give a path to a .toml file"
            )
        text = resources.files("jdsmc").joinpath(_PACKAGE_DIR, f"{name_or_path}.toml").read_text(encoding="utf-8")
        label = default_name = str(name_or_path)
        source = None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"scenario {label}: not valid TOML: {err}") from None
    try:
        scn = parse_scenario(data, name=default_name, base=None if source is None else source.parent)
    except ConfigError as err:
        raise ConfigError(f"scenario {label}: {err}") from None
    if source is not None:  # what finds it again (gains.json records both: jdsmc export --from, --scenario left out)
        scn = dataclasses.replace(scn, file=str(source.resolve()), file_sha256=hashlib.sha256(source.read_bytes()).hexdigest())
    return scn
