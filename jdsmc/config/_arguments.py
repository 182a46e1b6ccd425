"""The argument checks of the public entry points, before anything runs: one PRNG key (not a
scenario, a batch or a number), a :class:`~jdsmc.Scenario`, a count, and the law's own parameters
(or a :class:`~jdsmc.laws.Candidate`, or a schedule where one is taken). Each failure is one
:class:`~jdsmc.common.ConfigError` whose message starts with the calling function's name."""

from __future__ import annotations

import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.config._scenario import Scenario
from jdsmc.laws import Law, split_candidate
from jdsmc.sim._schedule import GainSchedule

__all__ = ["check_key", "check_count", "law_and_params"]

_NO_SCENARIO = object()


def check_key(key, what: str, scn=_NO_SCENARIO) -> None:
    """The argument check of every public entry point that samples, before anything runs: ``key``
    must be one PRNG key (``jax.random.key(seed)``, or ``scenario.key()``) and, where given, ``scn``
    a :class:`~jdsmc.Scenario`. Arguments in the wrong order, a batch of keys or another type are
    one :class:`ConfigError` that says the call's form.

    Raises:
        ConfigError: naming the argument and the fix.
    """
    form = f"{what}(key, scn, ...)"
    if isinstance(key, Scenario):
        raise ConfigError(f"{what}: the first argument is a Scenario: the PRNG key comes first, {form} with key = scn.key()")
    typed = hasattr(key, "dtype") and jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key)
    raw = hasattr(key, "dtype") and key.dtype == jnp.uint32 and key.shape[-1:] == (2,)
    if not (typed or raw):
        shown = type(key).__name__ if not isinstance(key, (int, float, str)) else repr(key)[:60]
        raise ConfigError(f"{what}: key = {shown}: must be a PRNG key, e.g. jax.random.key(0) or scenario.key()")
    if (typed and key.shape != ()) or (raw and key.shape != (2,)):
        shape = key.shape if typed else key.shape[:-1]
        raise ConfigError(f"{what}: key is a batch of keys {tuple(shape)}: give one key; each seed's key derives from it"
                          " (fold_in), so results do not depend on the batch")
    if isinstance(scn, (str, os.PathLike)):
        raise ConfigError(f"{what}: scn = {str(scn)!r} is a name: load it first, jdsmc.load_scenario({str(scn)!r}), then {form}")
    if scn is not _NO_SCENARIO and not isinstance(scn, Scenario):
        raise ConfigError(f"{what}: scn is a {type(scn).__name__}: must be a jdsmc.Scenario (jdsmc.load_scenario(name)), {form}")


def check_count(v, name: str, what: str, *, minimum: int = 1) -> int:
    """``v`` as an ``int >= minimum`` (a budget, a seed count), else one :class:`ConfigError` naming it."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        shown = type(v).__name__ if not isinstance(v, (int, float, str)) else repr(v)[:60]
        raise ConfigError(f"{what}: {name} = {shown}: must be an integer >= {minimum}")
    return int(v)


def law_and_params(scenario: Scenario, law: Law | None, params, what: str = "monte_carlo", *, schedules: bool = False):
    """The scenario's law and parameters, or the given ones, checked as the arguments of ``what``
    and in :meth:`Law.runtime` form; with ``schedules``, a :class:`GainSchedule` is taken as it is."""
    if not isinstance(scenario, Scenario):
        hint = f": load it first, jdsmc.load_scenario({scenario!r})" if isinstance(scenario, (str, Path)) else ""
        raise ConfigError(f"{what}: scenario is a {type(scenario).__name__}, not a jdsmc.Scenario{hint}")
    law, params = split_candidate(law, params, what)
    law = scenario.law if law is None else law
    if not isinstance(law, Law):
        raise ConfigError(f"{what}: law = {law!r}: must be a jdsmc.laws.Law, e.g. jdsmc.laws.get('pid')")
    params = scenario.params if params is None else params
    if schedules and isinstance(params, GainSchedule):
        return law, params
    if not isinstance(params, law.params_type):
        raise ConfigError(f"{what}: params is a {type(params).__name__}, not law {law.name}'s parameters"
                          f" ({law.params_type.__name__}); build them with law.params(...), names {', '.join(law.param_names)}")
    law.check(params, scenario.model())
    return law.runtime(params)
