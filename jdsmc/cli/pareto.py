"""``jdsmc pareto``: the tracking / chattering front, one tuning run per w_chat, all at once."""

from __future__ import annotations

import dataclasses
import time

from jdsmc.cli.args import add_run_options, dry_run, positive_int
from jdsmc.cli.outputs import check_out_dir, saving_partial
from jdsmc.cli.overrides import scenario_from_args
from jdsmc.common._errors import ConfigError

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    p = sub.add_parser("pareto", help="the tracking / chattering trade-off over a grid of w_chat", description=__doc__)
    add_run_options(p, "robust", out_required=False, from_file=False)
    p.add_argument("--weights", help="comma-separated w_chat values > 0 (default: 12 from 0.01 to 100, log-spaced)")
    p.add_argument("--steps", type=positive_int("steps"), help="optimiser steps per weight (default: [tuning] steps)")
    p.add_argument("--no-cma", action="store_true", help="skip CMA-ES (and its hypervolume)")
    p.add_argument("--out", default="runs/pareto", help="output directory (default %(default)s)")
    p.set_defaults(run=run)


def run(args) -> int:
    from tuning.pareto import check_pareto, check_weights, default_weights

    scn = scenario_from_args(args)
    from tuning.compare import require_one_point

    require_one_point(scn, "pareto")
    if args.weights is not None:
        parts = [v.strip() for v in args.weights.split(",") if v.strip()]
        try:
            values = [float(v) for v in parts]
        except ValueError:
            raise ConfigError(f"--weights {args.weights}: give numbers > 0, e.g. 0.01,0.1,1,10") from None
        try:
            weights = check_weights(values)
        except ConfigError as err:
            raise ConfigError(f"--weights: {err}") from None
    else:
        weights = default_weights()
    steps = args.steps or scn.tuning.steps
    check_pareto(scn, weights, steps)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=2e6, what="pareto")
    if args.dry_run:
        return dry_run(scn, out, f"pareto over {len(weights)} weights ({weights[0]:g} .. {weights[-1]:g}), {steps} steps each"
                       + ("" if args.no_cma else " + CMA-ES per weight"))

    from jdsmc.output._io import output_dir, write_json
    from jdsmc.output.plots import save
    from tuning.pareto import pareto
    from tuning.plots import pareto_figure, responses_figure
    from tuning.report import reference_candidates

    t0 = time.perf_counter()
    with saving_partial(out, "pareto", getattr(args, "argv", None)):
        res = pareto(scn.key(scn.tuning.seed), scn, weights, steps=args.steps, cma=not args.no_cma, progress=lambda line: print(line, flush=True))
    res = dataclasses.replace(res, wall_s=time.perf_counter() - t0)
    g = res["methods"]["gradient"]
    knee = g["rows"][g["knee"]]
    with output_dir(out, "pareto", getattr(args, "argv", None)):
        write_json(out / "pareto.json", res)
        save(pareto_figure(res), out / "pareto.png")
        paper = reference_candidates(scn)["paper"]
        save(responses_figure(scn, {"paper": paper, f"knee (w_chat {knee['w_chat']:.3g})": (scn.law, scn.law.params(**knee["params"]))}),
             out / "knee_responses.png")
    print(f"{'w_chat':>8s} {'IAE':>7s} {'TV/s':>7s} {'div':>4s}  front  (gradient; held-out, sign, mean over seeds and commands)")
    for i, r in enumerate(g["rows"]):
        mark = ("knee" if i == g["knee"] else "yes") if i in g["front"] else ""
        print(f"{r['w_chat']:8.3g} {r['iae']:7.4f} {r['tv_u_per_s']:7.3f} {r['n_diverged']:4d}  {mark}")
    ref = res["reference_point"]
    hv = ", ".join(f"{k} {m['hypervolume']:.4g}" for k, m in res["methods"].items())
    print(f"hypervolume (reference IAE {ref['iae']:.4g}, TV/s {ref['tv_u_per_s']:.4g}): {hv}")
    for name, r in res["references"].items():
        by = ", ".join(f"{g['rows'][i]['w_chat']:.3g}" for i in r["dominated_by"])
        dom = f"dominated by front point(s) w_chat {by}" if by else "NOT dominated by the front"
        print(f"{name} gains: IAE {r['iae']:.4f}, TV/s {r['tv_u_per_s']:.3f}: {dom}")
    print(f"wrote {out}/: pareto.json, pareto.png, knee_responses.png ({res['wall_s']:.1f} s)")
    return 0
