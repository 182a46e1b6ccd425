"""The ``jdsmc`` command: simulate, montecarlo, tune, compare, worst-case, pareto, margins, readiness, envelope, glide, export, reproduce, bench.

Each subcommand writes into ``--out DIR``, prints a short human summary, and on bad input exits
with status 2 and one line (no traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from jdsmc import _startup
from jdsmc._xla_guard import FLAGS
from jdsmc.cli.args import Parser
from jdsmc.common._cache import enable_compilation_cache
from jdsmc.common._compile import FAST_FLAGS, compile_fast_if_asked, restore_xla_flags
from jdsmc.common._distributed import initialize, is_main
from jdsmc.common._errors import ConfigError
from jdsmc.common._plugins import load_plugin
from jdsmc.output._io import release_out_dirs

__all__ = ["main", "console", "build_parser"]

#: The commands in the order ``jdsmc --help`` lists them: one module of this package each.
COMMANDS = ("simulate", "montecarlo", "tune", "worst_case", "pareto", "compare", "margins", "readiness", "envelope", "glide", "export", "reproduce",
            "bench")


def build_parser() -> argparse.ArgumentParser:
    import importlib

    p = Parser(prog="jdsmc", description=__doc__.splitlines()[0])
    p.add_argument("--plugin", action="append", default=[], metavar="PATH_OR_MODULE",
                   help="import a .py file or a module first: a user's plant kinds and laws (repeatable; anywhere on the line;"
                        " also JDSMC_PLUGINS, a scenario's plugins = [...] and the jdsmc.plants / jdsmc.laws entry points)")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name in COMMANDS:
        importlib.import_module(f"jdsmc.cli.{name}").add_parser(sub)
    return p


def _take_plugins(argv: list[str]) -> list[str]:
    """``argv`` without its ``--plugin X`` / ``--plugin=X`` options, each plugin loaded (before the
    parser is built: a plugin's laws are ``--law`` choices, its kinds scenario keys)."""
    rest, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a == "--plugin":
            if i + 1 >= len(argv):
                raise ConfigError("--plugin needs a value: a .py file or a module name")
            load_plugin(argv[i + 1])
            i += 2
            continue
        if a.startswith("--plugin="):
            load_plugin(a.partition("=")[2])
        else:
            rest.append(a)
        i += 1
    return rest


def _check_xla_flags() -> None:
    """Garbage in ``XLA_FLAGS`` makes XLA abort the process when JAX starts (a fatal C++ log line,
    exit 1, mid-run). Where the variable is set, a child process starts JAX first (about a
    second) and its complaint becomes one ConfigError."""
    import subprocess

    flags = os.environ.get("XLA_FLAGS", "")
    if all((t.startswith("--xla_force_host_platform_device_count=") and t.partition("=")[2].isdigit()) or t in FLAGS + FAST_FLAGS for t in flags.split()):
        return  # unset, or only the device count the benchmarks and multi-device runs set and jdsmc's own flags
    probe = subprocess.run([sys.executable, "-c", "import jax; jax.devices()"], capture_output=True, text=True, timeout=300)
    if probe.returncode != 0:
        lines = [ln for ln in probe.stderr.strip().splitlines() if ln.strip()]
        why = next((ln.split("] ", 1)[1] for ln in lines if "XLA_FLAGS" in ln and "] " in ln), lines[-1] if lines else "JAX did not start")
        raise ConfigError(f"XLA_FLAGS={flags!r}: {why}; fix it (flags are --xla_name=value) or unset XLA_FLAGS")


def _one_line(text: str) -> str:
    """Control characters (a newline in a user's value, say) shown escaped: the error stays one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _run_distributed(args) -> int:
    """Join the multi-process run; process 0 runs as usual, the others compute the same with their
    files going to a scratch directory (removed) and their prints discarded."""
    import contextlib
    import io
    import shutil
    import tempfile

    if not args.distributed:
        raise ConfigError("--coordinator / --num-processes / --process-id need --distributed")
    if getattr(args, "resume", False):  # only process 0 keeps the checkpoint; the others could not read it
        raise ConfigError("--resume with --distributed is not supported: resume the run in one process (without --distributed)")
    initialize(args.coordinator, args.num_processes, args.process_id, timeout_s=args.join_timeout)
    restore_xla_flags()
    if is_main():
        return args.run(args)
    scratch = tempfile.mkdtemp(prefix="jdsmc-worker-")
    try:
        args.out = str(Path(scratch) / "out")
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            return args.run(args)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _interrupt_in_a_callback(unraisable) -> None:
    """A Ctrl-C that lands inside a callback Python cannot raise from (JAX's garbage-collection
    callback, say) would be printed as "Exception ignored ... KeyboardInterrupt" with a traceback,
    and the interrupt lost. Deliver it to the main thread instead, where the command's own Ctrl-C
    handling saves what it finished and exits 130."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        import _thread
        import threading

        # from another thread, a moment later: raised here, it would be "ignored" in this hook too
        threading.Timer(0.05, _thread.interrupt_main).start()
        return
    sys.__unraisablehook__(unraisable)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    previous_hook, sys.unraisablehook = sys.unraisablehook, _interrupt_in_a_callback
    try:
        if _startup.take():  # a Ctrl-C while jdsmc was starting (jdsmc/_startup.py): nothing has run
            raise KeyboardInterrupt
        enable_compilation_cache()
        if argv[:1] == ["bench"]:  # its arguments go to the benchmark script as they are
            from jdsmc.cli import bench

            return bench.run(argparse.Namespace(rest=argv[1:]))
        args = build_parser().parse_args(_take_plugins(argv))
        args.argv = list(argv)
        _check_xla_flags()
        compile_fast_if_asked()  # JDSMC_XLA=fast: run-once programs compiled fast (jdsmc/common/_compile.py); XLA_FLAGS put back once JAX starts
        if getattr(args, "distributed", False) or getattr(args, "coordinator", None) or getattr(args, "num_processes", None) is not None:
            return _run_distributed(args)
        restore_xla_flags()
        return args.run(args)
    except ConfigError as err:
        print(f"jdsmc: error: {_one_line(str(err))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        msg = str(err)
        if not msg:  # a bare Ctrl-C: no part of the run had finished (a finished part says what it kept)
            msg = "interrupted before any part of the run had finished; nothing was kept or changed"
        print(f"jdsmc: {msg if msg.startswith('interrupted') else 'interrupted: ' + msg}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `jdsmc reproduce | head`: the outputs are written, stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as err:  # the file system refused a path the user gave (too long, a loop, ...): one line, not a traceback
        where = f"{err.filename}: " if err.filename else ""
        print(f"jdsmc: error: {_one_line(where + (err.strerror or str(err)))}; check the path", file=sys.stderr)
        return 2
    except RuntimeError as err:  # JAX_PLATFORMS naming a device this machine lacks: JAX's backend error, as one line
        if "backend" not in str(err).lower() or "platform" not in str(err).lower():
            raise
        first = str(err).strip().splitlines()[0]
        print(f"jdsmc: error: {_one_line(first)} (JAX_PLATFORMS={os.environ.get('JAX_PLATFORMS', '')!r}: unset it or name a"
              " device this machine has, e.g. cpu)", file=sys.stderr)
        return 2
    finally:

        release_out_dirs()
        sys.unraisablehook = previous_hook


def console() -> None:
    """The ``jdsmc`` executable: :func:`main`, then exit. After a Ctrl-C (status 130) the process
    ends at once, without the interpreter's teardown: XLA's threads may still be compiling or
    running an interrupted program, and tearing the runtime down under them can crash (a
    segmentation fault, exit 139, instead of 130). Everything worth keeping is written and the
    ``--out`` lock released by then. A Ctrl-C after a command finished is ignored."""
    import signal

    rc = main()
    if rc == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    # the command has finished and written its files: a Ctrl-C during the interpreter's teardown
    # has nothing left to stop (it would only print "Exception ignored in atexit callback")
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(rc)

