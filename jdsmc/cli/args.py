"""The argparse plumbing every ``jdsmc`` subcommand shares: the parser that fails with one line,
typed arguments, the progress bar, and the options that pick a scenario and a law (what they
change in the scenario: :mod:`jdsmc.cli.overrides`; where the files go: :mod:`jdsmc.cli.outputs`).

Each subcommand module (``jdsmc.cli``, ``tuning.cli``, ``jdsmc.analysis``) exposes
``add_parser(subparsers)``, which registers its options and ``run(args) -> int``; :mod:`jdsmc.cli`
only dispatches.
"""

from __future__ import annotations

import argparse
import sys
import time

from jdsmc.common._errors import ConfigError

__all__ = ["Parser", "int_at_least", "positive_int", "progress_bar", "add_run_options", "add_distributed", "add_dry_run", "dry_run"]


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
    """``--distributed`` and its explicit coordinates (:mod:`jdsmc.common`)."""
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
