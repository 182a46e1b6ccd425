"""The design-model gap on the winged-cone vehicle: every law tuned on its linear design model and on
the nonlinear vehicle, all judged held-out with ``sign`` on the vehicle (tuning/gap.py).

    python benchmarks/design_gap.py [--steps 150] [--laws improved,pid] [--out docs/nonlinear]

Writes ``gap.json`` and ``gap.md`` into ``--out`` and prints the tables. The default sizes are the
scenarios' own (``[tuning]`` of ``winged-cone``: 150 steps x 8 restarts on 32 seeds, 256 held-out).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

from jdsmc import load_scenario
from jdsmc.io import write_json
from tuning.compare import DEFAULT_LAWS
from tuning.gap import design_gap, gap_markdown


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int)
    ap.add_argument("--laws", default=",".join(DEFAULT_LAWS))
    ap.add_argument("--long-horizon", type=float, default=30.0)
    ap.add_argument("--out", default="docs/nonlinear")
    a = ap.parse_args()
    t0 = time.perf_counter()
    res = design_gap(load_scenario("winged-cone"), load_scenario("winged-cone-linear"), tuple(a.laws.split(",")), steps=a.steps,
                     long_horizon=a.long_horizon, progress=print)
    res["wall_s"] = time.perf_counter() - t0
    res["device"] = jax.devices()[0].device_kind
    res["jax"] = jax.__version__
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "gap.json", res)
    md = gap_markdown(res)
    (out / "gap.md").write_text(md)
    print(md)
    print(f"wall {res['wall_s']:.0f} s; wrote {out}/gap.json, gap.md")
    json.dumps(res)  # JSON-ready


if __name__ == "__main__":
    main()
