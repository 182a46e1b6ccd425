"""Small scenario files for the tests, written from keyword arguments (one builder, no copies)."""

from __future__ import annotations

import tomllib

from jdsmc.scenario import Scenario, parse_scenario

PAPER = dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)


def _table(name: str, values: dict) -> str:
    body = "".join(f"{k} = {v!r}\n" for k, v in values.items())
    return f"[{name}]\n{body}"


def scenario_toml(
    *,
    horizon: float = 0.5,
    steady_start: float | None = None,
    commands: tuple[str, ...] = ("sine", "step"),
    tables: dict[str, dict] | None = None,
    gains: dict | None = None,
    name: str | None = None,
) -> str:
    """TOML text: the top-level keys, one ``[[command]]`` per kind, then ``tables`` in order, then
    ``[gains]`` (default: the paper's improved gains)."""
    top = f'name = "{name}"\n' if name else ""
    top += f"T = 0.005\nhorizon = {horizon!r}\nsteady_start = {(horizon / 2 if steady_start is None else steady_start)!r}\n"
    cmds = "".join(f'[[command]]\nkind = "{c}"\n' for c in commands)
    rest = "".join(_table(k, v) for k, v in (tables or {}).items())
    return top + cmds + rest + _table("gains", gains or PAPER)


def scenario(name: str = "test", **kw) -> Scenario:
    return parse_scenario(tomllib.loads(scenario_toml(**kw)), name=name)
