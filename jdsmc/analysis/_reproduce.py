"""``jdsmc reproduce``: the paper's figures 1-7 (docs/model.md §8) and an honest claims table.

Every verdict is computed from metrics of the reproduction; the explanation column is filled only
where a claim does not hold. The scenarios are the built-ins ``paper-fig1`` ... ``paper-fig7`` as
written; none is adjusted to make a claim hold.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jdsmc import laws
from jdsmc.analysis._montecarlo import monte_carlo, run_seed
from jdsmc.config._load import load_scenario
from jdsmc.config._scenario import Scenario
from jdsmc.laws import PAPER_IMPROVED, PAPER_TRADITIONAL, Gains

__all__ = ["figure_runs", "claims", "claims_markdown", "claims_summary_markdown", "surface_roots", "FIGURES"]

FIGURES = tuple(range(1, 8))


def _run(scn: Scenario, gains: Gains):
    """Seed 0 of the scenario (nominal plant), all commands: trajectories and metrics per command."""
    return {label: (tr, m) for label, tr, m in run_seed(scn.key(), scn, gains, 0)}


def figure_runs(fig: int) -> tuple[Scenario, list[tuple[str, Gains, dict]]]:
    """The runs of one paper figure: ``(label, gains, {command: (trajectory, metrics)})`` each."""
    scn = load_scenario(f"paper-fig{fig}")
    if scn.sweep is None:
        return scn, [("", scn.params, _run(scn, scn.params))]
    name, values = scn.sweep
    runs = []
    for v in values:
        g = scn.params.replace(**{name: v})
        runs.append((f"{name} = {v:g}", g, _run(scn, g)))
    return scn, runs


def surface_roots(c1: float, c2: float) -> np.ndarray:
    """Roots of ``lambda^2 + c1 lambda + c2``: on ``s = 0`` the error obeys ``e'' + c1 e' + c2 e = 0``."""
    return np.roots([1.0, c1, c2])


def _slowest(c1: float, c2: float) -> str:
    r = surface_roots(c1, c2)
    return f"{max(r.real):.3g}"


def trend_holds(values: list[float], decreasing: bool) -> bool:
    """Monotone in the claimed direction, changes below 1 % of the largest |value| counting as flat,
    and a net change in that direction from the first to the last value."""
    v = np.asarray(values, dtype=float)
    if not decreasing:
        v = -v
    tol = 0.01 * np.max(np.abs(v))
    return bool(np.all(np.diff(v) <= tol) and v[-1] < v[0])


def _sweep_claim(cid, text, fig, runs, scn, metric, decreasing, why):
    rows = []
    name = scn.sweep[0]
    for lab in scn.command_labels:
        vals = [r[2][lab][1][metric] for r in runs]
        holds = trend_holds(vals, decreasing)
        roots = ", ".join(f"{r[0]}: {_slowest(float(r[1].c1), float(r[1].c2))}" for r in runs)
        rows.append(
            {
                "id": f"{cid}-{lab}",
                "claim": text,
                "figure": fig,
                "disturbance": _disturbance_label(scn),
                "command": lab,
                "metric": metric + (" (should decrease)" if decreasing else " (should increase)"),
                "values": {r[0]: v for r, v in zip(runs, vals, strict=True)},
                "holds": holds,
                "why_not": "" if holds else why.format(roots=roots, name=name),
            }
        )
    return rows


def _disturbance_label(scn: Scenario) -> str:
    d = scn.disturbance
    parts = []
    if d.slow_bias is not None or d.slow_amplitude is not None:
        parts.append(f"slow {d.slow_bias:g} + {d.slow_amplitude:g} sin")
    if d.white_sigma is not None:
        parts.append(f"white sigma {d.white_sigma:g}")
    if d.gm_sigma is not None:
        parts.append("Gauss-Markov")
    if scn.has_uncertainty:
        u = scn.uncertainty
        parts.append(f"plant Cma ±{u.cma:g} Cmd ±{u.cmd:g} Cmw ±{u.cmw:g}")
    a = scn.actuator
    if a.rate_limit is not None or a.lag_tau is not None:
        parts.append(f"actuator rate limit {a.rate_limit:g} deg/s, lag {1e3 * a.lag_tau:g} ms")
    return ", ".join(parts) or "none"


