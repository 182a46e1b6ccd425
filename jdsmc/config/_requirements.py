"""Requirements of a flight-control design, declared in the scenario, and their check per seed
(docs/readiness.md).

A scenario's ``[[requirements]]`` tables each name one requirement: a ``metric`` of
:data:`REQUIREMENT_METRICS`, a ``bound``, the ``commands`` it applies to (default every command)
and ``why`` (where the bound comes from, shown in the report). A metric is either an upper limit
(``sense = "max"``: the value must stay ``<= bound``) or a lower limit (``"min"``: ``>= bound``, the
margins). A run *violates* a requirement when, on any of its commands, the value is on the wrong
side of the bound, when it diverged, or when the value cannot be computed (NaN); a requirement is
judged per seed: one seed, one trial of the binomial count (:mod:`jdsmc.common`).

Scenarios without the table get :func:`default_requirements`: no divergence, the elevator inside
90 % of its limit, and 6 dB of disk gain margin on every sampled plant.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from jdsmc.common._errors import ConfigError, suggest
from jdsmc.common._schema import fill, key, nonneg, table

__all__ = ["Requirement", "RequirementMetric", "REQUIREMENT_METRICS", "parse_requirements", "default_requirements", "requirement_keys",
           "values", "exceedance", "disk_metrics", "PLANT_METRICS"]


class RequirementMetric(NamedTuple):
    """One metric a requirement may bound: the per-run value it reads (a name of
    :data:`jdsmc.sim.METRICS`, ``diverged``, or a margin of the sampled plant), whether the
    bound is an upper (``max``) or a lower (``min``) limit, its unit, and what it is."""

    source: str
    sense: str
    unit: str
    doc: str
    smooth: bool = True  # differentiable in the gains almost everywhere: usable by the tuner's chance term


REQUIREMENT_METRICS = {
    "overshoot": RequirementMetric("overshoot_pct", "max", "%", "step overshoot past the final command, % of the net change"),
    "settling_time": RequirementMetric("t_settle_final", "max", "s", "time after which |alpha - r_final| stays within 2 % of the net change",
                                       smooth=False),
    "steady_rms_error": RequirementMetric("rms_e_steady", "max", "deg", "rms tracking error over the steady window (t >= steady_start)"),
    "peak_u": RequirementMetric("max_u", "max", "deg", "peak |u| commanded"),
    "peak_rate": RequirementMetric("max_rate", "max", "deg/s", "peak commanded rate |u(k) - u(k-1)| / T"),
    "tv_u_per_s": RequirementMetric("tv_u_per_s", "max", "deg/s", "total variation of u per second (chattering)"),
    "divergence": RequirementMetric("diverged", "max", "", "the run diverged (bound 0: no divergence)", smooth=False),
    "disk_alpha": RequirementMetric("disk_alpha", "min", "", "balanced disk margin of the loop on the seed's sampled plant", smooth=False),
    "disk_gain_db": RequirementMetric("disk_gain_db", "min", "dB", "the disk margin's guaranteed gain margin (both ways)", smooth=False),
    "disk_phase_deg": RequirementMetric("disk_phase_deg", "min", "deg", "the disk margin's guaranteed phase margin", smooth=False),
    "gain_margin": RequirementMetric("gain_margin_db", "min", "dB", "classical gain margin on the seed's sampled plant, the smaller of up and down",
                                     smooth=False),
    "phase_margin": RequirementMetric("phase_margin_deg", "min", "deg", "classical phase margin on the seed's sampled plant", smooth=False),
}
#: Metrics of the seed's sampled plant (its loop's margins), not of a command's run.
PLANT_METRICS = ("disk_alpha", "disk_gain_db", "disk_phase_deg", "gain_margin", "phase_margin")
_STEP = ("overshoot", "settling_time")
_NAME_MAX = 60


@dataclasses.dataclass(frozen=True)
class Requirement:
    """One ``[[requirements]]`` table (module docstring)."""

    name: str = key(None, kind="str", allowed="required: a short unique name (letters, digits, - _ . and spaces, at most 60)")
    metric: str = key(None, kind="str", choices=tuple(REQUIREMENT_METRICS), allowed="required: one of " + ", ".join(f"`{m}`" for m in REQUIREMENT_METRICS))
    bound: float | None = key(None, allowed="required (except divergence, whose bound is 0): a number in the metric's unit")
    commands: tuple[str, ...] | None = key(None, kind="strs", allowed="command labels it applies to (default every command; none for the margins)")
    weight: float = nonneg(1.0, " (its weight in the tuner's chance term, [tuning] w_chance)")
    why: str = key("", kind="str", allowed="where the bound comes from (shown in the report)", toml_default=None)

    @property
    def spec(self) -> RequirementMetric:
        return REQUIREMENT_METRICS[self.metric]

    def text(self) -> str:
        """``peak_u <= 18 deg`` (how the report writes it); ``no run diverges`` for divergence."""
        if self.metric == "divergence":
            return "no run diverges"
        m = self.spec
        op = "<=" if m.sense == "max" else ">="
        return f"{self.metric} {op} {self.bound:g}{(' ' + m.unit) if m.unit else ''}"

    def to_json(self) -> dict:
        """``readiness.json``'s ``requirements`` entry (``metric``, ``bound``, ``commands`` are the stable keys)."""
        m = self.spec
        return {"metric": self.metric, "bound": self.bound, "commands": list(self.commands or ()), "sense": m.sense, "unit": m.unit,
                "weight": self.weight, "why": self.why}


