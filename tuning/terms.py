"""Cost terms as values: a user's own term of the tuning cost, from outside the package.

The built-in cost (:mod:`tuning.objective`: tracking, chattering, effort, limit) is computed from
each run's running sums. A :class:`CostTerm` adds a per-seed value to it, computed from the batch
of rollouts the tuner already has (:class:`Rollouts`: the running sums, and, when a term asks for
them, docs/model.md §7's metrics folded in the same scan). Terms travel with the scenario
(``scn.tuning.terms``, set by :func:`with_terms` or ``tune(..., terms=...)``), so everything that
scores the tuning cost scores them too: the tuner, the held-out report, Pareto, compare and the
restarts' screening. The chance of failure (:class:`tuning.chance.ChanceTerm`) is one.

A term is a frozen dataclass registered as a pytree (its weights are traced leaves: changing them
never recompiles), like optax's hyper-parameters closed over a pure function::

    @functools.partial(jax.tree_util.register_dataclass, data_fields=["weight"], meta_fields=[])
    @dataclasses.dataclass(frozen=True)
    class PeakElevator(tuning.CostTerm):
        name = "peak_u"
        needs_metrics = True
        weight: float

        def __call__(self, batch):
            return self.weight * jnp.mean(batch.metrics["max_u"] ** 2, axis=-1) / batch.exp.u_limit**2

The minimax tuner (``[tuning] aggregate = "worst"``) scores the built-in cost only and refuses terms.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, NamedTuple

import jax
import numpy as np

from jdsmc.common import ConfigError

__all__ = ["CostTerm", "Rollouts", "with_terms", "check_terms", "term_signature"]


class Rollouts(NamedTuple):
    """What a term sees of one batch: ``sums`` (:class:`jdsmc.sim.RunningSums`, each (B, C):
    seeds, commands), ``metrics`` (``{name: (B, C)}`` of :data:`jdsmc.sim.METRICS` when any term
    ``needs_metrics``, else ``None``), and ``exp`` (the :class:`jdsmc.analysis.Experiment`)."""

    sums: Any
    metrics: dict | None
    exp: Any


class CostTerm:
    """A term of the tuning cost (module docstring). Subclasses set ``name`` (the key of its mean
    in the tuner's history) and ``needs_metrics``, and implement ``__call__(batch) -> (B,)``: the
    value per seed, added to the seed's cost before the aggregation over seeds (mean or CVaR)."""

    name: ClassVar[str] = "term"
    needs_metrics: ClassVar[bool] = False

    def __call__(self, batch: Rollouts) -> jax.Array:
        raise NotImplementedError(f"{type(self).__name__}: a cost term implements __call__(batch) -> per-seed values (B,)")


def check_terms(terms, where: str = "terms") -> tuple[CostTerm, ...]:
    """``terms`` as a tuple of :class:`CostTerm` values with distinct names, or one ConfigError."""
    terms = (terms,) if isinstance(terms, CostTerm) else tuple(terms)
    for t in terms:
        if not isinstance(t, CostTerm):
            raise ConfigError(f"{where}: {t!r} is a {type(t).__name__}, not a tuning.CostTerm (subclass it; tuning/terms.py shows how)")
        try:
            jax.tree.leaves(t)
        except Exception as err:  # noqa: BLE001 - any failure to flatten is the same user error
            raise ConfigError(f"{where}: {type(t).__name__} is not a pytree ({err}); register it with jax.tree_util.register_dataclass") from None
    names = [t.name for t in terms]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{where}: two terms are named {dup[0]!r}; give each CostTerm subclass its own name")
    builtin = {"tracking", "chattering", "effort", "limit", "diverged", "margin", "cost"}
    clash = [n for n in names if n in builtin]
    if clash:
        raise ConfigError(f"{where}: a term named {clash[0]!r} would hide the built-in one in the history; choose another name")
    return terms


def with_terms(scn, *terms):
    """``scn`` whose tuning cost includes ``terms`` besides its own (:class:`CostTerm` values).

    Args:
        scn: the scenario.
        *terms: cost terms.

    Returns:
        The scenario with ``scn.tuning.terms`` extended.

    Raises:
        ConfigError: a value that is not a term, or two terms of one name.
    """
    t = scn.tuning
    return scn.replace(tuning=dataclasses.replace(t, terms=check_terms(tuple(t.terms) + tuple(terms), "with_terms")))


def term_signature(term: CostTerm) -> dict:
    """A term as a checkpoint records it: its class and its leaves' values (a resume with other
    terms or weights is refused)."""
    return {"class": f"{type(term).__module__}.{type(term).__qualname__}",
            "leaves": [np.asarray(v).tolist() for v in jax.tree.leaves(term)]}
