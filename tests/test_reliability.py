"""Reliability: interrupted runs lose nothing, bad input never gives a traceback, no silent NaN."""

import json
import math
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import fast_compile_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from profiles import examples
from scenarios import PAPER, scenario_toml

from jdsmc.cli import main

TINY = scenario_toml(
    name="tiny",
    horizon=0.3,
    commands=("sine",),
    tables={
        "disturbance.white": {"sigma": 0.1},
        "uncertainty": {"cma": 0.3},
        "tuning": {"steps": 300, "train_seeds": 4, "heldout_seeds": 4, "checkpoint_every": 5, "restarts": 2, "restart_pool": 4,
                   "validation_seeds": 2},
    },
    gains={**PAPER, "g": 0.9},
)


def _tune_cmd(scn, out, *extra):
    # no baselines, no lag margins: what these tests check is the checkpoint and resume path
    return [sys.executable, "-m", "jdsmc.cli", "tune", "--scenario", str(scn), "--out", str(out), "--no-baselines", "--no-margin", *extra]


def _wait_for_checkpoint(proc, ckpt, min_step=10, timeout=240):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if ckpt.exists():
            with np.load(ckpt) as f:
                if int(f["step"]) >= min_step:
                    return int(f["step"])
        if proc.poll() is not None:
            raise AssertionError(f"finished before a checkpoint: {proc.stderr.read()}")
        time.sleep(0.05)
    raise AssertionError("no checkpoint in time")


@pytest.fixture()
def tiny(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.mark.slow
def test_sigkill_then_resume_gives_the_uninterrupted_result(tiny, tmp_path):
    full = tmp_path / "full"
    # float32, as the CLI runs (the tests run float64); all three runs compile fast (one set of flags)
    subprocess.run(_tune_cmd(tiny, full), check=True, capture_output=True, timeout=600, env=fast_compile_env())
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_tune_cmd(tiny, killed), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=fast_compile_env())
    step = _wait_for_checkpoint(proc, killed / "checkpoint.partial.npz")  # a running tune's progress
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert step < 300
    assert not (killed / "gains.json").exists()
    with np.load(killed / "checkpoint.partial.npz") as f:  # under its final name a file is whole (a kill mid-write leaves only a temporary)
        assert int(f["step"]) >= step
    subprocess.run(_tune_cmd(tiny, killed, "--resume"), check=True, capture_output=True, timeout=600, env=fast_compile_env())
    assert not [p for p in killed.iterdir() if p.name.endswith(".tmp")]  # no half-written files left behind
    assert not (killed / "checkpoint.partial.npz").exists() and (killed / "checkpoint.npz").exists()
    a = json.loads((full / "gains.json").read_text())["tuned"]
    b = json.loads((killed / "gains.json").read_text())["tuned"]
    assert a == b


