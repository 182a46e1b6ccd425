"""Two processes as one run (issue 15): `jdsmc montecarlo --distributed` against one process.

    python benchmarks/distributed.py [--seeds 16384] [--scenario robust]

Runs `jdsmc montecarlo` three ways on this machine, each twice (the second with the XLA cache
warm), and prints the Monte Carlo's own wall time (summary.json's `wall_s`, compile included on
the cold run): one process with one device, one process with two host devices, and two processes
with one device each joined by jax.distributed over localhost (gloo collectives).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(how: str, seeds: int, scenario: str, out: Path, cache: str) -> float:
    env = dict(os.environ, JDSMC_XLA_CACHE=cache, XLA_FLAGS=f"--xla_force_host_platform_device_count={2 if how == '1 process, 2 devices' else 1}")
    base = [sys.executable, "-m", "jdsmc.cli", "montecarlo", "--scenario", scenario, "--seeds", str(seeds), "--chunk", str(seeds), "--out", str(out)]
    if how == "2 processes, 1 device each":
        port = _port()
        procs = [subprocess.Popen(base + ["--distributed", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(i)],
                                  env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for i in (0, 1)]
        for p in procs:
            _, err = p.communicate(timeout=1200)
            if p.returncode:
                raise SystemExit(err[-2000:])
    else:
        subprocess.run(base, env=env, check=True, capture_output=True, timeout=1200)
    return json.loads((out / "summary.json").read_text())["wall_s"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=16384)
    ap.add_argument("--scenario", default="robust")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rows = {}
        for how in ("1 process, 1 device", "1 process, 2 devices", "2 processes, 1 device each"):
            cache = str(Path(tmp) / how.replace(" ", "_").replace(",", ""))
            rows[how] = [run(how, a.seeds, a.scenario, Path(tmp) / f"o{i}", cache) for i in range(2)]
    base = rows["1 process, 1 device"][1]
    print(f"jdsmc montecarlo --scenario {a.scenario} --seeds {a.seeds} (one chunk): Monte Carlo wall, cold / warm XLA cache")
    for how, (cold, warm) in rows.items():
        print(f"  {how:28s} {cold:6.2f} s / {warm:6.2f} s   speed-up (warm) {base / warm:.2f}x")


if __name__ == "__main__":
    main()