COMPARISONS = (
    ("accuracy", "rms_e_steady", "steady rms tracking error"),
    ("robustness", "max_e_steady", "worst steady tracking error"),
    ("convergence", "t_s_settle", "time for s to settle within 2 % of s(0)"),
    ("chattering", "tv_u_per_s_steady", "steady TV(u) per second"),
    ("chattering-s", "rms_s_steady", "steady rms of s"),
)


def _why_comparison(aspect: str, white_only: bool) -> str:
    imp, trad = PAPER_IMPROVED, PAPER_TRADITIONAL
    if aspect in ("accuracy", "robustness"):
        return (
            f"the integral surface adds a slow mode: on s = 0, e'' + c1 e' + c2 e = 0 has its slowest root at"
            f" {_slowest(imp.c1, imp.c2)} /s for the improved gains (c1 = {imp.c1:g}, c2 = {imp.c2:g})"
            f" against {_slowest(trad.c1, trad.c2)} /s without the integral, so the initial error is still"
            " decaying in the steady window"
        )
    if aspect == "chattering":
        if white_only:
            return (
                "the observer is a one-step-delayed low-pass of d (docs/model.md §3): it cannot cancel white noise, and with"
                " g = 0.95 it copies the previous sample's noise into u"
            )
        return (
            "the improved law reaches the quasi-sliding band |s| <= eps T, where sign(s) flips every step and u jumps"
            " by 2 eps T / |CeF| (about 0.5 deg) per step, while the traditional law's s is held off the surface by the"
            " uncompensated disturbance, so its sign rarely flips"
        )
    return "not isolated here"


def _why_windup(diverged: int, seeds: int) -> str:
    return (
        f"the improved law diverged on {diverged} of {seeds} seeds: its observer attributes what the rate limiter"
        " removes from u to the disturbance, feeds it back and winds up (the actuator-aware observer,"
        " observer_input = 'applied', removes this; docs/design.md); the other numbers are its surviving seeds"
    )


def _comparison_rows(condition: str, scn: Scenario, seeds: int) -> list[dict]:
    key = scn.key()
    res = {
        name: monte_carlo(key, scn, p, seeds, law=law.replace(switching=scn.law.switching, width=scn.law.width))
        for name, law, p in (("improved", laws.IMPROVED, PAPER_IMPROVED), ("traditional", laws.TRADITIONAL, PAPER_TRADITIONAL))
    }
    white_only = scn.disturbance.white_sigma is not None and scn.disturbance.slow_bias is None
    rows = []
    for aspect, metric, desc in COMPARISONS:
        for lab in scn.command_labels:
            vi = res["improved"].summary[lab].metrics[metric].mean
            vt = res["traditional"].summary[lab].metrics[metric].mean
            di, dt = (res[n].summary[lab].n_diverged for n in ("improved", "traditional"))
            # a law that diverges on more seeds does not beat the other, whatever its survivors' mean
            holds = bool(vi is not None and vt is not None and vi < vt and di <= dt)
            rows.append(
                {
                    "id": f"improved-vs-traditional-{aspect}-{condition.split()[0]}-{lab}",
                    "claim": f"the improved law beats the traditional one in {aspect} ({desc}) (§5.2, §6 (4))",
                    "figure": "6 vs 7",
                    "disturbance": f"{condition}: {_disturbance_label(scn)}",
                    "command": lab,
                    "metric": f"{metric} (mean over {seeds} seeds, lower is better)",
                    "values": {"improved": vi, "traditional": vt},
                    "holds": holds,
                    "why_not": "" if holds else (_why_windup(di, seeds) if di > dt else _why_comparison(aspect, white_only)),
                    "diverged": {n: r.summary[lab].n_diverged for n, r in res.items()},
                }
            )
    return rows


