"""``jdsmc montecarlo``: batched Monte Carlo over seeds (and plant samples): per-seed metrics, statistics, histograms."""

from __future__ import annotations

import time

from jdsmc.cli.args import add_distributed, add_run_options, dry_run, positive_int, progress_bar
from jdsmc.cli.outputs import check_out_dir, saving_partial
from jdsmc.cli.overrides import scenario_from_args
from jdsmc.cli.simulate import params_text
from jdsmc.common._budget import CSV_BYTES_PER_VALUE, PNG_BYTES

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    m = sub.add_parser("montecarlo", help="batched Monte Carlo over seeds (and plant samples)")
    add_run_options(m, "robust")
    m.add_argument("--seeds", type=positive_int("seeds", 2**32 + 1), help="number of seeds (default: the scenario's)")
    m.add_argument("--chunk", type=positive_int("chunk"), help="seeds per compiled batch (memory bound)")
    add_distributed(m)
    m.set_defaults(run=run)


def _alpha_schedule(args, scn):
    """``--from``'s gain schedule when it is in alpha (flown whole, read at every step), else
    ``None`` (a schedule in Q is read at the scenario's Q as every command reads it)."""
    from jdsmc.cli.overrides import schedule_from_args
    from jdsmc.sim._schedule import LOG_Q

    sched = schedule_from_args(args, scn)
    return None if sched is None or sched.variable == LOG_Q else sched


def run(args) -> int:
    import numpy as np

    from jdsmc.analysis._montecarlo import check_monte_carlo, monte_carlo
    from jdsmc.output._io import output_dir, write_csv, write_json
    from jdsmc.output.plots import histogram_figure, save
    from jdsmc.sim._schedule import schedule_json

    scn = scenario_from_args(args)
    sched = _alpha_schedule(args, scn)
    flown = params_text(scn) if sched is None else f"gain schedule in {sched.variable} ({sched.knots} knots, from {args.from_file})"
    n = args.seeds or scn.montecarlo.seeds
    chunk = args.chunk or scn.montecarlo.chunk
    check_monte_carlo(scn, n, chunk=chunk)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=n * len(scn.commands) * 22 * CSV_BYTES_PER_VALUE + PNG_BYTES, what="montecarlo")
    if args.dry_run:
        return dry_run(scn, out, f"montecarlo over seeds 0 .. {n - 1} in chunks of {chunk}")
    t0 = time.perf_counter()
    with saving_partial(out, "montecarlo", args.argv):
        res = monte_carlo(scn.key(), scn, sched, n_seeds=n, chunk=chunk, progress=progress_bar("montecarlo"))
    wall = time.perf_counter() - t0
    with output_dir(out, "montecarlo", args.argv):
        seeds = np.repeat(res.seeds, len(res.commands))
        cmds = np.tile(np.arange(len(res.commands)), len(res.seeds))
        cols = {"seed": seeds, "command": np.asarray(res.commands)[cmds]}
        cols.update({k: v.reshape(-1) for k, v in res.per_seed.items()})
        cols["diverged"] = res.diverged.reshape(-1).astype(int)
        write_csv(out / "per_seed.csv", cols)
        write_json(
            out / "summary.json",
            {"scenario": scn.name, "law": scn.law.name, "gains": scn.law.as_dict(scn.params), "seeds": n, "wall_s": wall, "summary": res.summary,
             **({} if sched is None else {"schedule": schedule_json(scn.law, sched, scn.T)})},
        )
        names = ["iae", "rms_e_steady", "tv_u_per_s", "max_u"]
        save(
            histogram_figure(res.per_seed, names, labels=res.commands, diverged=res.diverged, title=f"{scn.name}: {n} seeds, {flown}"),
            out / "histogram.png",
        )
    print(f"scenario {scn.name}: {n} seeds x {len(res.commands)} commands in {wall:.1f} s; law {scn.law.name} {flown}")
    for lab in res.commands:
        s = res.summary[lab]
        line = f"  {lab:5s} diverged {s.n_diverged}/{s.n}" + (f"  outside {s.n_outside}/{s.n}" if s.n_outside else "")
        for k in names:
            st = s.metrics[k]
            line += f"  {k} {st.mean:.4g} ± {st.std:.2g}" if st.mean is not None else f"  {k} n/a"
        print(line)
    from jdsmc.plants._protocol import outside_note

    if note := outside_note(scn.plant, [f"{res.summary[lab].n_outside} of {n} seeds of {lab}" for lab in res.commands
                                        if res.summary[lab].n_outside]):
        print(note)
    print(f"wrote {out}/: per_seed.csv, summary.json, histogram.png")
    return 0
