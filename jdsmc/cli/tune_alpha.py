"""``jdsmc tune`` with ``[tuning] schedule_knots > 1`` (``--schedule-knots``): fixed gains, the fixed
gains continued and a schedule in the design model's alpha, judged on held-out seeds; writes
gains.json (with the schedule), history.csv and the schedule's figure."""

from __future__ import annotations

__all__ = ["run_tune"]


def run_tune(args, scn) -> int:
    from jdsmc.cli.tune_envelope import phased_run
    from jdsmc.output._io import output_dir
    from jdsmc.output.plots import save
    from jdsmc.sim._schedule import schedule_json
    from tuning.alpha_schedule import alpha_table
    from tuning.plots import alpha_schedule_figure

    t = scn.tuning
    out = args.out_path
    with output_dir(out, "tune", getattr(args, "argv", None)):
        run = phased_run(args, scn, out)
        res, report = run.result, run.report
        save(alpha_schedule_figure(scn, res.schedule, res.fixed), out / "schedule.png")
    law = scn.law
    sched = res.schedule
    print(f"scenario {scn.name}: law {law.name}, {t.train_seeds} training seeds, fixed gains ({max(1, len(res.tuned.restarts))} restarts),"
          f" then from them, with the same budget each, the fixed gains continued and a {sched.knots}-knot schedule in {sched.variable}"
          f" in {run.tune_s:.1f} s; held-out: {t.heldout_seeds} seeds, sign; total {run.wall_s:.1f} s")
    print("fixed gains: " + ", ".join(f"{k} {v:.4g}" for k, v in law.as_dict(res.fixed).items()))
    form = schedule_json(law, sched, scn.T)
    for a, row in zip(form["alpha_knots_deg"], form["knots"], strict=True):
        print(f"schedule knot {sched.variable} {a:+6.1f} deg: " + ", ".join(f"{k} {v:.4g}" for k, v in row.items()))
    print(alpha_table(report))
    print(f"wrote {out}/: gains.json, history.csv, schedule.png and the phases' checkpoints")
    return 0
