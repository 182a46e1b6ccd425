"""Output files: never half-written, mode from the umask, and a manifest per output directory.

* Every file is written to a temporary file beside it, then renamed over it (:func:`atomic_path`),
  so a reader, an interrupt or a full disk never leaves a half-written file under its final name.
  The file gets the mode an ``open()`` would give it (``0o666`` less the umask), not the
  temporary file's 0600.
* A write the file system refuses (full disk, quota, read-only) is one :class:`OutputError`
  naming the file: the partial temporary is removed; outside a command's output directory the
  files written before it stay complete.
* A run's files replace the previous run's all together or not at all: inside :func:`output_dir`
  each is written beside its final name, the manifest last, and the run switches to them when it
  completes (renames, and the removal of the previous run's files it did not write again, with
  Ctrl-C held); an interrupt, a full disk or an error before that leaves the directory as it was.
  A tune's progress is written at once (``atomic_path(..., immediate=True)``) and removed at the
  switch (:func:`remove_at_commit`).
* A command's files are listed in ``DIR/manifest.json`` (:func:`output_dir`), per command. When a
  command completes, the files the same command's previous run listed and this run did not write
  again (another scenario's ``trajectory_*.csv``, say) are removed, so a rerun never mixes two runs'
  outputs; another command's files (a tune's ``gains.json`` beside a simulate) stay, and a file the
  run read is never removed, nor is a file whose size or modification time differs from what the
  manifest recorded (``stamps``: changed since, or listed by a manifest jdsmc did not write).
  Files no manifest lists (the user's own) are never touched, and a
  ``manifest.json`` jdsmc did not write makes jdsmc leave the directory alone (the CLI refuses such
  an ``--out``). A run that fails or is interrupted changes neither the manifest nor the old files.
* A running command holds a lock on its ``--out`` (:func:`claim_out_dir`): a second run into the
  same directory is refused with one line. Taking the lock removes the temporaries a killed run
  (SIGKILL: no handler runs) left mid-write; nothing else of a killed run is half-written.
"""

from __future__ import annotations

import atexit
import contextlib
import csv
import datetime
import errno
import json
import math
import os
import re
import signal
import sys
import tempfile
import threading
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from jdsmc.common._errors import ConfigError, Interrupted
from jdsmc.output._manifest import LOCK, MANIFEST, check_ownership, read_manifest, stamp, unchanged

__all__ = ["atomic_path", "remove_at_commit", "write_json", "write_csv", "to_jsonable", "write_text", "output_dir", "claim_out_dir", "release_out_dirs", "OutputError", "read_manifest",
           "check_ownership", "MANIFEST", "LOCK"]

_SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
_RECORDERS: list = []  # the open output directories (_Run, innermost last): each records the files written into it


class OutputError(ConfigError):
    """An output file could not be written (full disk, permissions): the message names the file."""


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


class _Run:
    """An open output directory (:func:`output_dir`): the files its run wrote, and those staged
    beside their final names until the run completes (the commit protocol)."""

    def __init__(self, root: Path):
        self.root = root
        self.files: list[str] = []
        self.staged: dict[str, str] = {}  # final name -> its temporary, renamed at the commit
        self.scratch: set[str] = set()  # files written at once that the commit removes (a tune's progress)


@contextlib.contextmanager
def sigint_deferred():
    """Hold SIGINT (main thread, POSIX) while something must not be cut in two (a checkpoint inside
    ``np.savez``, a run's switch to its new files); the held signal is delivered when it is done."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _run_of(path: Path) -> _Run | None:
    """The open output directory ``path`` is written into (innermost first), if any."""
    return next((r for r in reversed(_RECORDERS) if path.resolve().parent == r.root), None)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, immediate: bool = False) -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically. Inside
    a command's :func:`output_dir` the replacement waits for the run to complete (all of a run's
    files replace the previous run's, or none do); ``immediate`` replaces at once (a checkpoint,
    which must survive the run's interruption)."""
    path = Path(path)
    run = _run_of(path)
    if _RECORDERS and run is None:
        # inside a command's output directory every file it writes lands directly in it (no label,
        # name or path from a scenario may lead elsewhere or make subfolders)
        raise OutputError(f"writing {path}: outside the output directory {_RECORDERS[-1].root}; a file name must not contain a path")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if _PENDING and str(path.parent.resolve()) in _PENDING:
            _lock(path.parent)  # the first file of a claimed new --out: its own lock now (the path lock held it until here)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        os.chmod(tmp, _file_mode())
    except OSError as err:
        raise _output_error(path, err) from None
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        if run is None or immediate:
            os.replace(tmp, path)
        else:
            with contextlib.suppress(FileNotFoundError):  # written twice in one run: the last one counts
                os.unlink(run.staged.pop(path.name, ""))
            run.staged[path.name] = tmp
    except BaseException as err:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise _output_error(path, err) from None
        raise
    for r in _RECORDERS:
        with contextlib.suppress(ValueError):
            r.files.append(str(path.resolve().relative_to(r.root)))


