"""A rare-event readiness claim on one and on two processes: seeds per second and the same counts.

    python benchmarks/readiness_rare.py [--allowed 0.0001] [--scenario robust] [--envelope dispersed]

Runs ``jdsmc readiness --scenario S --allowed A --no-paper`` (29 956 seeds for 1e-4 at 95 %) cold
(an empty XLA cache each) in one process with two host devices, then as two processes with one
device each (``--distributed`` over localhost), and prints each run's wall time, its seeds per
second, its peak RSS, and whether the two ``readiness.json`` files agree (everything but
``wall_s``). With ``--envelope`` (a scenario with an ``[envelope]``) the claims over the envelope run
too, and their seeds count. On a machine with two cores the two processes share them: the gain is what the
margins' chunks run side by side, less the second process's compiles.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cmd(args: list[str], out: Path) -> list[str]:
    return [sys.executable, "-m", "jdsmc.cli", "readiness", *args, "--out", str(out)]


def _env(devices: int, cache: str) -> dict:
    return dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}", JDSMC_XLA_CACHE=cache)


def one(args: list[str], root: Path) -> tuple[float, dict]:
    t0 = time.perf_counter()
    subprocess.run(_cmd(args, root / "one"), env=_env(2, tempfile.mkdtemp(prefix="jdsmc-cold-")), check=True, capture_output=True, timeout=3600)
    return time.perf_counter() - t0, json.loads((root / "one" / "readiness.json").read_text())


def two(args: list[str], root: Path) -> tuple[float, dict]:
    addr = f"127.0.0.1:{_port()}"
    t0 = time.perf_counter()
    procs = [subprocess.Popen([*_cmd(args, root / "two"), "--distributed", "--coordinator", addr, "--num-processes", "2", "--process-id", str(i)],
                              env=_env(1, tempfile.mkdtemp(prefix="jdsmc-cold-")), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    outs = [p.communicate(timeout=3600) for p in procs]
    if any(p.returncode for p in procs):
        raise SystemExit(outs[0][1][-2000:] + outs[1][1][-2000:])
    return time.perf_counter() - t0, json.loads((root / "two" / "readiness.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--allowed", default="0.0001")
    ap.add_argument("--scenario", default="robust")
    ap.add_argument("--envelope", choices=("points", "dispersed", "both"), help="the claims over the scenario's [envelope] too")
    a = ap.parse_args()
    args = ["--scenario", a.scenario, "--allowed", a.allowed, "--no-paper", *(["--envelope", a.envelope] if a.envelope else [])]
    root = Path(tempfile.mkdtemp(prefix="jdsmc-readiness-rare-"))
    t1, r1 = one(args, root)
    rss1 = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024**2
    t2, r2 = two(args, root)
    rss2 = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024**2  # the largest child so far
    env = r1.get("envelope") or {}
    n = r1["n_seeds"] + len(env.get("points") or ()) * (env.get("point_seeds") or 0) + ((env.get("dispersed") or {}).get("n_seeds") or 0)
    for r in (r1, r2):
        r.pop("wall_s"), (r.get("envelope") or {}).pop("wall_s", None)
    same = r1 == r2
    print(f"jdsmc readiness {' '.join(args)}: {n} seeds, cold (compile included)")
    print(f"  1 process, 2 devices        {t1:7.1f} s  {n / t1:7.0f} seeds/s  peak RSS {rss1:.2f} GiB")
    print(f"  2 processes, 1 device each  {t2:7.1f} s  {n / t2:7.0f} seeds/s  peak RSS of any child {rss2:.2f} GiB  ({t1 / t2:.2f}x)")
    print(f"  readiness.json the same (all but wall_s): {same}")


if __name__ == "__main__":
    main()
