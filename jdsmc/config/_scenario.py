"""Scenario files (TOML), validated on load, and the built-in scenarios shipped as package data.

A scenario fixes everything about a run except the gains under study: the plant (the controller's
model; the true plant is the model perturbed per Monte Carlo seed by ``[uncertainty]``), the
commands, the disturbance, the non-idealities, the gains to start from, and the Monte Carlo and
tuning settings. Each key is declared once, on the dataclass field it fills (:mod:`jdsmc.common`);
:func:`schema` assembles them, and the validator, the "did you mean" messages and
``docs/scenarios.md`` all read that. Any unknown key, wrong type or infeasible value raises one
:class:`~jdsmc.common.ConfigError` naming the key.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc import laws, plants
from jdsmc.common._errors import ConfigError, suggest
from jdsmc.common._plugins import load_plugins
from jdsmc.common._rng import MAX_COUNTER_SAMPLES, root_key
from jdsmc.common._schema import check_value, fill, validate
from jdsmc.config._requirements import Requirement, default_requirements, parse_requirements
from jdsmc.config._scenario_schema import param_keys, schema, top_keys
from jdsmc.config._specs import EnvelopeSpec, GlideSpec, LawSpec, MonteCarloSpec, SweepSpec, TuningSpec, check_banks
from jdsmc.laws import Law
from jdsmc.plants._atmosphere import H_RANGE_KM
from jdsmc.plants._flight import check_box
from jdsmc.plants._linear import DiscretePlant, discretize
from jdsmc.plants._protocol import Plant, has_lag_model, no_alpha_axis, no_envelope
from jdsmc.sim._actuator import Actuator, SensorNoise
from jdsmc.sim._disturbance import Disturbance, Uncertainty, plant_axes
from jdsmc.sim._reference import CommandSpec, Reference, check_command, make_command

__all__ = ["Scenario", "LawSpec", "MonteCarloSpec", "TuningSpec", "check_banks", "SweepSpec", "EnvelopeSpec", "GlideSpec", "parse_scenario", "schema"]


# --- the scenario object ---------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build one with :func:`load_scenario` or :func:`parse_scenario`."""

    name: str
    description: str
    T: float
    horizon: float
    x0: tuple[float, float]
    steady_start: float
    div_limit: float
    u_limit: float
    law: Law  # with the scenario's switching, width and controller options
    plant: Plant  # any plant of jdsmc.plants
    commands: tuple[CommandSpec, ...]
    disturbance: Disturbance
    uncertainty: Uncertainty
    actuator: Actuator
    sensor: SensorNoise
    params: object  # the law's parameters (Gains for the SMC laws)
    sweep: tuple[str, tuple[float, ...]] | None
    montecarlo: MonteCarloSpec
    tuning: TuningSpec
    envelope: EnvelopeSpec | None = None  # [envelope]: tune and evaluate over the flight envelope
    glide: GlideSpec | None = None  # [glide]: the operating point moves during the run
    # [[requirements]] (jdsmc.config), or its defaults where the scenario declares none
    requirements: tuple[Requirement, ...] = ()
    requirements_declared: bool = False
    file: str | None = None  # the TOML file it was loaded from (absolute), or None: a built-in or a table
    file_sha256: str | None = None  # that file's content hash when it was loaded
    # the plant whose design model the controller keeps, where it is not ``plant`` itself: a scenario
    # flown at an operating point with the design point's model (jdsmc.analysis.scenario_at)
    design_plant: Plant | None = None

    @property
    def N(self) -> int:
        """Number of samples: ``round(horizon / T)``."""
        return int(round(self.horizon / self.T))

    @property
    def seed(self) -> int:
        return self.montecarlo.seed

    def key(self, seed: int | None = None) -> jax.Array:
        """The root PRNG key ``seed`` (default ``[montecarlo] seed``) of the scenario's generator."""
        return root_key(self.seed if seed is None else seed, self.montecarlo.generator)

    def model(self) -> DiscretePlant:
        """The controller's model ``(G, F)``: exact ZOH of the nominal plant (of ``design_plant``
        where one is set)."""
        return discretize(self.plant if self.design_plant is None else self.design_plant, self.T)

    def references(self) -> Reference:
        """All commands stacked: ``r`` and ``rd`` of shape (n_commands, N)."""
        refs = [make_command(c, self.N, self.T) for c in self.commands]
        return Reference(jnp.stack([x.r for x in refs]), jnp.stack([x.rd for x in refs]))

    @property
    def command_labels(self) -> tuple[str, ...]:
        return tuple(c.label for c in self.commands)

    @property
    def has_uncertainty(self) -> bool:
        return self.uncertainty.samples(self.plant)

    def replace(self, **changes) -> Scenario:
        if "gains" in changes:
            changes["params"] = changes.pop("gains")
        return dataclasses.replace(self, **changes)


