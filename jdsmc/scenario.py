"""Scenario files (TOML), validated on load, and the built-in scenarios shipped as package data.

A scenario fixes everything about a run except the gains under study: the plant (the controller's
model; the true plant is the model perturbed per Monte Carlo seed by ``[uncertainty]``), the
commands, the disturbance, the non-idealities, the gains to start from, and the Monte Carlo and
tuning settings. ``docs/scenarios.md`` documents every key; :data:`SCHEMA` is the single source of
truth for names, types, ranges and defaults. Any unknown key, wrong type or infeasible value raises
one :class:`~jdsmc.errors.ConfigError` naming the key (with a "did you mean" suggestion).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import jax.numpy as jnp

from jdsmc.actuator import Actuator, SensorNoise
from jdsmc.control import SWITCHING, Gains, check_feasible
from jdsmc.disturbance import Disturbance, Uncertainty
from jdsmc.errors import ConfigError, suggest
from jdsmc.plant import DiscretePlant, LinearPlant, PitchPlant, discretize
from jdsmc.reference import COMMANDS, CommandSpec, Reference, make_command

__all__ = ["Scenario", "TuningSpec", "load_scenario", "parse_scenario", "builtin_scenarios", "SCHEMA"]


# --- schema ----------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Key:
    """One scenario key: its type, a check on the value, what the check allows, and a default."""

    kind: str  # "float", "int", "str", "bool", "floats", "matrix"
    allowed: str = ""
    ok: Any = None
    default: Any = None
    choices: tuple = ()


def _pos(default=None, unit=""):
    return Key("float", f"> 0{unit}", lambda v: v > 0, default)


def _nonneg(default=None, unit=""):
    return Key("float", f">= 0{unit}", lambda v: v >= 0, default)


def _num(default=None, unit=""):
    return Key("float", f"a number{unit}", lambda v: True, default)


def _unit(default=None):
    return Key("float", "in [0, 1) (relative half-width)", lambda v: 0 <= v < 1, default)


GAIN_KEYS = {
    "c1": _pos(unit=" (1/s)"),
    "c2": _nonneg(unit=" (1/s^2)"),
    "q": _pos(unit=" (1/s), with qT < 1"),
    "eps": _nonneg(unit=" (deg/s)"),
    "g": Key("float", "in [0, 2)", lambda v: 0 <= v < 2),
}

SCHEMA: dict[str, Any] = {
    "name": Key("str", default=None),
    "description": Key("str", default=""),
    "T": _pos(0.005, " s"),
    "horizon": _pos(10.0, " s"),
    "x0": Key("floats", "a list [alpha0 deg, omega0 deg/s]", lambda v: len(v) == 2, [-3.0, 0.0]),
    "steady_start": _nonneg(5.0, " s, and < horizon"),
    "switching": Key("str", "", None, "sign", SWITCHING),
    "width": _pos(0.05, " (switching width, units of s)"),
    "div_limit": _pos(90.0, " deg"),
    "u_limit": _pos(20.0, " deg (elevator limit for metrics and the tuning penalty)"),
    "plant": {
        "kind": Key("str", "", None, "pitch", ("pitch", "linear")),
        **{k: _num(None) for k in ("cma", "cmw", "cmd")},
        **{k: _pos(None) for k in ("V", "rho", "S", "l", "Jz")},
        "A": Key("matrix", "a 2x2 list of lists", lambda v: len(v) == 2 and all(len(r) == 2 for r in v)),
        "B": Key("floats", "a list of 2 numbers", lambda v: len(v) == 2),
    },
    "command": [  # an array of tables
        {
            "kind": Key("str", "", None, "sine", COMMANDS),
            "amplitude": _num(None, " deg"),
            "frequency_hz": _nonneg(0.5, " Hz"),
            "t_step": _nonneg(0.0, " s"),
            "prefilter": Key("bool", default=False),
            "omega_n": _pos(4.0, " rad/s"),
        }
    ],
    "disturbance": {
        "white": {"sigma": _nonneg(0.5, " deg")},
        "slow": {"bias": _num(0.5, " deg"), "amplitude": _num(0.5, " deg"), "frequency_hz": _nonneg(0.5, " Hz")},
        "gauss_markov": {"sigma": _nonneg(0.5, " deg"), "tau": _pos(1.0, " s")},
    },
    "uncertainty": {"cma": _unit(0.0), "cmw": _unit(0.0), "cmd": _unit(0.0)},
    "actuator": {"limit": _pos(None, " deg"), "rate_limit": _pos(None, " deg/s"), "lag_tau": _pos(None, " s")},
    "sensor": {"alpha_sigma": _pos(None, " deg"), "omega_sigma": _pos(None, " deg/s")},
    "gains": GAIN_KEYS,
    "sweep": {
        "gain": Key("str", "", None, None, tuple(GAIN_KEYS)),
        "values": Key("floats", "a non-empty list of numbers", lambda v: len(v) >= 1),
    },
    "montecarlo": {
        "seeds": Key("int", ">= 1", lambda v: v >= 1, 256),
        "seed": Key("int", ">= 0", lambda v: v >= 0, 0),
        "chunk": Key("int", ">= 1", lambda v: v >= 1, 1024),
    },
    "tuning": {
        "steps": Key("int", ">= 1", lambda v: v >= 1, 150),
        "lr": _pos(0.2),
        "train_seeds": Key("int", ">= 1", lambda v: v >= 1, 32),
        "heldout_seeds": Key("int", ">= 1", lambda v: v >= 1, 256),
        "seed": Key("int", ">= 0", lambda v: v >= 0, 0),
        "heldout_start": Key("int", ">= train_seeds (held-out seed indices never overlap training ones)", lambda v: v >= 0, 1_000_000),
        "tracking": Key("str", "", None, "ise", ("ise", "iae")),
        "w_track": _nonneg(1.0),
        "w_chat": _nonneg(1.0),
        "w_effort": _nonneg(0.0),
        "w_limit": _nonneg(10.0),
        "aggregate": Key("str", "", None, "cvar", ("mean", "cvar")),
        "cvar_alpha": Key("float", "in [0, 1)", lambda v: 0 <= v < 1, 0.9),
        "switching": Key("str", "", None, "tanh", ("sat", "tanh", "frac")),
        "width_start": _pos(1.0),
        "width_final": _pos(1e-3, " (below eps T, so the smooth law approaches sign)"),
        "g_max": Key("float", "1 or 2 (upper end of the observer gain)", lambda v: v in (1.0, 2.0), 1.0),
        "checkpoint_every": Key("int", ">= 1", lambda v: v >= 1, 10),
        "chat_ref": _pos(100.0, " deg/s (TV(u)/s that costs as much as w_track * 1)"),
        "clip_norm": _pos(1.0),
        "grad_mode": Key("str", "", None, "fwd", ("fwd", "rev")),
    },
}


def _check_value(path: str, key: Key, v):
    if key.kind == "float":
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{path} = {v!r}: must be a number, {key.allowed}")
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f"{path} = {v}: must be finite, {key.allowed}")
    elif key.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{path} = {v!r}: must be an integer, {key.allowed}")
    elif key.kind == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{path} = {v!r}: must be true or false")
    elif key.kind == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{path} = {v!r}: must be a string")
        if key.choices and v not in key.choices:
            raise ConfigError(f"{path} = {v!r}: must be one of {', '.join(map(repr, key.choices))}{suggest(v, key.choices)}")
        return v
    elif key.kind in ("floats", "matrix"):
        rows = v if key.kind == "matrix" else [v]
        if not isinstance(v, list) or not all(isinstance(r, list) for r in rows):
            raise ConfigError(f"{path} = {v!r}: must be {key.allowed}")
        for r in rows:
            for x in r:
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ConfigError(f"{path} = {v!r}: every entry must be a finite number ({key.allowed})")
    if key.ok is not None and not key.ok(v):
        raise ConfigError(f"{path} = {v!r}: must be {key.allowed}")
    return v


def _validate(table: dict, schema: dict, path: str) -> dict:
    out = {}
    for k, v in table.items():
        where = f"{path}.{k}" if path else k
        if k not in schema:
            raise ConfigError(f"unknown key {where!r}{suggest(k, schema)}; allowed here: {', '.join(schema)}")
        sub = schema[k]
        if isinstance(sub, dict):
            if not isinstance(v, dict):
                raise ConfigError(f"{where} must be a table [{where}]")
            out[k] = _validate(v, sub, where)
        elif isinstance(sub, list):
            items = v if isinstance(v, list) else [v]
            if not all(isinstance(i, dict) for i in items):
                raise ConfigError(f"{where} must be an array of tables [[{where}]]")
            out[k] = [_validate(i, sub[0], f"{where}[{n}]") for n, i in enumerate(items)]
        else:
            out[k] = _check_value(where, sub, v)
    return out


def _get(table: dict, schema: dict, k: str):
    return table.get(k, schema[k].default)


# --- the scenario object ---------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TuningSpec:
    """The ``[tuning]`` section with its defaults (see ``SCHEMA["tuning"]`` for ranges)."""

    steps: int = 150
    lr: float = 0.2
    train_seeds: int = 32
    heldout_seeds: int = 256
    seed: int = 0
    heldout_start: int = 1_000_000
    chat_ref: float = 100.0
    tracking: str = "ise"
    w_track: float = 1.0
    w_chat: float = 1.0
    w_effort: float = 0.0
    w_limit: float = 10.0
    aggregate: str = "cvar"
    cvar_alpha: float = 0.9
    switching: str = "tanh"
    width_start: float = 1.0
    width_final: float = 1e-3
    g_max: float = 1.0
    checkpoint_every: int = 10
    clip_norm: float = 1.0
    grad_mode: str = "fwd"  # forward-mode sensitivities (5 gains: cheaper than reverse); "rev": reverse mode, block-checkpointed


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build one with :func:`load_scenario` or :func:`parse_scenario`."""

    name: str
    description: str
    T: float
    horizon: float
    x0: tuple[float, float]
    steady_start: float
    switching: str
    width: float
    div_limit: float
    u_limit: float
    plant: PitchPlant | LinearPlant
    commands: tuple[CommandSpec, ...]
    disturbance: Disturbance
    uncertainty: Uncertainty
    actuator: Actuator
    sensor: SensorNoise
    gains: Gains
    sweep: tuple[str, tuple[float, ...]] | None
    seeds: int
    seed: int
    chunk: int
    tuning: TuningSpec

    @property
    def N(self) -> int:
        """Number of samples: ``round(horizon / T)``."""
        return int(round(self.horizon / self.T))

    def model(self) -> DiscretePlant:
        """The controller's model ``(G, F)``: exact ZOH of the nominal plant."""
        return discretize(self.plant, self.T)

    def references(self) -> Reference:
        """All commands stacked: ``r`` and ``rd`` of shape (n_commands, N)."""
        refs = [make_command(c, self.N, self.T) for c in self.commands]
        return Reference(jnp.stack([x.r for x in refs]), jnp.stack([x.rd for x in refs]))

    @property
    def command_labels(self) -> tuple[str, ...]:
        return tuple(c.label for c in self.commands)

    @property
    def has_uncertainty(self) -> bool:
        u = self.uncertainty
        return any(float(getattr(u, k)) > 0 for k in ("cma", "cmw", "cmd"))

    def replace(self, **changes) -> Scenario:
        return dataclasses.replace(self, **changes)


