"""``jdsmc tune``: tune on a scenario, evaluate on held-out seeds, write gains.json and plots."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from jdsmc.cli import _Parser, _positive_int, _progress, parse_gains
from jdsmc.errors import ConfigError

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="jdsmc tune", description=__doc__)
    p.add_argument("--scenario", default="robust", help="built-in name or .toml file (default %(default)s)")
    p.add_argument("--steps", type=_positive_int("steps"), help="optimiser steps (default: the scenario's [tuning] steps)")
    p.add_argument("--seeds", type=_positive_int("seeds"), help="training seeds (default: [tuning] train_seeds)")
    p.add_argument("--heldout-seeds", type=_positive_int("heldout-seeds"), help="held-out seeds (default: [tuning] heldout_seeds)")
    p.add_argument("--init", help="initial gains: c1=..,c2=.. (subset, over the scenario's), paper or traditional")
    p.add_argument("--no-baselines", action="store_true", help="skip random search and CMA-ES")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    p.add_argument("--out", default="runs/tune", help="output directory (default %(default)s)")
    return p


def _table(report: dict, order: list[str]) -> str:
    rows = [f"{'gains':12s} {'c1':>7s} {'c2':>7s} {'q':>7s} {'eps':>7s} {'g':>6s} | {'cost sign':>9s} {'smooth':>7s} | {'IAE sine':>8s} {'IAE step':>8s} {'TV/s sine':>9s} {'TV/s step':>9s} {'div':>4s}"]
    for name in order:
        c = report["candidates"][name]
        g = c["gains"]
        hs, hm = c["heldout/sign"], c["heldout/smooth"]
        m = hs["metrics"]
        rows.append(
            f"{name:12s} {g['c1']:7.3f} {g['c2']:7.3f} {g['q']:7.3f} {g['eps']:7.3f} {g['g']:6.3f} | {hs['cost']:9.4f} {hm['cost']:7.4f} |"
            f" {m.get('sine', {}).get('iae', float('nan')):8.4f} {m.get('step', {}).get('iae', float('nan')):8.4f}"
            f" {m.get('sine', {}).get('tv_u_per_s', float('nan')):9.3f} {m.get('step', {}).get('tv_u_per_s', float('nan')):9.3f} {hs['n_diverged']:4d}"
        )
    return "\n".join(rows)


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    from jdsmc.scenario import load_scenario

    scn = load_scenario(args.scenario)
    if args.heldout_seeds:
        scn = scn.replace(tuning=dataclasses.replace(scn.tuning, heldout_seeds=args.heldout_seeds))
    if args.seeds and args.seeds > scn.tuning.heldout_start:
        raise ConfigError(f"--seeds {args.seeds}: must be <= tuning.heldout_start = {scn.tuning.heldout_start}")
    if args.seeds:
        scn = scn.replace(tuning=dataclasses.replace(scn.tuning, train_seeds=args.seeds))
    init = parse_gains(args.init, scn.gains)
    from jdsmc.control import check_feasible

    check_feasible(scn.model(), init)
    if float(init.g) >= scn.tuning.g_max:
        raise ConfigError(f"--init g = {float(init.g)}: must be < tuning.g_max = {scn.tuning.g_max}")
    scn = scn.replace(gains=init)
    out = Path(args.out)

    import tuning
    from jdsmc.io import write_csv, write_json
    from jdsmc.plots import save
    from tuning.plots import cost_figure, heldout_histogram, responses_figure

    t0 = time.perf_counter()
    bar = _progress("tune")

    def progress(k, n, rec):
        bar(k, n, f"cost {rec['cost']:.4f} |grad| {rec['grad_norm']:.3g} c1 {rec['c1']:.2f} c2 {rec['c2']:.2f} q {rec['q']:.2f} eps {rec['eps']:.3f} g {rec['g']:.3f}")

    try:
        res = tuning.tune(scn, steps=args.steps, out=out, resume=args.resume, progress=progress)
    except tuning.TuneInterrupted as err:
        print(f"\njdsmc tune: {err} (jdsmc tune --scenario {args.scenario} --out {out} --resume)")
        return 130
    tune_s = time.perf_counter() - t0
    cands = {"tuned": res.gains, **tuning.reference_candidates()}
    budget = res.steps
    if not args.no_baselines:
        cands["random_search"] = tuning.random_search(scn, budget).gains
        try:
            cands["cma_es"] = tuning.cma_es(scn, budget).gains
        except ConfigError as err:
            print(f"note: {err}; CMA-ES skipped")
    report = tuning.heldout_report(scn, cands)
    wall = time.perf_counter() - t0
    hist = res.history
    write_csv(out / "history.csv", {k: [h[k] for h in hist] for k in hist[0]} if hist else {"step": []})
    write_json(
        out / "gains.json",
        {
            "scenario": scn.name,
            "tuned": res.gains.as_dict(),
            "paper": cands["paper"].as_dict(),
            "traditional": cands["traditional"].as_dict(),
            "baselines": {k: v.as_dict() for k, v in cands.items() if k in ("random_search", "cma_es")},
            "budget_evaluations": budget,
            "steps": res.steps,
            "tune_wall_s": tune_s,
            "compile_s": res.compile_s,
            "wall_s": wall,
            "report": report,
        },
    )
    save(cost_figure(hist), out / "cost.png")
    save(responses_figure(scn, {"paper": cands["paper"], "tuned": res.gains}), out / "responses.png")
    save(heldout_histogram(report, list(cands)), out / "heldout_hist.png")
    print(f"scenario {scn.name}: {res.steps} steps on {scn.tuning.train_seeds} training seeds in {tune_s:.1f} s"
          f" (first step incl. compile {res.compile_s:.1f} s); held-out: {scn.tuning.heldout_seeds} seeds; total {wall:.1f} s")
    print(_table(report, list(cands)))
    paper, tuned = report["candidates"]["paper"]["heldout/sign"]["cost"], report["candidates"]["tuned"]["heldout/sign"]["cost"]
    print(f"held-out cost with sign switching: tuned / paper = {tuned / paper:.3f}")
    print(f"wrote {out}/: gains.json, history.csv, {tuning.optimize.CHECKPOINT}, cost.png, responses.png, heldout_hist.png")

    return 0
