"""``jdsmc tune`` with ``[tuning] schedule_knots > 1`` (``--schedule-knots``): fixed gains, the fixed
gains continued and a schedule in the design model's alpha, judged on held-out seeds; writes
gains.json (with the schedule), history.csv and the schedule's figure."""

from __future__ import annotations

from jdsmc.cli.args import progress_bar
from jdsmc.cli.outputs import resume_command

__all__ = ["run_tune"]


def run_tune(args, scn) -> int:
    from jdsmc.io import output_dir, write_csv, write_json
    from jdsmc.plots import save
    from jdsmc.schedule import schedule_json
    from tuning.alpha_schedule import alpha_table
    from tuning.optimize import TuneInterrupted
    from tuning.pipeline import tune_and_judge
    from tuning.plots import alpha_schedule_figure

    t = scn.tuning
    out = args.out_path
    with output_dir(out, "tune", getattr(args, "argv", None)):
        bars = {}

        def progress(k, n, rec):
            bar = bars.setdefault(rec["phase"], progress_bar(f"tune {rec['phase']}"))
            bar(k, n, f"cost {rec['cost']:.4f} |grad| {rec['grad_norm']:.3g}")

        try:
            run = tune_and_judge(scn.key(t.seed), scn, steps=args.steps, out=out, resume=args.resume, progress=progress)
        except TuneInterrupted as err:
            raise TuneInterrupted(f"{err}; continue with: {resume_command(args)}") from None
        res, report = run.result, run.report
        hist = run.history()
        cols = sorted({k for h in hist for k in h}, key=lambda k: (k != "phase", k != "step", k))
        write_csv(out / "history.csv", {k: [h.get(k, float("nan")) for h in hist] for k in cols})
        write_json(out / "gains.json", run.gains_json())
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
