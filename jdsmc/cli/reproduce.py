"""``jdsmc reproduce``: the paper's figures 1-7 and the claims table (:mod:`jdsmc.analysis`), written into ``--out``."""

from __future__ import annotations

import time

from jdsmc.analysis._reproduce import FIGURES, claims, claims_markdown, claims_summary_markdown, figure_runs
from jdsmc.cli.args import add_dry_run, positive_int
from jdsmc.cli.outputs import check_out_dir

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="paper figures 1-7 and the claims table", description=__doc__)
    p.add_argument("--out", default="runs/reproduce", help="output directory (default %(default)s)")
    p.add_argument("--seeds", type=positive_int("seeds"), default=64, help="Monte Carlo seeds per comparison (default 64)")
    p.add_argument("--no-svg", action="store_true", help="write PNG only")
    add_dry_run(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from jdsmc.output._io import atomic_path, output_dir, write_json
    from jdsmc.output.plots import response_figure, save

    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=20e6, what="reproduce")
    if args.dry_run:
        print(f"dry run, all checks passed: reproduce figures {', '.join(map(str, FIGURES))} and the claims on {args.seeds} seeds into {out}/")
        return 0
    with output_dir(out, "reproduce", getattr(args, "argv", None)):
        t0 = time.perf_counter()
        runs_by_fig = {}
        for fig in FIGURES:
            scn, runs = figure_runs(fig)
            runs_by_fig[fig] = (scn, runs)
            for lab in scn.command_labels:
                trajs = [r[2][lab][0] for r in runs]
                labels = [r[0] or f"{lab}" for r in runs]
                observer = any(float(r[1].g) > 0 for r in runs) or scn.disturbance.slow_bias is not None
                title = f"{scn.description} ({lab} command)"
                save(response_figure(trajs, labels, title=title, observer=observer), out / f"fig{fig}_{lab}.png", svg=not args.no_svg)
        rows = claims(runs_by_fig, seeds=args.seeds)
        write_json(out / "claims.json", rows)
        with atomic_path(out / "claims.md") as tmp, open(tmp, "w", encoding="utf-8") as f:
            f.write(claims_markdown(rows))
        with atomic_path(out / "claims_summary.md") as tmp, open(tmp, "w", encoding="utf-8") as f:
            f.write(claims_summary_markdown(rows))
    n = sum(r["holds"] for r in rows)
    print(f"reproduced figures 1-7 ({len(FIGURES)} x {len(runs_by_fig[1][0].commands)} commands) and {len(rows)} claim rows"
          f" in {time.perf_counter() - t0:.1f} s: {n} hold, {len(rows) - n} do not")
    for r in rows:
        if not r["holds"]:
            print(f"  does not hold: {r['id']}")
    print(f"wrote {out}/: fig*_*.png{'' if args.no_svg else ', .svg'}, claims.md, claims_summary.md, claims.json")
    return 0

