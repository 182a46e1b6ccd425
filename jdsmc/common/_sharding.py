"""Spread the seed axis over all local devices (``jax.sharding``), or do nothing on one device.

Monte Carlo seeds are independent, so the batch is split evenly along its leading (seed) axis over
a 1-D mesh of the local devices; everything else (gains, scenario numbers) is replicated. Results
do not depend on the device count: each seed's computation is the same elementwise program on
every device (tested with 1 and 4 forced CPU devices).

On a CPU, XLA runs one device's loop on one thread; to use all cores, start the process with
``XLA_FLAGS=--xla_force_host_platform_device_count=<cores>`` (benchmarks/README.md shows the
effect). On several GPUs the local devices are used as they are. Several processes or hosts:
:func:`jdsmc.common.initialize` makes the mesh span all of them (seed ``i`` is
``fold_in(key, i)`` wherever it runs, so the numbers do not change).
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jdsmc.common._errors import Interrupted

__all__ = ["gather_owned", "seed_mesh", "shard_seeds", "to_host", "per_device", "round_up", "map_chunks", "LANES"]

AXIS = "seed"
#: Batches are padded to a multiple of this many seeds per device, so that every seed runs in a
#: full SIMD lane of the same compiled loop: XLA's vector body and its scalar remainder may round
#: differently (FMA contraction), and padding keeps a seed's bits independent of the batch size.
LANES = 16


def seed_mesh() -> Mesh | None:
    """A 1-D mesh over the local devices (over every process's devices in a multi-process run,
    :mod:`jdsmc.common`), or ``None`` with a single device."""
    devices = jax.devices() if jax.process_count() > 1 else jax.local_devices()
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
    sharding = NamedSharding(mesh, spec)
    if jax.process_count() > 1:  # every process holds the same host array and places its own shards
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])
    return jax.device_put(x, sharding)


def to_host(tree):
    """``tree``'s arrays as NumPy on this process: a leaf spread over other processes' devices
    (a seed-sharded result of a multi-process run) is gathered from all of them first."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    def one(a):
        if isinstance(a, jax.Array) and not a.is_fully_addressable and not a.is_fully_replicated:
            return np.asarray(multihost_utils.process_allgather(a, tiled=True))
        return np.asarray(jax.device_get(a))

    return jax.tree_util.tree_map(one, tree)


def gather_owned(local: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """Across the processes of a multi-process run: ``local`` (..., n) holds this process's columns,
    those with ``owner == jax.process_index()`` (the rest anything); returns every column from its
    owner, bit for bit, on every process (float64 and bool kept: gathered with x64 on). One process:
    ``local`` itself."""
    if jax.process_count() == 1:
        return local
    from jax.experimental import multihost_utils

    with jax.enable_x64(True):
        every = np.asarray(multihost_utils.process_allgather(np.asarray(local)))  # (P, ..., n)
    out = np.array(local, copy=True)
    for p in range(every.shape[0]):
        out[..., owner == p] = every[p][..., owner == p]
    return out


def per_device(fn, mesh: Mesh | None):
    """``fn(seeded, *shared)`` run as one program per device (``jax.shard_map``) on its share of
    the seeds: the leading axis of every leaf of ``seeded`` and of every output; ``shared``
    arguments are replicated. A no-op without a mesh or when the seeds do not split evenly.

    Why not leave it to the partitioner: under ``grad`` it put the all-reduce of the replicated
    gains' cotangents inside the backward loop, once per time step (docs/design.md, "Devices");
    inside ``shard_map`` each device sums its own seeds and one ``psum`` follows.
    """
    if mesh is None:
        return fn

    def wrapped(seeded, *shared):
        if jax.tree_util.tree_leaves(seeded)[0].shape[0] % mesh.size:
            return fn(seeded, *shared)
        return jax.shard_map(
            fn,
            mesh=mesh,
            in_specs=(PartitionSpec(AXIS),) + (PartitionSpec(),) * len(shared),
            out_specs=PartitionSpec(AXIS),
            check_vma=False,  # fn is seed-wise; the shared inputs' cotangents are psum'd on transpose
        )(seeded, *shared)

    return wrapped


def map_chunks(fn, items, chunk: int, *, mesh: Mesh | None, lanes: int = LANES, progress=None, min_size: int = 1, unit: str = "seeds"):
    """``fn`` over ``items`` (a NumPy array, leading axis = seeds or candidates) in fixed-size
    chunks: one compilation, bounded memory. Each chunk is padded (with its first item) to
    :func:`round_up` ``(min(chunk, max(len(items), min_size)))`` so every item runs in a full SIMD
    lane whatever the batch (see :data:`LANES`), placed over ``mesh``, and the padding dropped
    (``min_size``: calls with fewer items share one program of that size). Returns ``fn``'s output
    pytree as NumPy arrays concatenated along the leading axis. ``progress(done, total)`` is called
    after each chunk. Ctrl-C raises :class:`jdsmc.common.Interrupted` whose ``partial`` is
    ``(items_done, outputs_of_those_items)`` (``None`` outputs before the first chunk ends), and
    its message names the ``unit`` of the items ("seeds", "candidates", ...).
    """
    items = np.asarray(items)
    n = items.shape[0]
    if n == 0:
        raise ValueError("map_chunks: no items")
    size = round_up(min(chunk, max(n, min_size)), mesh, lanes)
    parts, done = [], 0
    try:
        for lo in range(0, n, size):
            part = items[lo : lo + size]
            k = part.shape[0]
            padded = np.concatenate([part, np.repeat(part[:1], size - k, axis=0)]) if k < size else part
            out = to_host(fn(shard_seeds(jax.numpy.asarray(padded), mesh)))
            parts.append(jax.tree_util.tree_map(lambda a, k=k: np.asarray(a)[:k], out))
            done += k
            if progress is not None:
                progress(done, n)
    except KeyboardInterrupt:  # the finished chunks go with the interrupt: (items done, their outputs)
        joined = jax.tree_util.tree_map(lambda *a: np.concatenate(a), *parts) if parts else None
        raise Interrupted(f"interrupted after {done} of {n} {unit}", partial=(done, joined)) from None
    return jax.tree_util.tree_map(lambda *a: np.concatenate(a), *parts)
