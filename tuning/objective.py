r"""The tuning cost (SPEC §9): pure, jittable, aggregated over seeds by mean or CVaR.

Per run (one seed, one command of amplitude ``A``, horizon ``H = N T``, elevator limit ``L``):

.. math::

    J = w_{track} \frac{\mathrm{ISE}}{A^2 H} \;(\text{or } w_{track}\frac{\mathrm{IAE}}{A H})
      + w_{chat} \frac{\mathrm{TV}(u)/H}{\mathrm{chat\_ref}}
      + w_{effort} \frac{\sum u^2 T}{L^2 H}
      + w_{limit} \,\mathrm{mean}_k \frac{\max(|u_k| - L, 0)^2}{L^2}

so a tracking error as large as the command over the whole horizon costs ``w_track``, and a
total variation of ``chat_ref`` deg/s (default 100) costs ``w_chat``. A diverged run costs
:data:`DIVERGED_COST` (bounded, with zero gradient: the simulator freezes the state at divergence,
so the discarded branch is finite and ``where`` cannot leak NaN into the gradient). A seed's cost
is the mean over the scenario's commands; the batch cost is the mean or the CVaR_alpha (mean of
the worst ``1 - alpha`` fraction) over seeds.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.control import Gains
from jdsmc.metrics import cvar, tail_count
from jdsmc.montecarlo import World, rollout_seed_sums, seed_keys, world
from jdsmc.scenario import Scenario, TuningSpec
from jdsmc.sharding import per_device, seed_mesh

__all__ = [
    "CostConfig",
    "cost_config",
    "seed_costs",
    "aggregate",
    "aggregate_np",
    "cvar_count",
    "batch_cost",
    "evaluate_cost",
    "DIVERGED_COST",
]

DIVERGED_COST = 100.0


class CostConfig(NamedTuple):
    """Traced numbers of the cost (changing them never recompiles)."""

    amplitude: jax.Array  # (C,) command amplitudes, deg
    u_limit: jax.Array
    w_track: jax.Array
    w_chat: jax.Array
    w_effort: jax.Array
    w_limit: jax.Array
    chat_ref: jax.Array


def cost_config(scn: Scenario) -> CostConfig:
    t: TuningSpec = scn.tuning
    f = lambda v: jnp.asarray(v, dtype=jnp.result_type(float))  # noqa: E731
    amps = [abs(c.amplitude) if c.amplitude != 0 else 1.0 for c in scn.commands]
    return CostConfig(
        amplitude=f(amps),
        u_limit=f(scn.u_limit),
        w_track=f(t.w_track),
        w_chat=f(t.w_chat),
        w_effort=f(t.w_effort),
        w_limit=f(t.w_limit),
        chat_ref=f(t.chat_ref),
    )


def seed_costs(
    w: World, cfg: CostConfig, gains: Gains, keys: jax.Array, width, *, switching: str, uncertain: bool, tracking: str
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Cost per seed, shape (B,), and the mean cost terms (for logging)."""
    # remat: a reverse-mode gradient stores one carry per block, not every step's residuals (it
    # is also faster here: less memory traffic); the primal and forward mode are unaffected.
    def sums(keys, w, gains, width):
        run = lambda k: rollout_seed_sums(w, gains, k, width, cfg.u_limit, switching=switching, uncertain=uncertain, remat=True)  # noqa: E731
        return jax.vmap(run)(keys)

    acc = per_device(sums, seed_mesh())(keys, w, gains, width)  # each (B, C)
    H = acc.steps * w.model.T
    A = cfg.amplitude[None, :]  # (1, C) against sums of shape (B, C)
    L = cfg.u_limit
    trk = acc.ise / (A**2 * H) if tracking == "ise" else acc.iae / (A * H)
    chat = acc.tv_u / H / cfg.chat_ref
    effort = acc.effort / (L**2 * H)
    limit = acc.over2 / acc.steps / L**2
    run = cfg.w_track * trk + cfg.w_chat * chat + cfg.w_effort * effort + cfg.w_limit * limit
    div = acc.diverged
    run = jnp.where(div, DIVERGED_COST, run)
    terms = {
        "tracking": jnp.mean(jnp.where(div, 0.0, trk)),
        "chattering": jnp.mean(jnp.where(div, 0.0, chat)),
        "effort": jnp.mean(jnp.where(div, 0.0, effort)),
        "limit": jnp.mean(jnp.where(div, 0.0, limit)),
        "diverged": jnp.sum(div),
    }
    return jnp.mean(run, axis=-1), terms


#: Number of tail seeds of CVaR_alpha over ``B`` seeds (the same rule as the batch statistics).
cvar_count = tail_count


def aggregate(per_seed: jax.Array, how: str, tail: int | None = None) -> jax.Array:
    """``mean`` over seeds, or ``cvar``: the mean of the ``tail`` worst seeds (a static count,
    from :func:`cvar_count`, since it fixes a shape)."""
    if how == "mean":
        return jnp.mean(per_seed)
    return jnp.mean(jax.lax.top_k(per_seed, tail)[0])


@functools.partial(jax.jit, static_argnames=("switching", "uncertain", "tracking", "how", "tail"))
def batch_cost(
    w: World, cfg: CostConfig, gains: Gains, key, seeds, width, *, switching, uncertain, tracking, how, tail
):
    """Aggregated cost of ``gains`` over the seed indices ``seeds`` (B,), plus per-seed costs."""
    per_seed, terms = seed_costs(
        w, cfg, gains, seed_keys(key, seeds), width, switching=switching, uncertain=uncertain, tracking=tracking
    )
    return aggregate(per_seed, how, tail), (per_seed, terms)


def evaluate_cost(scn: Scenario, gains: Gains, key, seeds: np.ndarray, *, switching: str, width, chunk: int = 256):
    """Per-seed costs of ``gains`` on any number of seeds (chunked), and the aggregated cost."""
    w, cfg = world(scn), cost_config(scn)
    t = scn.tuning
    out = []
    for lo in range(0, len(seeds), chunk):
        idx = np.asarray(seeds[lo : lo + chunk])
        n = idx.size
        pad = np.concatenate([idx, np.full(min(chunk, len(seeds)) - n, idx[0])]).astype(np.uint32)
        _, (per_seed, _) = batch_cost(
            w, cfg, gains, key, jnp.asarray(pad), jnp.asarray(width, w.r.dtype),
            switching=switching, uncertain=scn.has_uncertainty, tracking=t.tracking, how="mean", tail=None,
        )
        out.append(np.asarray(per_seed)[:n])
    per_seed = np.concatenate(out)
    return aggregate_np(per_seed, t.aggregate, t.cvar_alpha), per_seed


def aggregate_np(per_seed: np.ndarray, how: str, alpha: float) -> float:
    """:func:`aggregate` for concrete per-seed costs (NumPy)."""
    return float(np.mean(per_seed)) if how == "mean" else cvar(per_seed, alpha)