def _unique_labels(commands: list[CommandSpec]) -> tuple[CommandSpec, ...]:
    """Default labels are the kind, numbered when a kind repeats (``sine``, ``sine2``); explicit
    labels must be unique (they name summaries, CSV files and report columns)."""
    kinds = [c.kind for c in commands]
    out, seen = [], set()
    for c in commands:
        label = c.label
        if label == c.kind and kinds.count(c.kind) > 1:
            n = sum(1 for o in out if o.kind == c.kind) + 1
            label = c.kind if n == 1 else f"{c.kind}{n}"
        if label in seen:
            raise ConfigError(f"command label {label!r} is used twice: give each [[command]] a unique label = \"...\"")
        seen.add(label)
        out.append(dataclasses.replace(c, label=label))
    return tuple(out)


def _plant(p: dict):
    """The plant of a ``[plant]`` table: its kind's class (:func:`jdsmc.plants.get`) from its keys."""
    cls = plants.get(p.get("kind", "pitch"))
    own = cls.keys()
    extra = [k for k in p if k != "kind" and k not in own]
    if extra:
        owner = next(n for n in plants.names() if extra[0] in plants.get(n).keys())  # validate() knows every kind's keys
        raise ConfigError(f"plant.{extra[0]} is only for kind = {owner!r}; set plant.kind = {owner!r} or remove it")
    return cls.from_table({k: v for k, v in p.items() if k != "kind"})


def _uncertainty(table_: dict, plant) -> Uncertainty:
    """The ``[uncertainty]`` table for ``plant``: its declared factors (fields of :class:`Uncertainty`
    or ``extra``) and the actuator's ranges; a factor the plant does not have is refused."""
    own = set(plant_axes(plant)) | {"lag_tau", "rate_limit"}
    foreign = [k for k in table_ if k not in own]
    if foreign:
        owners = [n for n in plants.names() if foreign[0] in plants.get(n).factor_names()]
        whose = f"is a factor of kind {owners[0]!r}, not" if owners else "is not a factor"
        raise ConfigError(
            f"uncertainty.{foreign[0]} {whose} of this plant ([plant] kind = {type(plant).kind!r}, factors"
            f" {', '.join(plant_axes(plant)) or '(none)'}): remove it" + (f" or set [plant] kind = {owners[0]!r}" if owners else "")
        )
    fields = {f.name for f in dataclasses.fields(Uncertainty)}
    extra = {k: float(v) for k, v in table_.items() if k not in fields}
    return fill(Uncertainty, {k: v for k, v in table_.items() if k in fields}, extra=extra)


def _disturbance(dist: dict) -> Disturbance:
    kw = {}
    for f in dataclasses.fields(Disturbance):
        k = f.metadata["key"]
        tab, name = k.toml.split(".")
        if tab in dist:
            kw[f.name] = dist[tab].get(name, k.default)
    return Disturbance(**kw)


def _fill(cls, values: dict, where: str):
    try:
        return fill(cls, values)
    except ConfigError as err:
        raise ConfigError(f"[{where}]: {err}") from None


