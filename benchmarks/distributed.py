"""Two processes as one run: jax.distributed against one process, on this machine.

    python benchmarks/distributed.py [--seeds 16384] [--scenario robust]

Each configuration runs ``jdsmc.monte_carlo`` on the scenario three times in one process (or one
pair of processes) and prints the first call (compile included) and the best of the other two:
one process with one device, one process with two host devices, and two processes with one device
each joined by ``jdsmc.common.initialize`` over localhost (gloo collectives).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys

SNIPPET = """
import json, sys, time
import jax
if sys.argv[1] != "-":
    from jdsmc.common import initialize
    initialize(sys.argv[1], 2, int(sys.argv[2]))
from jdsmc import load_scenario, monte_carlo
scn = load_scenario(sys.argv[3]); n = int(sys.argv[4])
ts = []
for _ in range(3):
    t0 = time.perf_counter(); monte_carlo(jax.random.key(0), scn, n_seeds=n, chunk=n); ts.append(time.perf_counter() - t0)
print(json.dumps(ts))
"""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(how: str, seeds: int, scenario: str) -> list[float]:
    devices = 2 if how == "1 process, 2 devices" else 1
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}", JDSMC_XLA_CACHE="")
    if how.startswith("2 processes"):
        addr = f"127.0.0.1:{_port()}"
        procs = [subprocess.Popen([sys.executable, "-c", SNIPPET, addr, str(i), scenario, str(seeds)], env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for i in (0, 1)]
        outs = [p.communicate(timeout=1200) for p in procs]
        if any(p.returncode for p in procs):
            raise SystemExit(outs[0][1][-2000:] + outs[1][1][-2000:])
        return json.loads(outs[0][0].strip().splitlines()[-1])
    p = subprocess.run([sys.executable, "-c", SNIPPET, "-", "0", scenario, str(seeds)], env=env, capture_output=True, text=True, timeout=1200)
    if p.returncode:
        raise SystemExit(p.stderr[-2000:])
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=16384)
    ap.add_argument("--scenario", default="robust")
    a = ap.parse_args()
    rows = {how: run(how, a.seeds, a.scenario) for how in ("1 process, 1 device", "1 process, 2 devices", "2 processes, 1 device each")}
    base = min(rows["1 process, 1 device"][1:])
    print(f"monte_carlo --scenario {a.scenario}, {a.seeds} seeds in one chunk: first call (compile included) / best of the next two")
    for how, ts in rows.items():
        print(f"  {how:28s} {ts[0]:6.2f} s / {min(ts[1:]):6.2f} s   speed-up {base / min(ts[1:]):.2f}x")


if __name__ == "__main__":
    main()