def parse_scenario(data: dict, *, name: str = "scenario") -> Scenario:
    """Validate a parsed TOML table and build the :class:`Scenario`; raises ConfigError."""
    d = _validate(data, SCHEMA, "")
    top = {k: _get(d, SCHEMA, k) for k in ("T", "horizon", "x0", "steady_start", "switching", "width", "div_limit", "u_limit")}
    if top["steady_start"] >= top["horizon"]:
        raise ConfigError(f"steady_start = {top['steady_start']} s: must be < horizon = {top['horizon']} s")
    if round(top["horizon"] / top["T"]) < 2:
        raise ConfigError(f"horizon = {top['horizon']} s with T = {top['T']} s gives < 2 samples: lengthen the horizon")

    p = d.get("plant", {})
    kind = p.get("kind", "pitch")
    if kind == "pitch":
        extra = [k for k in ("A", "B") if k in p]
        if extra:
            raise ConfigError(f"plant.{extra[0]} is only for kind = 'linear'; set plant.kind = 'linear' or remove it")
        plant = PitchPlant(**{k: v for k, v in p.items() if k != "kind"})
    else:
        extra = [k for k in p if k not in ("kind", "A", "B")]
        if extra:
            raise ConfigError(f"plant.{extra[0]} is only for kind = 'pitch'")
        if "A" not in p or "B" not in p:
            raise ConfigError("plant.kind = 'linear' needs plant.A (2x2) and plant.B (2 numbers)")
        plant = LinearPlant(A=p["A"], B=p["B"])

    cmd_schema = SCHEMA["command"][0]
    commands = []
    for c in d.get("command", [{"kind": "sine"}]):
        ck = c.get("kind", "sine")
        amp = c.get("amplitude", 0.5 if ck == "sine" else 1.0)
        commands.append(CommandSpec(kind=ck, amplitude=amp, **{k: c.get(k, cmd_schema[k].default) for k in ("frequency_hz", "t_step", "prefilter", "omega_n")}))

    dist = d.get("disturbance", {})
    dsch = SCHEMA["disturbance"]
    dkw = {}
    if "white" in dist:
        dkw["white_sigma"] = dist["white"].get("sigma", dsch["white"]["sigma"].default)
    if "slow" in dist:
        for k, target in (("bias", "slow_bias"), ("amplitude", "slow_amplitude"), ("frequency_hz", "slow_frequency_hz")):
            dkw[target] = dist["slow"].get(k, dsch["slow"][k].default)
    if "gauss_markov" in dist:
        dkw["gm_sigma"] = dist["gauss_markov"].get("sigma", dsch["gauss_markov"]["sigma"].default)
        dkw["gm_tau"] = dist["gauss_markov"].get("tau", dsch["gauss_markov"]["tau"].default)

    g = d.get("gains", {})
    missing = [k for k in GAIN_KEYS if k not in g]
    if missing:
        raise ConfigError(f"[gains] is missing {', '.join(missing)}: a scenario gives all of c1, c2, q, eps, g")
    gains = Gains(**g)
    model = discretize(plant, top["T"])
    try:
        check_feasible(model, gains)
    except ConfigError as err:
        raise ConfigError(f"[gains]: {err}") from None

    sweep = None
    if "sweep" in d:
        s = d["sweep"]
        if "gain" not in s or "values" not in s:
            raise ConfigError("[sweep] needs both gain (one of c1, c2, q, eps, g) and values (a list)")
        for v in s["values"]:
            _check_value(f"sweep.values ({s['gain']})", GAIN_KEYS[s["gain"]], v)
            try:
                check_feasible(model, gains.replace(**{s["gain"]: float(v)}))
            except ConfigError as err:
                raise ConfigError(f"sweep.values: {err}") from None
        sweep = (s["gain"], tuple(float(v) for v in s["values"]))

    mc = d.get("montecarlo", {})
    msch = SCHEMA["montecarlo"]
    tun = d.get("tuning", {})
    tuning = TuningSpec(**tun)
    if tuning.heldout_start < tuning.train_seeds:
        raise ConfigError(
            f"tuning.heldout_start = {tuning.heldout_start}: must be >= tuning.train_seeds = {tuning.train_seeds}"
            " so that held-out seeds never overlap the training seeds"
        )
    if tuning.width_final > tuning.width_start:
        raise ConfigError(f"tuning.width_final = {tuning.width_final}: must be <= tuning.width_start = {tuning.width_start}")
    return Scenario(
        name=d.get("name", name),
        description=d.get("description", ""),
        T=float(top["T"]),
        horizon=float(top["horizon"]),
        x0=tuple(float(v) for v in top["x0"]),
        steady_start=float(top["steady_start"]),
        switching=top["switching"],
        width=float(top["width"]),
        div_limit=float(top["div_limit"]),
        u_limit=float(top["u_limit"]),
        plant=plant,
        commands=tuple(commands),
        disturbance=Disturbance(**dkw),
        uncertainty=Uncertainty(**d.get("uncertainty", {})),
        actuator=Actuator(**d.get("actuator", {})),
        sensor=SensorNoise(**d.get("sensor", {})),
        gains=gains,
        sweep=sweep,
        seeds=_get(mc, msch, "seeds"),
        seed=_get(mc, msch, "seed"),
        chunk=_get(mc, msch, "chunk"),
        tuning=tuning,
    )