def requirement_keys() -> list:
    """The schema of ``[[requirements]]``: an array of tables (:mod:`jdsmc.common`)."""

    return [table(Requirement)]


def _check_name(where: str, name) -> str:
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{where}.name is missing: give each requirement a short name, e.g. name = \"step overshoot\"")
    if len(name) > _NAME_MAX or not all(c.isalnum() or c in "-_. " for c in name):
        raise ConfigError(f"{where}.name = {name[:_NAME_MAX]!r}: use at most {_NAME_MAX} letters, digits, '-', '_', '.' or spaces"
                          " (it names rows of readiness.json and readiness.md)")
    return name.strip()


#: A step-response metric needs a command whose net change is at least this share of its largest
#: excursion from the start (a sine that happens to end 0.004 deg from where it began has no step
#: response: its overshoot "relative to the net change" read 12 710 %).
MIN_NET_SHARE = 0.1


def parse_requirements(tables: list[dict], labels: tuple[str, ...], net_change: dict[str, float], *,
                       excursion: dict[str, float] | None = None) -> tuple[Requirement, ...]:
    """The validated ``[[requirements]]`` tables (each already checked key by key by the schema).

    Args:
        tables: the tables, keyed by field name.
        labels: the scenario's command labels.
        net_change: ``{label: r_final - alpha(0)}`` of each command (a step-response requirement
            needs a command that moves).
        excursion: ``{label: max |r - alpha(0)|}`` of each command (the net change must be at least
            :data:`MIN_NET_SHARE` of it); ``None``: not checked.

    Raises:
        ConfigError: naming the table and key (a missing name, metric or bound, a name used twice,
            an unknown command, a step-response metric on a command with no net change).
    """
    if not tables:
        raise ConfigError("requirements = []: a readiness report with nothing to judge; give at least one [[requirements]] table,"
                          " or remove the key for the defaults (docs/readiness.md)")
    out, seen = [], set()
    for i, t in enumerate(tables):
        where = f"requirements[{i}]"
        name = _check_name(where, t.get("name"))
        if name in seen:
            raise ConfigError(f"{where}.name = {name!r} is used twice: give each requirement a unique name")
        seen.add(name)
        metric = t.get("metric")
        if metric is None:
            raise ConfigError(f"{where} ({name!r}): metric is missing; one of {', '.join(REQUIREMENT_METRICS)}")
        bound = t.get("bound")
        if metric == "divergence":
            if bound not in (None, 0, 0.0):
                raise ConfigError(f"{where}.bound = {bound!r}: a divergence requirement has bound 0 (no run may diverge); omit bound")
            bound = 0.0
        elif bound is None:
            unit = REQUIREMENT_METRICS[metric].unit
            raise ConfigError(f"{where} ({name!r}): bound is missing: give the limit of {metric}" + (f" in {unit}" if unit else ""))
        elif isinstance(bound, (int, float)) and not isinstance(bound, bool) and math.isfinite(bound):  # other values: fill's message
            if REQUIREMENT_METRICS[metric].sense == "max" and bound < 0:
                raise ConfigError(f"{where}.bound = {bound!r}: {metric} is never negative, so every run would violate it;"
                                  " give the largest acceptable value (>= 0)")
        cmds = t.get("commands")
        if metric in PLANT_METRICS:
            if cmds is not None:
                raise ConfigError(f"{where}.commands: {metric} is a margin of the seed's sampled plant, not of a command's run; remove commands")
        elif cmds is not None:
            if not cmds:
                raise ConfigError(f"{where}.commands = []: name at least one command ({', '.join(labels)}), or omit it for every command")
            for c in cmds:
                if c not in labels:
                    raise ConfigError(f"{where}.commands: {c!r} is not a command of this scenario{suggest(c, labels)}; its commands are {', '.join(labels)}")
            if len(set(cmds)) != len(cmds):
                raise ConfigError(f"{where}.commands = {cmds}: a command is named twice")
            cmds = tuple(cmds)
        if metric in _STEP:
            for c in cmds or labels:
                if net_change[c] == 0.0:
                    raise ConfigError(f"{where} ({name!r}): {metric} on command {c!r}, which ends where the run starts (no net change):"
                                      " it has no step response; name the step commands in commands = [...]")
                if excursion is not None and abs(net_change[c]) < MIN_NET_SHARE * excursion[c]:
                    raise ConfigError(f"{where} ({name!r}): {metric} on command {c!r}, whose net change {net_change[c]:.3g} deg is under"
                                      f" {100 * MIN_NET_SHARE:g} % of its excursion {excursion[c]:.3g} deg: it has no step response"
                                      " (the metric is relative to the net change); name the step commands in commands = [...]")
        why = t.get("why", "")
        if isinstance(why, str) and ("\n" in why or "\r" in why):
            raise ConfigError(f"{where}.why: one line of text (it is a cell of readiness.md's table); replace the line breaks with spaces")
        out.append(fill(Requirement, {**t, "name": name, "bound": float(bound), "commands": cmds, "why": t.get("why", "")}))
    return tuple(out)


