"""``jdsmc glide``: the paper's gains, fixed tuned gains and a gain schedule along a glide through the envelope, or along a vehicle's own flight (``missile-flight``: the schedule read at the coasting missile's measured Mach)."""

from __future__ import annotations

import time

from jdsmc.cli.args import add_run_options, dry_run, positive_int
from jdsmc.cli.outputs import check_out_dir
from jdsmc.cli.overrides import scenario_from_args

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    p = sub.add_parser("glide", help="fly a glide through the envelope, or a vehicle's own flight (time-varying plant, model and gains)", description=__doc__)
    add_run_options(p, "glide", out_required=False)
    p.add_argument("--seeds", type=positive_int("seeds", 2**16), default=64, help="Monte Carlo seeds (default %(default)s)")
    p.add_argument("--out", default="runs/glide", help="output directory (default %(default)s)")
    p.set_defaults(run=run)


def run(args) -> int:
    import dataclasses

    import numpy as np

    from jdsmc.analysis._glide import flies, glide_monte_carlo, glide_path, glide_trajectories
    from jdsmc.cli.overrides import params_from_file
    from jdsmc.output._io import output_dir, write_json
    from jdsmc.output.plots import glide_figure, save
    from jdsmc.sim._schedule import GainSchedule, schedule_json

    scn = scenario_from_args(_without_from(args))
    path = glide_path(scn)
    # each row is (law, parameters or schedule); the first is the command line's, named "paper" only
    # when it is the scenario's own law and parameters
    own = not (args.law or args.params)
    cands = {"paper" if own else "given": (scn.law, scn.params)}
    if args.from_file:
        law, fixed, sched = params_from_file(args.from_file, scn, law_given=bool(args.law))
        cands["fixed"] = (law, fixed)
        if sched is not None:
            from jdsmc.common._errors import ConfigError
            from jdsmc.sim._schedule import LOG_Q

            if sched.variable != LOG_Q:  # refused before the dry run says all is well (issue 50)
                raise ConfigError(f"--from {args.from_file}: its gain schedule is in {sched.variable}, and jdsmc glide reads a schedule in"
                                  " the dynamic pressure Q along the glide; fly an alpha schedule with jdsmc simulate, montecarlo,"
                                  " readiness or export, or give a gains.json tuned over an [envelope]")
            cands["schedule"] = (law, sched)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=2e6, what="glide")
    if args.dry_run:
        return dry_run(scn, out, f"glide from h {path.h[0]:g} km M {path.M[0]:g} to h {path.h[-1]:g} km M {path.M[-1]:g}: {', '.join(cands)} x {args.seeds} seeds")
    t0 = time.perf_counter()
    rows = {}
    for name, (law, p) in cands.items():
        r = glide_monte_carlo(scn.key(), scn.replace(law=law), p, args.seeds, law=law.replace(switching="sign"))
        m, div = r["metrics"], r["diverged"]
        ok = ~div
        rows[name] = {
            "law": law.name,
            **({"schedule": schedule_json(law, p, scn.T)} if isinstance(p, GainSchedule) else {"params": law.as_dict(p)}),
            "n_diverged": int(div.sum()), "runs": int(div.size),
            **{k: {lab: (float(np.mean(m[k][ok[:, c], c])) if ok[:, c].any() else None) for c, lab in enumerate(scn.command_labels)}
               for k in ("iae", "tv_u_per_s", "max_u", "frac_saturated")},
        }
    wall = time.perf_counter() - t0
    with output_dir(out, "glide", getattr(args, "argv", None)):
        write_json(out / "glide.json", {"scenario": scn.name, "law": next(iter(cands.values()))[0].name, "seeds": args.seeds, "wall_s": wall,
                                        "uncertainty": dataclasses.asdict(scn.uncertainty), "q_noise": scn.glide.q_noise if scn.glide else None,
                                        "path": {"h_km": [path.h[0], path.h[-1]], "mach": [path.M[0], path.M[-1]],
                                                 "Q_Pa": [float(path.Q.min()), float(path.Q.max())]}, "rows": rows})
        traj = {name: glide_trajectories(scn.key(), scn.replace(law=law), p, 0, law=law.replace(switching="sign"))[0] for name, (law, p) in cands.items()}
        for c, lab in enumerate(scn.command_labels):
            save(glide_figure(traj, path, c, lab), out / f"glide_{lab}.png")
    where = {"log_Q": "its measured Mach", "alpha": "its measured alpha", "alpha_command": "the commanded alpha"}
    read_at = next((where[p.variable] for _, p in cands.values() if isinstance(p, GainSchedule)), where["log_Q"])
    what = f"flight (the truth's own; a schedule read at {read_at})" if flies(scn) else "glide"
    print(f"{what} on {scn.name}: h {path.h[0]:g} -> {path.h[-1]:g} km, M {path.M[0]:g} -> {path.M[-1]:g}, Q {path.Q.min() / 1e3:.2f}-"
          f"{path.Q.max() / 1e3:.1f} kPa over {scn.horizon:g} s; {args.seeds} seeds, sign switching, {wall:.1f} s")
    labels = scn.command_labels
    head = " ".join(f"{'IAE ' + lab:>10s}" for lab in labels) + " " + " ".join(f"{'TV/s ' + lab:>10s}" for lab in labels)
    print(f"{'gains':9s} {head} {'max|u|':>7s} {'sat':>5s} {'div':>9s}")
    for name, r in rows.items():
        cell = lambda v, d: f"{'-' if v is None else format(v, f'.{d}f'):>10s}"  # noqa: E731
        mu = max((v for v in r["max_u"].values() if v is not None), default=float("nan"))
        sat = max((v for v in r["frac_saturated"].values() if v is not None), default=float("nan"))
        print(f"{name:9s} " + " ".join(cell(r["iae"][lab], 4) for lab in labels) + " " + " ".join(cell(r["tv_u_per_s"][lab], 2) for lab in labels)
              + f" {mu:7.2f} {sat:5.2f} {r['n_diverged']:4d}/{r['runs']}")
    print(f"wrote {out}/: glide.json, " + ", ".join(f"glide_{lab}.png" for lab in labels))
    return 0


def _without_from(args):
    """``args`` for :func:`scenario_from_args` without ``--from`` (the glide reads the file itself,
    to keep the schedule whole instead of reading it at the scenario's Q)."""
    import argparse

    ns = argparse.Namespace(**vars(args))
    ns.from_file = None
    return ns
