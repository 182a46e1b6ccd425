"""``jdsmc tune --scenario envelope``: fixed gains and a gain schedule over the flight envelope,
judged on held-out points x held-out seeds; writes gains.json (with the schedule) and envelope maps."""

from __future__ import annotations

import numpy as np

from jdsmc.cli.args import progress_bar
from jdsmc.cli.outputs import resume_command

__all__ = ["run_tune", "phased_run"]


def phased_run(args, scn, out):
    """A phased tune (fixed gains, then the fixed gains continued and a schedule) and its judging,
    with a progress bar per phase, into ``out``: history.csv (one row per step of every phase) and
    gains.json written; the pipeline's run returned (:func:`tuning.pipeline.tune_and_judge`)."""
    from jdsmc.output._io import write_csv, write_json
    from tuning.optimize import TuneInterrupted
    from tuning.pipeline import tune_and_judge

    bars = {}

    def progress(k, n, rec):
        bar = bars.setdefault(rec["phase"], progress_bar(f"tune {rec['phase']}"))
        bar(k, n, f"cost {rec['cost']:.4f} |grad| {rec['grad_norm']:.3g}")

    try:
        run = tune_and_judge(scn.key(scn.tuning.seed), scn, steps=args.steps, out=out, resume=args.resume, progress=progress)
    except TuneInterrupted as err:
        raise TuneInterrupted(f"{err}; continue with: {resume_command(args)}") from None
    hist = run.history()
    cols = sorted({k for h in hist for k in h}, key=lambda k: (k != "phase", k != "step", k))
    write_csv(out / "history.csv", {k: [h.get(k, float("nan")) for h in hist] for k in cols})
    write_json(out / "gains.json", run.gains_json())
    return run


def run_tune(args, scn) -> int:
    import tuning.envelope as te
    from jdsmc.analysis._envelope import envelope_monte_carlo, heldout_points, training_points
    from jdsmc.output._io import output_dir
    from jdsmc.output.plots import envelope_maps, save
    from jdsmc.sim._schedule import schedule_json
    from tuning.plots import cost_figure

    env, t = scn.envelope, scn.tuning
    out = args.out_path
    with output_dir(out, "tune", getattr(args, "argv", None)):
        run = phased_run(args, scn, out)
        res, cands, report, tune_s, wall = run.result, run.candidates, run.report, run.tune_s, run.wall_s
        law = scn.law
        save(cost_figure(res.fixed_history), out / "cost.png")
        if not args.no_maps:  # on a 6 x 6 grid, 16 seeds: the paper's gains against the schedule
            from jdsmc.analysis._envelope import envelope_grid

            n = (6, 6) if env.alpha_deg is None else (6, 6, env.grid[2])  # alpha*: the training grid's count
            hs, ms, *alphas = envelope_grid(env.h_km, env.mach, n, env.alpha_deg)
            for name in ("paper", "schedule"):
                res_map = envelope_monte_carlo(scn.key(), scn, cands[name], hs, ms, 16, law=law.replace(switching="sign"), scheduled=env.scheduled_model,
                                               alpha_deg=alphas[0] if alphas else None)
                save(envelope_maps(res_map, n, f"{law.name} {name} over {scn.name} (sign, 16 seeds)"), out / f"envelope_{name}.png")
    print(f"scenario {scn.name}: law {law.name}, {len(training_points(env)[0])} training points x {t.train_seeds} seeds, fixed gains"
          f" ({max(1, len(res.restarts))} restarts), then from them, with the same budget each, the fixed gains continued and a"
          f" {res.schedule.knots}-knot schedule in {tune_s:.1f} s; held-out:"
          f" {len(heldout_points(env)[0])} points x {t.heldout_seeds} seeds, sign; total {wall:.1f} s")
    print("fixed gains: " + ", ".join(f"{k} {v:.4g}" for k, v in law.as_dict(res.fixed).items()))
    for i, row in enumerate(schedule_json(law, res.schedule, scn.T)["knots"]):
        q = float(np.exp(np.asarray(res.schedule.log_q)[i]))
        print(f"schedule knot {i} (Q {q / 1e3:6.2f} kPa): " + ", ".join(f"{k} {v:.4g}" for k, v in row.items()))
    print(te.envelope_table(report))
    rows = report["rows"]
    m = "scheduled" if env.scheduled_model else "fixed"
    ratio = rows[f"schedule/{m}_model"]["cost"] / rows[f"fixed/{m}_model"]["cost"]
    print(f"held-out {report['aggregate']}: schedule / fixed gains = {ratio:.3f}; fixed gains / paper = "
          f"{rows[f'fixed/{m}_model']['cost'] / rows[f'paper/{m}_model']['cost']:.3f}")
    maps = "" if args.no_maps else ", envelope_paper.png, envelope_schedule.png"
    print(f"wrote {out}/: gains.json (tuned = fixed gains, schedule), history.csv, cost.png{maps}")
    return 0
