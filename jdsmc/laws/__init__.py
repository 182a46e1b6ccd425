"""Control laws (docs/model.md §10): the interface, the built-in laws, and a registry by name.

    law = jdsmc.laws.get("improved")   # traditional, power_rate, super_twisting, pid: jdsmc.laws.names()
    p   = law.params(c1=5., c2=1., q=2., eps=1., g=0.95)
    traj = jdsmc.simulate(dp, p, r=r, rd=rd, law=law.replace(switching="tanh", width=0.05))

A user's law is a :class:`Law` built from a parameter type (:func:`make_params_type` over a
tuple of :class:`Param`) and three pure functions; :func:`register` makes it available by name to
scenarios and the CLI. Everything downstream (simulate, Monte Carlo, metrics, the tuner, baselines,
reports) takes any law.
"""

from __future__ import annotations

from jdsmc.common._errors import ConfigError
from jdsmc.common._registry import Registry
from jdsmc.laws._base import (
    INTEGRAL_MODES,
    OBSERVER_INPUTS,
    OPTIONS,
    SWITCHING,
    Candidate,
    Law,
    LawInput,
    Signals,
    split_candidate,
    switch,
)
from jdsmc.laws._params import FLOOR, Param, make_params_type
from jdsmc.laws._pid import PID, PidParams
from jdsmc.laws._smc import (
    IMPROVED,
    PAPER_IMPROVED,
    PAPER_TRADITIONAL,
    POWER_RATE_LAW,
    SUPER_TWISTING_LAW,
    TRADITIONAL,
    Gains,
    PowerRateParams,
    SuperTwistingParams,
    check_feasible,
    smc_law,
)

__all__ = [
    "Candidate",
    "Law",
    "LawInput",
    "Param",
    "Signals",
    "make_params_type",
    "split_candidate",
    "switch",
    "LAWS",
    "get",
    "names",
    "register",
    "SWITCHING",
    "OBSERVER_INPUTS",
    "INTEGRAL_MODES",
    "OPTIONS",
    "carry_over",
    "FLOOR",
    "IMPROVED",
    "TRADITIONAL",
    "Gains",
    "PowerRateParams",
    "SuperTwistingParams",
    "PidParams",
    "POWER_RATE_LAW",
    "SUPER_TWISTING_LAW",
    "PID",
    "smc_law",
    "PAPER_IMPROVED",
    "PAPER_TRADITIONAL",
    "check_feasible",
]

def _check(law) -> None:
    if not isinstance(law, Law):
        raise ConfigError(f"register: {law!r} is not a jdsmc.laws.Law")


#: Every law by name (the same registry type as the plant kinds').
LAWS: Registry[Law] = Registry("law", "jdsmc.laws", lambda law: law.name, _check)


def register(law: Law, *, replace: bool = False) -> Law:
    """Make ``law`` available to :func:`get`, scenarios (``law = "name"``) and the CLI (``--law``).

    Args:
        law: the law.
        replace: allow it to take the place of another law of the same name.

    Returns:
        ``law``.
    """
    return LAWS.register(law, replace=replace)


def get(name: str) -> Law:
    """The registered law called ``name``, with its default settings (``sign`` switching); plugins are
    loaded on a miss.

    Args:
        name: the law's name.

    Returns:
        The :class:`Law`.
    """
    return LAWS.get(name)


def names() -> tuple[str, ...]:
    """Every registered law's name, plugins included.

    Returns:
        The names.
    """
    return LAWS.names()


def carry_over(old: Law, new: Law) -> Law:
    """``new`` as it replaces ``old`` in a scenario (``--law``, a comparison's row): ``old``'s
    switching and width carry over, and of its options (:data:`OPTIONS`) those it set differently
    from its registered law's defaults and that ``new`` has; otherwise ``new`` keeps its own (PID
    integrates conditionally unless told otherwise, and has no observer to take ``observer_input``).

    Args:
        old: the law being replaced (its settings).
        new: the law that replaces it.

    Returns:
        ``new`` with ``old``'s settings, as above.
    """
    default = LAWS.registered().get(old.name, old).options()
    options = {k: v for k, v in old.options().items() if v != default.get(k) and k in new.options()}
    return new.replace(switching=old.switching, width=old.width, **options)


register(IMPROVED)
register(TRADITIONAL)
register(POWER_RATE_LAW)
register(SUPER_TWISTING_LAW)
register(PID)
