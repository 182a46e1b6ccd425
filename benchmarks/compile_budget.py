"""The compile budget of the main job: a cold ``jdsmc tune`` (an empty persistent cache, as a new user's
first run), its wall time, the XLA compile time from JAX's own events (the wall time during which some
program compiles, and the sum over the programs: the two differ where the paper's rows compile on
their second thread while the tuner compiles), the programs compiled and the largest ones.

    python benchmarks/compile_budget.py [--scenario robust] [--fast] [--json out.json] [-- more jdsmc tune options]
    jdsmc bench --suite compile [...]

Targets (docs/performance.md): compiling during at most 25 % of the cold wall time, at most 8 programs over
0.5 s. The numbers come from ``jax.monitoring``'s duration events: ``backend_compile`` (XLA's compile
of one program, named by its jit), ``jaxpr_trace`` and ``jaxpr_to_mlir_module`` (tracing and
lowering). The run happens in this process, after the cache is pointed at a fresh empty folder and
before JAX compiles anything.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import tempfile
import time
from pathlib import Path

#: What counts as compiling: XLA's own compile, and the tracing and lowering before it.
EVENTS = {"/jax/core/compile/backend_compile_duration": "compile",
          "/jax/core/compile/jaxpr_trace_duration": "trace",
          "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower"}
TARGET_SHARE, TARGET_BIG, BIG_S = 0.25, 8, 0.5


def measure(argv: list[str]) -> dict:
    """Run ``jdsmc tune`` with ``argv`` cold and return the budget (what :func:`main` prints)."""
    cache = tempfile.mkdtemp(prefix="jdsmc-cold-cache-")
    os.environ["JDSMC_XLA_CACHE"] = cache  # read when the CLI enables the persistent cache: empty, so every program compiles
    import jax

    spans: dict[str, list[tuple[str, float]]] = collections.defaultdict(list)
    intervals: list[tuple[float, float]] = []  # (start, end) of each XLA compile, on whichever thread

    def listen(event, duration, **kw):
        if event in EVENTS:
            spans[EVENTS[event]].append((str(kw.get("fun_name", "?")), float(duration)))
            if EVENTS[event] == "compile":
                end = time.perf_counter()
                intervals.append((end - float(duration), end))

    jax.monitoring.register_event_duration_secs_listener(listen)
    from jdsmc.cli import main as cli
    from jdsmc.common import compiles_fast

    out = tempfile.mkdtemp(prefix="jdsmc-cold-tune-")
    t0 = time.perf_counter()
    rc = cli(["tune", "--out", out, *argv])
    wall = time.perf_counter() - t0
    comp = sorted(spans["compile"], key=lambda p: -p[1])
    total = sum(s for _, s in comp)
    during = covered(intervals)
    by_name = collections.Counter()
    for n, s in comp:
        by_name[n] += s
    return {
        "argv": argv, "xla": "fast" if compiles_fast() else "default", "rc": rc, "wall_s": wall, "compile_s": total, "compile_share": total / wall if wall else float("nan"),
        "compile_wall_s": during, "compile_wall_share": during / wall if wall else float("nan"),
        "trace_s": sum(s for _, s in spans["trace"]), "lower_s": sum(s for _, s in spans["lower"]),
        "programs": len(comp), "programs_over_0_5_s": sum(s > BIG_S for _, s in comp),
        "largest": [{"name": n, "s": s} for n, s in comp[:10]],
        "by_name": [{"name": n, "s": s, "count": sum(1 for m, _ in comp if m == n)} for n, s in by_name.most_common(10)],
        "targets": {"compile_share_max": TARGET_SHARE, "programs_over_0_5_s_max": TARGET_BIG},
    }


def covered(intervals: list[tuple[float, float]]) -> float:
    """The seconds of wall time during which at least one of ``intervals`` runs (their union's
    length): the summed compile where programs compile one after another, less where two threads
    compile at once (``jdsmc tune`` judges the paper's gains beside the tuner)."""
    total, end = 0.0, float("-inf")
    for a, b in sorted(intervals):
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def report(b: dict) -> str:
    ok = lambda c: "met" if c else "NOT met"  # noqa: E731
    mode = "" if b["xla"] == "default" else f"JDSMC_XLA={b['xla']} "
    lines = [f"cold `{mode}jdsmc tune {' '.join(b['argv'])}`: {b['wall_s']:.1f} s wall (exit {b['rc']})",
             f"  XLA compiling during {b['compile_wall_s']:.1f} s = {100 * b['compile_wall_share']:.0f} % of the wall"
             f" (target <= {100 * TARGET_SHARE:.0f} %: {ok(b['compile_wall_share'] <= TARGET_SHARE)});"
             f" {b['compile_s']:.1f} s summed over the programs ({100 * b['compile_share']:.0f} %: two threads compile at once at times);"
             f" tracing {b['trace_s']:.1f} s, lowering {b['lower_s']:.1f} s",
             f"  {b['programs']} programs compiled, {b['programs_over_0_5_s']} over {BIG_S} s"
             f" (target <= {TARGET_BIG}: {ok(b['programs_over_0_5_s'] <= TARGET_BIG)})",
             "  the ten largest compiles:"]
    lines += [f"    {p['s']:6.2f} s  {p['name']}" for p in b["largest"]]
    lines.append("  by program name (summed over its compiles):")
    lines += [f"    {p['s']:6.2f} s  {p['count']:3d}x  {p['name']}" for p in b["by_name"]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="robust")
    ap.add_argument("--json", help="also write the numbers here")
    ap.add_argument("--fast", action="store_true", help="run it as JDSMC_XLA=fast does: run-once programs compiled fast")
    args = ap.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    if args.fast:
        os.environ["JDSMC_XLA"] = "fast"
    b = measure(["--scenario", args.scenario, *extra])
    print(report(b))
    if args.json:
        Path(args.json).write_text(json.dumps(b, indent=1) + "\n")
    return 0 if b["rc"] == 0 else b["rc"]


if __name__ == "__main__":
    sys.exit(main())
