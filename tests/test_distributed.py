"""Two local processes, one CPU device each, as one run (``--distributed``, jax.distributed + gloo)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from conftest import fast_compile_env

from tests.scenarios import tuning_toml

# several processes: not in the fast lane
pytestmark = [pytest.mark.skipif(sys.platform != "linux", reason="gloo CPU collectives: Linux"), pytest.mark.slow]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(devices: int = 1, fast: bool = False) -> dict:
    """The environment of a jdsmc process with ``devices`` CPU devices; ``fast``: compiled fast
    (tests/conftest.py), for a test that compares no bits (the one-process-equals-two tests keep XLA's defaults)."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    return fast_compile_env(env) if fast else env


def _jdsmc(*args) -> list[str]:
    return [sys.executable, "-m", "jdsmc.cli", *map(str, args)]


def _two(args: list, tmp, port: int | None = None, fast: bool = False) -> list[subprocess.Popen]:
    """Both processes of a 2-process run of ``jdsmc args``, started at once, sharing one XLA cache folder:
    they compile the same programs at once and write the same entries (whole: jdsmc.common.write_cache_entries_whole)."""
    port = port or _port()
    procs = []
    for i in (0, 1):
        env = _env(1, fast)
        procs.append(subprocess.Popen(_jdsmc(*args, "--distributed", "--coordinator", f"127.0.0.1:{port}", "--num-processes", 2, "--process-id", i),
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env))
    return procs


def _finish(procs, timeout=300):
    outs = [p.communicate(timeout=timeout) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-3000:]
    return outs


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("dist")
    p = d / "tiny.toml"
    p.write_text(tuning_toml(steps=3, train_seeds=4, heldout_seeds=8, restarts=1))
    return p


def test_two_processes_give_the_one_process_monte_carlo_bit_for_bit(tiny, tmp_path):
    """Against one process with the same two devices: identical files. (Against a single device
    the float32 metric divisions may differ in the last bit: the sharded program fuses them
    differently; trajectories and sums are the same.)"""
    one = tmp_path / "one"
    subprocess.run(_jdsmc("montecarlo", "--scenario", tiny, "--seeds", 12, "--out", one), check=True, capture_output=True, env=_env(2), timeout=300)
    two = tmp_path / "two"
    (out0, _), (out1, _) = _finish(_two(["montecarlo", "--scenario", tiny, "--seeds", 12, "--out", two], tmp_path))
    assert (two / "per_seed.csv").read_bytes() == (one / "per_seed.csv").read_bytes()
    assert "wrote" in out0 and "wrote" not in out1 and "scenario" not in out1  # only process 0 prints and writes
    assert json.loads((two / "summary.json").read_text())["summary"] == json.loads((one / "summary.json").read_text())["summary"]


#: The API equivalent of ``jdsmc tune --distributed`` (the CLI's distributed path is the montecarlo
#: test's; this one skips the held-out report and plots, which the tuner's result does not need):
#: ``python -c TUNE scenario.toml [coordinator process_id]`` prints process 0's tuned gains.
TUNE = """
import json, sys
import jdsmc.common._distributed as distributed
if len(sys.argv) > 2:
    distributed.initialize(sys.argv[2], 2, int(sys.argv[3]))
import tuning
from jdsmc.config import load_scenario
scn = load_scenario(sys.argv[1])
res = tuning.tune(scn.key(scn.tuning.seed), scn)
if distributed.is_main():
    print(json.dumps(scn.law.as_dict(res.params)))
"""


def test_two_processes_tune_to_the_one_process_gains(tiny):
    def start(*extra):
        return subprocess.Popen([sys.executable, "-c", TUNE, str(tiny), *map(str, extra)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=_env(1))

    ref = start()  # one process, one device, beside the pair
    coordinator = f"127.0.0.1:{_port()}"
    (out0, _), (out1, _), (out_ref, _) = _finish([start(coordinator, 0), start(coordinator, 1), ref])
    def gains(out):  # gloo prints its own lines on stdout
        return [json.loads(line) for line in out.splitlines() if line.startswith("{")]

    assert gains(out1) == []  # only process 0 reports
    (a,), (b,) = gains(out_ref), gains(out0)
    for k in a:
        assert abs(a[k] - b[k]) <= 1e-6 * abs(a[k]), (k, a[k], b[k])


def test_a_killed_process_ends_the_run_in_bounded_time_with_nothing_written(tiny, tmp_path):
    out = tmp_path / "killed"
    t0 = time.perf_counter()  # this machine's start-up now (a loaded one starts slower): the kill must come after it
    subprocess.run([sys.executable, "-c", "import jdsmc.cli, tuning"], check=True, env=_env(1), timeout=300)
    started = time.perf_counter() - t0
    p0, p1 = _two(["montecarlo", "--scenario", tiny, "--seeds", 400_000, "--chunk", 64, "--out", out], tmp_path, fast=True)
    time.sleep(10 + 2 * started)  # past start-up, joining and compilation: both are in the chunk loop (it takes minutes)
    assert p0.poll() is None and p1.poll() is None
    p1.send_signal(signal.SIGKILL)
    t_kill = time.time()
    _, err = p0.communicate(timeout=120)
    waited = time.time() - t_kill
    p1.wait(timeout=30)
    assert p0.returncode != 0
    assert waited < 90, waited  # the coordinator's heartbeat timeout (jdsmc.common.HEARTBEAT_S = 20 s), not a hang
    assert "another task died" in err or "unhealthy" in err or "jdsmc: error" in err, err[-2000:]
    assert not out.exists()


def test_resume_is_refused_with_distributed(tiny, tmp_path, capsys):
    from jdsmc.cli import main

    code = main(["tune", "--scenario", str(tiny), "--out", str(tmp_path / "o"), "--resume", "--distributed"])
    assert code == 2 and "--resume with --distributed is not supported" in capsys.readouterr().err


def test_two_processes_give_the_one_process_readiness_with_the_margins_shared(tiny, tmp_path):
    """--distributed readiness: the Monte Carlo sharded over the processes and the sampled plants'
    margins shared chunk by chunk (130 seeds in --chunk 64: three chunks of tuning.readiness_margins.margin_chunks,
    shared round robin by the processes), gathered bit for bit: the same verdicts, counts, worst seeds and drivers as one process
    (with the same two devices, as the Monte Carlo test), at the design point and over the envelope as
    a distribution (the dispersed seeds' runs and their paired margins)."""
    env = tmp_path / "tiny-envelope.toml"  # and over an envelope: 130 seeds each at its own flight condition (a point is a readiness run)
    env.write_text(tiny.read_text() + '\n[envelope]\nh_km = [30.0, 45.0]\nmach = [5.0, 8.0]\ngrid = [2, 1]\nheldout_points = 1\n')
    args = ["readiness", "--scenario", env, "--seeds", 130, "--chunk", 64, "--no-paper", "--envelope", "dispersed", "--dispersed-seeds", 130]
    one = tmp_path / "one"
    subprocess.run(_jdsmc(*args, "--out", one), check=True, capture_output=True, env=_env(2), timeout=600)
    two = tmp_path / "two"
    _finish(_two([*args, "--out", two], tmp_path), timeout=600)
    a, b = (json.loads((d / "readiness.json").read_text()) for d in (one, two))
    for d in (a, b):
        d.pop("wall_s"), d["envelope"].pop("wall_s")
    assert a == b and a["n_seeds"] == 130
    assert a["envelope"]["points"] == [] and a["envelope"]["dispersed"]["n_seeds"] == 130
    judged = [req for verdicts in a["rows"].values() for req in verdicts]
    assert any("margin" in req for req in judged), judged  # the sampled plants' margins were judged