def remove_at_commit(path: str | os.PathLike) -> None:
    """``path`` (written with ``immediate``) is scratch of the run in progress: removed once the
    run's files are switched to (a tune's progress checkpoint, which the finished checkpoint
    replaces), kept if the run is interrupted first; outside a command's :func:`output_dir`, at once."""
    path = Path(path)
    run = _run_of(path)
    if run is None:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    else:
        run.scratch.add(path.name)


def _discard(run: _Run) -> None:
    for tmp in run.staged.values():
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    run.staged.clear()


def _commit(run: _Run, stale: Sequence[str] = ()) -> None:
    """Switch to the run's staged files (its manifest last) and remove the previous run's ``stale``
    ones and the run's scratch: renames and unlinks within one directory, with Ctrl-C held, so an
    interrupt sees the previous run's files and manifest or this run's, never a mix."""
    with sigint_deferred():
        for name, tmp in list(run.staged.items()):
            try:
                os.replace(tmp, run.root / name)
            except OSError as err:
                _discard(run)
                raise _output_error(run.root / name, err) from None
            del run.staged[name]
        for name in (*run.scratch, *stale):
            with contextlib.suppress(FileNotFoundError):
                (run.root / name).unlink()


def _output_error(path: Path, err: OSError) -> OutputError:
    if err.errno in _SPACE:
        return OutputError(
            f"writing {path}: {err.strerror} (no space left for it); the partial file was removed, and a run's files"
            " replace the previous run's only when all are written; free space (or choose another --out) and run again"
        )
    return OutputError(f"writing {path}: {err.strerror or err}; choose another --out or fix its permissions")


_LOCKS: dict[str, int] = {}
_PATH_LOCKS: dict[str, int] = {}  # the locks keyed by an --out's path (claim_out_dir)
_PENDING: set[str] = set()  # claimed --out directories that do not exist yet
_CREATED: set[str] = set()  # claimed --out directories this process made (removed again if it leaves them empty)


def claim_out_dir(out: str | os.PathLike) -> None:
    """Make ``out`` this process's for the run, before any work: refuse a directory whose ``manifest.json``
    jdsmc did not write, and lock it, so a second jdsmc run into the same ``--out`` is refused with one
    line. Two locks, both released by the kernel when the process ends, however it ends: one keyed by the
    resolved path, kept in the temporary directory (it holds for an ``--out`` not made yet: a failed run
    leaves no directory), and ``out/.jdsmc.lock`` (the holder's pid), taken at once for an existing
    directory, at the first file written into a new one (:func:`atomic_path`)."""
    root = Path(out)
    _path_lock(root)
    if root.is_dir():
        read_manifest(root)
        _lock(root)
    else:
        _PENDING.add(str(root.resolve()))


def _hold(fd: int, root: Path) -> None:
    """Take the exclusive lock of the open lock file ``fd`` and write this process's pid in it; a
    lock another process holds is one :class:`ConfigError` naming its pid (``fd`` closed)."""
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        try:
            pid = os.read(fd, 32).decode(errors="replace").strip()
        finally:
            os.close(fd)
        raise ConfigError(f"--out {root}: in use by another running jdsmc (pid {pid or '?'}); wait for it to finish or choose another --out") from None
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())


