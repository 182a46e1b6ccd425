"""The persistent XLA cache's entries are written whole (jdsmc.common.write_cache_entries_whole): a
process reading the folder while another writes sees no entry or a whole one, never half of one."""

import pathlib

import pytest

from jdsmc.common import write_cache_entries_whole

lru_cache = pytest.importorskip("jax._src.lru_cache")


def _cache(tmp_path):
    assert write_cache_entries_whole()  # the JAX this project pins has the class it patches
    return lru_cache.LRUCache(str(tmp_path), max_size=-1)  # -1: no eviction, the path every jdsmc run takes


def test_an_entry_is_written_whole_and_only_once(tmp_path):
    cache = _cache(tmp_path)
    cache.put("k", b"x" * 100_000)
    cache.put("k", b"other")  # JAX's rule: an existing entry is kept
    assert cache.get("k") == b"x" * 100_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k-cache"]  # no temporary left beside it


def test_a_write_that_fails_half_way_leaves_no_entry(tmp_path, monkeypatch):
    cache = _cache(tmp_path)
    real = pathlib.Path.write_bytes

    def half_then_fail(self, data):
        real(self, data[: len(data) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pathlib.Path, "write_bytes", half_then_fail)
    with pytest.raises(OSError):
        cache.put("k", b"x" * 1000)
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []  # in place, JAX's own put would have left 500 bytes under the entry's name
    assert cache.get("k") is None
    cache.put("k", b"y")  # and the next compile writes it
    assert cache.get("k") == b"y"


def test_patching_twice_wraps_once():
    assert write_cache_entries_whole() and write_cache_entries_whole()
    assert lru_cache.LRUCache.put._jdsmc_whole
