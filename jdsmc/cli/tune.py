"""``jdsmc tune``: tune on a scenario, evaluate on held-out seeds, write gains.json and plots."""

from __future__ import annotations

import math

import numpy as np

from jdsmc.cli.args import add_distributed, add_run_options, dry_run, positive_int, progress_bar
from jdsmc.cli.outputs import check_out_dir, resume_command
from jdsmc.cli.overrides import scenario_from_args
from jdsmc.common._errors import ConfigError
from jdsmc.config._scenario import check_banks

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    p = sub.add_parser("tune", help="tune the gains on a scenario (robust by default)", description=__doc__)
    add_run_options(p, "robust", out_required=False, from_file=False)
    p.add_argument("--steps", type=positive_int("steps"), help="optimiser steps (default: the scenario's [tuning] steps)")
    p.add_argument("--seeds", type=positive_int("seeds", 2**32), help="training seeds (default: [tuning] train_seeds)")
    p.add_argument("--heldout-seeds", type=positive_int("heldout-seeds", 2**32), help="held-out seeds (default: [tuning] heldout_seeds)")
    p.add_argument("--restarts", type=positive_int("restarts", 1024), help="initial parameter sets tuned at once (default: [tuning] restarts, 8)")
    p.add_argument("--init", help="initial parameters: c1=..,c2=.. (subset, over the scenario's), paper or traditional")
    p.add_argument("--no-baselines", action="store_true", help="skip random search and CMA-ES")
    p.add_argument("--no-margin", action="store_true", help="skip the lag margin of each candidate (tuning/simulated_margins.py)")
    p.add_argument("--schedule-knots", type=positive_int("schedule-knots", 65),
                   help="after the fixed tune, also the gains scheduled on the measured alpha (or where a scheduled design model is"
                        " read) at this many knots (default: [tuning] schedule_knots, 1 = fixed gains only)")
    p.add_argument("--no-maps", action="store_true", help="envelope scenarios: skip the maps of the paper's gains and the schedule")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.partial.npz (an interrupted run), else OUT/checkpoint.npz")
    p.add_argument("--out", default="runs/tune", help="output directory (default %(default)s)")
    add_distributed(p)
    p.set_defaults(run=run)


#: A side of the headline whose held-out runs sit at the elevator limit this share of the time or more (wound up) is
#: saturated: its cost is the limit's penalty, not its tracking, and a ratio to it says nothing.
SATURATED = 0.5


def ratio_line(report) -> str:
    """The headline: the tuned / paper held-out cost with sign switching, or, where a side diverged, sits
    at the elevator limit (:data:`SATURATED`) or has no finite cost, why there is no ratio and the two
    IAEs instead."""
    why, iae = {}, {}
    for name in ("tuned", "paper"):
        cell = report["candidates"][name]["heldout/sign"]
        reasons = []
        if cell["n_diverged"]:
            reasons.append(f"diverged in {cell['n_diverged']} held-out runs")
        sat = max((m.get("frac_saturated", 0.0) for m in cell["metrics"].values()), default=0.0)
        if sat >= SATURATED:
            reasons.append(f"sit at the elevator limit {100 * sat:.0f} % of the time (cost {cell['cost']:.4g}, mostly the limit's penalty)")
        if not math.isfinite(cell["cost"]):
            reasons.append("have no finite cost")
        why[name] = reasons
        iae[name] = sum(m["iae"] for m in cell["metrics"].values()) / max(len(cell["metrics"]), 1)
    if not any(why.values()):
        tuned, paper = (report["candidates"][n]["heldout/sign"]["cost"] for n in ("tuned", "paper"))
        return f"held-out cost with sign switching: tuned / paper = {tuned / paper:.3g}"
    said = "; ".join(f"the {n} gains {' and '.join(r)}" for n, r in why.items() if r)
    return (f"held-out cost with sign switching: no ratio: {said}; mean IAE over the commands: tuned {iae['tuned']:.4g},"
            f" paper {iae['paper']:.4g}")


