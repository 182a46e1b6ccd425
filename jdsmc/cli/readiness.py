"""``jdsmc readiness``: the flight-readiness report: each requirement's probability of violation,
with exact confidence bounds, per candidate (docs/readiness.md)."""

from __future__ import annotations

import json
import shlex

from jdsmc.cli.args import add_distributed, add_run_options, dry_run, int_at_least, positive_int, progress_bar
from jdsmc.cli.outputs import check_out_dir, saving_partial
from jdsmc.cli.overrides import scenario_from_args, schedule_from_args
from jdsmc.common._errors import ConfigError

__all__ = ["add_parser", "run", "candidates_of", "CHECKPOINT", "SEEDS"]

#: What an interrupted run keeps in ``--out``: each finished unit (a candidate at the design point, a
#: point of the envelope, a candidate's dispersed claim) and the settings it was judged with.
CHECKPOINT = "readiness_checkpoint.json"
#: And the seeds the candidate an interrupt stopped had finished: their in-scan metrics (a resumed run
#: runs its other seeds only; a seed's result does not depend on its batch).
SEEDS = "readiness_checkpoint_seeds.npz"


def _level(name: str):
    def conv(text):
        import argparse

        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not 0.0 < v < 1.0:
            raise argparse.ArgumentTypeError(f"{v:g} must lie strictly between 0 and 1 (a probability, e.g. 0.95 or 0.01)")
        return v

    conv.__name__ = name
    return conv


def add_parser(sub) -> None:
    p = sub.add_parser("readiness", help="flight-readiness report: probability of violating each requirement, with exact confidence bounds",
                       description=__doc__)
    add_run_options(p, "robust", out_required=False)
    p.add_argument("--seeds", type=int_at_least(1, "seeds", 2**31),
                   help="Monte Carlo seeds (default: the fewest that can make the claim, 299 for 1 %% at 95 %%)")
    p.add_argument("--start", type=int_at_least(0, "start", 2**32), help="first seed (default [tuning] heldout_start: the held-out bank)")
    p.add_argument("--confidence", type=_level("confidence"), default=0.95, help="confidence of the bounds (default %(default)s)")
    p.add_argument("--allowed", type=_level("allowed"), default=0.01, help="allowed probability of violating a requirement (default %(default)s)")
    p.add_argument("--plan", action="store_true", help="print the seeds a claim needs (with 0, 1, 2 violations) and exit")
    p.add_argument("--no-paper", action="store_true", help="do not add the paper's gains as a reference candidate")
    p.add_argument("--envelope", choices=("both", "points", "dispersed", "off"),
                   help="with an [envelope]: the claims over it, at every point (Bonferroni over the points), over the envelope as a distribution"
                        " (each seed at its own flight condition), both (the default there), or off (the design point only)")
    p.add_argument("--point-seeds", type=int_at_least(1, "point-seeds", 2**31),
                   help="seeds per operating point (default: the fewest that can make the per-point claim at its adjusted confidence)")
    p.add_argument("--dispersed-seeds", type=int_at_least(1, "dispersed-seeds", 2**31),
                   help="seeds over the envelope as a distribution (default: the fewest that can make the claim)")
    p.add_argument("--segments", type=int_at_least(0, "segments", 2**31),
                   help="where the plant moves during a run (a [glide], missile-flight): judge each of this many equal time segments of the"
                        " flight too (default 3 there; 0: the whole flight only)")
    p.add_argument("--chunk", type=positive_int("chunk"),
                   help="seeds per compiled batch, of the Monte Carlo and of the sampled plants' margins"
                        " (memory bound; default [montecarlo] chunk, and 2048 plants)")
    p.add_argument("--out", default="runs/readiness", help="output directory (default %(default)s)")
    p.add_argument("--resume", action="store_true",
                   help=f"continue an interrupted run from OUT/{CHECKPOINT}: the candidates, points and dispersed claims it finished are kept,"
                        " and the seeds the interrupted candidate at the design point had finished (the flight's segments run again whole)")
    add_distributed(p)
    p.set_defaults(run=run)


