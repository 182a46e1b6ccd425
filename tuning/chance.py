r"""The tuner's chance term: a smoothed probability of violating the scenario's requirements
(docs/readiness.md; Wang & Stengel searched such costs with a genetic algorithm, here they are
descended).

For requirement ``r`` (an upper limit ``m <= b``, or a lower one, sign ``sigma = -1``) on seed ``i``:

.. math::

    v_{r,i} = \max_{c \in C_r} \mathrm{sigmoid}\!\left(\sigma_r \frac{m_{r,i,c} - b_r}{w_r}\right),
    \qquad w_r = \mathrm{chance\_width} \cdot \max(|b_r|, 1),

1 where the run diverged; a seed's term is ``sum_r weight_r v_r``, added to its cost with the weight
``[tuning] w_chance`` and aggregated over seeds with the rest (the mean: the smoothed probability
itself, summed over requirements). As ``chance_width -> 0`` the sigmoid becomes the indicator of a
violation and the mean becomes the violation rate the readiness report counts.

Only requirements whose metric is differentiable in the gains almost everywhere enter (overshoot,
steady rms error, peak ``|u|``, peak rate, ``TV(u)/s``); settling time (a step function of the
gains), divergence and the sampled plants' margins do not, which :func:`chance_of` says.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from jdsmc.common import ConfigError
from jdsmc.config import Requirement, TuningSpec
from tuning.terms import CostTerm, Rollouts

__all__ = ["Chance", "ChanceTerm", "chance_of", "seed_chance"]


@functools.partial(jax.tree_util.register_dataclass, data_fields=["bound", "weight", "width"], meta_fields=["metrics", "senses", "commands", "names"])
@dataclasses.dataclass(frozen=True)
class Chance:
    """The requirements of the chance term as arrays (R,): bounds, weights, widths (traced); which
    metric, sense (+1 upper limit, -1 lower) and command indices each reads (static)."""

    bound: jax.Array
    weight: jax.Array
    width: jax.Array
    metrics: tuple[str, ...]
    senses: tuple[int, ...]
    commands: tuple[tuple[int, ...], ...]
    names: tuple[str, ...]


def chance_of(requirements: tuple[Requirement, ...], labels: tuple[str, ...], spec: TuningSpec) -> Chance:
    """The scenario's requirements that can enter the chance term (module docstring).

    Args:
        requirements: the scenario's ``[[requirements]]``.
        labels: its commands' labels (a requirement's ``commands`` name them).
        spec: its ``[tuning]`` (``w_chance``, ``chance_width``).

    Raises:
        ConfigError: no requirement of the scenario can (``[tuning] w_chance`` would weigh nothing).
    """
    usable = [r for r in requirements if r.spec.smooth and r.weight > 0]
    if not usable:
        names = ", ".join(f"{r.name} ({r.metric})" for r in requirements)
        raise ConfigError(f"tuning.w_chance = {spec.w_chance:g}: none of the scenario's requirements ({names}) can enter the chance term;"
                          " it takes overshoot, steady_rms_error, peak_u, peak_rate and tv_u_per_s with weight > 0 ([[requirements]])")
    f = lambda v: jnp.asarray(v, jnp.result_type(float))  # noqa: E731
    return Chance(
        bound=f([r.bound for r in usable]),
        weight=f([r.weight for r in usable]),
        width=f([spec.chance_width * max(abs(r.bound), 1.0) for r in usable]),
        metrics=tuple(r.spec.source for r in usable),
        senses=tuple(1 if r.spec.sense == "max" else -1 for r in usable),
        commands=tuple(tuple(labels.index(c) for c in (r.commands or labels)) for r in usable),
        names=tuple(r.name for r in usable),
    )


def seed_chance(metrics: dict, diverged: jax.Array, chance: Chance) -> tuple[jax.Array, jax.Array]:
    """The chance term of each seed (B,) from the in-scan metrics ``{name: (B, C)}`` and divergence
    flags (B, C), and each requirement's smoothed violation (B, R)."""
    cols = []
    for j, (m, sense, cmds) in enumerate(zip(chance.metrics, chance.senses, chance.commands, strict=True)):
        idx = jnp.asarray(cmds)
        z = sense * (metrics[m][:, idx] - chance.bound[j]) / chance.width[j]
        v = jnp.where(diverged[:, idx], 1.0, jax.nn.sigmoid(jnp.where(diverged[:, idx], 0.0, z)))
        cols.append(jnp.max(v, axis=-1))
    v = jnp.stack(cols, axis=-1)
    return v @ chance.weight, v


@functools.partial(jax.tree_util.register_dataclass, data_fields=["weight", "chance"], meta_fields=[])
@dataclasses.dataclass(frozen=True)
class ChanceTerm(CostTerm):
    """The chance term as a :class:`tuning.CostTerm`: ``weight`` (``[tuning] w_chance``) times each
    seed's smoothed violations of ``chance``'s requirements."""

    name = "chance"
    needs_metrics = True
    weight: jax.Array
    chance: Chance

    def __call__(self, batch: Rollouts) -> jax.Array:
        return self.weight * seed_chance(batch.metrics, batch.sums.diverged, self.chance)[0]
