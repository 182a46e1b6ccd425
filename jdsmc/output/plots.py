"""Matplotlib figures. Every function returns the Figure; library code never calls ``plt.show``."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg", force=False)
import jax  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from jdsmc.analysis._margins import frequency_grid
from jdsmc.output._io import atomic_path  # noqa: E402
from jdsmc.sim._loop import Trajectory  # noqa: E402

__all__ = ["response_figure", "histogram_figure", "envelope_maps", "envelope_margin_maps", "margins_figure", "save"]


def response_figure(
    trajs: Sequence[Trajectory] | Trajectory,
    labels: Sequence[str] | None = None,
    *,
    title: str = "",
    observer: bool | None = None,
):
    """Angle of attack against the command, elevator, sliding variable and (if the observer is
    on) ``dhat`` against the true disturbance, for one or several overlaid trajectories.
    """
    if isinstance(trajs, Trajectory):
        trajs = [trajs]
    trajs = [jax.tree.map(np.asarray, tr) for tr in trajs]
    labels = list(labels) if labels is not None else [None] * len(trajs)
    if observer is None:
        observer = any(np.any(tr.dhat != 0) for tr in trajs)
    columns = list(trajs[0].columns or {})  # a vehicle truth's extra outputs (Plant.COLUMNS) below the loop's signals
    vehicle = bool(columns)
    n = (4 if observer else 3) + len(columns)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.3 * n + 0.6), sharex=True, constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (tr, lab) in enumerate(zip(trajs, labels, strict=True)):
        c = colors[i % len(colors)]
        axes[0].plot(tr.t, tr.alpha, color=c, lw=1.2, label=lab)
        axes[1].plot(tr.t, tr.u, color=c, lw=0.8)
        axes[2].plot(tr.t, tr.s, color=c, lw=0.8)
        if observer:
            axes[3].plot(tr.t, tr.dhat, color=c, lw=0.9, label=None if lab is None else f"dhat, {lab}")
        for ax, name in zip(axes[n - len(columns):], columns, strict=True):
            ax.plot(tr.t, tr.columns[name], color=c, lw=0.9)
    axes[0].plot(trajs[0].t, trajs[0].r, "k--", lw=1.0, label="command r")
    axes[0].set_ylabel("alpha [deg]")
    axes[1].set_ylabel("elevator u [deg]")
    axes[2].set_ylabel("sliding variable s [deg/s]\n(symlog, linear below 0.01)")
    # symlog shows both the reaching phase and the quasi-sliding band |s| <= eps T (~0.005)
    axes[2].set_yscale("symlog", linthresh=1e-2)
    axes[2].axhline(0.0, color="0.6", lw=0.6)
    if observer:
        axes[3].plot(trajs[0].t, trajs[0].d, color="0.3", lw=0.6, alpha=0.6, label="true d")
        axes[3].set_ylabel("disturbance [deg]")
        axes[3].legend(loc="upper right", fontsize=7, ncol=2)
    if vehicle:
        for ax, name in zip(axes[n - len(columns):], columns, strict=True):
            ax.set_ylabel(_COLUMN_LABELS.get(name, name))
            ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        axes[0].set_ylabel("alpha - alpha* [deg]")
        axes[1].set_ylabel("deflection u - delta* [deg]")
    axes[0].legend(loc="lower right", fontsize=8, ncol=min(5, len(trajs) + 1))
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(textwrap.fill(title, 95), fontsize=10)
    return fig


#: Axis labels of the built-in vehicles' extra columns (a user's column is labelled by its name).
_COLUMN_LABELS = {"V": "V [ft/s]", "gamma": "flight path gamma [deg]", "h": "altitude h [ft]", "mach": "Mach"}


def histogram_figure(per_seed: dict[str, np.ndarray], names: Sequence[str], *, labels=None, diverged=None, title=""):
    """Histograms of per-seed metrics: one row per command (each with its own x range), one
    column per metric; divergent seeds are excluded and counted in the title."""
    first = np.asarray(per_seed[names[0]], dtype=float)
    n_cmd = first.reshape(first.shape[0], -1).shape[1]
    fig, axes = plt.subplots(n_cmd, len(names), figsize=(3.2 * len(names), 2.6 * n_cmd + 0.5), constrained_layout=True, squeeze=False)
    for j, name in enumerate(names):
        v = np.asarray(per_seed[name], dtype=float)
        v = v.reshape(v.shape[0], -1)
        ok = np.ones_like(v, dtype=bool) if diverged is None else ~np.asarray(diverged).reshape(v.shape)
        for c in range(n_cmd):
            ax = axes[c, j]
            x = v[ok[:, c], c]
            x = x[np.isfinite(x)]
            ax.hist(x, bins=30, color=f"C{c}", alpha=0.8)
            ax.ticklabel_format(axis="x", useOffset=False)
            ax.locator_params(axis="x", nbins=4)
            ax.set_xlabel(name if labels is None else f"{name} ({labels[c]})")
            ax.set_ylabel("seeds")
            ax.grid(alpha=0.3)
    if title:
        n_div = 0 if diverged is None else int(np.sum(diverged))
        fig.suptitle(f"{title} (divergent runs excluded: {n_div})", fontsize=10)
    return fig


def save(fig, path, *, svg: bool = False) -> None:
    """Write ``fig`` to ``path`` (PNG), and an SVG beside it if asked; then close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    if svg:
        with atomic_path(str(path)[: -len(".png")] + ".svg") as tmp:
            fig.savefig(tmp, format="svg")
    plt.close(fig)


