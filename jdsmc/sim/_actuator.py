r"""Non-idealities beyond the paper, each optional and off by default (docs/model.md §5).

* an effectiveness factor on the elevator and an extra transport delay of whole samples (what the
  time-domain stability margins vary, docs/model.md §14);
* elevator saturation ``|u| <= limit`` (deg), rate limit ``|du/dt| <= rate_limit`` (deg/s);
* first-order actuator lag ``delta' = (u - delta) / lag_tau``, discretised exactly (ZOH of the
  augmented state ``[alpha, omega, delta]``); the disturbance still adds to the deflection:
  ``xdot = A x + B (delta + d)``;
* sensor noise on the measured ``alpha`` and ``omega`` (deg, deg/s).

A feature is off when its field is ``None``. Presence changes the graph (static); the numbers are
traced leaves.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError
from jdsmc.common._schema import Key, check_fields, positive
from jdsmc.sim._disturbance import BLOCK, normal_block

__all__ = ["Actuator", "SensorNoise", "actuate", "sample_actuator", "actuator_at", "actuator_point", "LAG_MIN"]

#: A sampled lag below this [s] is simulated as this: at T = 5 ms, exp(-T / LAG_MIN) = e^-50, so the
#: lag state equals the command to float64 precision, while the exact ZOH of the augmented state
#: (which divides by tau) stays well conditioned.
LAG_MIN = 1e-4


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Actuator:
    """``limit`` [deg], ``rate_limit`` [deg/s], ``lag_tau`` [s]; ``None`` switches a feature off."""

    limit: jax.Array | None = positive(None, " deg")
    rate_limit: jax.Array | None = positive(None, " deg/s")
    lag_tau: jax.Array | None = positive(None, " s")
    # What reaches the plant is effectiveness * (the limiter's output), delay_samples samples late:
    # the time-domain margins (docs/model.md §14) vary them; a scenario may set them too.
    effectiveness: jax.Array | None = positive(None, " (factor on the elevator's effect; 1 = nominal)")
    delay_samples: int = dataclasses.field(default=0, metadata={
        "static": True, "key": Key("int", ">= 0 (extra transport delay of the elevator, samples)", lambda v: 0 <= v <= 1000, 0)})

    def __post_init__(self):
        check_fields(self, "actuator")
        n = self.delay_samples
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= 1000:
            raise ConfigError(f"actuator.delay_samples = {n!r}: must be an integer in [0, 1000] (samples of transport delay)")
        object.__setattr__(self, "delay_samples", int(n))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Gaussian measurement noise: ``alpha_sigma`` [deg], ``omega_sigma`` [deg/s]."""

    alpha_sigma: jax.Array | None = positive(None, " deg")
    omega_sigma: jax.Array | None = positive(None, " deg/s")

    def __post_init__(self):
        check_fields(self, "sensor")

    @property
    def enabled(self) -> bool:
        return self.alpha_sigma is not None or self.omega_sigma is not None

    def block(self, key: jax.Array, b, dtype=None) -> jax.Array:
        """Samples ``b BLOCK .. (b+1) BLOCK - 1`` of the noise, shape (BLOCK, 2) (see
        :func:`jdsmc.sim.normal_block`)."""
        dtype = dtype or jnp.result_type(float)
        sa = 0.0 if self.alpha_sigma is None else self.alpha_sigma
        so = 0.0 if self.omega_sigma is None else self.omega_sigma
        scale = jnp.stack([jnp.asarray(sa), jnp.asarray(so)]).astype(dtype)
        return normal_block(key, b, (2,), dtype) * scale[None, :]

    def sample(self, key: jax.Array, N: int, dtype=None) -> jax.Array:
        """Noise of shape (N, 2) added to the measured ``[alpha, omega]``: the blocks joined."""
        blocks = jax.vmap(lambda b: self.block(key, b, dtype))(jnp.arange(-(-N // BLOCK)))
        return blocks.reshape(-1, 2)[:N]


def sample_actuator(key: jax.Array, act: Actuator, unc) -> Actuator:
    """The true actuator of one seed: ``act`` with its lag and/or rate limit drawn uniformly from
    ``unc.lag_tau`` / ``unc.rate_limit`` (:class:`jdsmc.sim.Uncertainty`) where declared."""
    return actuator_at(act, unc, actuator_point(key))


def actuator_point(key: jax.Array) -> jax.Array:
    """The point ``u`` (2,) of ``[0, 1]^2`` that :func:`sample_actuator` draws from ``key``."""
    return jax.random.uniform(key, (2,), dtype=jnp.result_type(float))


def actuator_at(act: Actuator, unc, u: jax.Array) -> Actuator:
    """The true actuator at ``u`` (2,) in ``[0, 1]``: lag and rate limit at that fraction of their
    declared ranges (where declared)."""
    changes = {}
    if unc.lag_tau is not None:
        lo, hi = unc.lag_tau
        changes["lag_tau"] = jnp.maximum(lo + (hi - lo) * u[0], LAG_MIN)
    if unc.rate_limit is not None:
        lo, hi = unc.rate_limit
        changes["rate_limit"] = lo + (hi - lo) * u[1]
    return dataclasses.replace(act, **changes)


def actuate(act: Actuator, u: jax.Array, u_prev: jax.Array, T) -> jax.Array:
    """Commanded ``u(k)`` -> deflection command reaching the plant: rate limit, then saturation."""
    if act.rate_limit is not None:
        du = act.rate_limit * T
        u = jnp.clip(u, u_prev - du, u_prev + du)  # u itself (bit for bit) while within the rate
    if act.limit is not None:
        u = jnp.clip(u, -act.limit, act.limit)
    return u
