"""The persistent XLA compilation cache: compiled programs kept between runs of ``jdsmc``."""

from __future__ import annotations

import os
import sys
import threading

__all__ = ["enable_compilation_cache", "write_cache_entries_whole"]


def enable_compilation_cache() -> None:
    """Keep compiled XLA programs between runs (a rerun of ``jdsmc tune`` skips its compiles).

    Location: ``$JDSMC_XLA_CACHE``, default ``$XDG_CACHE_HOME/jdsmc/xla`` (``~/.cache/jdsmc/xla``);
    ``JDSMC_XLA_CACHE=`` (empty) switches it off; a cache directory configured for JAX itself wins.
    Either way its entries are written whole (:func:`write_cache_entries_whole`).
    """
    default = os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "jdsmc", "xla")
    path = os.environ.get("JDSMC_XLA_CACHE", default)
    if not path:
        return
    if os.path.exists(path) and not os.access(path, os.W_OK | os.X_OK):
        print(f"note: JDSMC_XLA_CACHE {path} is not writable: compiled programs are not cached this run", file=sys.stderr)
        return
    import jax

    write_cache_entries_whole()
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


def write_cache_entries_whole() -> bool:
    """Make JAX's file cache write each entry to a temporary name and rename it into place.

    JAX writes an entry in place (``Path.write_bytes``, JAX 0.10), so a process that reads an entry
    another one is still writing gets a truncated one ("Error -5 while decompressing data"): two
    ``jdsmc ... --distributed`` processes on one machine compile the same programs at once into the
    same cache. A rename is atomic on one file system, so a reader sees no entry or a whole one.
    Returns False, and changes nothing, where JAX's cache is not the class this knows (another JAX
    version, or the cache's own eviction on: that path takes a lock already).
    """
    try:
        from jax._src import lru_cache

        suffix, put = lru_cache._CACHE_SUFFIX, lru_cache.LRUCache.put
    except (ImportError, AttributeError):
        return False
    if getattr(put, "_jdsmc_whole", False):
        return True

    def put_whole(self, key, value):
        path = self.path / f"{key}{suffix}"
        if getattr(self, "eviction_enabled", True) or not isinstance(path, os.PathLike) or not key:
            return put(self, key, value)
        if path.exists():
            return None
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        try:
            tmp.write_bytes(value)
            os.replace(tmp, path)
        finally:
            if os.path.lexists(tmp):
                os.unlink(tmp)
        return None

    put_whole._jdsmc_whole = True
    lru_cache.LRUCache.put = put_whole
    return True
