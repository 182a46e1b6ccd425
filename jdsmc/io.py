"""Output files: never half-written, mode from the umask, and a manifest per output directory.

* Every file is written to a temporary file beside it, then renamed over it (:func:`atomic_path`),
  so a reader, an interrupt or a full disk never leaves a half-written file under its final name.
  The file gets the mode an ``open()`` would give it (``0o666`` less the umask), not the
  temporary file's 0600.
* A write the file system refuses (full disk, quota, read-only) is one :class:`OutputError`
  naming the file: the partial temporary is removed, the files written before it stay complete.
* A command's files are listed in ``DIR/manifest.json`` (:func:`output_dir`). When a command
  completes, the files the directory's *previous* manifest listed and this run did not write again
  (another scenario's ``trajectory_*.csv``, say) are removed, so a directory never mixes two runs'
  outputs. Files no manifest lists (the user's own) are never touched. A run that fails or is
  interrupted changes neither the manifest nor the old files.
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import errno
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from jdsmc.errors import ConfigError

__all__ = ["atomic_path", "write_json", "write_csv", "to_jsonable", "output_dir", "OutputError", "MANIFEST"]

MANIFEST = "manifest.json"
_SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
#: The open output directories (innermost last): each records the files written into it.
_RECORDERS: list[tuple[Path, list[str]]] = []


class OutputError(ConfigError):
    """An output file could not be written (full disk, permissions): the message names the file."""


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        os.chmod(tmp, _file_mode())
    except OSError as err:
        raise _output_error(path, err) from None
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise _output_error(path, err) from None
        raise
    for root, files in _RECORDERS:
        with contextlib.suppress(ValueError):
            files.append(str(path.resolve().relative_to(root)))


def _output_error(path: Path, err: OSError) -> OutputError:
    if err.errno in _SPACE:
        return OutputError(
            f"writing {path}: {err.strerror} (no space left for it); the partial file was removed and the files"
            " written before it are complete; free space (or choose another --out) and run again"
        )
    return OutputError(f"writing {path}: {err.strerror or err}; choose another --out or fix its permissions")


@contextlib.contextmanager
def output_dir(out: str | os.PathLike, command: str, argv: Sequence[str] | None = None) -> Iterator[Path]:
    """Record the files a ``command`` writes into ``out``; on success write ``out/manifest.json``
    and remove the files of the previous manifest that this run did not write (module docstring)."""
    root = Path(out).resolve()
    files: list[str] = []
    _RECORDERS.append((root, files))
    try:
        yield Path(out)
    finally:
        _RECORDERS.remove((root, files))
    old = _read_manifest(root)
    written = sorted(set(files))
    for name in old:
        stale = root / name
        if name not in written and stale.parent == root and stale.is_file():
            stale.unlink()
    removed = sorted(n for n in old if n not in written)
    if removed:
        print(f"note: removed {len(removed)} file(s) of the previous run in {out} ({', '.join(removed)}); see {MANIFEST}", file=sys.stderr)
    write_json(
        root / MANIFEST,
        {
            "command": command,
            "argv": list(sys.argv[1:] if argv is None else argv),
            "finished": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "files": written,
            "removed_from_previous_run": removed,
        },
    )


def _read_manifest(root: Path) -> list[str]:
    try:
        files = json.loads((root / MANIFEST).read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        return []  # none, or not ours: remove nothing
    return [f for f in files if isinstance(f, str) and "/" not in f and f not in ("", ".", "..", MANIFEST)]


def to_jsonable(obj):
    """NumPy/JAX scalars and arrays to plain Python; non-finite floats to ``None``."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if hasattr(obj, "__array__") and not isinstance(obj, (str, bytes)):
        a = np.asarray(obj)
        if a.ndim == 0:
            return to_jsonable(a.item())
        return [to_jsonable(v) for v in a.tolist()]
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def write_json(path, obj) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        json.dump(to_jsonable(obj), f, indent=2)
        f.write("\n")


def write_csv(path, columns: Mapping[str, Sequence]) -> None:
    """Columns of equal length to a CSV with a header row."""
    names = list(columns)
    cols = [np.asarray(columns[n]).reshape(-1) for n in names]
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in zip(*cols, strict=True):
            w.writerow([repr(float(v)) if np.issubdtype(type(v), np.floating) else v for v in row])
