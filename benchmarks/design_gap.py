"""The design-model gap on a vehicle: every law tuned on its linear design model and on the nonlinear
vehicle, all judged held-out with ``sign`` on the vehicle (tuning/gap.py).

    python benchmarks/design_gap.py [--vehicle winged-cone|missile] [--steps 150] [--laws improved,pid] [--out DIR]
    python benchmarks/design_gap.py --plot-only      # the figure from an existing gap.json

Writes ``gap.json``, ``gap.md`` and a figure (seed 0 of three candidates on the nominal vehicle:
the winged-cone's pull-up, ``pullup.png``; the missile's 15 deg step while coasting from Mach 4,
``flight.png``) into ``--out`` (default docs/nonlinear, docs/missile) and prints the tables. The
default sizes are the scenarios' own ``[tuning]``. The missile is judged over its 3 s (Mach held)
and on ``missile-flight`` (30 s coasting from Mach 4 across the stability boundary); its improved
law also gets a gain schedule tuned over ``missile-envelope`` (tuning/envelope.py), flown along the
coast from a table read at the missile's measured Mach, and every candidate's margins at five Mach
numbers of the coast. ``flight.png`` then shows the coast (alpha, q, fin, Mach) and the schedule's
gains along it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from jdsmc import laws, load_scenario
from jdsmc.analysis import glide_trajectories, run_seed
from jdsmc.output import write_json
from jdsmc.output.plots import response_figure, save
from jdsmc.sim import schedule_from_json, schedule_params
from tuning.compare import DEFAULT_LAWS
from tuning.envelope import tune_envelope
from tuning.gap import design_gap, gap_markdown


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vehicle", choices=tuple(VEHICLES), default="winged-cone")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--laws", default=",".join(DEFAULT_LAWS))
    ap.add_argument("--long-horizon", type=float, default=30.0)
    ap.add_argument("--out")
    ap.add_argument("--plot-only", action="store_true")
    a = ap.parse_args()
    v = VEHICLES[a.vehicle]
    out = Path(a.out or v["out"])
    if a.plot_only:
        save(response_figure_of(json.loads((out / "gap.json").read_text()), v), out / v["figure"])
        return
    t0 = time.perf_counter()
    nl = load_scenario(v["nonlinear"])
    long = load_scenario(v["long"]) if v.get("long") else None
    schedules = {}
    if v.get("envelope"):
        env = load_scenario(v["envelope"])
        t1 = time.perf_counter()
        tuned = tune_envelope(env.key(env.tuning.seed), env, steps=a.steps)
        schedules[env.law.name] = (env.law, tuned.schedule)
        print(f"{env.law.name}/schedule tuned over {env.name} in {time.perf_counter() - t1:.1f} s")
    res = design_gap(nl.key(nl.tuning.seed), nl, load_scenario(v["linear"]), tuple(a.laws.split(",")), steps=a.steps,
                     long_horizon=a.long_horizon, long_scenario=long, schedules=schedules, margin_mach=v.get("margin_mach"), progress=print)
    res["wall_s"] = time.perf_counter() - t0
    res["device"] = jax.devices()[0].device_kind
    res["jax"] = jax.__version__
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "gap.json", res)
    md = gap_markdown(res)
    (out / "gap.md").write_text(md)
    print(md)
    save(response_figure_of(res, v), out / v["figure"])
    print(f"wall {res['wall_s']:.0f} s; wrote {out}/gap.json, gap.md, {v['figure']}")


VEHICLES = {
    "winged-cone": {"nonlinear": "winged-cone", "linear": "winged-cone-linear", "out": "docs/nonlinear", "figure": "pullup.png",
                    "shown": "winged-cone", "command": "pullup", "candidates": ("paper", "improved/linear", "pid/linear")},
    "missile": {"nonlinear": "missile", "linear": "missile-linear", "long": "missile-flight", "out": "docs/missile",
                "figure": "flight.png", "shown": "missile-flight", "command": "step15", "envelope": "missile-envelope",
                "margin_mach": (4.0, 3.5, 3.0, 2.6, 2.3),
                "candidates": ("paper", "improved/linear", "improved/nonlinear", "improved/schedule")},
}


def response_figure_of(res: dict, v: dict):
    """Seed 0 of some candidates on the nominal vehicle (the shown scenario's command): the loop's
    signals and the vehicle's columns (V, gamma, h; or Mach); with a schedule, :func:`flight_figure`."""
    scn = load_scenario(v["shown"])
    command = v["command"]
    candidates = [c for c in v["candidates"] if c in res["rows"]]
    trajs, sched = [], None
    for name in candidates:
        row = res["rows"][name]
        law = laws.get(row["law"]).replace(switching="sign")
        if "schedule" in row:
            sched = (law, schedule_from_json(row["schedule"], law, scn.T))
            tr, _ = glide_trajectories(scn.key(), scn, sched[1], 0, law=law)  # the nominal vehicle, as run_seed flies the others
            c = scn.command_labels.index(command)
            trajs.append(jax.tree.map(lambda a, c=c: a[c] if np.ndim(a) else a, tr))
            continue
        runs = run_seed(scn.key(), scn.replace(law=law, params=law.params(**row["params"])), seed=0)
        trajs.append(next(tr for label, tr, _ in runs if label == command))
    title = f"{scn.name}, {command} command, nominal vehicle, seed 0 (sign switching)"
    if sched is None:
        return response_figure(trajs, list(candidates), title=title, observer=False)
    return flight_figure(scn, trajs, candidates, sched, title)


def flight_figure(scn, trajs, names, sched, title):
    """The coast: alpha against the command, q, the fin reaching the airframe, Mach; and the
    schedule's gains along it (read at each sample's measured Mach, as the run reads them)."""
    fig, ax = plt.subplots(5, 1, figsize=(9, 12), sharex=True, constrained_layout=True)
    for tr, name in zip(trajs, names, strict=True):
        ax[0].plot(tr.t, tr.alpha, lw=1.1, label=name + (" (diverged)" if bool(tr.diverged) else ""))
        ax[1].plot(tr.t, tr.omega, lw=0.8)
        ax[2].plot(tr.t, tr.u_applied, lw=0.7)
        ax[3].plot(tr.t, tr.columns["mach"], lw=1.0)
    ax[0].plot(trajs[0].t, trajs[0].r, "k--", lw=1.0, label="command")
    ax[0].legend(fontsize=8, ncol=2)
    law, s = sched
    mach = np.asarray(trajs[names.index(next(n for n in names if n.endswith("/schedule")))].columns["mach"])
    h = float(np.asarray(scn.plant.trim.h)) * 0.3048e-3
    grid = np.linspace(mach.min(), mach.max(), 40)
    Q = np.array([scn.plant.flown_at(h, float(m)).Q for m in grid])
    gains = [law.as_dict(schedule_params(law, s, jnp.asarray(q), scn.T)) for q in Q]
    t_of = np.interp(grid, mach[::-1], np.asarray(trajs[0].t)[::-1])  # the sample time at which the coast passes each Mach
    for k in ("c1", "q", "g"):
        ax[4].plot(t_of, [gd[k] * (10 if k == "g" else 1) for gd in gains], lw=1.2, label=f"{k}{' x 10' if k == 'g' else ''}")
    ax[4].legend(fontsize=8, ncol=3)
    for a_, lab in zip(ax, ("alpha dev. [deg]", "q dev. [deg/s]", "fin dev. applied [deg]", "Mach", "schedule along the coast"), strict=True):
        a_.set_ylabel(lab)
        a_.grid(alpha=0.3)
    ax[3].axhline(2.625, color="0.5", ls=":", lw=0.8)
    ax[3].annotate("static stability boundary M = 2.625", (0.5, 2.64), fontsize=8, color="0.4")
    ax[4].set_xlabel("t [s]")
    ax[0].set_title(title)
    return fig


if __name__ == "__main__":
    main()
