"""The persistent XLA compilation cache: compiled programs kept between runs of ``jdsmc``."""

from __future__ import annotations

import os
import sys

__all__ = ["enable_compilation_cache"]


def enable_compilation_cache() -> None:
    """Keep compiled XLA programs between runs (a rerun of ``jdsmc tune`` skips its compiles).

    Location: ``$JDSMC_XLA_CACHE``, default ``$XDG_CACHE_HOME/jdsmc/xla`` (``~/.cache/jdsmc/xla``);
    ``JDSMC_XLA_CACHE=`` (empty) switches it off; a cache directory configured for JAX itself wins.
    """
    default = os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "jdsmc", "xla")
    path = os.environ.get("JDSMC_XLA_CACHE", default)
    if not path:
        return
    if os.path.exists(path) and not os.access(path, os.W_OK | os.X_OK):
        print(f"note: JDSMC_XLA_CACHE {path} is not writable: compiled programs are not cached this run", file=sys.stderr)
        return
    import jax

    if jax.config.jax_compilation_cache_dir:
        return
    try:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        # every program, the small eager ones too: a rerun of a tiny `jdsmc tune` then takes 14 s
        # instead of 20 s (some 140 programs of ~50 ms each; benchmarks/README.md, compile time)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    except OSError:  # an unwritable cache only costs compile time
        pass
