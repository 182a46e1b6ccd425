"""Spread the seed axis over all local devices (``jax.sharding``), or do nothing on one device.

Monte Carlo seeds are independent, so the batch is split evenly along its leading (seed) axis over
a 1-D mesh of the local devices; everything else (gains, scenario numbers) is replicated. Results
do not depend on the device count: each seed's computation is the same elementwise program on
every device (tested with 1 and 4 forced CPU devices).

On a CPU, XLA runs one device's loop on one thread; to use all cores, start the process with
``XLA_FLAGS=--xla_force_host_platform_device_count=<cores>`` (benchmarks/README.md shows the
effect). On several GPUs the local devices are used as they are. Several hosts: call
``jax.distributed.initialize()`` and give each process its own seed range with ``start=`` of
:func:`jdsmc.montecarlo.monte_carlo` (seed ``i`` is ``fold_in(key, i)`` wherever it runs).
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["seed_mesh", "shard_seeds", "round_up", "LANES"]

AXIS = "seed"
#: Batches are padded to a multiple of this many seeds per device, so that every seed runs in a
#: full SIMD lane of the same compiled loop: XLA's vector body and its scalar remainder may round
#: differently (FMA contraction), and padding keeps a seed's bits independent of the batch size.
LANES = 16


def seed_mesh() -> Mesh | None:
    """A 1-D mesh over the local devices, or ``None`` with a single device."""
    devices = jax.local_devices()
    if len(devices) == 1:
        return None
    return Mesh(np.asarray(devices), (AXIS,))


def round_up(n: int, mesh: Mesh | None, lanes: int = LANES) -> int:
    """``n`` rounded up to a multiple of ``lanes`` x the device count (see :data:`LANES`)."""
    k = lanes * (1 if mesh is None else mesh.size)
    return -(-n // k) * k


def shard_seeds(x, mesh: Mesh | None):
    """Place ``x`` with its leading axis split over the mesh (a no-op without a mesh)."""
    if mesh is None:
        return x
    spec = PartitionSpec(AXIS, *([None] * (np.ndim(x) - 1)))
    return jax.device_put(x, NamedSharding(mesh, spec))
