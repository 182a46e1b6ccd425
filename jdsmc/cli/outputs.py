"""Where a command's files go and what it may do there: the ``--out`` check before any work
(:func:`check_out_dir`: writable, room, ownership, the lock), the file names each command writes
(:data:`OUTPUTS`), ``partial.json`` of an interrupted run, and the command that resumes a tune."""

from __future__ import annotations

import contextlib
from pathlib import Path

from jdsmc.common._errors import ConfigError

__all__ = ["OUTPUTS", "CHECKPOINTS", "check_checkpoints", "PARTIAL", "check_out_dir", "saving_partial", "resume_command"]


def resume_command(args) -> str:
    """The command line that continues this run: the user's own (every setting the checkpoint
    checks is in it), with ``--resume``, shell-quoted (a path with spaces survives a copy-paste)."""
    import shlex

    argv = [a for a in getattr(args, "argv", []) if a != "--resume"]
    return shlex.join(["jdsmc", *argv, "--resume"])


PARTIAL = "partial.json"


@contextlib.contextmanager
def saving_partial(out: str | Path, command: str, argv=None):
    """Ctrl-C inside: what the command had finished (:class:`jdsmc.common.Interrupted`'s
    ``partial``) is written to ``out/partial.json`` and the interrupt goes on with a message saying
    so (the CLI exits 130). The file is recorded under the run ``"<command> (interrupted)"`` of the
    manifest, so the previous complete run's files stay, and the next complete run removes it."""
    from jdsmc.common._errors import Interrupted
    from jdsmc.output._io import output_dir, write_json

    try:
        yield
    except Interrupted as err:
        if not isinstance(err.partial, dict):
            raise
        with output_dir(out, f"{command} (interrupted)", argv):
            write_json(Path(out) / PARTIAL, {"command": command, "interrupted": True, "note": str(err), "finished": err.partial})
        raise Interrupted(f"{err}; what it finished is in {Path(out) / PARTIAL}") from None


#: The files each command writes into ``--out`` (patterns; :func:`jdsmc.output.check_ownership` refuses
#: a file of these names that jdsmc did not write; tests/test_cli.py checks that every name a command's
#: module writes is here). Checkpoints are in :data:`CHECKPOINTS` instead: an interrupted tune's
#: checkpoint is jdsmc's though no manifest lists it, and ``--resume`` reads it.
OUTPUTS = {
    "simulate": ("trajectory_*.csv", "response_*.png", "metrics.json"),
    "montecarlo": ("per_seed.csv", "summary.json", "histogram*.png", "partial.json"),
    "tune": ("gains.json", "history*.csv", "cost.png", "responses.png", "heldout_hist.png", "envelope*.png", "envelope*.json", "schedule.png",
             "partial.json"),
    "worst-case": ("worst.json", "worst.png", "partial.json"),
    "pareto": ("pareto.json", "pareto.png", "knee_responses.png", "partial.json"),
    "compare": ("comparison.json", "comparison.md", "comparison.png", "partial.json"),
    "margins": ("margins.json", "margins.png"),
    "readiness": ("readiness.json", "readiness.md", "readiness.png", "readiness_envelope_*.png", "partial.json"),
    "envelope": ("envelope.json", "envelope*.png", "margins.png", "partial.json"),
    "glide": ("glide.json", "glide_*.png", "partial.json"),
    "export": ("*_controller.h", "*_controller.c", "golden*.csv", "golden_check.c", "*_controller*.fmu", "export.json"),  # * : --prefix
    "reproduce": ("fig*.png", "claims.json", "claims.md", "claims_summary.md"),
}


#: The checkpoints each command writes (patterns): jdsmc's own are known by their content, since no
#: manifest lists an interrupted run's (:func:`check_checkpoints`).
CHECKPOINTS = {"tune": ("checkpoint*.npz",), "readiness": ("readiness_checkpoint.json", "readiness_checkpoint_seeds.npz")}


def check_checkpoints(out: Path, patterns) -> None:
    """Refuse an ``--out`` holding a file under a checkpoint's name that is not a jdsmc checkpoint
    (:func:`tuning.checkpoint.is_checkpoint`): the tune would replace or delete it."""
    import fnmatch

    from tuning.checkpoint import is_checkpoint

    for p in sorted(out.iterdir()):
        if p.is_file() and any(fnmatch.fnmatchcase(p.name, pat) for pat in patterns) and not is_checkpoint(p):
            raise ConfigError(f"--out {out}: {p} is not a jdsmc checkpoint, and this command writes (and later removes) a file of that"
                              " name; jdsmc does not overwrite it: move it away or choose another --out")


def check_out_dir(out: str | Path, *, writes: float = 0.0, what: str = "this command", claim: bool = True) -> Path:
    """Refuse an ``--out`` that cannot be written before any work is done: an empty path, an
    existing file, a dangling link, a directory (or its first existing parent) that is not
    writable, one holding a ``manifest.json`` jdsmc did not write, one another running jdsmc holds,
    or a file system with less free space than the ``writes`` bytes the command's files will take.
    With ``claim`` (not for ``--dry-run``, which writes nothing) the directory is created and locked
    for this run (:func:`jdsmc.output.claim_out_dir`)."""
    import os

    from jdsmc.common._budget import require_disk

    if not str(out).strip():
        raise ConfigError("--out is empty: give a directory path (jdsmc never writes into the working directory by default)")
    out = Path(out)
    if out.is_symlink() and not out.exists():
        raise ConfigError(f"--out {out}: is a dangling symbolic link (to {os.readlink(out)}); give an existing directory or a new path")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is an existing file, not a directory; give a directory path")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"--out {out}: {probe} is a file, so the directory cannot be created")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: {probe} is not writable; choose another directory")
    require_disk(out, writes, what)
    from jdsmc.output._io import claim_out_dir, read_manifest

    if out.is_dir():
        read_manifest(out)  # a manifest jdsmc did not write: refused up front, before the work
        from jdsmc.output._io import check_ownership

        check_ownership(out, OUTPUTS.get(what, ()), what if what in OUTPUTS else None)  # the user's file, or another command's, under one of its names
        check_checkpoints(out, CHECKPOINTS.get(what, ()))
    if claim:
        claim_out_dir(out)
    return out
