"""Figures of a tuning run: cost history, before/after responses, held-out cost histograms."""

from __future__ import annotations

import jax
import matplotlib.pyplot as plt
import numpy as np

from jdsmc.montecarlo import run_seed
from jdsmc.plots import response_figure
from jdsmc.scenario import Scenario
from tuning.report import candidate

__all__ = ["cost_figure", "responses_figure", "heldout_histogram"]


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
    key = jax.random.key(scn.tuning.seed)
    trajs = []
    for cand in candidates.values():
        law, params = candidate(scn, cand)
        runs = run_seed(scn, params, scn.tuning.heldout_start, law=law.replace(switching="sign"), key=key)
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
