"""``jdsmc envelope``: Monte Carlo of given parameters over a grid of operating points (h, M), or
(h, M, alpha*) for a plant trimmed at a chosen angle of attack (the missile: ``--alpha``)."""

from __future__ import annotations

import time

from jdsmc.cli.args import add_distributed, add_run_options, dry_run, int_at_least, positive_int
from jdsmc.cli.outputs import check_out_dir
from jdsmc.cli.overrides import scenario_from_args, schedule_from_args
from jdsmc.common._errors import ConfigError

__all__ = ["add_parser", "run"]


def _pair(text: str, flag: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"{flag} {text!r}: give min,max, e.g. {flag} 30,45") from None
    return lo, hi


def _describe(scn, sched) -> str:
    if sched is None:
        return "(" + ", ".join(f"{k}={v:g}" for k, v in scn.law.as_dict(scn.params).items()) + ")"
    return f"gain schedule ({sched.knots} knots in log Q)"


def add_parser(sub) -> None:
    p = sub.add_parser("envelope", help="Monte Carlo over a grid of flight conditions (h, M)", description=__doc__)
    add_run_options(p, "robust", out_required=False)
    p.add_argument("--h", help="altitude range min,max in km (default: the scenario's [envelope], else its plant's box: 30,45 for the pitch plant)")
    p.add_argument("--mach", help="Mach range min,max (default: the scenario's [envelope], else its plant's box: 5,8 for the pitch plant, 2,4 for the missile)")
    p.add_argument("--alpha", help="trim alpha* range min,max in deg, e.g. --alpha=-5,5 (a value starting with '-' needs the '='): a third"
                   " axis, for a plant with one (the missile; default: the scenario's [envelope] alpha_deg, else every point at the plant's own alpha*)")
    p.add_argument("--grid", type=int_at_least(1, "grid", 65), default=6, help="points per axis in h and M (default %(default)s)")
    p.add_argument("--alpha-grid", type=int_at_least(1, "alpha-grid", 17), default=3, help="points in alpha* with --alpha (default %(default)s)")
    p.add_argument("--seeds", type=positive_int("seeds", 2**16), default=32, help="seeds per point (default %(default)s)")
    p.add_argument("--fixed-model", action="store_true", help="keep the scenario's model everywhere (default: the nominal plant at each point)")
    p.add_argument("--out", default="runs/envelope", help="output directory (default %(default)s)")
    add_distributed(p)
    p.set_defaults(run=run)


def run(args) -> int:
    import numpy as np

    from jdsmc.analysis._envelope import check_envelope_size, default_box, envelope_grid
    from jdsmc.plants._flight import check_box

    scn = scenario_from_args(args)
    sched = schedule_from_args(args, scn)
    box_h, box_m = default_box(scn.envelope, scn.plant)
    h = box_h if args.h is None else _pair(args.h, "--h")
    M = box_m if args.mach is None else _pair(args.mach, "--mach")
    alpha = (scn.envelope.alpha_deg if scn.envelope is not None else None) if args.alpha is None else _pair(args.alpha, "--alpha")
    n = (args.grid, args.grid) if alpha is None else (args.grid, args.grid, args.alpha_grid)
    hs, ms, *alphas = envelope_grid(h, M, n, alpha)
    alphas = alphas[0] if alphas else None
    check_box(scn.plant, h, M, alpha)  # every corner of the box inside the plant's model
    check_envelope_size(scn, hs.size, args.seeds)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=2e6, what="envelope")
    model = "fixed (the scenario's)" if args.fixed_model else "scheduled (the nominal plant at each point)"
    if args.dry_run:
        over = "" if alpha is None else f" x alpha* {alpha[0]:g}-{alpha[1]:g} deg"
        return dry_run(scn, out, f"envelope h {h[0]:g}-{h[1]:g} km x M {M[0]:g}-{M[1]:g}{over}, {'x'.join(map(str, n))} points x {args.seeds}"
                       f" seeds, model {model}")

    from jdsmc.analysis._envelope import envelope_monte_carlo
    from jdsmc.output._io import output_dir, write_json
    from jdsmc.output.plots import envelope_maps, envelope_margin_maps, save

    t0 = time.perf_counter()
    params = scn.params if sched is None else sched
    res = envelope_monte_carlo(scn.key(), scn, params, hs, ms, args.seeds, scheduled=not args.fixed_model, alpha_deg=alphas)
    what = _describe(scn, sched)
    from tuning.margins import envelope_margins  # the CLI may import both packages

    margins = envelope_margins(scn, params, hs, ms, scheduled=not args.fixed_model, alpha_deg=alphas)
    wall = time.perf_counter() - t0
    with output_dir(out, "envelope", getattr(args, "argv", None)):
        from jdsmc.sim._schedule import schedule_json

        given = {"params": scn.law.as_dict(scn.params)} if sched is None else {"schedule": schedule_json(scn.law, sched, scn.T)}
        write_json(out / "envelope.json", {"scenario": scn.name, "law": scn.law.name, **given, "model": model,
                                           "wall_s": wall, **{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in res.items()},
                                           "margins": {k: v.tolist() for k, v in margins.items()}})
        save(envelope_maps(res, n, f"{scn.law.name} {what} on {scn.name}, model {model}"), out / "envelope.png")
        save(envelope_margin_maps(margins, hs, ms, n, f"design-loop margins of {scn.law.name} {what}, model {model}"
                                  f" (linearised at rest, switching smooth at width {scn.law.width:g})", alpha_deg=alphas), out / "margins.png")
    worst = int(np.nanargmax(np.where(np.isnan(res["iae"]), -np.inf, res["iae"])))
    sat = res["frac_saturated"]
    print(f"envelope of {scn.law.name} {what} on {scn.name}: "
          f"{hs.size} points (Q {res['Q'].min() / 1e3:.2f}-{res['Q'].max() / 1e3:.1f} kPa) x {args.seeds} seeds in {wall:.1f} s, model {model}")
    at = f"h {hs[worst]:g} km, M {ms[worst]:g}" + ("" if alphas is None else f", alpha* {alphas[worst]:g} deg")
    print(f"  IAE {np.nanmin(res['iae']):.3f}-{np.nanmax(res['iae']):.3f} (worst at {at});"
          f" TV(u)/s {np.nanmin(res['tv_u_per_s']):.3g}-{np.nanmax(res['tv_u_per_s']):.3g}; saturated > 50 % at {int(np.sum(sat > 0.5))} points;"
          f" diverged runs {int(res['n_diverged'].sum())} of {res['runs'] * hs.size}")
    alpha = margins["disk_alpha"]
    print(f"  margins (design loop at each point): disk alpha {alpha.min():.3f}-{alpha.max():.3f}; unstable at {int((~margins['stable']).sum())}"
          f" points; 6 dB / 45 deg met at {int(margins['meets_mil'].sum())} of {hs.size}")
    print(f"wrote {out}/: envelope.json, envelope.png, margins.png")
    return 0
