"""Work-arounds for known XLA:CPU bugs of the installed jaxlib, applied when ``jdsmc`` is imported.

jaxlib 0.10.2 turned on XLA:CPU's ``__ynn_fusion`` path (YNNPACK/slinky kernels) by default, and
two bugs shipped with it (still in 0.11.0):

* a **silent miscompilation**: ``jax.jit`` of a vmapped matrix-vector product followed by a
  reduction returns wrong numbers on CPU once the batch passes 16 384 rows in float64 (32 768 in
  float32), e.g. 267 911 424 instead of 268 435 456 (jax-ml/jax#39103; reproduced here with
  jaxlib 0.10.2 and checked by tests/test_xla_guard.py). That is the shape of a Monte Carlo over
  many seeds, so a large batch could silently get wrong metrics;
* segfaults or hangs inside the fused kernels (jax-ml/jax#39257), which is how our CI workers died.

Both go away with the fusion off (``--xla_cpu_experimental_ynn_fusion_type=``, empty), at no cost
we could measure for this package's programs (1.02x, benchmarks/README.md). XLA reads ``XLA_FLAGS`` when
JAX first creates its CPU backend, so the flag is added to the environment before any array
exists; a user's own setting of that flag wins. Where JAX was already running before ``import
jdsmc`` the flag cannot take effect and a warning says how to set it by hand.
"""

from __future__ import annotations

import os
import re
import sys
import warnings
from importlib import metadata

__all__ = ["FLAGS", "apply", "backend_started", "unnamed"]

#: The flags this module adds to ``XLA_FLAGS`` (on a jaxlib that needs them).
FLAGS = ("--xla_cpu_experimental_ynn_fusion_type=",)

#: The first jaxlib with the fusion on by default (earlier ones may not know the flag, and XLA
#: aborts the process on an unknown flag).
_FIRST = (0, 10, 2)


def _version(dist: str) -> tuple[int, ...]:
    try:
        return tuple(int(p) for p in re.findall(r"\d+", metadata.version(dist))[:3])
    except metadata.PackageNotFoundError:
        return ()


def backend_started() -> bool:
    """Whether JAX has created its backends already (``XLA_FLAGS`` is read then, and only then)."""
    if "jax" not in sys.modules:
        return False
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # a JAX without the private helper: assume not
        return False


def unnamed(flags, current: str) -> list[str]:
    """Those of ``flags`` (``--name=value``) whose name the ``XLA_FLAGS`` value ``current`` does not
    set: a user's own setting of a flag wins."""
    return [f for f in flags if f.partition("=")[0] + "=" not in current]


def apply() -> None:
    """Add :data:`FLAGS` to ``XLA_FLAGS`` where the installed jaxlib needs them and the user has
    not set them (idempotent)."""
    if _version("jaxlib") < _FIRST:
        return
    current = os.environ.get("XLA_FLAGS", "")
    missing = unnamed(FLAGS, current)
    if not missing:
        return
    if backend_started():
        warnings.warn(f"JAX started before jdsmc was imported, so jdsmc could not switch off XLA:CPU's ynn fusion, which"
                      f" miscomputes large vmapped batches on jaxlib {metadata.version('jaxlib')} (jax-ml/jax#39103); set"
                      f" XLA_FLAGS='{' '.join(missing)}' before starting Python, or import jdsmc before using JAX", stacklevel=3)
        return
    os.environ["XLA_FLAGS"] = " ".join([current, *missing]).strip()