def claims(runs_by_fig: dict, seeds: int = 64) -> list[dict]:
    """Every claim of the paper's §5 and §6 as rows with computed verdicts."""
    rows = []
    slow_mode = "slowest surface root per {name} (1/s): {roots}"
    s1, r1 = runs_by_fig[1]
    for metric in ("t_reach", "t_settle"):
        rows += _sweep_claim(f"c1-speed-{metric}", "increasing c1 speeds up the response (§5.1 (1))", 1, r1, s1, metric, True,
                             "with c2 = 5 a larger c1 moves one surface root toward 0 (about -c2/c1), which slows the final"
                             " convergence; " + slow_mode)
    s2, r2 = runs_by_fig[2]
    for metric in ("t_reach", "t_settle"):
        rows += _sweep_claim(f"q-speed-{metric}", "increasing q speeds up the response (§5.1 (1))", 2, r2, s2, metric, True,
                             "q only shapes the reaching phase; on the surface the error decays with the surface roots; " + slow_mode)
    s3, r3 = runs_by_fig[3]
    rows += _sweep_claim("c2-steady-error", "increasing c2 lowers the steady error (§5.1 (2))", 3, r3, s3, "rms_e_steady", True,
                         "a small c2 adds a slow surface mode that is still decaying in the steady window; " + slow_mode)
    s4, r4 = runs_by_fig[4]
    rows += _sweep_claim("g-tracking", "increasing g improves tracking under disturbance (§5.1 (3))", 4, r4, s4, "rms_e_steady", True,
                         "not isolated here; " + slow_mode)
    rows += _sweep_claim("g-s-converges", "with larger g the sliding variable converges to zero (§5.1 (3))", 4, r4, s4, "rms_s_steady", True,
                         "not isolated here; " + slow_mode)
    s5, r5 = runs_by_fig[5]
    rows += _sweep_claim("eps-robustness", "increasing eps reduces the effect of the disturbance (§5.1 (4))", 5, r5, s5, "rms_e_steady", True,
                         "with the observer off (g = 0, our reading of the caption) the paper's robustness condition"
                         " |CeF| m / g < eps T does not apply, and the measured steady error grows with eps up to eps = 2;"
                         " the mechanism is not isolated here")
    rows += _sweep_claim("eps-chattering", "increasing eps increases chattering (§5.1 (4))", 5, r5, s5, "tv_u_per_s_steady", False,
                         "not isolated here")
    base7 = load_scenario("paper-fig7")
    rows += _comparison_rows("paper white noise", base7, seeds)
    slow = base7.replace(disturbance=load_scenario("paper-fig4").disturbance, name="slow")
    rows += _comparison_rows("slow disturbance", slow, seeds)
    robust = load_scenario("robust")
    rows += _comparison_rows("robust (plant uncertainty)", robust, seeds)
    # beyond the paper: its law as written (the paper's observer) behind a rate-limited, lagging elevator
    limited = robust.replace(actuator=dataclasses.replace(robust.actuator, rate_limit=150.0, lag_tau=0.02), name="rate-limited")
    rows += _comparison_rows("rate-limited actuator (robust + 150 deg/s, 20 ms lag)", limited, seeds)
    return rows


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:.4g}"


def claims_markdown(rows: list[dict]) -> str:
    lines = [
        "Verdicts are computed from the reproduction's metrics. A sweep claim holds when the metric moves"
        " monotonically in the claimed direction (changes below 1 % of its largest value count as flat) with a"
        " net change from the first to the last value; a comparison holds when the improved law's mean over"
        " seeds is lower. Disturbances and gains are the paper's (docs/model.md §8).",
        "",
        "| claim | fig | disturbance | command | metric | measured | holds | why not |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        vals = "; ".join(f"{k}: {_fmt(v)}" for k, v in r["values"].items())
        lines.append(
            f"| {r['claim']} | {r['figure']} | {r['disturbance']} | {r['command']} | {r['metric']} | {vals} |"
            f" {'yes' if r['holds'] else '**no**'} | {r['why_not']} |"
        )
    n = sum(r["holds"] for r in rows)
    lines.append("")
    lines.append(f"{n} of {len(rows)} rows hold.")
    return "\n".join(lines) + "\n"


def claims_summary_markdown(rows: list[dict]) -> str:
    """One line per claim and condition: the verdict for each command (for the README)."""
    groups: dict[tuple, dict] = {}
    for r in rows:
        cond = r["disturbance"].split(":")[0] if ":" in r["disturbance"] else r["disturbance"]
        key = (r["claim"], r["metric"].split(" (")[0], cond)
        groups.setdefault(key, {})[r["command"]] = r["holds"]
    lines = ["| claim | metric | disturbance | sine | step |", "| --- | --- | --- | --- | --- |"]
    def cell(verdicts: dict, command: str) -> str:
        if command not in verdicts:
            return "-"
        return "holds" if verdicts[command] else "**does not hold**"

    for (claim, metric, cond), v in groups.items():
        lines.append(f"| {claim} | {metric} | {cond} | {cell(v, 'sine')} | {cell(v, 'step')} |")
    return "\n".join(lines) + "\n"
