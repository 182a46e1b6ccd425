"""The random generator of a scenario (``[montecarlo] generator``): JAX's threefry, or ``counter``.

Every random stream of jdsmc starts from a root key (:func:`root_key`): seed ``i`` is
``fold_in(root, i)``, each component folds in its own tag, and Gaussian streams are drawn a block
of :data:`jdsmc.sim.BLOCK` samples at a time (:func:`jdsmc.sim.normal_block`).

* ``"threefry"`` (the default, what every number in this project was computed with): JAX's
  ``threefry2x32`` keys; block ``b`` is ``jax.random.normal(fold_in(key, b))``.
* ``"counter"``: keys of :data:`COUNTER`, a PRNG implementation with threefry's own seed, split,
  fold_in and bits, so seeds, sub-streams and plant samples are exactly threefry's. Only the
  Gaussian blocks differ: word ``j`` of block ``b`` of a stream is the Threefry-2x32 (20 rounds)
  hash of the counter ``b n + j`` (``n`` words per block) under the stream's key, two words per
  hash, mapped to a normal by the inverse error function (:func:`gaussian_counter`). No ``fold_in``
  per block, half the hash calls of JAX's partitionable layout, and the cipher in plain uint32
  operations that XLA fuses: ``monte_carlo`` on ``robust`` ran 1.22x faster (benchmarks/README.md;
  the Gaussian quality is tested on 2^20 samples). Still counter-based, so seed ``i``'s numbers do not
  depend on the batch, the chunk or the device; a stream holds ``2^32`` words (checked: the
  horizon at most ``2^30`` samples).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.random import define_prng_impl, threefry_prng_impl

__all__ = ["GENERATORS", "COUNTER", "root_key", "is_counter", "gaussian_counter", "threefry2x32_20", "MAX_COUNTER_SAMPLES"]

GENERATORS = ("threefry", "counter")

_TF = threefry_prng_impl
COUNTER = define_prng_impl(
    key_shape=_TF.key_shape, seed=_TF.seed, split=_TF.split, random_bits=_TF.random_bits, fold_in=_TF.fold_in,
    name="jdsmc_counter", tag="jctr",
)

#: The longest horizon (samples) a ``counter`` stream serves without reusing a counter: 4 words a
#: step (a 2-vector of float64 samples) in ``2^32`` words.
MAX_COUNTER_SAMPLES = 2**30


def root_key(seed: int, generator: str = "threefry") -> jax.Array:
    """The root PRNG key of a scenario's streams (:data:`GENERATORS`)."""
    return jax.random.key(seed, impl=COUNTER if generator == "counter" else None)


def is_counter(key: jax.Array) -> bool:
    """Whether ``key`` (typed, any batch shape) is a ``counter`` key: static, from its dtype."""
    return str(key.dtype) == "key<jctr>"


_ROTATIONS = (13, 15, 26, 6, 17, 29, 16, 24)


def threefry2x32_20(k0, k1, x0, x1):
    """Threefry-2x32 with 20 rounds (Salmon et al. 2011), the cipher of JAX's ``threefry_2x32``
    (tested bit-equal), written in plain uint32 operations so that XLA fuses it with the block's
    normal transform instead of calling it as a separate primitive."""
    ks = (k0, k1, k0 ^ k1 ^ jnp.uint32(0x1BD11BDA))
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for r in range(20):
        x0 = x0 + x1
        x1 = (x1 << jnp.uint32(_ROTATIONS[r % 8])) | (x1 >> jnp.uint32(32 - _ROTATIONS[r % 8]))
        x1 = x1 ^ x0
        if r % 4 == 3:
            i = r // 4 + 1
            x0, x1 = x0 + ks[i % 3], x1 + ks[(i + 1) % 3] + jnp.uint32(i)
    return x0, x1


def gaussian_counter(key: jax.Array, b, shape: tuple, dtype) -> jax.Array:
    """Block ``b`` of a ``counter`` stream: ``shape`` standard normal samples of ``dtype``
    (float32: one 32-bit word each; float64: two)."""
    n = math.prod(shape)
    per = 2 if jnp.dtype(dtype).itemsize == 8 else 1
    words_per_block = n * per
    w = jax.random.key_data(key)
    half = words_per_block // 2  # BLOCK is even: each hash gives two words, counters j and j + half
    c = jnp.asarray(b, jnp.uint32) * jnp.uint32(words_per_block) + jax.lax.iota(jnp.uint32, half)
    bits = jnp.concatenate(threefry2x32_20(w[0], w[1], c, c + jnp.uint32(half)))
    if per == 2:
        hi, lo = bits.reshape(2, n)
        m = ((hi.astype(jnp.uint64) << jnp.uint64(32)) | lo.astype(jnp.uint64)) >> jnp.uint64(12)
        one = jax.lax.bitcast_convert_type(m | jnp.uint64(0x3FF0000000000000), jnp.float64)  # [1, 2)
    else:
        one = jax.lax.bitcast_convert_type((bits >> jnp.uint32(9)) | jnp.uint32(0x3F800000), jnp.float32)
    u = 2.0 * (one - 1.0) - 1.0  # [-1, 1)
    lo_ = np.nextafter(np.asarray(-1.0, dtype), np.asarray(0.0, dtype))  # erfinv(-1) = -inf: as JAX's normal, open at -1
    z = np.asarray(np.sqrt(2.0), dtype) * jax.lax.erf_inv(jnp.maximum(u, lo_))
    return z.astype(dtype).reshape(shape)
