"""What a margin goal costs: the same tune with and without ``[tuning] margin_gain_db`` /
``margin_phase_deg`` (docs/model.md §14), judged on the same held-out seeds.

    python benchmarks/margin_goal.py [--scenario robust] [--gain-db 12] [--phase-deg 60] [--steps 150]

Prints, for each run: the tuned gains, their design-model margins (gain both ways, phase, disk
margin, whether the goal is met), the held-out cost with ``sign`` switching and its IAE and TV(u)/s
per command. The goal binds where the run without it misses it.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from jdsmc import load_scenario
from tuning import tune
from tuning.report import heldout_report


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="robust")
    ap.add_argument("--gain-db", type=float, default=12.0)
    ap.add_argument("--phase-deg", type=float, default=60.0)
    ap.add_argument("--steps", type=int)
    a = ap.parse_args()
    scn = load_scenario(a.scenario)
    goal = dataclasses.replace(scn.tuning, margin_gain_db=a.gain_db, margin_phase_deg=a.phase_deg)
    runs = {}
    for name, s in (("no goal", scn), (f"goal {a.gain_db:g} dB / {a.phase_deg:g} deg", scn.replace(tuning=goal))):
        t0 = time.perf_counter()
        runs[name] = (s, tune(s.key(s.tuning.seed), s, steps=a.steps), time.perf_counter() - t0)
    judge = scn.replace(tuning=goal)  # the same held-out seeds; meets_goals against the goal for both
    report = heldout_report(judge.key(judge.tuning.seed), judge, {name: r.params for name, (_, r, _) in runs.items()}, cells=("heldout/sign",))
    print(f"scenario {scn.name}, goal {a.gain_db:g} dB both ways and {a.phase_deg:g} deg (through the disk margin), "
          f"{scn.tuning.heldout_seeds} held-out seeds, sign switching")
    for name, (_, _, wall) in runs.items():
        c = report["candidates"][name]
        m, h = c["margins"], c["heldout/sign"]
        gm = ", ".join(f"{k} {v:+.2f} dB" for k, v in m["gain_db"].items() if v is not None)
        print(f"  {name:24s} {', '.join(f'{k}={v:.4g}' for k, v in c['gains'].items())}  ({wall:.0f} s)")
        print(f"    margins: GM {gm}, PM {m['phase_deg']:.1f} deg, disk {m['disk']['alpha']:.3f} (goal {m['goals']['disk_alpha']:.3f});"
              f" classical goal met: {m['meets_goals']}, disk goal met: {m['meets_disk_goal']}")
        print(f"    held-out cost {h['cost']:.4f}; " + "; ".join(
            f"{cmd} IAE {v['iae']:.4f} TV/s {v['tv_u_per_s']:.2f}" for cmd, v in h["metrics"].items()))


if __name__ == "__main__":
    main()
