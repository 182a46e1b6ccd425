"""The ``gains.json`` format, read and written in one place (docs/design.md's keys).

A gains.json of ``jdsmc tune`` records where its parameters come from and what they were tuned
with: ``scenario``, ``plant`` (its kind), ``law``, ``tuned`` (every free parameter), ``controller``
(the law's options: observer input, integral), and from an envelope tune its ``schedule``;
everything after those (the paper's and the baselines' gains, the budget, the report) is the
writer's. :func:`gains_header` writes the common part for both tunes, :func:`read_gains` reads any
(``--from``), checking every value against the law and the scenario.
"""

from __future__ import annotations

import json
from pathlib import Path

from jdsmc import laws
from jdsmc.common._errors import ConfigError
from jdsmc.laws import OPTIONS, Law
from jdsmc.sim._schedule import schedule_from_json

__all__ = ["gains_header", "read_gains"]


def gains_header(scn, law: Law, params) -> dict:
    """The keys every gains.json starts with: ``scenario``, ``plant``, ``law``, ``tuned``, ``controller``;
    for a scenario loaded from a file also ``scenario_file`` (its absolute path) and ``scenario_sha256``
    (its content's hash), which find it again."""
    found = {"scenario_file": scn.file, "scenario_sha256": scn.file_sha256} if getattr(scn, "file", None) else {}
    return {"scenario": scn.name, **found, "plant": type(scn.plant).kind, "law": law.name, "tuned": law.as_dict(params),
            "controller": law.options()}  # what the parameters were tuned with


def read_gains(path, scn, *, law_given: bool = False):
    """``(law, params, schedule or None)`` from a ``gains.json`` of ``jdsmc tune``: its law, its
    ``tuned`` parameters and, from an envelope tune, its ``schedule`` (:mod:`jdsmc.sim`). A
    file of another law than the scenario's replaces the law (with the scenario's switching),
    unless the law was given on the command line (``law_given``): then it is an error."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        name, values = data["law"], data["tuned"]
    except FileNotFoundError:
        raise ConfigError(f"--from {path}: no such file; give the gains.json of a jdsmc tune run") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as err:
        raise ConfigError(f"--from {path}: not a gains.json of jdsmc tune ({type(err).__name__}: {err}); it needs 'law' and 'tuned'") from None
    if not isinstance(name, str):
        raise ConfigError(f"--from {path}: 'law' = {name!r} must be a law's name, one of {', '.join(laws.names())}")
    if name != scn.law.name and law_given:
        raise ConfigError(f"--from {path}: its gains are for law {name!r}, not {scn.law.name!r}; drop --law or give a file tuned for {scn.law.name}")
    try:
        law = scn.law if name == scn.law.name else laws.get(name).replace(switching=scn.law.switching, width=scn.law.width)
    except ConfigError as err:
        raise ConfigError(f"--from {path}: {err}") from None
    law = _file_options(path, data, law)
    if not isinstance(values, dict):
        raise ConfigError(f"--from {path}: 'tuned' must be a table of parameters of law {name}")
    law.check_table(values, f"--from {path}: 'tuned'")
    for k, pinned in law.fixed:
        v = values.get(k, pinned)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or float(v) != float(pinned):
            raise ConfigError(f"--from {path}: {k} = {v!r}, but law {name} pins {k} = {pinned:g}; fix the file or use law 'improved'")
    params = law.params(**{k: v for k, v in values.items() if k in law.free_names})
    law.check(params, scn.model())
    sched = schedule_from_json(data["schedule"], law, scn.T, where=f"--from {path}: schedule") if "schedule" in data else None
    made_on = data.get("scenario")
    if isinstance(made_on, str) and made_on != scn.name:  # gains.json records where they were tuned
        kind = data.get("plant")
        other = isinstance(kind, str) and kind != type(scn.plant).kind
        print(f"note: --from {path}: these gains were tuned on scenario {made_on[:80]!r}, here they fly {scn.name!r}"
              + (f" (tuned on plant kind {kind[:40]!r}, this is {type(scn.plant).kind!r})" if other else ""))
    return law, params, sched


def _file_options(path, data: dict, law):
    """The law's static options a gains.json recorded (``controller``: ``observer_input``,
    ``integral``): the file's parameters were tuned with them, so they are run with them."""
    opts = data.get("controller", {})
    if not isinstance(opts, dict):
        raise ConfigError(f"--from {path}: 'controller' must be a table of the law's options ({', '.join(OPTIONS)})")
    changes = {}
    for k, allowed in OPTIONS.items():
        if k in opts:
            if opts[k] not in allowed:
                raise ConfigError(f"--from {path}: controller.{k} = {opts[k]!r}: must be one of {', '.join(allowed)}")
            if k in law.options():
                changes[k] = opts[k]
            elif opts[k] != allowed[0]:  # files before 2026-12-25 wrote every option for every law, the default where it had none
                raise ConfigError(f"--from {path}: controller.{k} = {opts[k]!r}, but law {law.name} has no {k} option; drop it")
    return law.replace(**changes) if changes else law
