"""An output directory's ``manifest.json``: which run of which command wrote which file, with
each file's size and time right after the run (``stamps``), and the ownership rule read from it:
a file jdsmc did not write, or that changed since, is not jdsmc's to overwrite or remove
(:func:`check_ownership`). :func:`jdsmc.output.output_dir` writes the manifest as its run's last file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

from jdsmc.common._errors import ConfigError

__all__ = ["MANIFEST", "LOCK", "read_manifest", "check_ownership", "stamp", "unchanged"]

MANIFEST = "manifest.json"
#: The lock a running command holds on its ``--out`` (:func:`jdsmc.output.claim_out_dir`).
LOCK = ".jdsmc.lock"
#: The keys of the manifests jdsmc wrote before they carried ``written_by``.
_LEGACY_KEYS = {"command", "argv", "finished", "files", "removed_from_previous_run"}


def read_manifest(root: Path) -> dict | None:
    """``root``'s manifest as ``{"runs": {command: [files]}, ...}`` if jdsmc wrote it, ``None`` if
    there is none; a :class:`ConfigError` if there is one jdsmc did not write (left alone)."""
    path = root / MANIFEST
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        data = None
    ours = isinstance(data, dict) and (data.get("written_by") == "jdsmc" or set(data) == _LEGACY_KEYS)
    if not ours:
        raise ConfigError(f"--out {root}: holds a {MANIFEST} that jdsmc did not write; jdsmc leaves it and the files it"
                          " lists alone: choose another --out (or move that file)")
    runs = data.get("runs") if isinstance(data.get("runs"), dict) else {str(data.get("command")): {"files": data.get("files", [])}}
    return {"runs": {str(c): _names(r.get("files", []) if isinstance(r, dict) else []) for c, r in runs.items()},
            "meta": {str(c): r for c, r in runs.items() if isinstance(r, dict)}}


def stamp(path: Path) -> list[int]:
    """What identifies a file jdsmc wrote: ``[bytes, mtime_ns]`` right after the run."""
    st = path.stat()
    return [st.st_size, st.st_mtime_ns]


def unchanged(root: Path, meta: dict, name: str) -> bool:
    """``name`` is still the file a previous run recorded: its stamp in the manifest matches. A
    manifest that lists a file without its stamp (forged, or from before stamps) proves nothing,
    and a file changed since (edited, replaced by the user's own) is no longer jdsmc's."""
    recorded = meta.get("stamps", {}).get(name) if isinstance(meta.get("stamps"), dict) else None
    try:
        return recorded is not None and list(recorded) == stamp(root / name)
    except (OSError, TypeError):
        return False


def _names(files) -> list[str]:
    """The plain file names of a manifest list (no paths, nothing odd)."""
    return [f for f in files if isinstance(f, str) and "/" not in f and f not in ("", ".", "..", MANIFEST, LOCK)] if isinstance(files, list) else []


def check_ownership(out: str | os.PathLike, patterns: Sequence[str], command: str | None = None) -> None:
    """Before any work: refuse an ``--out`` holding a file the command would write (a name matching
    one of ``patterns``) that jdsmc did not write, i.e. that no run of its manifest lists with the
    size and time it left (the user's own ``metrics.json``, a hand-edited ``gains.json``), or that
    another command's run in it owns (``margins`` then ``envelope`` would both write
    ``margins.png``). One :class:`ConfigError` naming the file; nothing is overwritten.

    Raises:
        ConfigError: naming the file and the fix.
    """
    import fnmatch

    root = Path(out)
    if not root.is_dir() or not patterns:
        return
    manifest = read_manifest(root) or {"runs": {}, "meta": {}}
    for p in sorted(root.iterdir()):
        if not p.is_file() or not any(fnmatch.fnmatchcase(p.name, pat) for pat in patterns):
            continue
        runs = [r for r, files in manifest["runs"].items() if p.name in files]
        meta = [manifest["meta"].get(r, {}) for r in runs]
        ours = any(unchanged(root, m, p.name) or "stamps" not in m for m in meta)  # a manifest from before stamps: as it says
        if not ours:
            why = "changed since jdsmc wrote it" if runs else "not written by jdsmc (no manifest.json lists it)"
            raise ConfigError(f"--out {root}: {p} is {why}, and this command writes a file of that name; jdsmc does not"
                              " overwrite it: move it away or choose another --out")
        others = sorted({r for r in runs if r.split(" (")[0] != command})
        if command is not None and others:
            raise ConfigError(f"--out {root}: {p.name} belongs to the {others[0]} run in this directory, and {command} writes a file of"
                              " that name; give each command its own --out")
