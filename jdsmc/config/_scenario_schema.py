"""Every scenario key, assembled from the declarations on the dataclasses each table fills
(:mod:`jdsmc.common`) and from the registered plant kinds: what the validator of
:mod:`jdsmc.config`, its "did you mean" messages and ``docs/scenarios.md`` read."""

from __future__ import annotations

from jdsmc import laws, plants
from jdsmc.common._schema import Key, table
from jdsmc.config._requirements import requirement_keys
from jdsmc.config._specs import EnvelopeSpec, GlideSpec, LawSpec, MonteCarloSpec, SweepSpec, TuningSpec
from jdsmc.laws import Law
from jdsmc.sim._actuator import Actuator, SensorNoise
from jdsmc.sim._disturbance import Disturbance, Uncertainty
from jdsmc.sim._reference import CommandSpec

__all__ = ["schema", "param_keys", "top_keys"]


def param_keys(law: Law) -> dict[str, Key]:
    """``[params]`` (or ``[gains]``): the law's parameters, with their ranges (from its PARAMS)."""
    return {
        p.name: Key("float", p.allowed() + (f" ({p.unit})" if p.unit else ""), lambda v, p=p: p.check(v) is None)
        for p in law.specs
    }


def _gain_keys() -> dict[str, Key]:
    return param_keys(laws.IMPROVED)


def _plain(v: str, n: int) -> bool:
    """Printable and short: a shared file's control characters cannot reach the terminal raw."""
    return len(v) <= n and v.isprintable()


def top_keys() -> dict:
    return {
        "name": Key("str", "printable text, at most 200 characters (it names runs and files' headers)", lambda v: _plain(v, 200)),
        "description": Key("str", "printable text, at most 2000 characters (a terminal shows it)", lambda v: _plain(v, 2000), ""),
        "T": Key("float", "> 0 s", lambda v: v > 0, 0.005),
        "horizon": Key("float", "> 0 s (a whole number of samples T)", lambda v: v > 0, 10.0),
        "x0": Key("floats", "a list [alpha0 deg, omega0 deg/s]", lambda v: len(v) == 2, [-3.0, 0.0]),
        "steady_start": Key("float", ">= 0 s, and < horizon", lambda v: v >= 0, 5.0),
        "div_limit": Key("float", "> 0 deg, and above the initial angle alpha0", lambda v: v > 0, 90.0),
        "u_limit": Key("float", "> 0 deg (elevator limit for metrics and the tuning penalty)", lambda v: v > 0, 20.0),
        "plugins": Key("strs", "paths of .py files (relative to the scenario file) or module names, imported before the rest is read:"
                       " a user's plant kinds and laws (docs/add-a-vehicle.md)", None, []),
    }


def schema(kinds: tuple[str, ...] | None = None) -> dict:
    """Every scenario key, assembled from the declarations above and the dataclasses they fill;
    ``[plant]`` and ``[uncertainty]`` from the registered plant kinds (``kinds``: only these, e.g.
    the built-in ones for the generated docs, which must not depend on what a process registered)."""
    law_keys = table(LawSpec)
    controller = law_keys.pop("controller")
    return {
        **top_keys(),
        **law_keys,
        "plant": _plant_keys(kinds),
        "command": [table(CommandSpec)],
        "disturbance": table(Disturbance),
        "uncertainty": _uncertainty_keys(kinds),
        "actuator": table(Actuator),
        "sensor": table(SensorNoise),
        "controller": controller,
        "gains": _gain_keys(),
        "sweep": table(SweepSpec),
        "montecarlo": table(MonteCarloSpec),
        "tuning": table(TuningSpec),
        "envelope": table(EnvelopeSpec),
        "glide": table(GlideSpec),
        "requirements": requirement_keys(),
    }


def _plant_keys(kinds=None) -> dict:
    """``[plant]``: ``kind`` (a registered plant kind) and the keys every kind declares
    (:meth:`jdsmc.plants.Plant.keys`); :func:`_plant` checks that the keys given belong to the kind."""
    kinds = plants.names() if kinds is None else kinds
    out = {"kind": Key("str", "", None, "pitch", tuple(kinds))}
    owners: dict[str, list[str]] = {}
    for name in kinds:
        for k, v in plants.get(name).keys().items():
            owners.setdefault(k, []).append(name)
            out[k] = v if k not in out else _shared_key(out[k], v, owners[k])
    return out


def _shared_key(a: Key, b: Key, kinds: list[str]) -> Key:
    """One schema row for a key two plant kinds declare (``h_ft``): either's values pass here, and
    the kind's own table check (its ``from_table``) holds it to its own range."""
    if (a.kind, a.allowed, a.default, a.choices) == (b.kind, b.allowed, b.default, b.choices):
        return a
    first = a.allowed if a.allowed.startswith(f"{kinds[0]}: ") else f"{kinds[0]}: {a.allowed}"
    ok = None if a.ok is None or b.ok is None else (lambda v, f=a.ok, g=b.ok: f(v) or g(v))
    return Key(a.kind, f"{first}; {kinds[-1]}: {b.allowed}", ok, a.default if a.default == b.default else None,
               tuple(dict.fromkeys(a.choices + b.choices)))


def _uncertainty_keys(kinds=None) -> dict:
    """``[uncertainty]``: the actuator's ranges and every registered plant's factors."""
    out = {k: v for k, v in table(Uncertainty).items()}
    for name, f in plants.all_factors(kinds).items():
        out.setdefault(name, f.key())
    return out