def parse_scenario(data: dict, *, name: str = "scenario", base: str | Path | None = None) -> Scenario:
    """Validate a parsed TOML table and build the :class:`Scenario`.

    Args:
        data: the table (``tomllib.loads`` of a scenario file; keys: docs/scenarios.md).
        name: the scenario's name where the table gives none.
        base: the folder the table's ``plugins`` paths are relative to (its file's folder; default:
            the working directory).

    Returns:
        A :class:`Scenario`.

    Raises:
        ConfigError: any bad key, named, with the fix.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"parse_scenario: a {type(data).__name__} is not a scenario table; give a dict (tomllib.loads of a scenario file)")
    if "plugins" in data:  # before validation: a plugin's plant kinds bring their own [plant] keys
        plugins = check_value("plugins", top_keys()["plugins"], data["plugins"])
        load_plugins(plugins, base)
    kind = data.get("plant", {}).get("kind") if isinstance(data.get("plant"), dict) else None
    for where, given, registry in (("plant.kind", kind, plants), ("law", data.get("law"), laws)):
        if isinstance(given, str) and given not in registry.names():
            try:
                registry.get(given)  # the registry's message: did you mean, and how a plugin provides one
            except ConfigError as err:
                raise ConfigError(f"{where} = {given!r}: {err}") from None
    if "gains" in data and "params" in data:
        raise ConfigError("give the law's parameters once: [params] or [gains] (its alias), not both")
    table_name = "params" if "params" in data else "gains"
    d = validate({k: v for k, v in data.items() if k not in ("gains", "params")}, schema())
    top = {k: d.get(k, v.default) for k, v in top_keys().items()}
    if top["steady_start"] >= top["horizon"]:
        raise ConfigError(f"steady_start = {top['steady_start']} s: must be < horizon = {top['horizon']} s")
    n = top["horizon"] / top["T"]
    if not n <= MAX_SAMPLES:  # also inf (a subnormal T)
        raise ConfigError(
            f"horizon = {top['horizon']} s with T = {top['T']} s is N = {n:.4g} samples: at most {MAX_SAMPLES}"
            f" (the time index is int32); shorten the horizon to <= {MAX_SAMPLES * top['T']:g} s"
        )
    if round(n) < 2:
        raise ConfigError(f"horizon = {top['horizon']} s with T = {top['T']} s gives < 2 samples: lengthen the horizon")
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise ConfigError(
            f"horizon = {top['horizon']} s is not a whole number of samples T = {top['T']} s ({n:.6g}):"
            f" use horizon = {round(n) * top['T']:g} ({round(n)} samples)"
        )
    if top["div_limit"] <= abs(top["x0"][0]):
        raise ConfigError(f"div_limit = {top['div_limit']} deg: must be > |x0[0]| = {abs(top['x0'][0])} deg, or every run starts diverged")

    law_values = {"name": d.get("law", "improved"), **{k: d[k] for k in ("switching", "width") if k in d}, **d.get("controller", {})}
    spec = fill(LawSpec, law_values)
    law = spec.law()
    plant = _plant(d.get("plant", {}))
    commands = _unique_labels([fill(CommandSpec, c) for c in d.get("command", [{"kind": "sine"}])])
    for i, c in enumerate(commands):
        check_command(c, int(round(n)), float(top["T"]), f"command[{i}]")

    raw = data.get(table_name, {})
    if not isinstance(raw, dict):
        raise ConfigError(f"{table_name} must be a table [{table_name}]")
    g = validate(raw, param_keys(law), table_name)
    missing = [k for k in law.free_names if k not in g]
    if missing:
        raise ConfigError(
            f"[{table_name}] is missing {', '.join(missing)}: a scenario gives all of {', '.join(law.free_names)} (law {law.name})"
        )
    try:
        params = law.params(**g)
    except ConfigError as err:
        raise ConfigError(f"[{table_name}]: {err}") from None
    model = discretize(plant, top["T"])
    try:
        law.check(params, model)
    except ConfigError as err:
        raise ConfigError(f"[{table_name}]: {err}") from None

    sweep = None
    if "sweep" in d:
        s = d["sweep"]
        if "gain" not in s or "values" not in s:
            raise ConfigError(f"[sweep] needs both gain (one of {', '.join(law.free_names)}) and values (a list)")
        if s["gain"] not in law.free_names:
            raise ConfigError(f"sweep.gain = {s['gain']!r}: must be one of {', '.join(law.free_names)}{suggest(s['gain'], law.free_names)}")
        gk = param_keys(law)[s["gain"]]
        for v in s["values"]:
            check_value(f"sweep.values ({s['gain']})", gk, v)
            try:
                law.check(dataclasses.replace(params, **{s["gain"]: float(v)}), model)
            except ConfigError as err:
                raise ConfigError(f"sweep.values: {err}") from None
        sweep = (s["gain"], tuple(float(v) for v in s["values"]))

    montecarlo = fill(MonteCarloSpec, d.get("montecarlo", {}))
    if montecarlo.generator == "counter" and n > MAX_COUNTER_SAMPLES:
        raise ConfigError(f"montecarlo.generator = 'counter' serves at most {MAX_COUNTER_SAMPLES} samples per stream; this horizon is"
                          f" N = {n:.0f}: shorten it or use generator = 'threefry'")
    tuning = _fill(TuningSpec, d.get("tuning", {}), "tuning")
    if "margin_weight" in d.get("tuning", {}) and tuning.margin_gain_db is None and tuning.margin_phase_deg is None:
        raise ConfigError(f"tuning.margin_weight = {tuning.margin_weight:g}: there is no margin goal to weigh; set tuning.margin_gain_db"
                          " and/or tuning.margin_phase_deg, or remove margin_weight")
    if tuning.refine_restarts > 0 and tuning.design_fraction == 0:
        raise ConfigError(f"tuning.refine_restarts = {tuning.refine_restarts}: it chooses which restarts go on from the design model to the"
                          " truth, and with design_fraction = 0 every step is on the truth (nothing to choose); set tuning.design_fraction"
                          " in (0, 1), or remove refine_restarts")
    check_banks(tuning)
    envelope, glide = _envelope(d, plant)
    uncertainty = _uncertainty(d.get("uncertainty", {}), plant)
    if tuning.width_final > tuning.width_start:
        raise ConfigError(f"tuning.width_final = {tuning.width_final}: must be <= tuning.width_start = {tuning.width_start}")
    actuator = fill(Actuator, d.get("actuator", {}))
    _check_lag(plant, float(top["T"]), actuator, uncertainty)
    labels = tuple(c.label for c in commands)
    if "requirements" in d:
        x0 = float(top["x0"][0])
        runs = {c.label: np.asarray(make_command(c, int(round(n)), float(top["T"])).r, float) - x0 for c in commands}
        net = {lab: float(r[-1]) for lab, r in runs.items()}
        requirements = parse_requirements(d["requirements"], labels, net, excursion={lab: float(np.max(np.abs(r))) for lab, r in runs.items()})
    else:
        lim = None if actuator.limit is None else float(actuator.limit)
        requirements = default_requirements(labels, float(top["u_limit"]), lim)
    return Scenario(
        name=d.get("name", name),
        description=d.get("description", ""),
        T=float(top["T"]),
        horizon=float(top["horizon"]),
        x0=tuple(float(v) for v in top["x0"]),
        steady_start=float(top["steady_start"]),
        div_limit=float(top["div_limit"]),
        u_limit=float(top["u_limit"]),
        law=law,
        plant=plant,
        commands=commands,
        disturbance=_disturbance(d.get("disturbance", {})),
        uncertainty=uncertainty,
        actuator=actuator,
        sensor=fill(SensorNoise, d.get("sensor", {})),
        params=params,
        sweep=sweep,
        montecarlo=montecarlo,
        tuning=tuning,
        envelope=envelope,
        glide=glide,
        requirements=requirements,
        requirements_declared="requirements" in d,
    )


def _check_lag(plant, T: float, actuator: Actuator, uncertainty: Uncertainty) -> None:
    """An actuator lag (``[actuator] lag_tau`` or ``[uncertainty] lag_tau``) needs a plant whose truth
    takes one: refused here, when the file is read, not after a run's work."""
    asked = [k for k, v in (("actuator.lag_tau", actuator.lag_tau), ("uncertainty.lag_tau", uncertainty.lag_tau)) if v is not None]
    if asked and not has_lag_model(plant, T):
        raise ConfigError(f"{' and '.join(asked)}: plant kind {type(plant).kind!r} has no actuator lag model (its truth_at refuses"
                          f" lag_tau); remove {' and '.join(asked)}, or give the plant's truth_at a lag (docs/add-a-vehicle.md)")


