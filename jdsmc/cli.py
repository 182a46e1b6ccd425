"""The ``jdsmc`` command: simulate, montecarlo, tune, reproduce, bench.

Each subcommand writes into ``--out DIR``, prints a short human summary, and on bad input exits
with status 2 and one line (no traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from jdsmc.errors import ConfigError

__all__ = ["main", "parse_gains"]

GAIN_NAMES = ("c1", "c2", "q", "eps", "g")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2
        raise ConfigError(f"{self.prog}: {message}")


def parse_gains(text: str | None, base):
    """``"c1=5,c2=1"`` (any subset, overriding ``base``), or ``paper`` / ``traditional``."""
    from jdsmc.control import PAPER_IMPROVED, PAPER_TRADITIONAL, Gains
    from jdsmc.errors import suggest

    if text is None:
        return base
    presets = {"paper": PAPER_IMPROVED, "improved": PAPER_IMPROVED, "traditional": PAPER_TRADITIONAL}
    if text in presets:
        return Gains(**presets[text])
    values = base.as_dict()
    for item in filter(None, (p.strip() for p in text.split(","))):
        name, sep, val = item.partition("=")
        name = name.strip()
        if not sep:
            raise ConfigError(f"--gains item {item!r}: write name=value, e.g. c1=5,c2=1,q=2,eps=1,g=0.95")
        if name not in GAIN_NAMES:
            raise ConfigError(f"--gains: unknown gain {name!r}{suggest(name, GAIN_NAMES)}; gains are {', '.join(GAIN_NAMES)}")
        try:
            values[name] = float(val)
        except ValueError:
            raise ConfigError(f"--gains {name}={val!r}: not a number") from None
    return Gains(**values)


def _int_at_least(lo: int, name: str):
    """An argparse type: an integer >= ``lo`` (its message becomes the one error line)."""

    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (must be >= {lo})") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"{v} must be >= {lo}")
        return v

    conv.__name__ = name
    return conv


def _positive_int(name):
    return _int_at_least(1, name)


def _progress(label: str):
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


def _scenario_and_gains(args):
    from jdsmc.scenario import load_scenario

    scn = load_scenario(args.scenario)
    gains = parse_gains(getattr(args, "gains", None), scn.gains)
    if getattr(args, "switching", None):
        scn = scn.replace(switching=args.switching)
    if getattr(args, "width", None) is not None:
        if not args.width > 0:
            raise ConfigError(f"--width {args.width}: must be > 0")
        scn = scn.replace(width=args.width)
    from jdsmc.control import check_feasible

    check_feasible(scn.model(), gains)
    return scn, gains


def cmd_simulate(args) -> int:
    import jax
    import numpy as np

    from jdsmc.io import write_csv, write_json
    from jdsmc.montecarlo import per_command, rollout_seed, world
    from jdsmc.plots import response_figure, save

    scn, gains = _scenario_and_gains(args)
    out = Path(args.out)
    w = world(scn)
    key = jax.random.fold_in(jax.random.key(scn.seed), args.seed)
    traj = rollout_seed(w, gains, key, scn.width, switching=scn.switching, uncertain=False)
    traj = jax.device_get(traj)
    metrics = {}
    print(f"scenario {scn.name}: {scn.description}")
    print(f"gains {gains.as_dict()}  switching {scn.switching}")
    for label, tr, m in per_command(traj, scn):
        m["diverged"] = bool(tr.diverged)
        metrics[label] = m
        cols = {f: np.asarray(getattr(tr, f)) for f in ("t", "r", "rd", "d", "alpha", "omega", "u", "u_applied", "s", "dhat", "theta", "e")}
        write_csv(out / f"trajectory_{label}.csv", cols)
        save(response_figure(tr, [label], title=f"{scn.name}, {label} command, {_fmt_gains(gains)}"), out / f"response_{label}.png")
        print(
            f"  {label:5s} IAE {float(m['iae']):8.4f} deg s  steady rms(e) {float(m['rms_e_steady']):.4f} deg"
            f"  TV(u)/s {float(m['tv_u_per_s']):8.3f} deg/s  max|u| {float(m['max_u']):7.3f} deg"
            + ("  DIVERGED" if m["diverged"] else "")
        )
    write_json(out / "metrics.json", {"scenario": scn.name, "gains": gains.as_dict(), "metrics": metrics})
    print(f"wrote {out}/: trajectory_*.csv, metrics.json, response_*.png")
    return 0


def _fmt_gains(g) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in g.as_dict().items())


def cmd_montecarlo(args) -> int:
    import jax
    import numpy as np

    from jdsmc.io import write_csv, write_json
    from jdsmc.montecarlo import monte_carlo
    from jdsmc.plots import histogram_figure, save

    scn, gains = _scenario_and_gains(args)
    n = args.seeds or scn.seeds
    out = Path(args.out)
    t0 = time.perf_counter()
    res = monte_carlo(
        jax.random.key(scn.seed), scn, gains, n, chunk=args.chunk or scn.chunk, progress=_progress("montecarlo")
    )
    wall = time.perf_counter() - t0
    seeds = np.repeat(res.seeds, len(res.commands))
    cmds = np.tile(np.arange(len(res.commands)), len(res.seeds))
    cols = {"seed": seeds, "command": np.asarray(res.commands)[cmds]}
    cols.update({k: v.reshape(-1) for k, v in res.per_seed.items()})
    cols["diverged"] = res.diverged.reshape(-1).astype(int)
    write_csv(out / "per_seed.csv", cols)
    write_json(out / "summary.json", {"scenario": scn.name, "gains": gains.as_dict(), "seeds": n, "wall_s": wall, "summary": res.summary})
    names = ["iae", "rms_e_steady", "tv_u_per_s", "max_u"]
    save(
        histogram_figure(res.per_seed, names, labels=res.commands, diverged=res.diverged, title=f"{scn.name}: {n} seeds, {_fmt_gains(gains)}"),
        out / "histogram.png",
    )
    print(f"scenario {scn.name}: {n} seeds x {len(res.commands)} commands in {wall:.1f} s; gains {_fmt_gains(gains)}")
    for lab in res.commands:
        s = res.summary[lab]
        line = f"  {lab:5s} diverged {s['n_diverged']}/{s['n']}"
        for k in names:
            st = s["metrics"][k]
            line += f"  {k} {st['mean']:.4g} ± {st['std']:.2g}" if st["mean"] is not None else f"  {k} n/a"
        print(line)
    print(f"wrote {out}/: per_seed.csv, summary.json, histogram.png")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="jdsmc", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common(sp, default_scenario):
        sp.add_argument("--scenario", default=default_scenario, help="built-in name or a .toml file (default %(default)s)")
        sp.add_argument("--gains", help="c1=5,c2=1,q=2,eps=1,g=0.95 (any subset), or paper / traditional")
        sp.add_argument("--switching", choices=("sign", "sat", "tanh", "frac"), help="override the scenario's switching function")
        sp.add_argument("--width", type=float, help="switching width for sat/tanh/frac")
        sp.add_argument("--out", required=True, help="output directory")

    s = sub.add_parser("simulate", help="simulate one seed of a scenario")
    common(s, "paper-fig7")
    s.add_argument("--seed", type=_int_at_least(0, "seed"), default=0, help="Monte Carlo seed index for the random draws (default 0)")
    s.set_defaults(func=cmd_simulate)

    m = sub.add_parser("montecarlo", help="batched Monte Carlo over seeds (and plant samples)")
    common(m, "robust")
    m.add_argument("--seeds", type=_positive_int("seeds"), help="number of seeds (default: the scenario's)")
    m.add_argument("--chunk", type=_positive_int("chunk"), help="seeds per compiled batch (memory bound)")
    m.set_defaults(func=cmd_montecarlo)

    for name, module, helptext in (
        ("tune", "tuning.cli", "tune the gains on a scenario (robust by default)"),
        ("reproduce", "jdsmc.reproduce", "paper figures 1-7 and the claims table"),
        ("bench", None, "throughput vs NumPy / Numba baselines (benchmarks/throughput.py of a checkout)"),
    ):
        sp = sub.add_parser(name, help=helptext, add_help=False)
        sp.set_defaults(func=None, module=module)
    return p


def _bench(argv: list[str]) -> int:
    """Run benchmarks/throughput.py of the repository checkout this package was installed from."""
    root = Path(__file__).resolve().parents[1] / "benchmarks"
    if not (root / "throughput.py").exists():
        raise ConfigError("jdsmc bench runs benchmarks/throughput.py of a repository checkout; install with pip install -e . from one")
    sys.path.insert(0, str(root))
    import throughput

    return throughput.main(argv)


def _enable_compilation_cache() -> None:
    """Keep compiled XLA programs between runs (a rerun of ``jdsmc tune`` skips the ~2 s compile).

    Location: ``$JDSMC_XLA_CACHE``, default ``$XDG_CACHE_HOME/jdsmc/xla`` (``~/.cache/jdsmc/xla``);
    ``JDSMC_XLA_CACHE=`` (empty) switches it off; a cache directory configured for JAX itself wins.
    """
    default = os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "jdsmc", "xla")
    path = os.environ.get("JDSMC_XLA_CACHE", default)
    if not path:
        return
    import jax

    if jax.config.jax_compilation_cache_dir:
        return
    try:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    except OSError:  # an unwritable cache only costs compile time
        pass


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    _enable_compilation_cache()
    parser = build_parser()
    try:
        args, rest = parser.parse_known_args(argv)
        if args.func is None:
            import importlib

            if args.module is None:
                return _bench(rest)
            return importlib.import_module(args.module).main(rest)
        if rest:
            raise ConfigError(f"jdsmc {args.command}: unrecognized arguments: {' '.join(rest)}")
        return args.func(args)
    except ConfigError as err:
        print(f"jdsmc: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jdsmc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `jdsmc reproduce | head`: the outputs are written, stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