def default_requirements(labels: tuple[str, ...], u_limit: float, actuator_limit: float | None) -> tuple[Requirement, ...]:
    """What a scenario without ``[[requirements]]`` is judged against (module docstring)."""
    lim, what = (actuator_limit, "its actuator limit") if actuator_limit is not None else (u_limit, "the scenario's u_limit")
    return (
        Requirement("no divergence", "divergence", 0.0, None, 1.0, "a run that leaves the flight envelope (|alpha| > div_limit) is a loss"),
        Requirement("elevator reserve", "peak_u", 0.9 * lim, None, 1.0, f"90 % of {what} ({lim:g} deg): a 10 % reserve for trim and other axes"),
        Requirement("disk gain margin", "disk_gain_db", 6.0, None, 1.0, "MIL-F-9490D's 6 dB, in its disk form (also >= 36.9 deg of phase)"),
    )


def disk_metrics(alpha: np.ndarray) -> dict[str, np.ndarray]:
    """The margins of :data:`PLANT_METRICS` from the balanced disk margin ``alpha``: its gain range
    ``20 log10((1 + a/2) / (1 - a/2))`` dB both ways (inf from ``a >= 2``) and phase ``2 atan(a/2)``."""
    a = np.asarray(alpha, float)
    with np.errstate(divide="ignore"):
        gain = np.where(a >= 2.0, np.inf, 20.0 * np.log10((1.0 + a / 2.0) / np.maximum(1.0 - a / 2.0, 1e-300)))
    return {"disk_alpha": a, "disk_gain_db": gain, "disk_phase_deg": np.degrees(2.0 * np.arctan(a / 2.0))}


def values(req: Requirement, per_seed: dict, diverged: np.ndarray, plant: dict | None, labels: tuple[str, ...]) -> np.ndarray:
    """The requirement's metric per seed and command it applies to (n, C_r); margins (n, 1)."""
    src = req.spec.source
    if req.metric in PLANT_METRICS:
        if plant is None:
            raise ConfigError(f"requirement {req.name!r}: {req.metric} needs the sampled plants' margins")
        return np.asarray(plant[src], float)[:, None]
    cols = [labels.index(c) for c in (req.commands or labels)]
    v = np.asarray(diverged, float) if src == "diverged" else np.asarray(per_seed[src], float)
    return v[:, cols]


def exceedance(req: Requirement, per_seed: dict, diverged: np.ndarray, plant: dict | None, labels: tuple[str, ...], *,
               horizon: float | None = None) -> np.ndarray:
    """How far each seed is past the bound, relative to it: ``(value - bound) / scale`` for an upper
    limit, ``(bound - value) / scale`` for a lower one, the worst of the requirement's commands
    (``scale = max(|bound|, 1)``); ``+inf`` where a run diverged or the value is NaN. For a settling
    time with the run's ``horizon`` [s] given, a run that has not settled by its end (its settling
    time is then the horizon, which a bound at or past it would otherwise pass) violates whatever
    the bound (its exceedance at least the smallest positive number). A seed violates the
    requirement where this is ``> 0`` (shape (n,))."""
    v = values(req, per_seed, diverged, plant, labels)
    scale = max(abs(req.bound), 1.0)
    ex = (v - req.bound) / scale if req.spec.sense == "max" else (req.bound - v) / scale
    ex = np.where(np.isnan(ex), np.inf, ex)
    if req.metric == "settling_time" and horizon is not None:
        ex = np.where(v >= horizon * (1 - 1e-9), np.maximum(ex, np.finfo(float).tiny), ex)  # out of the band at the last sample
    if req.metric not in PLANT_METRICS:
        cols = [labels.index(c) for c in (req.commands or labels)]
        ex = np.where(np.asarray(diverged, bool)[:, cols], np.inf, ex)
    return np.max(ex, axis=1)