def _alpha_rows(alpha, n: tuple) -> list:
    """The rows of a map over ``n = (n_h, n_M)`` points, or one row per alpha* of ``n = (n_h, n_M,
    n_alpha)`` (alpha* fastest, as :func:`jdsmc.analysis.envelope_grid` orders them): ``[(label,
    take)]``, ``take(values)`` the (n_h, n_M) slice of that row."""
    if len(n) == 2:
        return [("", lambda v: np.asarray(v).reshape(n))]
    a = np.asarray(alpha, float).reshape(n)[0, 0]
    return [(f"alpha* {a[k]:g} deg: ", lambda v, k=k: np.asarray(v).reshape(n)[:, :, k]) for k in range(n[2])]


def envelope_maps(result: dict, n: tuple, title: str = ""):
    """Maps over ``(M, h)`` of :func:`jdsmc.analysis.envelope_monte_carlo`'s result on an
    ``n = (n_h, n_M)`` grid (one row of maps per alpha* of ``n = (n_h, n_M, n_alpha)``, each
    metric on one colour scale over all rows): IAE, TV(u)/s, max |u|, saturated fraction, diverged runs."""
    panels = [("iae", "IAE (mean)"), ("tv_u_per_s", "TV(u)/s, deg/s"), ("max_u", "max |u|, deg"),
              ("frac_saturated", "saturated fraction"), ("n_diverged", f"diverged runs (of {result['runs']})")]
    rows = _alpha_rows(result.get("alpha_deg"), n)
    fig, axes = plt.subplots(len(rows), len(panels), figsize=(4.0 * len(panels), 3.4 * len(rows)), constrained_layout=True, squeeze=False)
    for j, (key, label) in enumerate(panels):
        v_all = np.asarray(result[key], dtype=float)
        log = key in ("tv_u_per_s", "max_u") and np.nanmin(v_all) > 0 and np.nanmax(v_all) / max(np.nanmin(v_all), 1e-300) > 20
        # counts and fractions start at 0 (a map where none diverged reads 0 .. 1, not -0.1 .. 0.1)
        if key in ("n_diverged", "frac_saturated"):
            scale = {"vmin": 0.0, "vmax": max(float(np.nanmax(v_all)), 1.0 if key == "n_diverged" else 1e-3)}
        else:
            scale = {"vmin": float(np.nanmin(v_all)), "vmax": float(np.nanmax(v_all))} if np.any(np.isfinite(v_all)) else {}
        for i, (where, take) in enumerate(rows):
            ax = axes[i, j]
            norm = LogNorm(**scale) if log else None
            pc = ax.pcolormesh(take(result["mach"]), take(result["h_km"]), take(v_all), shading="nearest", cmap="viridis", norm=norm,
                               **({} if log else scale))
            fig.colorbar(pc, ax=ax, label=label)
            ax.set_xlabel("Mach")
            ax.set_ylabel("altitude, km")
            ax.set_title(where + label, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def envelope_margin_maps(margins: dict, h_km, mach, n: tuple, title: str = "", alpha_deg=None):
    """Maps over ``(M, h)`` of the design loop's margins at each point
    (:func:`tuning.margins.envelope_margins`; one row per alpha* of ``n = (n_h, n_M, n_alpha)``):
    disk margin, the smaller gain margin, phase margin; the points that meet 6 dB / 45 deg are
    ringed."""
    panels = [("disk_alpha", "disk margin alpha"), ("gain_db_min", "gain margin, dB (smaller side)"), ("phase_deg", "phase margin, deg")]
    rows = _alpha_rows(alpha_deg, n)
    fig, axes = plt.subplots(len(rows), len(panels), figsize=(4.2 * len(panels), 3.4 * len(rows)), constrained_layout=True, squeeze=False)
    for i, (where, take) in enumerate(rows):
        H, M = take(h_km), take(mach)
        ok = take(np.asarray(margins["meets_mil"], bool))
        bad = ~take(np.asarray(margins["stable"], bool))
        for j, (key, label) in enumerate(panels):
            ax = axes[i, j]
            v_all = np.asarray(margins[key], dtype=float)
            v_all = np.where(np.isfinite(v_all), v_all, np.nan)
            scale = {"vmin": float(np.nanmin(v_all)), "vmax": float(np.nanmax(v_all))} if np.any(np.isfinite(v_all)) else {}
            pc = ax.pcolormesh(M, H, take(v_all), shading="nearest", cmap="viridis", **scale)
            fig.colorbar(pc, ax=ax, label=label)
            ax.scatter(M[ok], H[ok], s=40, facecolors="none", edgecolors="w", linewidths=1.2, label="meets 6 dB / 45 deg")
            ax.scatter(M[bad], H[bad], s=30, marker="x", color="r", label="unstable")
            ax.set_xlabel("Mach")
            ax.set_ylabel("altitude, km")
            ax.set_title(where + label, fontsize=9)
    axes[0, 0].legend(loc="lower left", fontsize=7)
    if title:
        fig.suptitle(textwrap.fill(title, 130), fontsize=10)
    return fig


def glide_figure(runs: dict, path, command: int = 0, label: str = ""):
    """Responses along a glide: ``runs`` maps a name to its trajectories (C, N); the path's ``h``,
    ``M`` and ``Q`` below."""
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    first = next(iter(runs.values()))
    t = np.asarray(first.t[command])
    ax[0].plot(t, np.asarray(first.r[command]), "k--", lw=1, label="r")
    for name, tr in runs.items():
        ax[0].plot(t, np.asarray(tr.alpha[command]), lw=1.2, label=name + (" (diverged)" if bool(tr.diverged[command]) else ""))
        ax[1].plot(t, np.asarray(tr.u_applied[command]), lw=0.8, label=name)
    ax[0].set_ylabel("alpha [deg]")
    ax[0].legend(fontsize=8, ncol=4)
    ax[0].set_title(f"glide, {label} command, nominal plant")
    ax[1].set_ylabel("u applied [deg]")
    ax[2].plot(path.t, path.Q / 1e3, "k")
    ax[2].set_ylabel("Q [kPa]")
    ax[2].set_xlabel("t [s]")
    tw = ax[2].twinx()
    tw.plot(path.t, path.h, "C0", lw=0.8, label="h [km]")
    tw.plot(path.t, 5 * path.M, "C1", lw=0.8, label="5 M")
    tw.legend(fontsize=8, loc="upper center")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def margins_figure(loop, m, *, title: str = ""):
    """Bode plot of the loop transfer ``L`` (magnitude and phase against rad/s up to Nyquist) with
    the gain and phase margins marked, and its Nyquist plot with the balanced disk margin's
    exclusion region (:mod:`jdsmc.analysis`)."""

    with jax.enable_x64(True):
        theta = frequency_grid(2000, jax.numpy.float64)
        L = np.asarray(loop.response(theta))
    w = np.asarray(theta) / loop.T
    fig = plt.figure(figsize=(11, 6.5), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.4, 1])
    ax_m, ax_p, ax_n = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[:, 1])
    ax_m.semilogx(w, 20 * np.log10(np.abs(L)), lw=1.2)
    ax_m.axhline(0.0, color="0.5", lw=0.8)
    ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(L))), lw=1.2)
    for k in (-180.0, 180.0):
        ax_p.axhline(k, color="0.5", lw=0.8, ls="--")
    f = m.frequencies_rad_s if m.stable else {}
    for key, gm in (("phase_crossover_upper", m.gain_db_upper), ("phase_crossover_lower", m.gain_db_lower)):
        if f.get(key) is not None and gm is not None:
            ax_m.axvline(f[key], color="C3", lw=0.8, ls=":")
            ax_m.annotate(f"GM {gm:+.1f} dB", (f[key], -gm), color="C3", fontsize=8, ha="right")
            ax_m.plot([f[key], f[key]], [0.0, -gm], color="C3", lw=2)
    if f.get("gain_crossover") is not None and m.phase_deg is not None:
        ax_p.axvline(f["gain_crossover"], color="C2", lw=0.8, ls=":")
        ax_p.annotate(f"PM {m.phase_deg:.1f} deg", (f["gain_crossover"], -180.0 + m.phase_deg), color="C2", fontsize=8)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("arg L [deg]")
    ax_p.set_xlabel("frequency [rad/s] (to Nyquist, pi/T)")
    # Nyquist, clipped to a window around -1 (the low-frequency integrators make |L| huge)
    ax_n.plot(L.real, L.imag, lw=1.2, label="L(e^{j w T}), w > 0")
    ax_n.plot(L.real, -L.imag, lw=0.8, color="C0", alpha=0.4, ls="--")
    ax_n.plot([-1], [0], "kx")
    t = np.linspace(0, 2 * np.pi, 200)
    ax_n.plot(np.cos(t), np.sin(t), color="0.6", lw=0.6)
    if m.stable and m.disk_alpha > 0:
        # the balanced disk: L may be perturbed by f in the disk {(1 + d/2)/(1 - d/2), |d| < alpha}; the loop
        # stays stable while L avoids the region -1/f: the disk with real points -(1 - a/2)/(1 + a/2), -(1 + a/2)/(1 - a/2)
        a = m.disk_alpha
        lo = -(1 + a / 2) / (1 - a / 2) if a < 2 else -1e3
        hi = -(1 - a / 2) / (1 + a / 2)
        c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
        ax_n.fill(c + r * np.cos(t), r * np.sin(t), color="C3", alpha=0.15, label=f"disk margin alpha = {a:.3f}")
    ax_n.set_xlim(-3, 1.5)
    ax_n.set_ylim(-2.5, 2.5)
    ax_n.set_aspect("equal")
    ax_n.set_xlabel("Re L")
    ax_n.set_ylabel("Im L")
    ax_n.legend(loc="upper right", fontsize=7)
    for ax in (ax_m, ax_p, ax_n):
        ax.grid(alpha=0.3)
    note = " (sign law: margins inside its boundary layer)" if m.boundary_layer else ""
    fig.suptitle(textwrap.fill((title + note) if title else note, 110), fontsize=10)
    return fig