def _plan(allowed: float, confidence: float) -> str:
    from jdsmc.common._probability import percent, seeds_needed, upper_bound

    lines = [f"a claim P(violation) < {allowed:g} at {percent(confidence, 6)} confidence (exact one-sided Clopper-Pearson bound) needs:"]
    n = seeds_needed(allowed, confidence)
    lines.append(f"  {n} seeds with no violation")
    for k in (1, 2):
        lo, hi = k + 1, max(2 * n, k + 2)
        while float(upper_bound(k, hi, confidence)) >= allowed:  # the bound falls as n grows
            lo, hi = hi, 2 * hi
        while lo < hi:  # the fewest seeds whose k violations still pass
            mid = (lo + hi) // 2
            lo, hi = (mid + 1, hi) if float(upper_bound(k, mid, confidence)) >= allowed else (lo, mid)
        lines.append(f"  {lo} seeds with at most {k} violation{'s' if k > 1 else ''}")
    return "\n".join(lines)


def candidates_of(args, scn) -> tuple[dict, dict]:
    """The candidates of the command line: the one its run options select (``tuned`` with ``--from``,
    ``given`` with ``--params``, else ``scenario``) and, unless ``--no-paper`` or it is the same, the
    paper's gains; and, per candidate, the ``jdsmc simulate`` arguments that replay it."""
    from tuning.report import reference_candidates

    base = ["--scenario", args.scenario]
    own = [*base, *(["--law", args.law] if args.law else []), *_switching(scn.law),
           *(["--observer-input", args.observer_input] if args.observer_input else [])]
    name = "tuned" if args.from_file else ("given" if args.params else "scenario")
    own += ["--from", args.from_file] if args.from_file else ["--params", ",".join(f"{k}={v!r}" for k, v in scn.law.as_dict(scn.params).items())]
    cands, replay = {name: (scn.law, scn.params)}, {name: shlex.join(own)}
    if not args.no_paper:
        law, params = reference_candidates(scn)["paper"]
        law = law.replace(switching=scn.law.switching, width=scn.law.width)
        if not (law.name == scn.law.name and law.as_dict(params) == scn.law.as_dict(scn.params)):
            cands["paper"] = (law, params)
            replay["paper"] = shlex.join([*base, "--law", "improved", *_switching(law), "--params", "paper"])
    return cands, replay


def _switching(law) -> list[str]:
    """The switching and width a candidate was judged with, as ``jdsmc simulate`` options: its replay
    flies that law, not the scenario's default."""
    if not law.switches:
        return []
    return ["--switching", law.switching, *(["--width", repr(float(law.width))] if law.switching != "sign" else [])]


def _claims(args, scn) -> tuple[str, ...]:
    """The claims over the envelope the options ask for (none without an [envelope])."""
    if scn.envelope is None:
        if args.envelope not in (None, "off"):
            raise ConfigError(f"--envelope {args.envelope}: scenario {scn.name!r} has no [envelope] table (its operating points); add one"
                              " (docs/readiness.md) or drop --envelope")
        if args.point_seeds or args.dispersed_seeds:
            raise ConfigError(f"--point-seeds / --dispersed-seeds: scenario {scn.name!r} has no [envelope]; give --seeds for its design point")
        return ()
    return {None: ("points", "dispersed"), "both": ("points", "dispersed"), "points": ("points",), "dispersed": ("dispersed",), "off": ()}[args.envelope]


def _envelope_plan(scn, allowed: float, confidence: float) -> str:
    from jdsmc.common._probability import percent, seeds_needed
    from tuning.readiness_envelope import operating_points, point_confidence

    env = scn.envelope
    K = len(operating_points(env))
    c = point_confidence(confidence, K)
    return (f"over the envelope of {scn.name} ({K} points: the {'x'.join(map(str, env.grid))} grid and {env.heldout_points} held out):\n"
            f"  at every point, {percent(confidence, 6)} jointly (Bonferroni: {percent(c, 6)} per point): {seeds_needed(allowed, c)} seeds per point"
            f" with no violation ({K * seeds_needed(allowed, c)} runs of each command)\n"
            f"  as a distribution (each seed at its own flight condition): {seeds_needed(allowed, confidence)} seeds with no violation")


def _segments(args, scn) -> int:
    """The segments of the flight the options ask for (0: none), checked before anything runs."""
    from jdsmc.analysis._segments import moves
    from tuning.readiness_flight import DEFAULT_SEGMENTS, check_segments

    if args.segments is None:
        return DEFAULT_SEGMENTS if moves(scn) else 0
    return check_segments(scn, args.segments) if args.segments else 0