@pytest.mark.slow
def test_ctrl_c_saves_a_checkpoint_and_says_how_to_resume(tiny, tmp_path):
    out = tmp_path / "int"
    proc = subprocess.Popen(_tune_cmd(tiny, out, "--seeds", "3"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=fast_compile_env())
    _wait_for_checkpoint(proc, out / "checkpoint.partial.npz", min_step=5)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "--resume" in stderr and "checkpoint saved" in stderr and "--resume" not in stdout  # on stderr
    assert "Traceback" not in stderr
    with np.load(out / "checkpoint.partial.npz") as f:
        assert int(f["step"]) >= 5
    # the printed command continues the run as it is: it carries what was overridden (and every
    # setting the checkpoint checks), and nothing that was not
    cmd = stderr.split("continue with: ")[1].strip().splitlines()[0]
    assert cmd.startswith("jdsmc tune") and "--seeds 3" in cmd and "--no-baselines" in cmd, cmd
    assert "--steps" not in cmd, cmd
    # run as printed (float32, as a user would: the interrupted run's programs come from the cache)
    subprocess.run([sys.executable, "-m", "jdsmc.cli", *shlex.split(cmd)[1:]], check=True, capture_output=True, timeout=300, env=fast_compile_env())
    assert (out / "gains.json").exists() and (out / "checkpoint.npz").exists()
    assert not (out / "checkpoint.partial.npz").exists()  # the finished run's checkpoint replaced its progress


@pytest.mark.slow
def test_same_seed_same_bits_across_runs(tiny, tmp_path):
    outs = []
    for i in range(2):
        d = tmp_path / f"r{i}"
        assert main(["montecarlo", "--scenario", str(tiny), "--seeds", "6", "--out", str(d)]) == 0
        outs.append((d / "per_seed.csv").read_text())
    assert outs[0] == outs[1]


# --- fuzzing -------------------------------------------------------------------------------------

def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def _toml(doc: dict) -> str:
    top = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    tables = [f"[{k}]\n" + "\n".join(f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()) for k, v in doc.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n\n" + "\n\n".join(tables) + "\n"


numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.integers(-5, 400), st.just(0.0))
values = st.one_of(numbers, st.booleans(), st.sampled_from(["sign", "tanh", "x", ""]), st.lists(numbers, max_size=3))
gains = st.fixed_dictionaries({k: numbers for k in ("c1", "c2", "q", "eps", "g")})
top_keys = st.sampled_from(["T", "horizon", "x0", "steady_start", "switching", "width", "u_limit", "horizn", "div_limit"])
scenario_docs = st.fixed_dictionaries(
    {"horizon": st.just(0.1), "steady_start": st.just(0.05), "gains": gains},
    optional={
        "extra": st.dictionaries(top_keys, values, max_size=2),
        "disturbance": st.fixed_dictionaries({"white": st.fixed_dictionaries({"sigma": numbers})}),
        "uncertainty": st.dictionaries(st.sampled_from(["cma", "cmd", "cmw", "cmx"]), numbers, max_size=2),
        "actuator": st.dictionaries(st.sampled_from(["limit", "rate_limit", "lag_tau"]), numbers, max_size=2),
    },
)


@settings(max_examples=examples(25), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(doc=scenario_docs)
def test_cli_on_random_scenarios_gives_results_or_one_clear_error(doc, tmp_path, capsys):
    extra = doc.pop("extra", {})
    doc = {**extra, **{k: v for k, v in doc.items()}}
    p = tmp_path / "fuzz.toml"
    p.write_text(_toml(doc))
    try:
        rc = main(["simulate", "--scenario", str(p), "--out", str(tmp_path / "o")])
    except Exception as err:  # noqa: BLE001 -- exactly what must never happen
        pytest.fail(f"traceback-worthy exception {type(err).__name__}: {err}\n{_toml(doc)}")
    err = capsys.readouterr().err.strip()
    assert rc in (0, 2)
    if rc == 2:
        assert len(err.splitlines()) == 1 and err.startswith("jdsmc: error:"), err
    else:
        m = json.loads((tmp_path / "o" / "metrics.json").read_text())
        for cmd in m["metrics"].values():
            # metrics are finite, or the run is flagged divergent (JSON writes non-finite as null)
            assert cmd["diverged"] or all(v is not None for v in cmd.values()), cmd


@settings(max_examples=examples(30), deadline=None)
@given(c1=st.floats(0.01, 100), c2=st.floats(0, 100), qT=st.floats(0.001, 0.999), eps=st.floats(0, 50),
       g=st.floats(0, 1.999), cma=st.floats(-5, 5), cmd=st.sampled_from([-0.15, -0.01, 0.15]))
def test_library_never_returns_nan_metrics_silently(c1, c2, qT, eps, g, cma, cmd):
    import jdsmc
    from jdsmc.sim import trajectory_metrics

    dp = jdsmc.discretize(jdsmc.PitchPlant(), 0.005)
    true = jdsmc.PitchPlant(cma=cma, cmd=cmd)
    ref = jdsmc.sine(300, 0.005)
    tr = jdsmc.simulate(dp, jdsmc.Gains(c1, c2, qT / 0.005, eps, g), r=ref.r, rd=ref.rd, x0=[-3.0, 0.0], plant=true)
    m = trajectory_metrics(tr, 0.005, steady_start=0.75)
    finite = all(np.isfinite(float(v)) for v in m.values())
    assert finite, (bool(tr.diverged), m)


# --- silent results of issue 11 ------------------------------------------------------------------


@pytest.mark.slow
def test_tune_where_every_seed_diverges_says_so_and_writes_nothing_as_tuned(tmp_path):
    """A step to -10 deg with div_limit 4 deg: every run from the paper's gains crosses the limit.
    (One restart: random starts find slow gains that stay inside it for 0.3 s; the table then shows
    the diverged candidates' metrics as '-'.)"""
    text = scenario_toml(horizon=0.3, commands=("step",), tables={"tuning": {"steps": 3, "train_seeds": 2, "heldout_seeds": 2, "restarts": 1}})
    text = text.replace('[[command]]\nkind = "step"\n', '[[command]]\nkind = "step"\namplitude = -10.0\n')
    p = tmp_path / "div.toml"
    p.write_text("div_limit = 4.0\n" + text)
    out = tmp_path / "out"
    proc = subprocess.run(_tune_cmd(p, out), capture_output=True, text=True, timeout=300, env=fast_compile_env())
    assert proc.returncode == 2, proc.stderr
    assert "every training run diverged" in proc.stderr and "Traceback" not in proc.stderr
    assert not (out / "gains.json").exists()


@settings(max_examples=examples(200), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(train=st.integers(1, 2**33), start=st.integers(-5, 2**33), held=st.integers(1, 2**33))
def test_heldout_and_training_banks_never_coincide(train, start, held):
    """Any [tuning] setting the scenario accepts gives disjoint uint32 seed banks (seeds are folded
    in as uint32: an index >= 2^32 would wrap onto a training seed)."""
    import tomllib

    from jdsmc import ConfigError
    from jdsmc.analysis import seed_indices
    from jdsmc.config import parse_scenario

    text = scenario_toml(horizon=0.2, tables={"tuning": {"train_seeds": train, "heldout_start": start, "heldout_seeds": held}})
    try:
        scn = parse_scenario(tomllib.loads(text), name="banks")
    except ConfigError:
        return
    t = scn.tuning
    # the banks' end points as the tuner and the report fold them in (the banks are ranges)
    tr_lo, tr_hi = seed_indices([0, t.train_seeds - 1])
    ho_lo, ho_hi = seed_indices([t.heldout_start, t.heldout_start + t.heldout_seeds - 1])
    assert int(ho_lo) == t.heldout_start and int(ho_hi) == t.heldout_start + t.heldout_seeds - 1  # no wrap
    assert int(tr_hi) == t.train_seeds - 1 and int(tr_hi) < int(ho_lo)


def test_seed_indices_outside_uint32_are_refused():
    import jax

    from jdsmc import ConfigError, load_scenario, monte_carlo, seed_trajectories

    scn = load_scenario("paper-fig1")
    for start in (2**32, -1, 2**32 - 1):  # the last: its second seed is 2^32
        with pytest.raises(ConfigError, match=r"seed indices must lie in \[0, 2\^32\)"):
            monte_carlo(jax.random.key(0), scn, n_seeds=2, start=start) if start != -1 else seed_trajectories(jax.random.key(0), scn, seeds=[-1])
    assert main(["montecarlo", "--scenario", "paper-fig1", "--seeds", str(2**40), "--out", "/tmp/x"]) == 2


# --- resources, output hygiene, input classes of issue 11 ----------------------------------------


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("jdsmc: error:"), err
    return err


def test_runs_that_cannot_fit_in_memory_are_refused_with_the_estimate(tmp_path, monkeypatch, capsys):
    big = tmp_path / "big.toml"
    big.write_text(scenario_toml(horizon=1e6))  # N = 2e8 samples: ~40 GB of trajectories
    monkeypatch.setenv("JDSMC_MEMORY_BYTES", str(8e9))
    assert main(["simulate", "--scenario", str(big), "--out", str(tmp_path / "o")]) == 2
    assert re.search(r"N = 200000000 samples of trajectories needs about [\d.]+ GB of memory, 8 GB is available; shorten the horizon", _err(capsys))
    assert not (tmp_path / "o").exists()
    t0 = time.perf_counter()
    assert main(["montecarlo", "--scenario", "paper-fig7", "--seeds", str(10**9), "--out", str(tmp_path / "o")]) == 2
    assert "monte_carlo over 1000000000 seeds x 2 command(s) needs about" in _err(capsys)
    assert time.perf_counter() - t0 < 30  # refused before allocating a 10^9 index range
    assert main(["tune", "--scenario", "robust", "--heldout-seeds", str(10**8), "--out", str(tmp_path / "t"), "--dry-run"]) == 2
    assert "tuning on 32 training seeds (100000000 held out)" in _err(capsys)

    from jdsmc import PAPER_IMPROVED, ConfigError, PitchPlant, discretize, simulate

    with pytest.raises(ConfigError, match=r"simulate over N = 10000000 samples needs about"):
        monkeypatch.setenv("JDSMC_MEMORY_BYTES", str(1e8))
        simulate(discretize(PitchPlant(), 0.005), PAPER_IMPROVED, r=np.zeros(10**7), rd=np.zeros(10**7))


def test_out_without_room_for_the_files_is_refused_before_the_work(tmp_path, monkeypatch, capsys):
    import shutil

    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage", lambda p: real(p)._replace(free=10_000))
    assert main(["montecarlo", "--scenario", "paper-fig7", "--seeds", "2000", "--out", str(tmp_path / "o")]) == 2
    assert re.search(r"montecarlo writes about [\d.]+ MB, only 0.01 MB is free there", _err(capsys))


def test_a_disk_that_fills_mid_run_gives_one_line_and_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    import errno

    import jdsmc.output._io

    out = tmp_path / "o"
    assert main(["simulate", "--scenario", "paper-fig1", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    calls = {"n": 0}
    real_fsync = jdsmc.output._io.os.fsync

    def fsync(fd):
        calls["n"] += 1
        if calls["n"] == 3:  # the third file of the run
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(jdsmc.output._io.os, "fsync", fsync)
    capsys.readouterr()
    assert main(["simulate", "--scenario", "paper-fig1", "--gains", "c1=6", "--out", str(out)]) == 2
    assert re.search(r"writing .*: No space left on device .* the partial file was removed", _err(capsys))
    names = {p.name for p in out.iterdir()}
    assert names == set(before)  # no temporary left behind, nothing removed
    assert (out / "manifest.json").read_bytes() == before["manifest.json"]  # the failed run changed no manifest


def test_output_files_follow_the_umask(tmp_path):
    import os

    for mask, mode in ((0o022, 0o644), (0o077, 0o600), (0o002, 0o664)):
        old = os.umask(mask)
        try:
            out = tmp_path / f"m{mask:o}"
            assert main(["simulate", "--scenario", "paper-fig1", "--out", str(out)]) == 0
        finally:
            os.umask(old)
        modes = {p.name: p.stat().st_mode & 0o777 for p in out.iterdir()}
        assert set(modes.values()) == {mode}, modes


def test_rerunning_into_an_old_out_removes_only_the_previous_runs_stale_files(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "--scenario", "paper-fig1", "--out", str(out)]) == 0
    (out / "notes.txt").write_text("mine")
    one = tmp_path / "one.toml"
    one.write_text(scenario_toml(horizon=0.5, commands=("sine",)))
    capsys.readouterr()
    assert main(["simulate", "--scenario", str(one), "--out", str(out)]) == 0
    assert "removed 2 file(s) of the previous simulate run" in capsys.readouterr().err
    names = {p.name for p in out.iterdir()}
    assert names == {"manifest.json", "metrics.json", "trajectory_sine.csv", "response_sine.png", "notes.txt"}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"] == "simulate" and manifest["removed_from_previous_run"] == ["response_step.png", "trajectory_step.csv"]
    assert "trajectory_step.csv" not in manifest["files"]


@pytest.mark.parametrize(
    "text,match",
    [
        (b'name = "\xff\xfe"\n', r"not UTF-8 text \(invalid start byte at byte 8\); save it as UTF-8 TOML"),
        (b"T = 1e-320\n", r"is N = inf samples: at most 2147483647 \(the time index is int32\)"),
        (b"horizon = 1e9\n", r"is N = 2e\+11 samples: at most 2147483647"),
        (b"T = 1e-12\nhorizon = 1e-9\nsteady_start = 0.0\n", r"sampling time T = 1e-12 s: the input matrix F .* is ~0 .* use a larger T"),
        (b"[montecarlo]\nseed = 18446744073709551616\n", r"montecarlo.seed = 18446744073709551616: must be in \[0, 2\^63\)"),
        (b'name = "a\\nb\\rc"\n[gains]\nc1 = "x"\n', r"name = 'a\\nb\\rc': must be printable text"),  # control characters never reach the terminal
        (b'description = "' + b"x" * 3000 + b'"\n', r"description = 'x{60}\.\.\.' \(3000 characters\): must be printable text, at most 2000"),
    ],
)
def test_scenario_input_classes_give_one_line(tmp_path, capsys, text, match):
    p = tmp_path / "s.toml"
    gains = "".join(f"{k} = {v}\n" for k, v in PAPER.items())
    body = text if b"[gains]" in text else text + b'[[command]]\nkind = "sine"\n[gains]\n' + gains.encode()
    p.write_bytes(body)
    assert main(["simulate", "--scenario", str(p), "--out", str(tmp_path / "o"), "--dry-run"]) == 2
    assert re.search(match, _err(capsys))


def test_an_omega_start_beyond_the_alpha_divergence_limit_is_accepted(tmp_path, capsys):
    """div_limit bounds |alpha|; a large initial pitch rate is not a divergence."""
    p = tmp_path / "s.toml"
    p.write_text(scenario_toml().replace("steady_start", "x0 = [0.0, 30.0]\nsteady_start"))
    assert main(["simulate", "--scenario", str(p), "--out", str(tmp_path / "o"), "--dry-run"]) == 0


def test_control_characters_in_a_value_keep_the_error_on_one_line(capsys):
    assert main(["simulate", "--law", "a\nb\rc", "--out", "x"]) == 2
    assert "a\\nb\\rc" in _err(capsys)


def test_api_misuse_is_one_config_error():
    import jdsmc
    from jdsmc import ConfigError

    dp = jdsmc.discretize(jdsmc.PitchPlant(), 0.005)
    ref = jdsmc.sine(50, 0.005)
    with pytest.raises(ConfigError, match=r"improved parameter c1 has shape \(2,\): one run takes scalar parameters; for a batch, jax.vmap"):
        jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED.replace(c1=np.array([4.0, 5.0])), r=ref.r, rd=ref.rd)
    with pytest.raises(ConfigError, match=r"PitchPlant.cma = 'x': must be a number"):
        jdsmc.PitchPlant(cma="x")
    with pytest.raises(ConfigError, match=r"discretize: T has shape \(2,\): must be a scalar"):
        jdsmc.discretize(jdsmc.PitchPlant(), np.array([0.005, 0.01]))
    with pytest.raises(ConfigError, match=r"x0 = None: must be an array of real numbers of shape \(2,\)"):
        jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, r=ref.r, rd=ref.rd, x0=None)

    import jax

    # a batch of gains through vmap is the supported way (the check above only refuses concrete arrays)
    gains = jax.vmap(lambda c1: jdsmc.PAPER_IMPROVED.replace(c1=c1))(np.array([4.0, 5.0]))
    iae = jax.vmap(lambda g: jdsmc.simulate(dp, g, r=ref.r, rd=ref.rd).alpha[-1])(gains)
    assert iae.shape == (2,)


def test_a_builtin_scenario_name_wins_over_a_directory_of_that_name(tmp_path, monkeypatch, capsys):
    """`jdsmc compare --out robust` then `--scenario robust` in the same directory must still load
    the built-in scenario, not fail on the directory."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "robust").mkdir()
    assert main(["simulate", "--scenario", "robust", "--out", "o", "--dry-run"]) == 0
    (tmp_path / "mine").mkdir()
    assert main(["simulate", "--scenario", "mine", "--out", "o", "--dry-run"]) == 2
    assert "scenario file 'mine' not found (it is a directory)" in capsys.readouterr().err


def test_a_new_out_is_locked_before_any_work_and_nothing_is_left_if_nothing_was_written(tmp_path, capsys):
    """issue 35: the lock on an --out that did not exist was taken at the first file, so a second
    run into the same new directory compiled and ran before it was refused."""
    new = tmp_path / "a" / "new"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from jdsmc.output._io import claim_out_dir; claim_out_dir(sys.argv[1]);"
                               " print('held', flush=True); time.sleep(60)", str(new)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        t0 = time.perf_counter()
        assert main(["simulate", "--scenario", "robust", "--out", str(new)]) == 2
        assert time.perf_counter() - t0 < 10  # refused at the check, not after the runs
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "in use by another running jdsmc" in err[0] and f"pid {holder.pid}" in err[0]
        assert not (tmp_path / "a").exists()  # neither run has written anything
    finally:
        holder.kill()  # SIGKILL: the kernel releases its locks
        holder.wait()
    assert main(["simulate", "--scenario", "robust", "--out", str(new), "--dry-run"]) == 0
    assert not (tmp_path / "a").exists()
    from jdsmc.output import claim_out_dir, release_out_dirs

    claim_out_dir(new)  # the killed holder's lock is gone with it
    release_out_dirs()
    assert not (tmp_path / "a").exists()


def test_a_new_out_that_a_failed_run_left_empty_is_removed_with_its_lock(tmp_path):
    """issue 50: a failed tune could leave a new directory holding only .jdsmc.lock."""
    from jdsmc.output import atomic_path, claim_out_dir, release_out_dirs

    new = tmp_path / "fresh"
    claim_out_dir(new)
    with pytest.raises(RuntimeError), atomic_path(new / "gains.json") as tmp:  # the first file locks the new directory, then the run fails
        Path(tmp).write_text("{}")
        raise RuntimeError("the run failed")
    assert sorted(p.name for p in new.iterdir()) == [".jdsmc.lock"]
    release_out_dirs()
    assert not new.exists()
    kept = tmp_path / "kept"  # a directory that already existed stays, whatever the run did
    kept.mkdir()
    claim_out_dir(kept)
    release_out_dirs()
    assert kept.is_dir() and not any(kept.iterdir())


_OUT_NAMES = ["metrics.json", "trajectory_step.csv", "response_step.png", "manifest.json", "notes.txt", "gains.json", ".hidden", "data.csv"]


@settings(max_examples=examples(12), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(names=st.lists(st.sampled_from(_OUT_NAMES), unique=True, max_size=4), first=st.booleans(), edit=st.booleans())
def test_files_in_out_are_never_lost_whatever_the_directory_holds(names, first, edit, tmp_path_factory, capsys):
    """Fuzz of the --out ownership rule and the commit protocol: a directory holding a finished
    run (or not), then files of the user's own under jdsmc's names or others (a manifest among
    them), or an edited output. simulate then either finishes, with every file it did not write
    byte-identical, or refuses with one line and changes nothing at all."""
    out = tmp_path_factory.mktemp("out")
    scn = str(out.parent / f"{out.name}.toml")
    open(scn, "w").write(scenario_toml(horizon=0.2, commands=("step",)))
    if first:
        assert main(["simulate", "--scenario", scn, "--out", str(out)]) == 0
    for n in names:
        (out / n).write_text(f"the user's own {n}\n")
    if edit and first and "metrics.json" not in names:
        (out / "metrics.json").write_text("edited by hand\n")
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    rc = main(["simulate", "--scenario", scn, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    if rc != 0:
        assert rc == 2 and len(err) == 1 and err[0].startswith("jdsmc: error: --out"), err
        assert after == before  # refused: nothing changed
        return
    mine = {n for n, b in before.items() if b.startswith(b"the user's own") or b == b"edited by hand\n"}
    for n in mine:  # finished: none of the user's files was touched
        assert after.get(n) == before[n], n
    assert {"metrics.json", "trajectory_step.csv", "manifest.json"} <= set(after)


@settings(max_examples=examples(12), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(at=st.integers(1, 14), hook=st.sampled_from(["mkstemp", "fsync"]), failure=st.sampled_from(["ctrl-c", "full-disk"]))
def test_a_failure_anywhere_in_the_write_phase_leaves_one_whole_run(at, hook, failure, tmp_path_factory, capsys, monkeypatch):
    """Fuzz of the commit protocol: a rerun into a finished run's --out (one command fewer, so two
    of the old run's files are stale) fails at a random point of its write phase: before a file
    is written or after (the at-th temporary created or synced, the manifest included). The
    directory then holds the old run, every byte of it, or (past the last write) the new run
    whole: its files as its manifest stamped them and none of the old run's stale files."""
    import errno
    import os
    import tempfile

    from jdsmc.output import read_manifest

    out = tmp_path_factory.mktemp("out")
    two, one = out.parent / f"{out.name}-2.toml", out.parent / f"{out.name}-1.toml"
    two.write_text(scenario_toml(name="w", horizon=0.2, commands=("step", "sine")))
    one.write_text(scenario_toml(name="w", horizon=0.2, commands=("step",)))
    assert main(["simulate", "--scenario", str(two), "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.name != ".jdsmc.lock"}
    assert {"trajectory_sine.csv", "response_sine.png"} <= set(before)
    calls = {"n": 0}
    real = {"mkstemp": tempfile.mkstemp, "fsync": os.fsync}[hook]

    def trip(*a, **k):
        calls["n"] += 1
        if calls["n"] == at:
            if failure == "ctrl-c":
                raise KeyboardInterrupt
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*a, **k)

    monkeypatch.setattr(tempfile if hook == "mkstemp" else os, hook, trip)
    capsys.readouterr()
    rc = main(["simulate", "--scenario", str(one), "--out", str(out)])
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert "Traceback" not in err
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.name != ".jdsmc.lock"}
    if calls["n"] < at:  # past the last write: the new run, whole
        assert rc == 0, err
        runs = read_manifest(out)
        m = runs["meta"]["simulate"]
        assert set(after) == {*m["files"], "manifest.json"} and "trajectory_sine.csv" not in after
        assert all(m["stamps"][f] == [(out / f).stat().st_size, (out / f).stat().st_mtime_ns] for f in m["files"])
    else:
        assert rc == (130 if failure == "ctrl-c" else 2), err
        assert after == before, sorted(set(after) ^ set(before))  # the old run, every byte; no temporary
        assert main(["simulate", "--scenario", str(one), "--out", str(out)]) == 0  # and a rerun is not refused