def _table(report: dict, order: list[str]) -> str:
    names = list(report["candidates"][order[0]]["gains"])

    def params(g: dict) -> str:
        # a candidate of another law (the paper's gains beside a tuned pid) shows its own names
        return " ".join(f"{g[n]:7.3f}" for n in names) if set(names) <= set(g) else ", ".join(f"{k}={v:.3g}" for k, v in g.items())

    cells = {name: params(report["candidates"][name]["gains"]) for name in order}
    width = max(len(" ".join(f"{n:>7s}" for n in names)), *(len(v) for v in cells.values()))
    head = " ".join(f"{n:>7s}" for n in names)
    cmds = list(report["candidates"][order[0]]["heldout/sign"]["metrics"])  # every command of the scenario
    cols = [(f"IAE {c}", c, "iae", 4) for c in cmds] + [(f"TV/s {c}", c, "tv_u_per_s", 3) for c in cmds]
    widths = [max(8 if metric == "iae" else 9, len(label)) for label, _, metric, _ in cols]
    rows = [f"{'gains':13s} {head:>{width}s} | {'cost sign':>9s} {'smooth':>7s} | "
            + " ".join(f"{label:>{w}s}" for (label, *_), w in zip(cols, widths, strict=True)) + f" {'div':>4s} {'lag ms':>6s}"
            + f" | {'GM dB':>6s} {'PM deg':>6s} {'disk':>5s} {'goal':>4s}"]
    for name in order:
        c = report["candidates"][name]
        hs, hm = c["heldout/sign"], c["heldout/smooth"]
        m = hs["metrics"]
        rows.append(
            f"{name:13s} {cells[name]:>{width}s} | {hs['cost']:9.4f} {hm['cost']:7.4f} | "
            + " ".join(_cell(m, cmd, metric, w, d) for (_, cmd, metric, d), w in zip(cols, widths, strict=True))
            + f" {hs['n_diverged']:4d}"
            + (f" {_margin_ms(c['lag_margin']):>6s}" if "lag_margin" in c else f" {'':>6s}")
            + (f" | {_margins_cells(c['margins'])}" if "margins" in c else "")
        )
    return "\n".join(rows)


def _margins_cells(m: dict) -> str:
    """GM (the smaller of up and down, dB), PM, disk margin alpha, and whether the goals are met."""
    if not m["stable"]:
        return f"{'unstable':>19s} {'no':>4s}"
    gms = [abs(v) for v in (m["gain_db"]["upper"], m["gain_db"]["lower"]) if v is not None]
    gm = f"{min(gms):6.2f}" if gms else f"{'inf':>6s}"
    pm = f"{m['phase_deg']:6.1f}" if m["phase_deg"] is not None else f"{'inf':>6s}"
    return f"{gm} {pm} {m['disk']['alpha']:5.3f} {'yes' if m['meets_goals'] else 'no':>4s}"


def _margins_note(report: dict, scn) -> str:
    """What the margin columns are."""
    c = next(iter(report["candidates"].values()))
    goals = c["margins"]["goals"]
    return (f"margins: the design-model loop broken at the actuator input, linearised at rest with the switching smooth at width"
            f" {scn.law.width:g} (for sign laws: inside the boundary layer); goal {goals['gain_db']:g} dB / {goals['phase_deg']:g} deg"
            f" ({'[tuning] margin goals' if scn.tuning.margin_gain_db or scn.tuning.margin_phase_deg else 'MIL-F-9490D'})")


def _cell(metrics: dict, cmd: str, metric: str, w: int, d: int) -> str:
    """One metric of the table; '-' where every run of the command diverged (its mean is None)."""
    v = metrics.get(cmd, {}).get(metric)
    return f"{'-' if v is None else format(v, f'.{d}f'):>{w}s}"


