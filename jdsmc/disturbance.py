"""Matched disturbances ``d(k)`` (deg, added to the elevator) and plant-parameter samples (SPEC §5).

Everything that samples takes a typed PRNG key first. Each component draws from its own
``fold_in`` sub-key, so switching one component on or off never changes another's path, and a
Monte Carlo seed ``i`` (key ``fold_in(key, i)``) gives the same path whatever the batch size.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.errors import ConfigError, concrete
from jdsmc.plant import LinearPlant, PitchPlant, perturb

__all__ = ["Disturbance", "Uncertainty", "sample_disturbance", "sample_plant", "WHITE", "GAUSS_MARKOV"]

# Sub-stream tags under a seed's key (see module docstring).
WHITE, GAUSS_MARKOV = 0, 1


def _check(owner: str, **fields):
    for name, (value, ok, allowed) in fields.items():
        if value is None:
            continue
        vals = concrete(value)
        if vals is None:
            continue
        v = vals[0]
        if not (np.all(np.isfinite(v)) and np.all(ok(v))):
            raise ConfigError(f"{owner}.{name} = {v}: must be finite and {allowed}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Disturbance:
    """Sum of optional components; a component is off when its first field is ``None``.

    * white: Gaussian, ``white_sigma`` deg per sample (the paper's §5.2 noise);
    * slow: ``slow_bias + slow_amplitude sin(2 pi slow_frequency_hz t)`` deg;
    * Gauss-Markov: first-order coloured noise, stationary std ``gm_sigma`` deg, time constant
      ``gm_tau`` s: ``d(k+1) = a d(k) + gm_sigma sqrt(1 - a^2) w(k)``, ``a = exp(-T / gm_tau)``,
      started from its stationary law.
    """

    white_sigma: jax.Array | None = None
    slow_bias: jax.Array | None = None
    slow_amplitude: jax.Array | None = None
    slow_frequency_hz: jax.Array | None = None
    gm_sigma: jax.Array | None = None
    gm_tau: jax.Array | None = None

    def __post_init__(self):
        _check(
            "disturbance",
            white_sigma=(self.white_sigma, lambda v: v >= 0, ">= 0 deg"),
            slow_frequency_hz=(self.slow_frequency_hz, lambda v: v >= 0, ">= 0 Hz"),
            slow_bias=(self.slow_bias, lambda v: True, "a number of deg"),
            slow_amplitude=(self.slow_amplitude, lambda v: True, "a number of deg"),
            gm_sigma=(self.gm_sigma, lambda v: v >= 0, ">= 0 deg"),
            gm_tau=(self.gm_tau, lambda v: v > 0, "> 0 s"),
        )
        if (self.gm_sigma is None) != (self.gm_tau is None):
            raise ConfigError("disturbance gauss_markov needs both sigma (deg) and tau (s)")

    @classmethod
    def slow(cls, bias=0.5, amplitude=0.5, frequency_hz=0.5) -> Disturbance:
        """SPEC §5 default slow disturbance ``0.5 + 0.5 sin(pi t)`` deg."""
        return cls(slow_bias=bias, slow_amplitude=amplitude, slow_frequency_hz=frequency_hz)


def sample_disturbance(key: jax.Array, spec: Disturbance, N: int, T, dtype=None) -> jax.Array:
    """Draw ``d`` of shape (N,) in deg from ``key`` (one Monte Carlo seed)."""
    dtype = dtype or jnp.result_type(float)
    d = jnp.zeros(N, dtype)
    t = jnp.arange(N, dtype=dtype) * T
    if spec.slow_bias is not None or spec.slow_amplitude is not None:
        bias = 0.0 if spec.slow_bias is None else spec.slow_bias
        amp = 0.0 if spec.slow_amplitude is None else spec.slow_amplitude
        f = 0.5 if spec.slow_frequency_hz is None else spec.slow_frequency_hz
        d = d + bias + amp * jnp.sin(2.0 * jnp.pi * f * t)
    if spec.white_sigma is not None:
        d = d + spec.white_sigma * jax.random.normal(jax.random.fold_in(key, WHITE), (N,), dtype)
    if spec.gm_sigma is not None:
        w = jax.random.normal(jax.random.fold_in(key, GAUSS_MARKOV), (N,), dtype)
        a = jnp.exp(-T / spec.gm_tau)
        b = spec.gm_sigma * jnp.sqrt(1.0 - a**2)

        def body(x, wk):
            x = a * x + b * wk
            return x, x

        x0 = spec.gm_sigma * w[0]
        _, rest = jax.lax.scan(body, x0, w[1:])
        d = d + jnp.concatenate([x0[None], rest])
    return d


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Uncertainty:
    """Relative half-widths of uniform factors on the true plant: ``cma`` (stiffness ``A[1,0]``),
    ``cmw`` (damping ``A[1,1]``), ``cmd`` (control ``B[1]``). ``cma = 0.3`` means a factor drawn
    from ``U(0.7, 1.3)``. The controller keeps the nominal model.
    """

    cma: jax.Array = 0.0
    cmw: jax.Array = 0.0
    cmd: jax.Array = 0.0

    def __post_init__(self):
        _check(
            "uncertainty",
            cma=(self.cma, lambda v: (v >= 0) & (v < 1), "in [0, 1) (relative half-width)"),
            cmw=(self.cmw, lambda v: (v >= 0) & (v < 1), "in [0, 1) (relative half-width)"),
            cmd=(self.cmd, lambda v: (v >= 0) & (v < 1), "in [0, 1) (relative half-width; the sign of Cmd must not flip)"),
        )


def sample_plant(key: jax.Array, plant: PitchPlant | LinearPlant, unc: Uncertainty) -> LinearPlant:
    """One true plant: the nominal ``plant`` with factors ``U(1 - p, 1 + p)`` on its three entries."""
    u = jax.random.uniform(key, (3,), minval=-1.0, maxval=1.0, dtype=jnp.result_type(float))
    p = jnp.stack([jnp.asarray(unc.cma), jnp.asarray(unc.cmw), jnp.asarray(unc.cmd)]).astype(u.dtype)
    f = 1.0 + p * u
    return perturb(plant, a21=f[0], a22=f[1], b2=f[2])