def run(args) -> int:
    from jdsmc.common._probability import percent, seeds_needed

    if args.plan:
        print(_plan(args.allowed, args.confidence))
        scn = scenario_from_args(args)
        if _claims(args, scn):
            print(_envelope_plan(scn, args.allowed, args.confidence))
        return 0
    scn = scenario_from_args(args)
    claims, segments = _claims(args, scn), _segments(args, scn)
    n = args.seeds or seeds_needed(args.allowed, args.confidence)
    start = scn.tuning.heldout_start if args.start is None else args.start
    if start + n > 2**32:
        raise ConfigError(f"--start {start} with {n} seeds runs past seed 2^32 - 1; lower --start or --seeds")
    cands, replay = candidates_of(args, scn)
    from jdsmc.analysis._montecarlo import check_monte_carlo

    sched = schedule_from_args(args, scn) if claims or segments else None
    # over the envelope (along the flight) a gain schedule of --from is read at each point's (each step's) Q (at the design point, at its own)
    env_cands = cands if sched is None else {**cands, "tuned": (scn.law, sched)}

    chunk = args.chunk or scn.montecarlo.chunk
    margins = {"margin_chunk": args.chunk} if args.chunk else {}  # and the margins' (default tuning.readiness_margins.MARGIN_CHUNK)
    check_monte_carlo(scn, n, start=start, chunk=chunk)
    out = check_out_dir(args.out, claim=not args.dry_run, writes=2e6, what="readiness")
    plan = (f"readiness of {', '.join(cands)} on {n} seeds from {start}, {len(scn.requirements)} requirements,"
            f" P(violation) < {args.allowed:g} at {percent(args.confidence, 6)}")
    if claims:
        plan += "; over the envelope: " + " and ".join({"points": "at every point", "dispersed": "as a distribution"}[c] for c in claims)
    if segments:
        plan += f"; along the flight: the whole flight and {segments} segments"
    if args.dry_run:
        return dry_run(scn, out, plan)

    from jdsmc.cli.outputs import resume_command
    from jdsmc.common._errors import Interrupted
    from jdsmc.output._io import atomic_path, output_dir, write_json
    from jdsmc.output.plots import save
    from tuning.checkpoint import READINESS_MARK, load_seeds, save_seeds
    from tuning.plots import readiness_envelope_figure, readiness_figure
    from tuning.readiness import CandidateVerdicts, readiness
    from tuning.readiness_envelope import envelope_readiness
    from tuning.readiness_flight import flight_readiness
    from tuning.readiness_page import envelope_markdown, flight_markdown, readiness_markdown

    bar = progress_bar("readiness")
    env = flight = None
    ckpt = out / CHECKPOINT
    settings = _settings(scn, env_cands, n, start, args, claims, segments)
    units = _resumed(ckpt, settings) if args.resume else {}
    seeds_done = load_seeds(out / SEEDS) if args.resume else {}
    if not args.resume:
        (out / SEEDS).unlink(missing_ok=True)  # an older run's

    def keep(key=None, value=None):  # each finished unit, at once (it must survive the interrupt)
        if key is not None:
            units[key] = value
        with atomic_path(ckpt, immediate=True) as tmp, open(tmp, "w", encoding="utf-8") as f:
            json.dump({READINESS_MARK: 1, "settings": settings, "units": units}, f)

    def keep_seeds(err):  # the seeds the interrupted candidate or dispersed claim had finished, with the settings they were run with
        if err.arrays:
            save_seeds(out / SEEDS, err.arrays)
            keep()

    design = {k.split("/", 1)[1]: CandidateVerdicts.from_json(k.split("/", 1)[1], v) for k, v in units.items() if k.startswith("design/")}
    try:
        with saving_partial(out, "readiness", getattr(args, "argv", None)):
            try:
                rep = readiness(scn.key(), scn, cands, n_seeds=n, start=start, confidence=args.confidence, allowed=args.allowed, chunk=chunk,
                                **margins, progress=lambda d, t: bar(d, t, ""), done=design, seeds_done=seeds_done,
                                on_candidate=lambda cv: keep(f"design/{cv.name}", cv.to_json()))
            except Interrupted as err:
                keep_seeds(err)
                raise
            if claims:
                try:  # an interrupt over the envelope keeps the design point's report and the finished points
                    env = envelope_readiness(scn.key(), scn, env_cands, point_seeds=args.point_seeds, dispersed_seeds=args.dispersed_seeds,
                                             start=start, confidence=args.confidence, allowed=args.allowed, claims=claims, chunk=chunk, **margins,
                                             progress=lambda d, t: bar(d, t, "envelope"), done=units, on_unit=keep, seeds_done=seeds_done)
                except Interrupted as err:
                    keep_seeds(err)
                    raise Interrupted(str(err), partial={"design_point": rep.to_json(), "envelope": err.partial}) from None
            if segments:
                try:  # each candidate along the flight is a unit of the checkpoint
                    flight = flight_readiness(scn.key(), scn, env_cands, segments=segments, n_seeds=n, start=start, confidence=args.confidence,
                                              allowed=args.allowed, chunk=chunk, progress=lambda d, t: bar(d, t, "flight"), done=units, on_unit=keep)
                except Interrupted as err:
                    raise Interrupted(str(err), partial={"design_point": rep.to_json(), "flight": err.partial}) from None
    except Interrupted as err:
        if ckpt.exists():
            raise Interrupted(f"{err}; continue with: {resume_command(args)}") from None
        raise
    text = readiness_markdown(rep, replay) + ("" if env is None else envelope_markdown(env, replay)) + ("" if flight is None else flight_markdown(flight))
    data = rep.to_json()
    data["replay"] = {c: {v.requirement: f"jdsmc simulate {replay[c]} --seed {v.worst_seed} --sampled --out runs/replay-{v.worst_seed}"
                          for v in rep.candidate(c).verdicts} for c in replay}
    if env is not None:
        data["envelope"] = env.to_json()
        data["envelope"]["replay"] = _envelope_replay(env, replay)
    if flight is not None:
        data["flight"] = flight.to_json()
    maps = [] if env is None or not env.points else [f"readiness_envelope_{c}.png" for c in env.candidates]
    with output_dir(out, "readiness", getattr(args, "argv", None)):
        write_json(out / "readiness.json", data)
        with atomic_path(out / "readiness.md") as tmp, open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
        save(readiness_figure(rep), out / "readiness.png")
        for c, name in zip(env.candidates if maps else (), maps, strict=True):
            save(readiness_envelope_figure(env, c), out / name)
    ckpt.unlink(missing_ok=True)  # the run is whole: nothing left to resume
    (out / SEEDS).unlink(missing_ok=True)
    for c in rep.candidates:
        print(c.line(rep.confidence, rep.allowed))
    if n < rep.seeds_needed:
        print(f"  {n} seeds cannot make the claim even with no violation: it needs {rep.seeds_needed} (jdsmc readiness --plan)")
    for line in (_envelope_lines(env) if env is not None else []) + (_flight_lines(flight) if flight is not None else []):
        print(line)
    extra = [f"{what}: {x.wall_s:.1f} s" for what, x in (("over the envelope", env), ("along the flight", flight)) if x is not None]
    print(f"readiness on {scn.name}: {len(rep.candidates)} candidate(s) x {len(rep.requirements)} requirements on {n} seeds"
          + (f" (and {', '.join(extra)})" if extra else "") + f" in {rep.wall_s + sum(x.wall_s for x in (env, flight) if x is not None):.1f} s;"
          f" wrote {out}/: readiness.json, readiness.md, readiness.png" + "".join(f", {m}" for m in maps))
    return 0