def schema_markdown() -> str:
    """docs/scenarios.md, generated from :data:`SCHEMA` (a test keeps the file in step)."""
    lines = [
        "# Scenario files",
        "",
        "A scenario is a TOML file (or a built-in name: " + ", ".join(f"`{n}`" for n in builtin_scenarios()) + ").",
        "Every key below is optional unless said; an unknown key, a wrong type or an infeasible value is one",
        "error naming the key. `[gains]` must give all five gains. `[[command]]` may repeat (default: one sine).",
        "A `[disturbance.*]` table switches its component on. Generated from `jdsmc.scenario.SCHEMA`.",
        "",
        "| key | type | allowed | default |",
        "| --- | --- | --- | --- |",
    ]

    def walk(table, prefix):
        for k, v in table.items():
            name = f"{prefix}{k}"
            if isinstance(v, dict):
                walk(v, f"{name}.")
            elif isinstance(v, list):
                walk(v[0], f"{name}[].")
            else:
                allowed = v.allowed
                if v.choices and not allowed:
                    allowed = "one of " + ", ".join(f"`{c}`" for c in v.choices)
                default = "" if v.default is None else f"`{v.default}`"
                lines.append(f"| `{name}` | {v.kind} | {allowed} | {default} |")

    walk(SCHEMA, "")
    return "\n".join(lines) + "\n"


_PACKAGE_DIR = "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (``paper-fig1`` ... ``paper-fig7``, ``robust``)."""
    files = resources.files("jdsmc").joinpath(_PACKAGE_DIR).iterdir()
    return sorted(f.name[: -len(".toml")] for f in files if f.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(f"scenario file {str(path)!r} not found")
        text, label, default_name = path.read_text(encoding="utf-8"), str(path), path.stem
    else:
        names = builtin_scenarios()
        if str(name_or_path) not in names:
            raise ConfigError(
                f"unknown scenario {str(name_or_path)!r}{suggest(str(name_or_path), names)};"
                f" built-ins: {', '.join(names)}, or give a path to a .toml file"
            )
        text = resources.files("jdsmc").joinpath(_PACKAGE_DIR, f"{name_or_path}.toml").read_text(encoding="utf-8")
        label = default_name = str(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"scenario {label}: not valid TOML: {err}") from None
    try:
        return parse_scenario(data, name=default_name)
    except ConfigError as err:
        raise ConfigError(f"scenario {label}: {err}") from None
