"""The ``jdsmc`` command: simulate, montecarlo, tune, compare, worst-case, pareto, margins, envelope, glide, reproduce, bench.

Each subcommand writes into ``--out DIR``, prints a short human summary, and on bad input exits
with status 2 and one line (no traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from jdsmc.budget import CSV_BYTES_PER_VALUE
from jdsmc.cliargs import (
    Parser,
    add_distributed,
    add_run_options,
    check_out_dir,
    dry_run,
    int_at_least,
    positive_int,
    progress_bar,
    saving_partial,
    scenario_from_args,
)
from jdsmc.errors import ConfigError

__all__ = ["main", "console", "build_parser"]

#: A generous size for one response or histogram PNG, for the free-space check.
PNG_BYTES = 500_000


def _fmt_params(scn) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in scn.law.as_dict(scn.params).items())


def run_simulate(args) -> int:
    import numpy as np

    from jdsmc.io import output_dir, write_csv, write_json
    from jdsmc.montecarlo import check_trajectories, run_seed
    from jdsmc.plots import response_figure, save

    scn = scenario_from_args(args)
    check_trajectories(scn, 1)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=len(scn.commands) * (scn.N * 12 * CSV_BYTES_PER_VALUE + PNG_BYTES), what="simulate")
    if args.dry_run:
        return dry_run(scn, out, f"simulate seed {args.seed}")
    runs = run_seed(scn, seed=args.seed)
    with output_dir(out, "simulate", args.argv):
        metrics = {}
        print(f"scenario {scn.name}: {scn.description}")
        print(f"law {scn.law.name} {scn.law.as_dict(scn.params)}  switching {scn.law.switching}")
        for label, tr, m in runs:
            m["diverged"] = bool(tr.diverged)
            metrics[label] = m
            names = ("t", "r", "rd", "d", "alpha", "omega", "u", "u_applied", "s", "dhat", "theta", "e", "V", "gamma", "h")
            cols = {f: np.asarray(getattr(tr, f)) for f in names if getattr(tr, f) is not None}
            write_csv(out / f"trajectory_{label}.csv", cols)
            save(response_figure(tr, [label], title=f"{scn.name}, {label} command, {_fmt_params(scn)}"), out / f"response_{label}.png")
            print(
                f"  {label:5s} IAE {float(m['iae']):8.4f} deg s  steady rms(e) {float(m['rms_e_steady']):.4f} deg"
                f"  TV(u)/s {float(m['tv_u_per_s']):8.3f} deg/s  max|u| {float(m['max_u']):7.3f} deg"
                + ("  DIVERGED" if m["diverged"] else "")
            )
        write_json(out / "metrics.json", {"scenario": scn.name, "law": scn.law.name, "gains": scn.law.as_dict(scn.params), "metrics": metrics})
        print(f"wrote {out}/: trajectory_*.csv, metrics.json, response_*.png")
    return 0


def run_montecarlo(args) -> int:

    import numpy as np

    from jdsmc.io import output_dir, write_csv, write_json
    from jdsmc.montecarlo import check_monte_carlo, monte_carlo
    from jdsmc.plots import histogram_figure, save

    scn = scenario_from_args(args)
    n = args.seeds or scn.montecarlo.seeds
    chunk = args.chunk or scn.montecarlo.chunk
    check_monte_carlo(scn, n, chunk=chunk)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=n * len(scn.commands) * 22 * CSV_BYTES_PER_VALUE + PNG_BYTES, what="montecarlo")
    if args.dry_run:
        return dry_run(scn, out, f"montecarlo over seeds 0 .. {n - 1} in chunks of {chunk}")
    t0 = time.perf_counter()
    with saving_partial(out, "montecarlo", args.argv):
        res = monte_carlo(scn.key(), scn, n_seeds=n, chunk=chunk, progress=progress_bar("montecarlo"))
    wall = time.perf_counter() - t0
    with output_dir(out, "montecarlo", args.argv):
        seeds = np.repeat(res.seeds, len(res.commands))
        cmds = np.tile(np.arange(len(res.commands)), len(res.seeds))
        cols = {"seed": seeds, "command": np.asarray(res.commands)[cmds]}
        cols.update({k: v.reshape(-1) for k, v in res.per_seed.items()})
        cols["diverged"] = res.diverged.reshape(-1).astype(int)
        write_csv(out / "per_seed.csv", cols)
        write_json(
            out / "summary.json",
            {"scenario": scn.name, "law": scn.law.name, "gains": scn.law.as_dict(scn.params), "seeds": n, "wall_s": wall, "summary": res.summary},
        )
        names = ["iae", "rms_e_steady", "tv_u_per_s", "max_u"]
        save(
            histogram_figure(res.per_seed, names, labels=res.commands, diverged=res.diverged, title=f"{scn.name}: {n} seeds, {_fmt_params(scn)}"),
            out / "histogram.png",
        )
    print(f"scenario {scn.name}: {n} seeds x {len(res.commands)} commands in {wall:.1f} s; law {scn.law.name} {_fmt_params(scn)}")
    for lab in res.commands:
        s = res.summary[lab]
        line = f"  {lab:5s} diverged {s['n_diverged']}/{s['n']}"
        for k in names:
            st = s["metrics"][k]
            line += f"  {k} {st['mean']:.4g} ± {st['std']:.2g}" if st["mean"] is not None else f"  {k} n/a"
        print(line)
    print(f"wrote {out}/: per_seed.csv, summary.json, histogram.png")
    return 0


def run_bench(args) -> int:
    """Run benchmarks/throughput.py of the repository checkout this package was installed from."""
    root = Path(__file__).resolve().parents[1] / "benchmarks"
    if not (root / "throughput.py").exists():
        raise ConfigError("jdsmc bench runs benchmarks/throughput.py of a repository checkout; install with pip install -e . from one")
    sys.path.insert(0, str(root))
    rest = list(args.rest)
    for i, a in enumerate(rest):  # the results file is checked before the work, not after it
        target = rest[i + 1] if a == "--json" and i + 1 < len(rest) else (a.partition("=")[2] if a.startswith("--json=") else None)
        if target is not None and (Path(target).is_dir() or not os.access(Path(target).resolve().parent, os.W_OK)):
            raise ConfigError(f"bench --json {target}: must be a file path in a writable directory (it is a directory or not writable)")
    if rest[:1] == ["--suite"] or any(r.startswith("--suite=") for r in rest[:1]):
        name = rest[1] if rest[:1] == ["--suite"] and len(rest) > 1 else rest[0].partition("=")[2]
        if name != "gpu":
            raise ConfigError(f"jdsmc bench --suite {name!r}: the suite is 'gpu' (throughput, gradient and tune at GPU-sized batches)")
        import suite

        return suite.main(rest[2:] if rest[:1] == ["--suite"] else rest[1:])
    import throughput

    return throughput.main(rest)


def _add_simulate(sub) -> None:
    s = sub.add_parser("simulate", help="simulate one seed of a scenario")
    add_run_options(s, "paper-fig7")
    s.add_argument("--seed", type=int_at_least(0, "seed", 2**32), default=0, help="Monte Carlo seed index for the random draws (default 0)")
    s.set_defaults(run=run_simulate)


def _add_montecarlo(sub) -> None:
    m = sub.add_parser("montecarlo", help="batched Monte Carlo over seeds (and plant samples)")
    add_run_options(m, "robust")
    m.add_argument("--seeds", type=positive_int("seeds", 2**32 + 1), help="number of seeds (default: the scenario's)")
    m.add_argument("--chunk", type=positive_int("chunk"), help="seeds per compiled batch (memory bound)")
    add_distributed(m)
    m.set_defaults(run=run_montecarlo)


def _add_bench(sub) -> None:
    # its arguments go to benchmarks/throughput.py as they are (see main); --suite gpu: benchmarks/suite.py
    b = sub.add_parser("bench", help="throughput vs NumPy / Numba baselines (benchmarks/throughput.py of a checkout);"
                       " --suite gpu: throughput, gradient and tune at GPU-sized batches (benchmarks/suite.py)", add_help=False)
    b.set_defaults(run=run_bench, rest=[])


def build_parser() -> argparse.ArgumentParser:
    from jdsmc import envelope_cli, glide_cli, reproduce
    from tuning import cli as tuning_cli
    from tuning import compare_cli, margins_cli, pareto_cli, worst_cli

    p = Parser(prog="jdsmc", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in (_add_simulate, _add_montecarlo, tuning_cli.add_parser, worst_cli.add_parser, pareto_cli.add_parser, compare_cli.add_parser, margins_cli.add_parser, envelope_cli.add_parser, glide_cli.add_parser, reproduce.add_parser, _add_bench):
        add(sub)
    return p


def _enable_compilation_cache() -> None:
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


def _check_xla_flags() -> None:
    """Garbage in ``XLA_FLAGS`` makes XLA abort the process when JAX starts (a fatal C++ log line,
    exit 1, mid-run). Where the variable is set, a child process starts JAX first (about a
    second) and its complaint becomes one ConfigError."""
    import subprocess

    flags = os.environ.get("XLA_FLAGS", "")
    if all(t.startswith("--xla_force_host_platform_device_count=") and t.partition("=")[2].isdigit() for t in flags.split()):
        return  # unset, or only the device count the benchmarks and multi-device runs set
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

    from jdsmc.distributed import initialize, is_main

    if not args.distributed:
        raise ConfigError("--coordinator / --num-processes / --process-id need --distributed")
    if getattr(args, "resume", False):  # only process 0 keeps the checkpoint; the others could not read it
        raise ConfigError("--resume with --distributed is not supported: resume the run in one process (without --distributed)")
    initialize(args.coordinator, args.num_processes, args.process_id, timeout_s=args.join_timeout)
    if is_main():
        return args.run(args)
    scratch = tempfile.mkdtemp(prefix="jdsmc-worker-")
    try:
        args.out = str(Path(scratch) / "out")
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            return args.run(args)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    _enable_compilation_cache()
    try:
        if argv[:1] == ["bench"]:
            return run_bench(argparse.Namespace(rest=argv[1:]))
        args = build_parser().parse_args(argv)
        args.argv = list(argv)
        _check_xla_flags()
        if getattr(args, "distributed", False) or getattr(args, "coordinator", None) or getattr(args, "num_processes", None) is not None:
            return _run_distributed(args)
        return args.run(args)
    except ConfigError as err:
        print(f"jdsmc: error: {_one_line(str(err))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        msg = str(err)
        print(f"jdsmc: {msg if msg.startswith('interrupted') else 'interrupted' + (': ' + msg if msg else '')}", file=sys.stderr)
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
        from jdsmc.io import release_out_dirs

        release_out_dirs()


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


if __name__ == "__main__":
    console()