def _settings(scn, cands: dict, n: int, start: int, args, claims, segments: int) -> dict:
    """What a checkpoint's units were judged with: a resume with anything else is refused."""
    from jdsmc.sim import GainSchedule, schedule_json

    def cand(law, params):
        values = schedule_json(law, params, scn.T) if isinstance(params, GainSchedule) else law.as_dict(params)
        return {"law": law.name, "options": law.options(), "switching": law.switching, "width": float(law.width), "params": values}

    return json.loads(json.dumps({
        "scenario": scn.name, "scenario_sha256": scn.file_sha256, "candidates": {k: cand(*c) for k, c in cands.items()}, "n_seeds": n,
        "start": start, "confidence": args.confidence, "allowed": args.allowed, "claims": list(claims), "point_seeds": args.point_seeds,
        "dispersed_seeds": args.dispersed_seeds, "segments": segments, "requirements": [r.to_json() for r in scn.requirements]}, default=float))


def _resumed(path, settings: dict) -> dict:
    """The finished units of ``path``, refused (one line) where there is none or its settings differ."""
    from tuning.checkpoint import READINESS_MARK

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"--resume: no {path}: nothing of a readiness run was interrupted there (a whole run removes it); run without"
                          " --resume") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"--resume: {path} cannot be read ({type(err).__name__}); remove it and run without --resume") from None
    if not isinstance(data, dict) or READINESS_MARK not in data:
        raise ConfigError(f"--resume: {path} is not a jdsmc readiness checkpoint; remove it and run without --resume")
    old = data.get("settings", {})
    changed = [k for k in settings if old.get(k) != settings[k]]
    if changed:
        raise ConfigError(f"--resume: {path} was judged with other settings ({', '.join(changed)}); give the same options, or run without"
                          " --resume to start again")
    return dict(data.get("units", {}))


