"""The pages of a design review: ``readiness.md`` of :func:`tuning.readiness` and its section over
the envelope (:func:`tuning.readiness_envelope.envelope_readiness`) and along the flight
(:func:`tuning.readiness_flight.flight_readiness`)."""

from __future__ import annotations

import numpy as np

from jdsmc.common import percent
from jdsmc.config import PLANT_METRICS
from tuning.readiness import Readiness
from tuning.readiness_envelope import EnvelopeReadiness
from tuning.readiness_flight import FlightReadiness

__all__ = ["readiness_markdown", "envelope_markdown", "flight_markdown"]


def _pct(p: float) -> str:
    return percent(p)


def readiness_markdown(rep: Readiness, replay: dict[str, str] | None = None) -> str:
    """``readiness.md``: the page of a design review. ``replay``: per candidate, the ``jdsmc
    simulate`` arguments that select it (its scenario, law and parameters), to which the worst seed's
    ``--seed N --sampled`` is added."""
    conf = percent(rep.confidence, 6)
    lines = [
        f"# Flight readiness: {rep.scenario}",
        "",
        f"{rep.n_seeds} Monte Carlo seeds ({rep.start} .. {rep.start + rep.n_seeds - 1}), each one trial: its own disturbance, noise,"
        f" sampled plant and actuator. A requirement **passes** when the exact one-sided Clopper-Pearson upper bound of its probability"
        f" of violation at {conf} confidence is below the allowed {_pct(rep.allowed)}. With no violation, that takes"
        f" {rep.seeds_needed} seeds." + ("" if rep.n_seeds >= rep.seeds_needed else
                                          f" **{rep.n_seeds} seeds cannot show it even with no violation**: every requirement fails."),
        "",
        "## Requirements",
        "",
        "| requirement | bound | commands | where the bound comes from |",
        "| --- | --- | --- | --- |",
    ]
    for r in rep.requirements:
        bound = r.text()
        cmds = "per sampled plant" if r.metric in PLANT_METRICS else ", ".join(r.commands or ("all",))
        lines.append(f"| {r.name} | {bound} | {cmds} | {r.why.replace('|', chr(92) + '|')} |")
    for c in rep.candidates:
        params = ", ".join(f"{k}={v:.6g}" for k, v in c.params)
        lines += ["", f"## {c.name}: {'PASSES' if c.passes else 'FAILS'}", "", f"law {c.law} ({params})", "",
                  f"| requirement | violations | p_hat | {conf} interval | {conf} upper bound | verdict | worst seed | worst value | driven by |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r, v in zip(rep.requirements, c.verdicts, strict=True):
            top = v.drivers[0] if v.drivers and v.drivers[0].spread > 0 else None
            drive = ("-" if not v.violations else "no factor (as often in every quartile)") if top is None else f"{top.factor} (rate {_pct(np.nanmin(top.rates))} .. {_pct(np.nanmax(top.rates))} over its {'quartiles' if len(top.rates) == 4 else f'{len(top.rates)} bins'})"
            worst = "diverged" if v.worst_value is None else f"{v.worst_value:.4g} {r.spec.unit}".strip()
            lines.append(f"| {r.name} | {v.violations} / {v.n} | {_pct(v.p_hat)} | [{_pct(v.ci[0])}, {_pct(v.ci[1])}] | {_pct(v.upper)} |"
                         f" {'pass' if v.passes else '**FAIL**'} | {v.worst_seed} | {worst} | {drive} |")
        if replay and c.name in replay:
            fails = [v for v in c.verdicts if v.violations]
            if fails:
                lines += ["", "Replay the worst seed of a violated requirement:", ""]
                lines += [f"    jdsmc simulate {replay[c.name]} --seed {v.worst_seed} --sampled --out runs/replay-{v.worst_seed}   # {v.requirement}"
                          for v in fails]
    lines += ["", "The drivers: the violation rate in each quartile of every uncertain factor's sampled values; the factor whose rate",
              "spreads most is named (a ranking of association, not a proof of cause). readiness.png plots it."]
    return "\n".join(lines) + "\n"


def _where(at: str) -> str:
    vals = [float(v) for v in at.split(",")]
    return ", ".join(f"{n} {v:.4g}" for n, v in zip(("h", "M", "alpha*"), vals, strict=False))


def envelope_markdown(rep: EnvelopeReadiness, replay: dict[str, str] | None = None) -> str:
    """``readiness.md``'s section over the envelope: per candidate, each requirement's points that
    fail and its worst point, then the envelope as a distribution. ``replay``: per candidate, the
    ``jdsmc simulate`` arguments that select it (as :func:`readiness_markdown`)."""
    replay = replay or {}
    conf, conf_p = percent(rep.confidence, 6), percent(rep.point_confidence, 6)
    lines = ["", f"# Over the envelope: {rep.scenario}", ""]
    if rep.points:
        K = len(rep.points)
        grid = sum(p.kind == "grid" for p in rep.points)
        model = "the design model there" if rep.scheduled else "the design point's"
        lines += [
            "## At every point", "",
            f"{K} operating points ({grid} of the training grid, {K - grid} held out), the scenario flown at each (the controller's model"
            f" {model}), each on {rep.point_seeds} seeds. A requirement passes at a point"
            f" when its exact one-sided upper bound at {conf_p} confidence is below the allowed {percent(rep.allowed)}: {conf} over {K} points"
            f" ({rep.adjustment.capitalize()}, valid whatever the dependence between points), so that passing at every point shows"
            f" P(violation) < {percent(rep.allowed)} at each of the {K} points jointly at {conf}. With no violation that takes"
            f" {rep.point_seeds_needed} seeds per point." + ("" if rep.point_seeds >= rep.point_seeds_needed else
                                                          f" **{rep.point_seeds} seeds per point cannot show it even with no violation.**"),
        ]
        for name in rep.candidates:
            failing = [p for p in rep.points if not p.report.candidate(name).passes]
            head = "PASSES at every point" if not failing else f"FAILS at {len(failing)} of {K} points"
            lines += ["", f"### {name}: {head}", "", "| requirement | points failing | worst point | violations there | upper bound there | replay |",
                      "| --- | --- | --- | --- | --- | --- |"]
            for r in rep.requirements:
                p, v = rep.worst_point(name, r.name)
                n_fail = sum(not q.verdict(name, r.name).passes for q in rep.points)
                cmd = f"`jdsmc simulate {replay[name]} --at {p.at()} --seed {v.worst_seed} --sampled`" if name in replay and v.violations else "-"
                lines.append(f"| {r.name} | {n_fail} / {K} | {_where(p.at())} ({p.kind}) | {v.violations} / {v.n} | {percent(v.upper)} | {cmd} |")
        lines += ["", "Every point's table (violations, intervals, drivers) is in readiness.json's `envelope.points`; readiness_envelope_*.png maps"
                  " each requirement's upper bound over the points."]
    d = rep.dispersed
    if d is not None:
        lines += ["", "## The envelope as a distribution", "",
                  f"{d.n} seeds ({d.start} .. {d.start + d.n - 1}), each at its own flight condition drawn {d.distribution}, with its own disturbance,"
                  f" noise, sampled plant and actuator: one trial of a flight somewhere in the envelope. A requirement passes when the exact"
                  f" one-sided upper bound at {conf} confidence is below {percent(rep.allowed)}; with no violation that takes {d.seeds_needed} seeds."]
        for c in d.candidates:
            lines += ["", f"### {c.name}: {'PASSES' if c.passes else 'FAILS'}", "",
                      f"| requirement | violations | p_hat | {conf} interval | {conf} upper bound | verdict | worst seed, at | driven by |",
                      "| --- | --- | --- | --- | --- | --- | --- | --- |"]
            for v in c.verdicts:
                top = v.drivers[0] if v.drivers and v.drivers[0].spread > 0 else None
                drive = "-" if top is None else f"{top.factor} (rate {percent(np.nanmin(top.rates))} .. {percent(np.nanmax(top.rates))})"
                lines.append(f"| {v.requirement} | {v.violations} / {v.n} | {percent(v.p_hat)} | [{percent(v.ci[0])}, {percent(v.ci[1])}] |"
                             f" {percent(v.upper)} | {'pass' if v.passes else '**FAIL**'} | {v.worst_seed}, {_where(d.worst_at[c.name][v.requirement])} | {drive} |")
    return "\n".join(lines) + "\n"


def flight_markdown(rep: FlightReadiness) -> str:
    """``readiness.md``'s section along the flight: per candidate, each requirement over the whole
    flight and in each time segment (violations and the upper bound; a requirement not judged in a
    segment is ``-``)."""
    conf = percent(rep.confidence, 6)
    what = "the [glide] line" if rep.flight == "glide" else "the vehicle's own flight (its truth flies by itself)"
    lines = ["", f"# Along the flight: {rep.scenario}", "",
             f"{rep.n_seeds} seeds ({rep.start} .. {rep.start + rep.n_seeds - 1}), each flying {what} with its own disturbance, noise, sampled"
             f" plant and actuator, judged over the whole flight and in {len(rep.segments)} equal time segments, each a trial per requirement"
             f" (passes when the exact one-sided upper bound at {conf} is below {percent(rep.allowed)}). Per segment: the peak and rate of u,"
             " its total variation per second, the steady rms error where the segment reaches the steady window, divergence (by the"
             " segment's end); overshoot and settling are whole-flight properties"
             + (f"; the margins of the sampled plants ({', '.join(rep.design_point_only)}) are judged at the design point only." if rep.design_point_only
                else ".")]
    heads = ["whole flight"] + [f"{s.t[0]:g}-{s.t[1]:g} s (M {s.mach[0]:.3g}-{s.mach[1]:.3g}, h {s.h_km[0]:.3g}-{s.h_km[1]:.3g} km)"
                                for s in rep.segments]
    for name in rep.candidates:
        whole = rep.candidate(name)
        segs = [{v.requirement: v for v in s.candidate(name).verdicts} for s in rep.segments]
        ok = whole.passes and not rep.failing_segments(name)
        lines += ["", f"## {name}: {'PASSES' if ok else 'FAILS'}", "", "| requirement | " + " | ".join(heads) + " |",
                  "| --- |" + " --- |" * len(heads)]
        cell = lambda v: "-" if v is None else f"{v.violations} / {v.n}, {percent(v.upper)}{'' if v.passes else ' **FAIL**'}"  # noqa: E731
        for v in whole.verdicts:
            lines.append(f"| {v.requirement} | {cell(v)} | " + " | ".join(cell(s.get(v.requirement)) for s in segs) + " |")
    lines += ["", "Each cell: violations / seeds, the upper bound. The segments' verdicts and worst seeds are in readiness.json's `flight`."]
    return "\n".join(lines) + "\n"
