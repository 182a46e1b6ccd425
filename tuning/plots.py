"""Figures of a tuning run: cost history, before/after responses, held-out cost histograms."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from jdsmc.analysis import run_seed
from jdsmc.config import Scenario
from jdsmc.output.plots import response_figure
from jdsmc.sim import schedule_at
from tuning.report import candidate

__all__ = ["cost_figure", "responses_figure", "heldout_histogram", "worst_figure", "pareto_figure", "readiness_figure", "readiness_envelope_figure", "alpha_schedule_figure"]


def cost_figure(history: list[dict]):
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.2), constrained_layout=True)
    k = [h["step"] for h in history]
    ax[0].plot(k, [h["cost"] for h in history], label="training cost")
    ax[0].plot(k, [h["tracking"] for h in history], label="tracking term (mean)", lw=0.8)
    ax[0].plot(k, [h["chattering"] for h in history], label="chattering term (mean)", lw=0.8)
    ax[0].set_xlabel("iteration")
    ax[0].set_ylabel("cost")
    ax[0].legend(fontsize=8)
    ax[1].semilogy(k, [h["width"] for h in history])
    ax[1].set_xlabel("iteration")
    ax[1].set_ylabel("switching width")
    for a in ax:
        a.grid(alpha=0.3)
    return fig


def responses_figure(scn: Scenario, candidates: dict):
    """First held-out seed, nominal plant, ``sign`` switching, first command, each candidate
    (parameters of the scenario's law, or ``(law, params)``)."""
    key = scn.key(scn.tuning.seed)
    trajs = []
    for cand in candidates.values():
        law, params = candidate(scn.law, cand)
        runs = run_seed(key, scn, params, scn.tuning.heldout_start, law=law.replace(switching="sign"))
        trajs.append(runs[0][1])
    return response_figure(trajs, list(candidates), title=f"{scn.name}: {scn.command_labels[0]} command, held-out seed, sign switching")


def heldout_histogram(report: dict, names: list[str]):
    fig, ax = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
    allv = np.concatenate([report["candidates"][n]["heldout/sign"]["per_seed_cost"] for n in names])
    bins = np.linspace(np.min(allv), np.quantile(allv, 0.995), 40)
    for n in names:
        ax.hist(report["candidates"][n]["heldout/sign"]["per_seed_cost"], bins=bins, alpha=0.5, label=n)
    ax.set_xlabel("per-seed cost, held-out seeds, sign switching")
    ax.set_ylabel("seeds")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def comparison_figure(result: dict):
    """Held-out IAE against TV(u)/s (mean over the commands), one point per candidate: each tuned
    law (filled), its CMA-ES run (open) and the scenario's own parameters (star)."""
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    rows = result["rows"]
    laws = sorted({r["law"] for r in rows.values()})
    colours = {law: plt.cm.tab10(i) for i, law in enumerate(laws)}
    for name, r in rows.items():
        x = float(np.mean(list(r["tv_u_per_s"].values())))
        y = float(np.mean(list(r["iae"].values())))
        if name == "paper":
            ax.plot(x, y, "*", ms=16, color="k", label=f"scenario's {r['law']} parameters")
        elif name.endswith("/cma_es"):
            ax.plot(x, y, "o", ms=9, mfc="none", color=colours[r["law"]], label=f"{r['law']} (CMA-ES)")
        else:
            ax.plot(x, y, "o", ms=9, color=colours[r["law"]], label=f"{r['law']} (tuned)")
        if r["n_diverged"]:
            ax.annotate(f"{r['n_diverged']} div", (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("held-out TV(u)/s, mean over commands [deg/s] (chattering)")
    ax.set_ylabel("held-out IAE, mean over commands [deg s] (tracking)")
    v = result["verdict"]
    ax.set_title(f"{result['scenario']}: laws tuned alike, judged on held-out seeds; best: {v['best']}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def worst_figure(result: dict):
    """``sign`` cost over the two most sensitive axes of ``U`` through the worst point, with the
    ascent paths projected on them (``result`` of :func:`tuning.worst.worst_case`)."""
    sl = result["slice"]
    lo = [result["uncertainty_set"][a][0] for a in sl["axes"]]
    hi = [result["uncertainty_set"][a][1] for a in sl["axes"]]
    phys = lambda v, j: lo[j] + (hi[j] - lo[j]) * (np.asarray(v) + 1) / 2  # noqa: E731
    paths = np.asarray(result["paths"])  # (steps + 1, starts, dim)
    idx = sl["index"]
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    x = phys(sl["v"], 0)
    cost = np.asarray(sl["cost"])
    if len(idx) == 1:
        ax.plot(x, cost[0], label="cost (sign)")
        for p in range(paths.shape[1]):
            ax.plot(phys(paths[:, p, idx[0]], 0), result["costs"][-1][p] * np.ones(paths.shape[0]), ".", ms=3)
        ax.set_xlabel(sl["axes"][0])
        ax.set_ylabel("cost")
    else:
        y = phys(sl["v"], 1)
        cs = ax.contourf(x, y, cost, levels=20, cmap="viridis")
        fig.colorbar(cs, ax=ax, label="cost (sign), other axes at the worst point")
        for p in range(paths.shape[1]):
            ax.plot(phys(paths[:, p, idx[0]], 0), phys(paths[:, p, idx[1]], 1), "w.-", lw=0.8, ms=2, alpha=0.8)
        w = result["worst"]["point"]
        ax.plot([w[sl["axes"][0]]], [w[sl["axes"][1]]], "r*", ms=14, clip_on=False, label=f"worst: {result['worst']['cost_sign']:.4f}")
        ax.set_xlabel(sl["axes"][0] + (" factor" if sl["axes"][0].startswith("cm") else ""))
        ax.set_ylabel(sl["axes"][1] + (" factor" if sl["axes"][1].startswith("cm") else ""))
        ax.legend(loc="best", fontsize=8)
    ax.set_title(f"worst case of {result['law']} on {result['scenario']}: ascent paths (white) from {paths.shape[1]} starts", fontsize=9)
    return fig


def pareto_figure(result: dict):
    """Held-out IAE against TV(u)/s: the gradient front, CMA-ES's points, the paper's and the
    traditional gains, the knee (``result`` of :func:`tuning.pareto.pareto`)."""
    fig, ax = plt.subplots(figsize=(6.8, 4.6), constrained_layout=True)
    styles = {"gradient": ("C0", "o", "gradient (one vmapped run)"), "cma_es": ("C1", "s", "CMA-ES, same budget per weight")}
    for name, m in result["methods"].items():
        c, mk, label = styles[name]
        P = np.array([[r["iae"], r["tv_u_per_s"]] for r in m["rows"]])
        ax.plot(P[:, 0], P[:, 1], mk, color=c, alpha=0.35, ms=5)
        F = P[m["front"]]
        ax.plot(F[:, 0], F[:, 1], mk + "-", color=c, ms=6, label=f"{label}: HV {m['hypervolume']:.4g}")
    g = result["methods"]["gradient"]
    k = g["rows"][g["knee"]]
    ax.plot([k["iae"]], [k["tv_u_per_s"]], "*", color="C3", ms=16, label=f"knee: w_chat {k['w_chat']:.3g}")
    for name, r in result["references"].items():
        ax.plot([r["iae"]], [r["tv_u_per_s"]], "kx" if name == "paper" else "k+", ms=10, label=f"{name} gains")
    ax.set_xlabel("held-out IAE (mean over seeds and commands, sign)")
    ax.set_ylabel("held-out TV(u)/s, deg/s")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(f"tracking / chattering trade-off, {result['law']} on {result['scenario']}", fontsize=9)
    return fig


def readiness_figure(rep):
    """For each requirement some candidate violates: its violation rate in each quartile of its top
    driver (the factor whose rate spreads most), per candidate, beside the allowed probability. A
    bar chart of the verdicts' one-sided upper bounds where nothing is violated."""
    failing = [i for i, _ in enumerate(rep.requirements) if any(c.verdicts[i].violations for c in rep.candidates)]
    panels = max(len(failing), 1)
    cols = min(panels, 3)
    rows = -(-panels // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), constrained_layout=True, squeeze=False)
    for ax in axes.ravel()[panels:]:
        ax.set_visible(False)
    if not failing:
        ax = axes[0, 0]
        names = [r.name for r in rep.requirements]
        for j, c in enumerate(rep.candidates):
            ax.barh(np.arange(len(names)) + 0.8 * j / len(rep.candidates), [v.upper for v in c.verdicts], height=0.8 / len(rep.candidates), label=c.name)
        ax.axvline(rep.allowed, color="k", ls="--", lw=0.8, label="allowed")
        ax.set_yticks(np.arange(len(names)), names, fontsize=7)
        ax.set_xlabel(f"{100 * rep.confidence:g} % upper bound of P(violation)")
        ax.legend(fontsize=7)
        return fig
    for ax, i in zip(axes.ravel(), failing, strict=False):
        req = rep.requirements[i]
        top = max((c.verdicts[i] for c in rep.candidates if c.verdicts[i].drivers), key=lambda v: v.violations, default=None)
        factor = top.drivers[0].factor if top is not None else None
        for c in rep.candidates:
            v = c.verdicts[i]
            d = next((d for d in v.drivers if d.factor == factor), None)
            if d is None:
                ax.plot([0.0, 1.0], [v.p_hat, v.p_hat], marker="o", label=f"{c.name} (no factor varies)")
                continue
            mid = 0.5 * (np.asarray(d.edges[:-1]) + np.asarray(d.edges[1:]))
            ax.plot(mid, d.rates, marker="o", label=f"{c.name}: {v.violations}/{v.n}")
        ax.axhline(rep.allowed, color="k", ls="--", lw=0.8, label="allowed")
        ax.set_title(f"{req.name}: {req.text()}", fontsize=8)
        ax.set_xlabel(f"{factor} (quartile centres)" if factor else "(no uncertain factor)")
        ax.set_ylabel("violation rate")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    return fig


def alpha_schedule_figure(scn: Scenario, sched, fixed):
    """A schedule in alpha (:mod:`tuning.alpha_schedule`): each free parameter along alpha (its
    interpolation in the unconstrained parameters), the schedule's own knots marked, and the fixed
    gains as a dashed line."""

    law = scn.law
    a0 = float(getattr(getattr(scn.plant, "trim", None), "alpha", 0.0))
    xk = np.asarray(sched.log_q, float)
    x = np.linspace(xk[0], xk[-1], 161)
    read = [law.as_dict(schedule_at(law, sched, v, scn.T)) for v in x]
    at_knots = [law.as_dict(schedule_at(law, sched, v, scn.T)) for v in np.asarray(sched.log_q)]
    names = law.free_names
    fig, axes = plt.subplots(1, len(names), figsize=(2.6 * len(names), 2.8), constrained_layout=True, squeeze=False)
    for ax, n in zip(axes[0], names, strict=True):
        ax.plot(x + a0, [r[n] for r in read], "-", color="C0", label="schedule")
        ax.plot(np.asarray(sched.log_q) + a0, [r[n] for r in at_knots], "o", color="C0", ms=4)
        ax.axhline(float(getattr(fixed, n)), color="C1", ls="--", lw=1, label="fixed")
        vals = [r[n] for r in read] + [float(getattr(fixed, n))]
        lo, hi = min(vals), max(vals)
        if hi - lo <= 1e-3 * max(abs(hi), 1e-12):  # flat (a gain at its bound): a +-5 % window, no offset label
            ax.set_ylim(lo - 0.05 * abs(lo) - 1e-12, hi + 0.05 * abs(hi) + 1e-12)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xlabel(f"{sched.variable} [deg]")
        ax.set_title(n, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{scn.name}: {law.name}'s gains scheduled on {sched.variable} ({sched.knots} knots)", fontsize=9)
    return fig


def readiness_envelope_figure(rep, name: str):
    """Readiness over the envelope of candidate ``name``: one panel per requirement, each operating
    point at its (Mach, h) coloured by the one-sided upper bound of its probability of violation (the
    log scale from the allowed probability's tenth to 1; squares: the training grid, circles: the
    held-out points; the worst point ringed; with an alpha* axis the points of one (h, M) overlap and
    the worst is drawn on top)."""
    reqs = rep.requirements
    cols = min(len(reqs), 4)
    rows = -(-len(reqs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.9 * rows), constrained_layout=True, squeeze=False)
    for ax in axes.ravel()[len(reqs):]:
        ax.set_visible(False)
    norm = plt.matplotlib.colors.LogNorm(vmin=rep.allowed / 10, vmax=1.0)
    for ax, r in zip(axes.ravel(), reqs, strict=False):
        pts = [(p, p.verdict(name, r.name)) for p in rep.points]
        for p, v in sorted(pts, key=lambda pv: pv[1].upper):  # the worst on top
            ax.scatter(p.mach, p.h_km, c=[max(v.upper, rep.allowed / 10)], cmap="RdYlGn_r", norm=norm, s=70,
                       marker="s" if p.kind == "grid" else "o", edgecolors="k" if not v.passes else "none", linewidths=0.6)
        worst, wv = rep.worst_point(name, r.name)
        ax.scatter(worst.mach, worst.h_km, s=220, facecolors="none", edgecolors="k", linewidths=1.2)
        fails = sum(not v.passes for _, v in pts)
        ax.set_title(f"{r.name}: {r.text()}\nfails at {fails}/{len(pts)} points; worst {wv.violations}/{wv.n}", fontsize=7)
        ax.set_xlabel("Mach", fontsize=7)
        ax.set_ylabel("h (km)", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
    sm = plt.cm.ScalarMappable(norm=norm, cmap="RdYlGn_r")
    fig.colorbar(sm, ax=axes.ravel().tolist(), shrink=0.8, label=f"{100 * rep.point_confidence:.4g} % upper bound of P(violation)")
    fig.suptitle(f"{rep.scenario}, {name}: readiness at each point (allowed {rep.allowed:g}, Bonferroni over {len(rep.points)} points)", fontsize=8)
    return fig