def _check_altitude(where: str, h: float) -> None:
    lo, hi = H_RANGE_KM
    if not lo <= h <= hi:
        raise ConfigError(f"{where} = {h:g} km: outside the standard atmosphere's range [{lo:g}, {hi:g}] km")


def _envelope(d: dict, plant) -> tuple[EnvelopeSpec | None, GlideSpec | None]:
    """The ``[envelope]`` and ``[glide]`` tables (a glide without an envelope gets the default one,
    whose ``Q`` range spaces the schedule's knots)."""
    if "envelope" not in d and "glide" not in d:
        return None, None
    if "glide" in d and "Q" not in plant.SCHEDULING:
        raise ConfigError(f"[glide] needs a plant whose flight condition is prescribed by its air data (the pitch plant, [plant] kind = \"pitch\");"
                          f" kind {type(plant).kind!r} flies its own path: its [envelope] maps and schedules work, a prescribed glide does not")
    if type(plant).ENVELOPE is None:

        raise no_envelope(type(plant))
    env = _fill(EnvelopeSpec, d.get("envelope", {}), "envelope")
    alpha = None if env.alpha_deg is None else tuple(map(float, env.alpha_deg))
    env = dataclasses.replace(env, h_km=tuple(map(float, env.h_km)), mach=tuple(map(float, env.mach)), grid=tuple(int(n) for n in env.grid),
                              alpha_deg=alpha)
    for i, h in enumerate(env.h_km):
        _check_altitude(f"envelope.h_km[{i}]", h)
    if alpha is not None and type(plant).ALPHA_AXIS is None:

        raise no_alpha_axis(type(plant))
    if (alpha is None) != (len(env.grid) == 2):
        raise ConfigError(f"envelope.grid = {list(env.grid)}: give " + ("[points in h, points in M] (no alpha_deg is given)" if alpha is None
                          else f"three counts, [points in h, points in M, points in alpha*], with alpha_deg = {list(alpha)}"))
    if "envelope" in d:  # the box's corners inside the plant's model (its own error names the value)

        check_box(plant, env.h_km, env.mach, alpha)
    glide = None
    if "glide" in d:
        glide = _fill(GlideSpec, d["glide"], "glide")
        for name in ("start", "end"):
            _check_altitude(f"glide.{name}[0] (h)", getattr(glide, name)[0])
        glide = dataclasses.replace(glide, start=tuple(map(float, glide.start)), end=tuple(map(float, glide.end)))
    return env, glide


#: The most samples a horizon may have: the scan's time index is an int32.
MAX_SAMPLES = 2**31 - 1


