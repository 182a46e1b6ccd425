"""Small scenario files for the tests, written from keyword arguments (one builder, no copies)."""

from __future__ import annotations

import tomllib

from jdsmc.config import Scenario, parse_scenario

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


def tuning_toml(*, horizon: float = 0.6, uncertainty: dict | None = None, **tuning) -> str:
    """The tuning tests' small scenario ``tiny``: slow + white disturbance, plant uncertainty, a 20 deg
    limit, the paper's gains with g = 0.9, and the ``[tuning]`` keys given (annealed 0.5 -> 0.01)."""
    return scenario_toml(
        name="tiny",
        horizon=horizon,
        tables={
            "disturbance.slow": {"bias": 0.5},
            "disturbance.white": {"sigma": 0.1},
            "uncertainty": {"cma": 0.3, "cmd": 0.2} if uncertainty is None else uncertainty,
            "actuator": {"limit": 20.0},
            "tuning": {**tuning, "width_start": 0.5, "width_final": 0.01},
        },
        gains={**PAPER, "g": 0.9},
    )


def scenario(name: str = "test", **kw) -> Scenario:
    return parse_scenario(tomllib.loads(scenario_toml(**kw)), name=name)


def cost_fn(scn: Scenario, *, switching="tanh", width=0.05, how="mean", tail=None, seeds=4, uncertain=None):
    """``f(z)``: the tuning objective of ``scn`` on seeds ``0 .. seeds-1`` through the public pieces."""
    import jax
    import jax.numpy as jnp

    from jdsmc.analysis import experiment
    from tuning.objective import batch_cost, objective
    from tuning.params import from_unconstrained

    exp = experiment(scn)
    if uncertain is not None:
        exp = exp.replace(uncertain=uncertain)
    obj = objective(scn, seeds).replace(aggregate=how, tail=tail)
    law = scn.law.replace(switching=switching, width=width)
    idx = jnp.arange(seeds, dtype=jnp.uint32)
    return lambda z, seeds=idx: batch_cost(exp, obj, law, from_unconstrained(z, scn.T, 1.0), jax.random.key(0), seeds)[0]