def _restarts_line(res, t) -> str:
    """The spread of the restarts' final costs and which one was kept."""
    v = np.array([r["validation_cost"] for r in res.restarts])
    tr = np.array([r["train_cost"] for r in res.restarts])
    q = lambda a: f"min {np.min(a):.4f} median {np.median(a):.4f} max {np.max(a):.4f}"  # noqa: E731
    refined = ""
    if res.refined:  # the others' last training cost is the design model's; the line gives the truth's
        tr = tr[list(res.refined)]
        refined = (f", {len(res.refined)} of them ({', '.join(map(str, res.refined))}: the best on the validation bank at the switch)"
                   f" refined on the truth")
    return (f"restarts: {len(v)} tuned at once (the scenario's parameters and the best {len(v) - 1} of {res.screened} random"
            f" candidates){refined}; final training cost {q(tr)}; validation ({t.validation_seeds} seeds, sign) {q(v)};"
            f" kept restart {res.chosen}")


def _margin_ms(m: dict) -> str:
    ms = f"{1e3 * m['margin_s']:.0f}"
    return (">=" + ms) if m["limited_by"] == "tau_max" else ms


def run(args) -> int:
    import dataclasses

    scn = scenario_from_args(args)
    t = scn.tuning
    if args.heldout_seeds:
        t = dataclasses.replace(t, heldout_seeds=args.heldout_seeds)
    if args.seeds:
        t = dataclasses.replace(t, train_seeds=args.seeds)
    if args.restarts:
        t = dataclasses.replace(t, restarts=args.restarts)
    if args.schedule_knots:
        t = dataclasses.replace(t, schedule_knots=args.schedule_knots)
    check_banks(t)
    scn = scn.replace(tuning=t)
    from jdsmc.cli.overrides import parse_params

    init = parse_params(args.init, scn.law, scn.params, flag="--init")
    from tuning.optimize import check_tune

    check_tune(scn, args.steps or t.steps, t.train_seeds, init)
    scn = scn.replace(params=init)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=2e6 + 500 * (args.steps or t.steps), what="tune")
    if t.schedule_knots > 1:
        from tuning.alpha_schedule import check_alpha_schedule

        check_alpha_schedule(scn)
    if scn.envelope is not None:  # tune over the flight envelope: fixed gains and a gain schedule
        from jdsmc.analysis._envelope import heldout_points, training_points

        if t.aggregate == "worst":
            raise ConfigError("tuning.aggregate = 'worst' (minimax) is not built for envelope tuning; use 'mean' or 'cvar'")
        if args.init:
            raise ConfigError("--init: envelope tuning starts from the scenario's parameters; set them with --params")
        P, H = len(training_points(scn.envelope)[0]), len(heldout_points(scn.envelope)[0])
        if args.dry_run:
            return dry_run(scn, out, f"envelope tune: {args.steps or t.steps} steps x ({t.restarts} fixed restarts + 1 schedule) on {P} points x"
                                     f" {t.train_seeds} training seeds, held out {H} points x {t.heldout_seeds} seeds")
        from jdsmc.cli.tune_envelope import run_tune

        args.out_path = out
        return run_tune(args, scn)
    if t.schedule_knots > 1:  # gains scheduled on alpha
        from tuning.alpha_schedule import schedule_variable

        variable = schedule_variable(scn.plant)
        if args.dry_run:
            return dry_run(scn, out, f"alpha-schedule tune: {args.steps or t.steps} steps x ({t.restarts} fixed restarts, then the fixed gains"
                                     f" continued and a {t.schedule_knots}-knot schedule in {variable}) on {t.train_seeds} training seeds,"
                                     f" {t.heldout_seeds} held out")
        from jdsmc.cli.tune_alpha import run_tune

        args.out_path = out
        return run_tune(args, scn)
    if args.dry_run:
        return dry_run(scn, out, f"tune: {args.steps or t.steps} steps on {t.train_seeds} training seeds, {t.heldout_seeds} held out")

    import tuning
    from jdsmc.output._io import output_dir, write_csv, write_json
    from jdsmc.output.plots import save
    from tuning.pipeline import tune_and_judge
    from tuning.plots import cost_figure, heldout_histogram, responses_figure

    with output_dir(out, "tune", getattr(args, "argv", None)):
        bar = progress_bar("tune")
        law = scn.law

        def progress(k, n, rec):
            vals = " ".join(f"{p} {rec[p]:.3g}" for p in law.free_names)
            bar(k, n, f"cost {rec['cost']:.4f} |grad| {rec['grad_norm']:.3g} {vals}")

        try:
            run_ = tune_and_judge(scn.key(t.seed), scn, steps=args.steps, out=out, resume=args.resume, progress=progress,
                                  baselines=not args.no_baselines, lag_margin=not args.no_margin)
        except tuning.TuneInterrupted as err:
            raise tuning.TuneInterrupted(f"{err}; continue with: {resume_command(args)}") from None
        except KeyboardInterrupt as err:  # before the first step (the restarts' screening) or after the last, while judging
            from tuning.checkpoint import CHECKPOINT, resumable

            if resumable(out / CHECKPOINT) is None:  # nothing was checkpointed: a --resume would find nothing (issue 50)
                raise tuning.TuneInterrupted(f"interrupted before the first tuning step ({str(err) or 'Ctrl-C'}), while the restarts'"
                                             " starting points were screened: nothing to resume; run the same command again") from None
            raise tuning.TuneInterrupted(f"interrupted while judging the tuned gains ({str(err) or 'Ctrl-C'}); the tune's steps are"
                                         f" done and checkpointed: continue with: {resume_command(args)}") from None
        for note in run_.notes:
            print(f"note: {note}")
        res, cands, report, tune_s, wall = run_.result, run_.candidates, run_.report, run_.tune_s, run_.wall_s
        hist = res.history
        write_csv(out / "history.csv", {k: [h[k] for h in hist] for k in hist[0]} if hist else {"step": []})
        write_json(out / "gains.json", run_.gains_json())
        save(cost_figure(hist), out / "cost.png")
        save(responses_figure(scn, {"paper": cands["paper"], "tuned": res.params}), out / "responses.png")
        save(heldout_histogram(report, list(cands)), out / "heldout_hist.png")
    try:  # every file is written: a Ctrl-C from here on loses nothing, and says so
        print(f"scenario {scn.name}: law {law.name}, {res.steps} steps on {t.train_seeds} training seeds in {tune_s:.1f} s"
              f" (first step incl. compile {res.compile_s:.1f} s); held-out: {t.heldout_seeds} seeds; total {wall:.1f} s")
        if res.restarts:
            print(_restarts_line(res, t))
        print(_table(report, list(cands)))
        print(_margins_note(report, scn))
        print(ratio_line(report))
        for name in ("tuned", "paper"):
            w = report["candidates"][name].get("worst_case")
            if w is not None:
                m = report["candidates"][name]["heldout/sign"]["cost_mean"]
                print(f"{name}: worst case over U ({w['random_parts'].split(' (')[0]}) {w['worst']['cost_sign']:.4f} at "
                      + ", ".join(f"{k} {v:.3g}" for k, v in w["worst"]["point"].items()) + f"; held-out mean {m:.4f}")
        wide = report["candidates"]["tuned"]["heldout/sign"].get("lag_range_x1.5")
        if wide is not None:
            print(f"tuned at 1.5x the declared lag range ({1e3 * wide['lag_tau'][0]:g}-{1e3 * wide['lag_tau'][1]:g} ms), held-out seeds:"
                  f" {wide['n_diverged']} diverged, IAE " + ", ".join(f"{k} {v:.4f}" for k, v in wide["iae"].items()))
        from tuning.readiness import pass_lines

        for line in pass_lines(scn.key(), scn, {"tuned": cands["tuned"], "paper": cands["paper"]}):
            print(line)
        print(f"wrote {out}/: gains.json, history.csv, {tuning.optimize.CHECKPOINT}, cost.png, responses.png, heldout_hist.png")
    except KeyboardInterrupt:
        from jdsmc.common._errors import Interrupted

        raise Interrupted(f"interrupted after the run finished: every file is written in {out}/ (gains.json, ...); only the rest"
                          " of this summary was not printed") from None
    return 0
