"""``jdsmc simulate``: one seed of a scenario: trajectories, metrics and response plots."""

from __future__ import annotations

from jdsmc.cli.args import add_run_options, dry_run, int_at_least
from jdsmc.cli.outputs import check_out_dir
from jdsmc.cli.overrides import scenario_from_args, schedule_from_args
from jdsmc.common._budget import CSV_BYTES_PER_VALUE, PNG_BYTES

__all__ = ["add_parser", "run", "params_text", "at_point"]


def add_parser(sub) -> None:
    s = sub.add_parser("simulate", help="simulate one seed of a scenario")
    add_run_options(s, "paper-fig7")
    s.add_argument("--seed", type=int_at_least(0, "seed", 2**32), default=0, help="Monte Carlo seed index for the random draws (default 0)")
    s.add_argument("--sampled", action="store_true",
                   help="fly the seed's sampled plant and actuator (as montecarlo and readiness do), not the nominal ones; metrics.json then holds the Monte Carlo's in-scan metrics, bit for bit what readiness reports")
    s.add_argument("--at", metavar="H_KM,MACH[,ALPHA_DEG]",
                   help="fly the scenario at this operating point of its envelope (the true plant there, the controller's model there or the"
                        " design point's as [envelope] scheduled_model says, a schedule read there): what readiness over the envelope judged")
    s.set_defaults(run=run)


def at_point(text: str, scn):
    """``--at H_KM,MACH[,ALPHA_DEG]``: the scenario flown there (:func:`jdsmc.analysis.scenario_at`)."""
    from jdsmc.analysis import scenario_at
    from jdsmc.common._errors import ConfigError

    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (2, 3):
        raise ConfigError(f"--at {text}: give H_KM,MACH or H_KM,MACH,ALPHA_DEG (numbers, e.g. --at 6.1,3.0)")
    try:
        return scenario_at(scn, *vals)[0]
    except ConfigError as err:
        raise ConfigError(f"--at {text}: {err}") from None


def params_text(scn) -> str:
    """The scenario's parameters as ``c1=5, c2=1, ...`` (plot titles)."""
    return ", ".join(f"{k}={v:g}" for k, v in scn.law.as_dict(scn.params).items())


def run(args) -> int:
    import numpy as np

    from jdsmc.analysis._montecarlo import check_trajectories, run_seed
    from jdsmc.output._io import output_dir, write_csv, write_json
    from jdsmc.output.plots import response_figure, save

    scn = scenario_from_args(args)
    if args.at is not None:  # a gain schedule of --from is read at that point
        sched = schedule_from_args(args, scn)
        scn = at_point(args.at, scn if sched is None else scn.replace(params=sched))
    check_trajectories(scn, 1)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=len(scn.commands) * (scn.N * 12 * CSV_BYTES_PER_VALUE + PNG_BYTES), what="simulate")
    if args.dry_run:
        return dry_run(scn, out, f"simulate seed {args.seed}" + (" (its sampled plant)" if args.sampled else ""))
    runs = run_seed(scn.key(), scn, seed=args.seed, nominal=not args.sampled)
    if args.sampled:  # the metrics by the Monte Carlo's own in-scan path: bit for bit what montecarlo and readiness report
        from jdsmc.analysis._montecarlo import monte_carlo

        mc = monte_carlo(scn.key(), scn, n_seeds=1, start=args.seed)
        runs = [(label, tr, {k: float(v[0, c]) for k, v in mc.per_seed.items()}) for c, (label, tr, _) in enumerate(runs)]
    with output_dir(out, "simulate", args.argv):
        metrics = {}
        print(f"scenario {scn.name}: {scn.description}")
        print(f"law {scn.law.name} {scn.law.as_dict(scn.params)}  switching {scn.law.switching}")
        for label, tr, m in runs:
            m["diverged"] = bool(tr.diverged)
            metrics[label] = m
            names = ("t", "r", "rd", "d", "alpha", "omega", "u", "u_applied", "s", "dhat", "theta", "e")
            cols = {f: np.asarray(getattr(tr, f)) for f in names} | {k: np.asarray(v) for k, v in (tr.columns or {}).items()}
            write_csv(out / f"trajectory_{label}.csv", cols)
            save(response_figure(tr, [label], title=f"{scn.name}, {label} command, {params_text(scn)}"), out / f"response_{label}.png")
            print(
                f"  {label:5s} IAE {float(m['iae']):8.4f} deg s  steady rms(e) {float(m['rms_e_steady']):.4f} deg"
                f"  TV(u)/s {float(m['tv_u_per_s']):8.3f} deg/s  max|u| {float(m['max_u']):7.3f} deg"
                + ("  DIVERGED" if m["diverged"] else "")
                + (f"  OUTSIDE its validity range {100 * float(m['frac_outside']):.0f} % of steps" if float(m.get("frac_outside", 0)) > 0 else "")
            )
        write_json(out / "metrics.json", {"scenario": scn.name, "law": scn.law.name, "gains": scn.law.as_dict(scn.params), "seed": args.seed,
                                          "sampled": args.sampled, "metrics": metrics})
        from jdsmc.plants._protocol import outside_note

        if note := outside_note(scn.plant, [lab for lab, m in metrics.items() if float(m.get("frac_outside", 0)) > 0]):
            print(note)
        print(f"wrote {out}/: trajectory_*.csv, metrics.json, response_*.png")
    return 0
