"""What every ``jdsmc`` subcommand shares: the parser that fails with one line, typed arguments,
the progress bar, ``--law/--params`` parsing, and the options that pick a scenario and a law.

Each subcommand module (``jdsmc.cli``, ``tuning.cli``, ``jdsmc.reproduce``) exposes
``add_parser(subparsers)``, which registers its options and ``run(args) -> int``; :mod:`jdsmc.cli`
only dispatches.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

from jdsmc.errors import ConfigError, suggest

__all__ = [
    "Parser",
    "int_at_least",
    "positive_int",
    "progress_bar",
    "parse_params",
    "add_run_options",
    "add_distributed",
    "scenario_from_args",
    "schedule_from_args",
    "params_from_file",
    "check_out_dir",
    "resume_command",
]


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2 (the main parser's prog is the "jdsmc: error:" already printed)
        raise ConfigError(message if self.prog == "jdsmc" else f"{self.prog}: {message}")


def int_at_least(lo: int, name: str, hi: int | None = None):
    """An argparse type: an integer in ``[lo, hi)`` (its message becomes the one error line)."""

    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (must be >= {lo})") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"{v} must be >= {lo}")
        if hi is not None and v >= hi:
            raise argparse.ArgumentTypeError(f"{v} must be < {hi}")
        return v

    conv.__name__ = name
    return conv


def positive_int(name: str, hi: int | None = None):
    return int_at_least(1, name, hi)


def progress_bar(label: str):
    """Progress on stderr: a redrawn bar on a terminal, otherwise a line every 10 %."""
    start = time.perf_counter()
    tty = sys.stderr.isatty()
    shown = {"decile": -1}

    def show(done: int, total: int, extra: str = ""):
        frac = done / max(total, 1)
        el = time.perf_counter() - start
        if tty:
            sys.stderr.write(f"\r{label} [{'#' * int(30 * frac):<30}] {done}/{total} {el:5.1f}s {extra}\033[K")
            if done >= total:
                sys.stderr.write("\n")
        elif int(10 * frac) > shown["decile"]:
            shown["decile"] = int(10 * frac)
            sys.stderr.write(f"{label} {done}/{total} {el:5.1f}s {extra}\n")
        sys.stderr.flush()

    return show


def _check_in_working_precision(flag: str, name: str, text: str, v: float, law) -> None:
    """One validation, in the precision the runs use: a value that is feasible as typed but not once
    rounded to it (``c1=1e-50`` is 0 in float32, ``g=1.99999999999`` is 2) is refused, saying so."""
    import jax.numpy as jnp
    import numpy as np

    dtype = jnp.result_type(float)
    rounded = float(np.asarray(v, dtype))
    if rounded == v:
        return
    spec = next(p for p in law.specs if p.name == name)
    why = spec.check(rounded)
    if why is not None and spec.check(v) is None:
        raise ConfigError(f"{flag} {name}={text}: is {rounded!r} in {np.dtype(dtype).name} (the precision of every run): {why}")


def parse_params(text: str | None, law, base, *, flag: str = "--params"):
    """``"c1=5,c2=1"`` (any subset, each name once, overriding ``base``), or a preset name:
    ``paper`` / ``improved`` (the paper's Fig. 7 gains) or ``traditional`` (Fig. 6)."""
    from jdsmc.laws import PAPER_IMPROVED, PAPER_TRADITIONAL

    if text is None:
        return base
    presets = {"paper": PAPER_IMPROVED, "improved": PAPER_IMPROVED, "traditional": PAPER_TRADITIONAL}
    if text.strip() in presets:
        preset = presets[text.strip()]
        if law.params_type is not type(preset):
            raise ConfigError(f"{flag} {text}: a preset of the SMC laws; law {law.name} takes {', '.join(law.param_names)}")
        return law.params(**{k: v for k, v in preset.as_dict().items() if k in law.free_names})
    items = [p.strip() for p in text.split(",") if p.strip()]
    if not items:
        raise ConfigError(f"{flag} is empty: give name=value pairs, e.g. {', '.join(f'{n}=...' for n in law.free_names[:2])}")
    values = law.as_dict(base)
    noun = "gain" if law.params_type.__name__ == "Gains" else "parameter"
    given = set()
    for item in items:
        name, sep, val = item.partition("=")
        name = name.strip()
        if not sep:
            raise ConfigError(f"{flag} item {item!r}: write name=value, e.g. {law.free_names[0]}=1.0")
        if name not in law.param_names:
            raise ConfigError(
                f"{flag}: unknown {noun} {name!r} of law {law.name}{suggest(name, law.param_names)};"
                f" its {noun}s are {', '.join(law.param_names)}"
            )
        if name in given:
            raise ConfigError(f"{flag}: {name} is given twice; give each parameter once")
        given.add(name)
        try:
            values[name] = float(val)
        except ValueError:
            raise ConfigError(f"{flag} {name}={val!r}: not a number") from None
        _check_in_working_precision(flag, name, val, values[name], law)
    pinned = dict(law.fixed)
    return law.params(**{k: v for k, v in values.items() if k not in pinned or k in given})


def add_run_options(sp, default_scenario: str, *, out_required: bool = True, from_file: bool = True) -> None:
    """``--scenario``, ``--law``, ``--params`` (alias ``--gains``), ``--from`` (a gains.json),
    ``--switching``, ``--width``, ``--observer-input`` and ``--out``."""
    from jdsmc.laws import OBSERVER_INPUTS, SWITCHING

    sp.add_argument("--scenario", default=default_scenario, help="built-in name or a .toml file (default %(default)s)")
    sp.add_argument("--law", help="control law (default: the scenario's); jdsmc.laws.names() lists them")
    sp.add_argument("--params", "--gains", dest="params", help="c1=5,c2=1,... (any subset over the scenario's), or paper / traditional")
    if from_file:
        sp.add_argument("--from", dest="from_file", help="take the law and parameters (or gain schedule) from a gains.json of jdsmc tune")
    sp.add_argument("--switching", choices=SWITCHING, help="override the scenario's switching function")
    sp.add_argument("--width", type=float, help="switching width for sat/tanh/frac (units of s)")
    sp.add_argument("--observer-input", choices=OBSERVER_INPUTS, help="what the SMC observer subtracts: the commanded u (paper) or the limiter's applied u")
    if out_required:
        sp.add_argument("--out", required=True, help="output directory")
    add_dry_run(sp)


def add_distributed(sp) -> None:
    """``--distributed`` and its explicit coordinates (:mod:`jdsmc.distributed`)."""
    sp.add_argument("--distributed", action="store_true",
                    help="one run over several processes / hosts (jax.distributed; SLURM and Open MPI are detected); only process 0 writes --out")
    sp.add_argument("--coordinator", help="with --distributed: HOST:PORT of process 0 (else detected)")
    sp.add_argument("--num-processes", type=positive_int("num-processes", 4097), help="with --distributed: how many processes")
    sp.add_argument("--process-id", type=int_at_least(0, "process-id", 4096), help="with --distributed: this process's index, 0 .. N-1")
    sp.add_argument("--join-timeout", type=positive_int("join-timeout", 86401), default=120,
                    help="with --distributed: seconds to wait for every process to join (default %(default)s)")


def add_dry_run(sp) -> None:
    sp.add_argument(
        "--dry-run", action="store_true",
        help="check the scenario, the options, --out, memory and disk as a run would, print the plan, and exit (0 or 2)",
    )


def dry_run(scn, out, plan: str) -> int:
    """What ``--dry-run`` prints once every check a run makes before its work has passed."""
    params = ", ".join(f"{k}={v:g}" for k, v in scn.law.as_dict(scn.params).items())
    print(f"dry run, all checks passed: {plan}")
    print(f"  scenario {scn.name}: N = {scn.N} samples (T = {scn.T:g} s), commands {', '.join(scn.command_labels)}")
    print(f"  law {scn.law.name} ({params}), switching {scn.law.switching}")
    print(f"  would write into {out}/")
    return 0


def scenario_from_args(args):
    """The scenario with the command line's law, switching and observer options, and its parameters."""
    import dataclasses
    import math

    from jdsmc import laws
    from jdsmc.scenario import load_scenario

    scn = load_scenario(args.scenario)
    law = scn.law
    if getattr(args, "law", None):
        law = laws.carry_over(law, laws.get(args.law))
    changes = {}
    if getattr(args, "switching", None):
        changes["switching"] = args.switching
    if getattr(args, "width", None) is not None:
        if not (math.isfinite(args.width) and args.width > 0):
            raise ConfigError(f"--width {args.width}: must be finite and > 0")
        changes["width"] = args.width
    if getattr(args, "observer_input", None):
        if "g" not in law.param_names:
            raise ConfigError(f"--observer-input {args.observer_input}: law {law.name} has no disturbance observer; drop the option"
                              " (it applies to the SMC laws)")
        changes["observer_input"] = args.observer_input
    law = law.replace(**changes) if changes else law
    base = scn.params
    if law.params_type is not type(base):
        base = law.params()
    elif law.fixed:
        base = law.params(**{k: v for k, v in law.as_dict(base).items() if k in law.free_names})
    if getattr(args, "from_file", None):
        if getattr(args, "params", None):
            raise ConfigError("--from and --params both give the parameters; give one")
        law, params, sched = params_from_file(args.from_file, dataclasses.replace(scn, law=law), law_given=bool(getattr(args, "law", None)))
        if sched is not None:
            from jdsmc.schedule import schedule_params

            params = law.params(**law.as_dict(schedule_params(law, sched, scn.plant.Q, scn.T)))  # read at the scenario's own Q
    else:
        params = parse_params(getattr(args, "params", None), law, base)
    law.check(params, scn.model())
    return dataclasses.replace(scn, law=law, params=params)


def params_from_file(path, scn, *, law_given: bool = False):
    """``--from``: :func:`jdsmc.gains.read_gains` (the law, parameters and schedule of a gains.json)."""
    from jdsmc.gains import read_gains

    return read_gains(path, scn, law_given=law_given)


def schedule_from_args(args, scn):
    """The gain schedule of ``--from``'s gains.json, or ``None`` (no ``--from``, or fixed gains)."""
    if not getattr(args, "from_file", None):
        return None
    return params_from_file(args.from_file, scn, law_given=True)[2]


def resume_command(args) -> str:
    """The command line that continues this run: the user's own (every setting the checkpoint
    checks is in it), with ``--resume``, shell-quoted (a path with spaces survives a copy-paste)."""
    import shlex

    argv = [a for a in getattr(args, "argv", []) if a != "--resume"]
    return shlex.join(["jdsmc", *argv, "--resume"])


PARTIAL = "partial.json"


@contextlib.contextmanager
def saving_partial(out: str | Path, command: str, argv=None):
    """Ctrl-C inside: what the command had finished (:class:`jdsmc.errors.Interrupted`'s
    ``partial``) is written to ``out/partial.json`` and the interrupt goes on with a message saying
    so (the CLI exits 130). The file is recorded under the run ``"<command> (interrupted)"`` of the
    manifest, so the previous complete run's files stay, and the next complete run removes it."""
    from jdsmc.errors import Interrupted
    from jdsmc.io import output_dir, write_json

    try:
        yield
    except Interrupted as err:
        if not isinstance(err.partial, dict):
            raise
        with output_dir(out, f"{command} (interrupted)", argv):
            write_json(Path(out) / PARTIAL, {"command": command, "interrupted": True, "note": str(err), "finished": err.partial})
        raise Interrupted(f"{err}; what it finished is in {Path(out) / PARTIAL}") from None


#: The files each command writes into ``--out`` (patterns; :func:`jdsmc.io.check_ownership` refuses
#: a file of these names that jdsmc did not write). Checkpoints are not listed: an interrupted
#: tune's checkpoint is jdsmc's though no manifest lists it, and ``--resume`` reads it.
OUTPUTS = {
    "simulate": ("trajectory_*.csv", "response_*.png", "metrics.json"),
    "montecarlo": ("per_seed.csv", "summary.json", "histogram*.png", "partial.json"),
    "tune": ("gains.json", "history*.csv", "cost.png", "responses.png", "heldout_hist.png", "envelope*.png", "envelope*.json", "partial.json"),
    "worst-case": ("worst.json", "worst.png", "partial.json"),
    "pareto": ("pareto.json", "pareto.png", "knee_responses.png", "partial.json"),
    "compare": ("comparison.json", "comparison.md", "comparison.png", "partial.json"),
    "margins": ("margins.json", "margins.png"),
    "readiness": ("readiness.json", "readiness.md", "readiness.png", "partial.json"),
    "envelope": ("envelope.json", "envelope*.png", "margins.png", "partial.json"),
    "glide": ("glide.json", "glide_*.png", "partial.json"),
    "export": ("jdsmc_controller.h", "jdsmc_controller.c", "golden*.csv", "golden_check.c", "export.json"),
    "reproduce": ("fig*.png", "claims.json", "claims.md", "claims_summary.md"),
}


def check_out_dir(out: str | Path, *, writes: float = 0.0, what: str = "this command", claim: bool = True) -> Path:
    """Refuse an ``--out`` that cannot be written before any work is done: an empty path, an
    existing file, a dangling link, a directory (or its first existing parent) that is not
    writable, one holding a ``manifest.json`` jdsmc did not write, one another running jdsmc holds,
    or a file system with less free space than the ``writes`` bytes the command's files will take.
    With ``claim`` (not for ``--dry-run``, which writes nothing) the directory is created and locked
    for this run (:func:`jdsmc.io.claim_out_dir`)."""
    import os

    from jdsmc.budget import require_disk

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
    from jdsmc.io import claim_out_dir, read_manifest

    if out.is_dir():
        read_manifest(out)  # a manifest jdsmc did not write: refused up front, before the work
        from jdsmc.io import check_ownership

        check_ownership(out, OUTPUTS.get(what, ()), what if what in OUTPUTS else None)  # the user's file, or another command's, under one of its names
    if claim:
        claim_out_dir(out)
    return out
