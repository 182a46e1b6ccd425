"""What the command line changes in a scenario: ``--law``, ``--switching``, ``--width``,
``--observer-input``, ``--params``/``--gains`` (checked in the working precision) and ``--from``
(a gains.json, :mod:`jdsmc.config`)."""

from __future__ import annotations

from jdsmc.common._errors import ConfigError, suggest

__all__ = ["parse_params", "scenario_from_args", "schedule_from_args", "params_from_file"]


def _check_in_working_precision(flag: str, name: str, text: str, v: float, law) -> None:
    """One validation, in the precision the runs use: a value that is feasible as typed but not once
    rounded to it (``c1=1e-50`` is 0 in float32, ``g=1.99999999999`` is 2) is refused, saying so."""
    import jax.numpy as jnp
    import numpy as np

    dtype = jnp.result_type(float)
    rounded = float(np.asarray(v, dtype))
    if rounded == v:
        return
    spec = next(p for p in law.specs if p.name == name)
    why = spec.check(rounded)
    if why is not None and spec.check(v) is None:
        raise ConfigError(f"{flag} {name}={text}: is {rounded!r} in {np.dtype(dtype).name} (the precision of every run): {why}")


def parse_params(text: str | None, law, base, *, flag: str = "--params"):
    """``"c1=5,c2=1"`` (any subset, each name once, overriding ``base``), or a preset name:
    ``paper`` / ``improved`` (the paper's Fig. 7 gains) or ``traditional`` (Fig. 6)."""
    from jdsmc.laws import PAPER_IMPROVED, PAPER_TRADITIONAL

    if text is None:
        return base
    presets = {"paper": PAPER_IMPROVED, "improved": PAPER_IMPROVED, "traditional": PAPER_TRADITIONAL}
    if text.strip() in presets:
        preset = presets[text.strip()]
        if law.params_type is not type(preset):
            raise ConfigError(f"{flag} {text}: a preset of the SMC laws; law {law.name} takes {', '.join(law.param_names)}")
        return law.params(**{k: v for k, v in preset.as_dict().items() if k in law.free_names})
    items = [p.strip() for p in text.split(",") if p.strip()]
    if not items:
        raise ConfigError(f"{flag} is empty: give name=value pairs, e.g. {', '.join(f'{n}=...' for n in law.free_names[:2])}")
    values = law.as_dict(base)
    noun = "gain" if law.params_type.__name__ == "Gains" else "parameter"
    given = set()
    for item in items:
        name, sep, val = item.partition("=")
        name = name.strip()
        if not sep:
            raise ConfigError(f"{flag} item {item!r}: write name=value, e.g. {law.free_names[0]}=1.0")
        if name not in law.param_names:
            raise ConfigError(
                f"{flag}: unknown {noun} {name!r} of law {law.name}{suggest(name, law.param_names)};"
                f" its {noun}s are {', '.join(law.param_names)}"
            )
        if name in given:
            raise ConfigError(f"{flag}: {name} is given twice; give each parameter once")
        given.add(name)
        try:
            values[name] = float(val)
        except ValueError:
            raise ConfigError(f"{flag} {name}={val!r}: not a number") from None
        _check_in_working_precision(flag, name, val, values[name], law)
    pinned = dict(law.fixed)
    return law.params(**{k: v for k, v in values.items() if k not in pinned or k in given})


def scenario_from_args(args):
    """The scenario with the command line's law, switching and observer options, and its parameters."""
    import dataclasses
    import math

    from jdsmc import laws
    from jdsmc.config._load import load_scenario

    scn = load_scenario(args.scenario)
    law = scn.law
    if getattr(args, "law", None):
        law = laws.carry_over(law, laws.get(args.law))
    changes = {}
    if getattr(args, "switching", None):
        changes["switching"] = args.switching
    if getattr(args, "width", None) is not None:
        if not (math.isfinite(args.width) and args.width > 0):
            raise ConfigError(f"--width {args.width}: must be finite and > 0")
        changes["width"] = args.width
    if getattr(args, "observer_input", None):
        if "observer_input" not in law.options():
            raise ConfigError(f"--observer-input {args.observer_input}: law {law.name} has no disturbance observer; drop the option"
                              " (it applies to the SMC laws)")
        changes["observer_input"] = args.observer_input
    law = law.replace(**changes) if changes else law
    base = scn.params
    if law.params_type is not type(base):
        base = law.params()
    elif law.fixed:
        base = law.params(**{k: v for k, v in law.as_dict(base).items() if k in law.free_names})
    if getattr(args, "from_file", None):
        if getattr(args, "params", None):
            raise ConfigError("--from and --params both give the parameters; give one")
        law, params, sched = params_from_file(args.from_file, dataclasses.replace(scn, law=law), law_given=bool(getattr(args, "law", None)))
        if sched is not None:
            params = _read_at_design_point(args, scn, law, sched)
    else:
        params = parse_params(getattr(args, "params", None), law, base)
    law.check(params, scn.model())
    return dataclasses.replace(scn, law=law, params=params)


def _read_at_design_point(args, scn, law, sched):
    """A schedule of ``--from`` read where the scenario flies: a schedule in ``Q`` at its own ``Q``;
    one in alpha at the design point's alpha* (said, and where the whole schedule flies)."""
    from jdsmc.sim._schedule import LOG_Q, schedule_at, schedule_params

    if sched.variable == LOG_Q:
        return law.params(**law.as_dict(schedule_params(law, sched, scn.plant.Q, scn.T)))  # read at the scenario's own Q
    if getattr(args, "command", None) != "montecarlo":
        print(f"note: --from {args.from_file}: its gain schedule in {sched.variable} is read at the design point's alpha* here; jdsmc montecarlo"
              " flies the whole schedule")
    return law.params(**law.as_dict(schedule_at(law, sched, 0.0, scn.T)))


def params_from_file(path, scn, *, law_given: bool = False):
    """``--from``: :func:`jdsmc.config.read_gains` (the law, parameters and schedule of a gains.json)."""
    from jdsmc.config._gains import read_gains

    return read_gains(path, scn, law_given=law_given)


def schedule_from_args(args, scn):
    """The gain schedule of ``--from``'s gains.json, or ``None`` (no ``--from``, or fixed gains)."""
    if not getattr(args, "from_file", None):
        return None
    return params_from_file(args.from_file, scn, law_given=True)[2]
