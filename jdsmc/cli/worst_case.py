"""``jdsmc worst-case``: the worst case of given parameters over the scenario's uncertainty set."""

from __future__ import annotations

import dataclasses
import time

from jdsmc.cli.args import add_run_options, dry_run, int_at_least, positive_int
from jdsmc.cli.outputs import check_out_dir, saving_partial
from jdsmc.cli.overrides import scenario_from_args

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    p = sub.add_parser("worst-case", help="worst case of given parameters over the uncertainty set", description=__doc__)
    add_run_options(p, "robust", out_required=False)
    p.add_argument("--seeds", type=int_at_least(0, "seeds", 2**16), default=0,
                   help="0 (default): random inputs off; K: the disturbance and noise of seeds 0..K-1, cost averaged")
    p.add_argument("--starts", type=positive_int("starts", 4097), default=8, help="ascent starts, run at once (default %(default)s)")
    p.add_argument("--steps", type=positive_int("steps", 10001), default=30, help="ascent steps (default %(default)s)")
    p.add_argument("--grid", type=int_at_least(2, "grid", 65), default=9, help="grid points per axis where U has <= 3 axes (default %(default)s)")
    p.add_argument("--out", default="runs/worst", help="output directory (default %(default)s)")
    p.set_defaults(run=run)


def run(args) -> int:
    from tuning.worst import uncertainty_set

    scn = scenario_from_args(args)
    law, params = scn.law, scn.params
    uset = uncertainty_set(scn)
    from tuning.worst import check_worst_size

    check_worst_size(scn, args.starts, args.seeds)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=2e6, what="worst-case")
    grid = f", {args.grid}^{uset.dim} grid" if uset.dim <= 3 else ""
    plan = f"worst case over {', '.join(uset.axes)}: {args.starts} starts x {args.steps} ascent steps{grid}"
    if args.dry_run:
        return dry_run(scn.replace(law=law, params=params), out, plan)

    from jdsmc.output._io import output_dir, write_json
    from jdsmc.output.plots import save
    from tuning.plots import worst_figure
    from tuning.worst import worst_case

    t0 = time.perf_counter()
    with saving_partial(out, "worst-case", getattr(args, "argv", None)):
        res = worst_case(scn.key(scn.tuning.seed), scn, params, law=law, seeds=args.seeds, starts=args.starts, steps=args.steps, grid=args.grid)
    res = dataclasses.replace(res, wall_s=time.perf_counter() - t0)
    with output_dir(out, "worst-case", getattr(args, "argv", None)):
        save(worst_figure(res), out / "worst.png")
        write_json(out / "worst.json", {k: v for k, v in res.items() if k not in ("paths", "costs")} | {"ascent_paths": res["paths"]})
    w, ev = res["worst"], res["evaluations"]
    print(f"worst case of {law.name} ({', '.join(f'{k}={v:.4g}' for k, v in res['params'].items())}) on {scn.name}, random parts {res['random_parts']}:")
    print(f"  worst point ({w.get('found_by', 'ascent')}) {', '.join(f'{k} {v:.4g}' for k, v in w['point'].items())}: cost {w['cost_sign']:.4f} (sign), {w['cost_smooth']:.4f} (smooth);"
          f" {ev['ascent_gradients']} ascent gradients + {ev['sign']} sign evaluations")
    if "grid_max" in res:
        print(grid_line(res, uset.dim))
    mc, sm = res["monte_carlo"], res["sampled"]
    print(f"  Monte Carlo ({mc['seeds']} seeds, its own noise): max {mc['max']:.4f}, CVaR {mc['cvar']:.4f}; {sm['points']} uniform samples of U"
          f" (same fixed random parts): max {sm['max']:.4f}, so sampling misses the worst case by {100 * res['sampling_misses_by_rel']:.2f} %")
    print(f"wrote {out}/: worst.json, worst.png ({res['wall_s']:.1f} s)")
    return 0


def grid_line(res, dim: int) -> str:
    """The grid and vertex line of the worst-case summary: which search found the worst point, and how
    far the gradient ascent alone got (so a worst point found by the vertices or the grid does not read
    as contradicted by an ascent that stopped short)."""
    g, w = res["grid_max"], res["worst"]
    found_by = w.get("found_by", "ascent")
    best = res["ascent"]["best"]["cost_sign"]
    rel = 100 * res["ascent_minus_grid_max_rel"]
    head = f"  {g['per_axis']}^{dim} grid max {g['cost']:.4f} ({res['evaluations']['grid']} evaluations), vertex max {res['vertex_max']['cost']:.4f}: "
    if res["ascent_reached_grid_max"]:
        return head + f"the gradient ascent reached the grid max ({best:.4f}, {rel:+.2f} %)"
    return head + (f"the gradient ascent alone stopped at {best:.4f} ({rel:+.2f} % from the grid max), so the worst point"
                   f" above is the {found_by} search's")

