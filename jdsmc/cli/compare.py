"""``jdsmc compare``: every law tuned alike on a scenario, judged on the same held-out seeds."""

from __future__ import annotations

import dataclasses
import time

from jdsmc.cli.args import add_distributed, add_dry_run, dry_run, positive_int, progress_bar
from jdsmc.cli.outputs import check_out_dir, saving_partial
from jdsmc.common._errors import ConfigError

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="tune every law alike and compare them on held-out seeds", description=__doc__)
    p.add_argument("--scenario", default="robust", help="built-in name or a .toml file (default %(default)s)")
    p.add_argument("--laws", default=None, help="comma-separated law names (default: every built-in law)")
    p.add_argument("--steps", type=positive_int("steps"), help="optimiser steps per law (default: the scenario's [tuning] steps)")
    p.add_argument("--no-cma", action="store_true", help="skip CMA-ES per law")
    p.add_argument("--out", default="runs/compare", help="output directory (default %(default)s)")
    add_dry_run(p)
    add_distributed(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from jdsmc import laws as registry
    from jdsmc.config._load import load_scenario
    from tuning.compare import DEFAULT_LAWS, law_scenario, require_one_point
    from tuning.optimize import check_tune

    scn = load_scenario(args.scenario)
    require_one_point(scn, "compare")
    names = DEFAULT_LAWS if args.laws is None else tuple(n.strip() for n in args.laws.split(",") if n.strip())
    if not names:
        raise ConfigError("--laws is empty: give law names, e.g. improved,pid")
    if len(set(names)) != len(names):
        raise ConfigError(f"--laws {args.laws}: a law is given twice")
    steps = args.steps or scn.tuning.steps
    for n in names:
        registry.get(n)  # "did you mean" for a misspelt law
        s = law_scenario(scn, n)
        check_tune(s, steps, s.tuning.train_seeds, s.params)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=2e6, what="compare")
    if args.dry_run:
        return dry_run(scn, out, f"compare {', '.join(names)}: {steps} steps each" + ("" if args.no_cma else " + CMA-ES"))

    from jdsmc.output._io import atomic_path, output_dir, write_json
    from jdsmc.output.plots import save
    from tuning.compare import compare, comparison_markdown
    from tuning.plots import comparison_figure

    t0 = time.perf_counter()
    bar = progress_bar("compare")
    done = [0]

    def progress(line: str) -> None:
        done[0] += 1
        bar(min(done[0], len(names)), len(names), "")
        print(line, flush=True)

    with saving_partial(out, "compare", getattr(args, "argv", None)):
        result = compare(scn.key(scn.tuning.seed), scn, names, steps=steps, cma=not args.no_cma, progress=progress)
    result = dataclasses.replace(result, total_wall_s=time.perf_counter() - t0)
    with output_dir(out, "compare", getattr(args, "argv", None)):
        write_json(out / "comparison.json", result)
        with atomic_path(out / "comparison.md") as tmp, open(tmp, "w", encoding="utf-8") as f:
            f.write(comparison_markdown(result))
        save(comparison_figure(result), out / "comparison.png")
    print(comparison_markdown(result))
    from tuning.readiness import pass_lines

    best = {n: result.rows[n] for n in ("paper", *(v["candidate"] for v in result.verdict["per_law"].values()))}
    cands = {}
    for n, row in best.items():
        law = law_scenario(scn, row["law"]).law if n != "paper" else scn.law
        cands[n] = (law, law.params(**{k: v for k, v in row["params"].items() if k in law.free_names}))
    for line in pass_lines(scn.key(), scn, cands):
        print(line)
    print(f"compare on {scn.name}: {len(names)} laws in {result['total_wall_s']:.1f} s; wrote {out}/: comparison.json, comparison.md, comparison.png")
    return 0
