"""Matched disturbances ``d(k)`` (deg, added to the elevator) and plant-parameter samples (docs/model.md §5).

Everything that samples takes a typed PRNG key first. Each component draws from its own
``fold_in`` sub-key, so switching one component on or off never changes another's path, and a
Monte Carlo seed ``i`` (key ``fold_in(key, i)``) gives the same path whatever the batch size.
Gaussian streams are drawn in blocks of :data:`BLOCK` samples (:func:`normal_block`), so the
simulator can draw them inside its scan, a block at a time, with memory independent of the horizon.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError, concrete
from jdsmc.common._rng import gaussian_counter, is_counter
from jdsmc.common._schema import as_number, check_fields, key, nonneg, number, positive

__all__ = [
    "Disturbance",
    "Uncertainty",
    "BLOCK",
    "normal_block",
    "disturbance_block",
    "sample_disturbance",
    "sample_plant",
    "plant_point",
    "plant_at",
    "plant_axes",
    "LINEAR_AXES",
    "WHITE",
    "GAUSS_MARKOV",
]

# Sub-stream tags under a seed's key (see module docstring).
WHITE, GAUSS_MARKOV = 0, 1
#: Samples per random block (see :func:`normal_block`).
BLOCK = 128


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

    white_sigma: jax.Array | None = nonneg(None, " deg", toml="white.sigma", toml_default=0.5)
    slow_bias: jax.Array | None = number(None, " deg", toml="slow.bias", toml_default=0.5)
    slow_amplitude: jax.Array | None = number(None, " deg", toml="slow.amplitude", toml_default=0.5)
    slow_frequency_hz: jax.Array | None = nonneg(None, " Hz", toml="slow.frequency_hz", toml_default=0.5)
    gm_sigma: jax.Array | None = nonneg(None, " deg", toml="gauss_markov.sigma", toml_default=0.5)
    gm_tau: jax.Array | None = positive(None, " s", toml="gauss_markov.tau", toml_default=1.0)

    def __post_init__(self):
        check_fields(self, "disturbance")
        if (self.gm_sigma is None) != (self.gm_tau is None):
            raise ConfigError("disturbance gauss_markov needs both sigma (deg) and tau (s)")

    @classmethod
    def slow(cls, bias=0.5, amplitude=0.5, frequency_hz=0.5) -> Disturbance:
        """docs/model.md §5 default slow disturbance ``0.5 + 0.5 sin(pi t)`` deg."""
        return cls(slow_bias=bias, slow_amplitude=amplitude, slow_frequency_hz=frequency_hz)


def normal_block(key: jax.Array, b, shape=(), dtype=None) -> jax.Array:
    """Block ``b`` of a per-seed Gaussian stream: ``BLOCK`` samples (times ``shape``) drawn from
    ``fold_in(key, b)``. Sample ``k`` of a stream is entry ``k % BLOCK`` of block ``k // BLOCK``, so
    a stream can be drawn whole (:func:`sample_disturbance`) or a block at a time inside a scan
    (:func:`jdsmc.sim.rollout_sums`) with the same numbers, and its memory never has to grow
    with the horizon. A ``counter`` key (:mod:`jdsmc.common`) draws the block in counter mode instead.
    """
    dtype = dtype or jnp.result_type(float)
    if is_counter(key):
        return gaussian_counter(key, b, (BLOCK, *shape), dtype)
    return jax.random.normal(jax.random.fold_in(key, b), (BLOCK, *shape), dtype)


def disturbance_block(key: jax.Array, spec: Disturbance, b, T, gm_prev, dtype=None):
    """Samples ``b BLOCK .. (b+1) BLOCK - 1`` of ``d`` (deg), and the Gauss-Markov state to carry
    into block ``b + 1`` (``gm_prev`` is the last sample of block ``b - 1``; ignored for ``b = 0``).
    """
    dtype = dtype or jnp.result_type(float)
    k = b * BLOCK + jnp.arange(BLOCK)
    d = jnp.zeros(BLOCK, dtype)
    if spec.slow_bias is not None or spec.slow_amplitude is not None:
        bias = 0.0 if spec.slow_bias is None else spec.slow_bias
        amp = 0.0 if spec.slow_amplitude is None else spec.slow_amplitude
        f = 0.5 if spec.slow_frequency_hz is None else spec.slow_frequency_hz
        d = d + bias + amp * jnp.sin(2.0 * jnp.pi * f * (k.astype(dtype) * T))
    if spec.white_sigma is not None:
        d = d + spec.white_sigma * normal_block(jax.random.fold_in(key, WHITE), b, (), dtype)
    if spec.gm_sigma is not None:
        w = normal_block(jax.random.fold_in(key, GAUSS_MARKOV), b, (), dtype)
        a = jnp.exp(-T / spec.gm_tau)
        scale = spec.gm_sigma * jnp.sqrt(1.0 - a**2)

        def body(x, wk_first):
            wk, first = wk_first
            x = jnp.where(first, spec.gm_sigma * wk, a * x + scale * wk)  # sample 0: stationary law
            return x, x

        gm_prev, x = jax.lax.scan(body, jnp.asarray(gm_prev, dtype), (w, k == 0))
        d = d + x
    return d, gm_prev


def sample_disturbance(key: jax.Array, spec: Disturbance, N: int, T, dtype=None) -> jax.Array:
    """One seed's disturbance ``d``: white, slow and Gauss-Markov parts as ``spec`` declares, drawn in
    blocks of 128 samples (:func:`disturbance_block`), joined and cut to ``N``.

    Args:
        key: the seed's PRNG key.
        spec: the :class:`Disturbance`.
        N: number of samples.
        T: sampling time [s].
        dtype: the result's dtype (default JAX's float).

    Returns:
        ``d`` [deg], shape (N,).
    """
    dtype = dtype or jnp.result_type(float)
    blocks = -(-N // BLOCK)
    _, d = jax.lax.scan(
        lambda gm, b: disturbance_block(key, spec, b, T, gm, dtype)[::-1], jnp.zeros((), dtype), jnp.arange(blocks)
    )
    return d.reshape(-1)[:N]


_HALF_WIDTH = "in [0, 1) (relative half-width)"


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Uncertainty:
    """Relative half-widths of uniform factors on the true plant: ``cma`` (stiffness ``A[1,0]``),
    ``cmw`` (damping ``A[1,1]``), ``cmd`` (control ``B[1]``). ``cma = 0.3`` means a factor drawn
    from ``U(0.7, 1.3)``. The controller keeps the nominal model. For the winged-cone vehicle
    (:class:`jdsmc.plants.winged_cone.WingedCone`) ``cma``, ``cmw``, ``cmd`` are factors on ``C_M(alpha)``,
    ``C_M(q)`` and the 0.0292 of ``C_M(delta_e)``, and ``cl``, ``cd``, ``rho``, ``iyy`` (that
    vehicle's only) on ``C_L``, ``C_D``, the density and ``I_yy``.

    Unmodelled actuator dynamics: ``lag_tau = (lo, hi)`` [s] draws the true actuator's lag time
    constant uniformly per seed, ``rate_limit = (lo, hi)`` [deg/s] its rate limit (each replaces
    the scenario's ``[actuator]`` value; see :func:`jdsmc.sim.sample_actuator`).
    """

    cma: jax.Array = key(0.0, allowed=_HALF_WIDTH, ok=lambda v: 0 <= v < 1)
    cmw: jax.Array = key(0.0, allowed=_HALF_WIDTH, ok=lambda v: 0 <= v < 1)
    cmd: jax.Array = key(0.0, allowed=_HALF_WIDTH, ok=lambda v: 0 <= v < 1)
    # factors of the winged-cone vehicle (docs/model.md) on C_L, C_D, the density and I_yy; a
    # user's vehicle declares its own (jdsmc.plants: Plant.FACTORS), which go to ``extra``
    cl: jax.Array = key(0.0, allowed=_HALF_WIDTH + " (winged-cone only: C_L)", ok=lambda v: 0 <= v < 1)
    cd: jax.Array = key(0.0, allowed=_HALF_WIDTH + " (winged-cone only: C_D)", ok=lambda v: 0 <= v < 1)
    rho: jax.Array = key(0.0, allowed=_HALF_WIDTH + " (winged-cone only: the density)", ok=lambda v: 0 <= v < 1)
    iyy: jax.Array = key(0.0, allowed=_HALF_WIDTH + " (winged-cone only: I_yy)", ok=lambda v: 0 <= v < 1)
    # the factors of a plant of the protocol that are not fields above ({name: half-width}; jdsmc.plants)
    extra: dict = dataclasses.field(default_factory=dict)
    lag_tau: tuple | None = key(None, kind="floats", allowed="[lo, hi] s with 0 <= lo <= hi (actuator lag, uniform per seed)",
                                ok=lambda v: len(v) == 2 and 0 <= v[0] <= v[1])
    rate_limit: tuple | None = key(None, kind="floats", allowed="[lo, hi] deg/s with 0 < lo <= hi (uniform per seed)",
                                   ok=lambda v: len(v) == 2 and 0 < v[0] <= v[1])

    def __post_init__(self):
        check_fields(self, "uncertainty")
        if not isinstance(self.extra, dict):
            raise ConfigError(f"uncertainty.extra = {self.extra!r}: must be a table {{factor name: half-width in [0, 1)}}")
        for name, v in self.extra.items():
            vals = concrete(v)
            if vals is not None and not (np.all(np.isfinite(vals[0])) and np.all((vals[0] >= 0) & (vals[0] < 1))):
                raise ConfigError(f"uncertainty.{name} = {vals[0]}: must be in [0, 1) (relative half-width)")
        for name, lo_ok in (("lag_tau", lambda lo: lo >= 0), ("rate_limit", lambda lo: lo > 0)):
            v = getattr(self, name)
            if v is None:
                continue
            allowed = f"[lo, hi], finite, with {'0 <= lo' if name == 'lag_tau' else '0 < lo'} <= hi"
            if isinstance(v, jax.core.Tracer):
                continue
            if not isinstance(v, (list, tuple)) or len(v) != 2:
                raise ConfigError(f"uncertainty.{name} = {v!r}: must be {allowed}")
            v = tuple(as_number(f"uncertainty.{name}", x, allowed) for x in v)
            object.__setattr__(self, name, v)
            vals = concrete(*v)
            if vals is not None and not (len(vals) == 2 and np.all(np.isfinite(vals)) and lo_ok(vals[0]) and vals[0] <= vals[1]):
                raise ConfigError(f"uncertainty.{name} = {list(v)}: must be [lo, hi], finite, with {'0 <= lo' if name == 'lag_tau' else '0 < lo'} <= hi")

    def half_width(self, name: str):
        """The half-width of the plant factor ``name`` (0 where the scenario gives none)."""
        if name in self.extra:
            return self.extra[name]
        if name in _FIELD_FACTORS:
            return getattr(self, name)
        return 0.0

    @property
    def actuator(self) -> bool:
        """Whether the true actuator is sampled per seed."""
        return self.lag_tau is not None or self.rate_limit is not None

    def samples(self, plant) -> bool:
        """Whether a true plant (of ``plant``'s kind) or actuator is drawn per seed: the actuator's
        ranges, or a half-width > 0 on one of ``plant``'s factors."""
        return self.actuator or any(float(self.half_width(a)) > 0 for a in plant_axes(plant))


#: The plant factors of the uncertainty set of a linear 2-state plant, in the order of a plant point.
LINEAR_AXES = ("cma", "cmw", "cmd")
#: The factors that are fields of :class:`Uncertainty` (a plant's other factors go to ``extra``).
_FIELD_FACTORS = ("cma", "cmw", "cmd", "cl", "cd", "rho", "iyy")


def plant_axes(plant) -> tuple[str, ...]:
    """The factors of ``plant``'s uncertainty set, in the order of a plant point ``u``: what the
    plant declares (:attr:`jdsmc.plants.Plant.FACTORS`)."""
    return plant.factor_names()


def sample_plant(key: jax.Array, plant, unc: Uncertainty):
    """One true plant: the nominal ``plant`` with factors ``U(1 - p, 1 + p)`` on its uncertain terms.

    Args:
        key: the seed's PRNG key.
        plant: the nominal plant (any plant of :mod:`jdsmc.plants`).
        unc: the :class:`Uncertainty` (relative half-widths ``p`` per factor).

    Returns:
        The perturbed plant, of the same kind as ``plant``.
    """
    return plant_at(plant, unc, plant_point(key, len(plant_axes(plant))))


def plant_point(key: jax.Array, n: int = 3) -> jax.Array:
    """The point ``u`` (n,) of ``[-1, 1]^n`` that :func:`sample_plant` draws from ``key`` (``n`` =
    the number of :func:`plant_axes`; 3 for the linear plants)."""
    return jax.random.uniform(key, (n,), minval=-1.0, maxval=1.0, dtype=jnp.result_type(float))


def plant_at(plant, unc: Uncertainty, u: jax.Array):
    """The true plant at ``u`` in ``[-1, 1]^n`` (:func:`plant_axes`): factors ``1 + p u``, applied by
    the plant itself (:meth:`jdsmc.plants.Plant.perturbed`; for a linear plant on ``A[1,0]``,
    ``A[1,1]`` and ``B[1]``)."""
    axes = plant_axes(plant)
    if not axes:
        return plant
    p = jnp.stack([jnp.asarray(unc.half_width(a)) for a in axes]).astype(u.dtype)
    f = 1.0 + p * u
    return plant.perturbed({a: f[i] for i, a in enumerate(axes)})