def _envelope_replay(env, replay: dict) -> dict:
    """Per candidate and requirement, the ``jdsmc simulate`` line of its worst seed at its worst point
    (``points``) and, over the envelope as a distribution, at that seed's own flight condition."""
    out = {}
    for c in env.candidates:
        if c not in replay:
            continue
        row = {}
        if env.points:
            row["points"] = {}
            for r in env.requirements:
                p, v = env.worst_point(c, r.name)
                row["points"][r.name] = f"jdsmc simulate {replay[c]} --at {p.at()} --seed {v.worst_seed} --sampled --out runs/replay-{v.worst_seed}"
        if env.dispersed is not None:
            d = env.dispersed
            verdicts = d.candidate(c).verdicts
            row["dispersed"] = {v.requirement: f"jdsmc simulate {replay[c]} --at {d.worst_at[c][v.requirement]} --seed {v.worst_seed} --sampled"
                                f" --out runs/replay-{v.worst_seed}" for v in verdicts}
        out[c] = row
    return out


def _envelope_lines(env) -> list[str]:
    """The printed claims over the envelope, one line per candidate and claim."""
    from jdsmc.common._probability import percent

    lines = []
    for c in env.candidates:
        if env.points:
            K = len(env.points)
            failing = [p for p in env.points if not p.report.candidate(c).passes]
            reqs = [r.name for r in env.requirements if any(not p.verdict(c, r.name).passes for p in env.points)]
            head = f"every point of {K} passes" if not failing else f"fails at {len(failing)} of {K} points ({', '.join(reqs)})"
            lines.append(f"  over the envelope, {c}: {head} ({env.point_seeds} seeds per point, P(violation) < {env.allowed:g} at each point jointly"
                         f" at {percent(env.confidence, 6)}: {percent(env.point_confidence, 6)} per point, {env.adjustment})")
            if env.point_seeds < env.point_seeds_needed:
                lines.append(f"    {env.point_seeds} seeds per point cannot make it even with no violation: it needs {env.point_seeds_needed}")
        if env.dispersed is not None:
            d = env.dispersed
            cv = d.candidate(c)
            fails = cv.failing()
            lines.append(f"  the envelope as a distribution, {c}: {len(cv.verdicts) - len(fails)}/{len(cv.verdicts)} requirements pass ({d.n} seeds,"
                         f" {d.distribution})" + (f"; fails: {', '.join(fails)}" if fails else ""))
    return lines


def _flight_lines(flight) -> list[str]:
    """The printed claims along the flight, one line per candidate."""
    lines = []
    for c in flight.candidates:
        cv, bad = flight.candidate(c), flight.failing_segments(c)
        segs = ", ".join(f"{s.t[0]:g}-{s.t[1]:g} s" for s in (flight.segments[j] for j in bad))
        lines.append(f"  along the flight, {c}: {len(cv.verdicts) - len(cv.failing())}/{len(cv.verdicts)} requirements pass over the whole flight"
                     + (f" (fails: {', '.join(cv.failing())})" if cv.failing() else "")
                     + f"; {len(flight.segments) - len(bad)}/{len(flight.segments)} segments pass" + (f" (fail: {segs})" if bad else ""))
    return lines