def _path_lock(root: Path) -> None:
    import hashlib

    key = str(root.resolve())
    if key in _PATH_LOCKS:
        return
    try:
        folder = Path(tempfile.gettempdir()) / f"jdsmc-locks-{os.getuid()}"
        folder.mkdir(mode=0o700, exist_ok=True)
        fd = os.open(folder / (hashlib.sha256(key.encode()).hexdigest()[:32] + ".lock"), os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        return  # no private temporary directory: the lock inside the --out still holds once it exists
    _hold(fd, root)
    _PATH_LOCKS[key] = fd


def _lock(root: Path) -> None:
    key = str(root.resolve())
    if key in _PENDING:
        _CREATED.add(key)
    _PENDING.discard(key)
    if key in _LOCKS:
        return
    try:
        fd = os.open(root / LOCK, os.O_RDWR | os.O_CREAT, _file_mode())
    except OSError as err:
        raise _output_error(root / LOCK, err) from None
    _hold(fd, root)
    _LOCKS[key] = fd
    _remove_stale_temporaries(root)


#: The name :func:`atomic_path` gives a temporary of a file jdsmc writes (JSON, CSV, figures,
#: tables, checkpoints): ``.<name>.<8 characters of mkstemp>.tmp``.
_TEMPORARY = re.compile(r"\..+\.(json|csv|png|svg|md|npz|c|h)\.[A-Za-z0-9_]{8}\.tmp")


def _remove_stale_temporaries(root: Path) -> None:
    """Temporaries of :func:`atomic_path` left by a run that was killed mid-write (SIGKILL, power
    loss: no handler ran). Called with the lock held, so no live jdsmc is writing them."""
    for p in root.iterdir():
        if _TEMPORARY.fullmatch(p.name) and p.is_file():
            with contextlib.suppress(OSError):
                p.unlink()


def release_out_dirs() -> None:
    """Release every ``--out`` this process claimed (the CLI calls it when a command ends; also at exit)."""
    for key, fd in list(_LOCKS.items()):
        with contextlib.suppress(OSError):
            (Path(key) / LOCK).unlink()
        with contextlib.suppress(OSError):
            os.close(fd)
        del _LOCKS[key]
        if key in _CREATED:  # a new --out that a failed run left empty goes again (issue 50: it held only the lock)
            with contextlib.suppress(OSError):
                os.rmdir(key)  # only if empty
    for key, fd in list(_PATH_LOCKS.items()):  # the file stays (unlinking a locked file would let two runs lock two files)
        with contextlib.suppress(OSError):
            os.close(fd)
        del _PATH_LOCKS[key]
    _PENDING.clear()
    _CREATED.clear()


atexit.register(release_out_dirs)


def _abandon(run: _Run, err: BaseException, command: str, out) -> None:
    """The run failed before its switch: none of its staged files replace the previous run's. A
    Ctrl-C while they were being written says so (the caller re-raises anything else)."""
    writing = bool(run.staged)
    _discard(run)
    if writing and type(err) is KeyboardInterrupt:

        raise Interrupted(f"interrupted while writing the {command} run's files in {out}: none of them replaced the previous"
                          " run's, the directory is as it was") from None


@contextlib.contextmanager
def output_dir(out: str | os.PathLike, command: str, argv: Sequence[str] | None = None) -> Iterator[Path]:
    """Record the files a ``command`` writes into ``out``; on success write ``out/manifest.json``
    and remove the files that the same command's previous run in ``out`` wrote and this run did
    not (module docstring). Files of other commands' runs stay (and stay listed); a file this run
    read (an argument that is a file in ``out``, e.g. ``--from out/gains.json``) is never removed;
    a manifest jdsmc did not write is left alone and nothing is removed."""
    root = Path(out).resolve()
    argv = list(sys.argv[1:] if argv is None else argv)
    run = _Run(root)
    _RECORDERS.append(run)
    try:
        yield Path(out)
    except BaseException as err:
        _abandon(run, err, command, out)
        raise
    finally:
        _RECORDERS.remove(run)
    try:
        old = read_manifest(root) or {"runs": {}, "meta": {}}
    except ConfigError as err:
        _commit(run)
        print(f"note: {err}; this run's manifest was not written", file=sys.stderr)
        return
    written = sorted(set(run.files) - run.scratch)
    inputs = {Path(a).resolve().name for a in argv if Path(a).is_file() and Path(a).resolve().parent == root}
    # a complete run replaces the same command's previous run, and the partial.json its interrupted run left
    mine = (command, f"{command} (interrupted)")
    removed = sorted({name for r in mine for name in old["runs"].get(r, [])
                      if name not in written and name not in inputs and (root / name).is_file() and unchanged(root, old["meta"].get(r, {}), name)})
    runs = {c: [f for f in fs if f not in written and (root / f).is_file()] for c, fs in old["runs"].items() if c not in mine}
    runs = {c: fs for c, fs in runs.items() if fs}
    finished = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    # a rename keeps a file's size and time: the stamps of the staged files are those of the final ones
    stamps = {f: stamp(Path(run.staged[f]) if f in run.staged else root / f) for f in written}
    _RECORDERS.append(run)
    try:  # the manifest is the run's last staged file: the switch replaces files and manifest together
        write_json(root / MANIFEST, {
            "written_by": "jdsmc",
            "command": command,
            "argv": argv,
            "finished": finished,
            "files": sorted(set(written) | {f for fs in runs.values() for f in fs}),
            "removed_from_previous_run": removed,
            "runs": {**{c: {**old["meta"].get(c, {}), "files": fs} for c, fs in runs.items()},
                     command: {"argv": argv, "finished": finished, "files": written, "stamps": stamps}},
        })
    except BaseException as err:
        _abandon(run, err, command, out)
        raise
    finally:
        _RECORDERS.remove(run)
    _commit(run, removed)
    if removed:
        print(f"note: removed {len(removed)} file(s) of the previous {command} run in {out} ({', '.join(removed)}); see {MANIFEST}",
              file=sys.stderr)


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


def write_text(path, text: str) -> None:
    """``text`` as a UTF-8 file, newlines as given."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)


def write_csv(path, columns: Mapping[str, Sequence]) -> None:
    """Columns of equal length to a CSV with a header row."""
    names = list(columns)
    cols = [np.asarray(columns[n]).reshape(-1) for n in names]
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in zip(*cols, strict=True):
            w.writerow([repr(float(v)) if np.issubdtype(type(v), np.floating) else v for v in row])
