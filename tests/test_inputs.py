"""Reliability round 3: files jdsmc does not own, resumes, gains and schedule files, commands that
cannot be sampled, and the Python API's argument types. Each class of input ends in its right
result or exit 2 with one line (the CLI) / one ConfigError (the API)."""

import argparse
import json
import shlex
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest
from scenarios import scenario_toml

import jdsmc
import tuning
from jdsmc.cli import main
from jdsmc.cli.outputs import resume_command
from jdsmc.common import ConfigError
from jdsmc.config import load_scenario, read_gains


def _one_line_error(argv, capsys, match):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and match in err[0], (rc, err)


@pytest.fixture()
def small(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(scenario_toml(horizon=0.2, commands=("step",)))
    return str(p)


def test_a_manifest_jdsmc_did_not_write_is_left_alone(tmp_path, small, capsys):
    out = tmp_path / "userdir"
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"name": "my app", "files": ["notes.txt", "data.csv"]}))
    for f in ("notes.txt", "data.csv"):
        (out / f).write_text("mine")
    _one_line_error(["simulate", "--scenario", small, "--out", str(out)], capsys, "manifest.json that jdsmc did not write")
    assert {p.name for p in out.iterdir()} == {"manifest.json", "notes.txt", "data.csv"}
    assert json.loads((out / "manifest.json").read_text())["name"] == "my app"


@pytest.mark.parametrize("label", ["/../../../escaped", "a b/c", "..", ".hidden", "x" * 65])
def test_a_label_cannot_leave_out_or_make_folders(tmp_path, capsys, label):
    p = tmp_path / "s.toml"
    p.write_text(scenario_toml(horizon=0.2, commands=()) + f'[[command]]\nkind = "step"\nlabel = {json.dumps(label)}\n')
    out = tmp_path / "o" / "deep"
    _one_line_error(["simulate", "--scenario", str(p), "--out", str(out)], capsys, "label")
    assert not (tmp_path / "o").exists() and not list(tmp_path.glob("*escaped*"))


def test_writes_outside_the_output_directory_are_refused(tmp_path):
    from jdsmc.output import OutputError, output_dir, write_json

    with pytest.raises(OutputError, match="outside the output directory"), output_dir(tmp_path / "o", "x"):
        write_json(tmp_path / "o" / ".." / "escaped.json", {})
    assert not (tmp_path / "escaped.json").exists()


def test_another_commands_files_stay_and_a_rerun_replaces_its_own(tmp_path, small, capsys):
    out = tmp_path / "d"
    assert main(["montecarlo", "--scenario", small, "--seeds", "4", "--out", str(out)]) == 0
    assert main(["simulate", "--scenario", small, "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"per_seed.csv", "summary.json", "trajectory_step.csv"} <= names
    m = json.loads((out / "manifest.json").read_text())
    assert m["written_by"] == "jdsmc" and set(m["runs"]) == {"montecarlo", "simulate"} and "per_seed.csv" in m["files"]
    capsys.readouterr()


@pytest.mark.slow  # a subprocess holds the lock
def test_an_out_in_use_by_another_run_is_refused(tmp_path, small, capsys):
    out = tmp_path / "busy"
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import os, sys, time
        from jdsmc.output import claim_out_dir
        os.makedirs({str(out)!r}, exist_ok=True)  # an existing --out is locked at once (a new one at its first file)
        claim_out_dir({str(out)!r}); print("held", flush=True); time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        _one_line_error(["simulate", "--scenario", small, "--out", str(out)], capsys, "in use by another running jdsmc")
    finally:
        holder.kill()
        holder.wait()
    assert main(["simulate", "--scenario", small, "--out", str(out)]) == 0  # free again
    assert not (out / ".jdsmc.lock").exists()


@pytest.mark.parametrize("out,match", [("", "--out is empty"), (" ", "--out is empty")])
def test_an_empty_out_is_refused(small, capsys, out, match):
    _one_line_error(["simulate", "--scenario", small, "--out", out], capsys, match)


def test_a_dangling_link_out_is_refused_up_front(tmp_path, small, capsys):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "nowhere")
    _one_line_error(["simulate", "--scenario", small, "--out", str(link)], capsys, "dangling symbolic link")


def test_resume_command_is_the_users_own_shell_quoted():
    args = argparse.Namespace(argv=["tune", "--scenario", "my runs/s.toml", "--out", "a b", "--seeds", "3"])
    cmd = resume_command(args)
    assert shlex.split(cmd) == ["jdsmc", "tune", "--scenario", "my runs/s.toml", "--out", "a b", "--seeds", "3", "--resume"]


def _gains_file(tmp_path, data) -> str:
    p = tmp_path / "gains.json"
    p.write_text(json.dumps(data))
    return str(p)


@pytest.mark.parametrize("data,match", [
    ({"law": "improved", "tuned": {"c1": 5.0, "c2": 1.0, "q": 2.0, "eps": 1.0}}, "'tuned' lacks g"),
    ({"law": "improved", "tuned": {}}, "'tuned' lacks c1, c2, q, eps, g"),
    ({"law": "traditional", "tuned": {"c1": 5.0, "c2": 3.0, "q": 2.0, "eps": 1.0, "g": 0.5}}, "pins c2 = 0"),
    ({"law": 5, "tuned": {}}, "'law' = 5 must be a law's name"),
    ({"law": ["pid"], "tuned": {}}, "must be a law's name"),
    ({"law": "improved", "tuned": {"c1": 5.0, "c2": 1.0, "q": 2.0, "eps": 1.0, "g": 0.5}, "controller": {"observer_input": "x"}},
     "controller.observer_input = 'x'"),
    ({"law": "pid", "tuned": {"Kp": 1.0, "Ki": 0.0, "Kd": 0.0}, "controller": {"observer_input": "applied"}},
     "controller.observer_input = 'applied', but law pid has no observer_input option; drop it"),
])
def test_gains_files_follow_one_schema(tmp_path, small, capsys, data, match):
    _one_line_error(["simulate", "--scenario", small, "--from", _gains_file(tmp_path, data), "--out", str(tmp_path / "o")], capsys, match)


def test_a_pid_gains_file_of_an_older_jdsmc_that_wrote_every_option_still_runs(tmp_path, small, capsys):
    """Before a law declared its own options, gains.json wrote ``observer_input`` for PID too (its
    default, ``commanded``): such a file runs as the same PID; today's file has ``integral`` only."""
    g = {"Kp": 1.0, "Ki": 0.5, "Kd": 0.1}
    old = _gains_file(tmp_path, {"law": "pid", "tuned": g, "controller": {"observer_input": "commanded", "integral": "always"}})
    law, params, _ = read_gains(old, load_scenario(small))
    assert law.name == "pid" and law.options() == {"integral": "always"} and law.as_dict(params) == g
    assert main(["simulate", "--scenario", small, "--from", old, "--out", str(tmp_path / "a")]) == 0
    capsys.readouterr()


def test_a_gains_file_runs_with_the_options_it_was_tuned_with(tmp_path, small, capsys):
    g = {"c1": 5.0, "c2": 1.0, "q": 2.0, "eps": 1.0, "g": 0.9}
    f = _gains_file(tmp_path, {"law": "improved", "tuned": g, "controller": {"observer_input": "applied", "integral": "always"}})
    assert main(["simulate", "--scenario", small, "--from", f, "--out", str(tmp_path / "a")]) == 0
    assert main(["simulate", "--scenario", small, "--gains", ",".join(f"{k}={v}" for k, v in g.items()), "--observer-input", "applied",
                 "--out", str(tmp_path / "b")]) == 0
    a, b = (json.loads((tmp_path / d / "metrics.json").read_text())["metrics"]["step"] for d in ("a", "b"))
    assert a == b
    capsys.readouterr()


@pytest.mark.parametrize("change,match", [
    ({"knots": [{"c1": 5.0, "c2": 1.0, "q": 500.0, "eps": 1.0, "g": 0.5}]}, "knots[0].q = 500.0"),
    ({"knots": [{"c1": 5.0, "c2": 1.0, "q": 2.0, "eps": 1.0, "g": 1.5}]}, "must be < the schedule's upper bound 1"),
    ({"variable": "h_km"}, "variable = 'h_km'"),
])
def test_schedule_knots_are_not_clamped_silently(change, match):
    from jdsmc.sim import schedule_from_json

    data = {"law": "improved", "variable": "log_Q", "T": 0.005, "upper": {"g": 1.0}, "Q_knots_Pa": [1e4],
            "knots": [{"c1": 5.0, "c2": 1.0, "q": 2.0, "eps": 1.0, "g": 0.5}]} | change
    with pytest.raises(ConfigError, match=match.replace("[", r"\[").replace("]", r"\]")):
        schedule_from_json(data, jdsmc.laws.IMPROVED, 0.005)


@pytest.mark.parametrize("extra,match", [
    ('[[command]]\nkind = "sine"\nfrequency_hz = 150.0\n', "a sine needs at least 4"),
    ('[[command]]\nkind = "step"\nt_step = 50.0\n', "beyond the horizon"),
    ('[[command]]\nkind = "step"\nprefilter = true\nomega_n = 1e6\n', "omega_n T <= 1"),
])
def test_commands_that_cannot_be_sampled_are_refused(tmp_path, capsys, extra, match):
    p = tmp_path / "s.toml"
    p.write_text(scenario_toml(horizon=1.0, commands=()) + extra)
    _one_line_error(["simulate", "--scenario", str(p), "--out", str(tmp_path / "o")], capsys, match)


def test_the_default_sine_at_a_one_second_sample_is_refused(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text('T = 1.0\nhorizon = 10.0\nsteady_start = 5.0\n[gains]\nc1 = 0.5\nc2 = 0.0\nq = 0.5\neps = 1.0\ng = 0.0\n')
    _one_line_error(["simulate", "--scenario", str(p), "--out", str(tmp_path / "o")], capsys, "2 samples a period")


def test_pareto_weights_beyond_float32_are_refused():
    from tuning.pareto import check_weights

    with pytest.raises(ConfigError, match="outside"):
        check_weights([1e-300, 1e300])


def test_api_arguments_are_checked_at_the_boundary():
    scn = jdsmc.load_scenario("robust")
    key = jax.random.key(0)
    cases = [
        (lambda: jdsmc.monte_carlo(key, "robust"), "load it first"),
        (lambda: jdsmc.monte_carlo(0, scn), "must be a PRNG key"),
        (lambda: jdsmc.monte_carlo(None, scn), "must be a PRNG key"),
        (lambda: jdsmc.monte_carlo(key, scn, [5.0, 1.0, 2.0, 1.0, 0.9]), "params is a list"),
        (lambda: jdsmc.monte_carlo(key, scn, {"c1": 5.0}), "params is a dict"),
        (lambda: jdsmc.monte_carlo(key, scn, jdsmc.laws.get("pid").params()), "params is a PidParams"),
        (lambda: jdsmc.seed_trajectories(0, scn), "must be a PRNG key"),
        (lambda: jdsmc.load_scenario(5), "load_scenario(5)"),
        (lambda: tuning.heldout_report(scn.key(scn.tuning.seed), scn, [jdsmc.PAPER_IMPROVED]), "candidates is a list"),
        (lambda: jdsmc.laws.get(None), "must be a string"),
    ]
    for f, match in cases:
        with pytest.raises(ConfigError, match=match.replace("(", r"\(").replace(")", r"\)")):
            f()
    mc = jdsmc.monte_carlo(scn.key(), scn.replace(horizon=0.2, steady_start=0.1), n_seeds=2)  # the right call still works
    assert np.all(np.isfinite(mc.per_seed["iae"]))


@pytest.mark.parametrize("argv,env,match", [
    (["simulate", "--law", "pid", "--observer-input", "applied", "--out", "x"], {}, "has no disturbance observer"),
    (["montecarlo", "--seeds", "4", "--out", "x", "--dry-run"], {"JDSMC_MEMORY_BYTES": "-1"}, "JDSMC_MEMORY_BYTES = '-1'"),
    (["simulate", "--scenario", "/dev/null", "--out", "x"], {}, "not a regular file"),
    (["simulate", "--gains", "c1=1e39", "--out", "x", "--dry-run"], {}, "at most 1e30"),
])
def test_more_one_line_errors(tmp_path, monkeypatch, capsys, argv, env, match):
    monkeypatch.chdir(tmp_path)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    _one_line_error(argv, capsys, match)


def test_a_path_the_file_system_refuses_is_one_line(tmp_path, capsys):
    long = "a" * 300
    _one_line_error(["simulate", "--scenario", str(tmp_path / f"{long}.toml"), "--out", str(tmp_path / "o")], capsys, "File name too long")
    _one_line_error(["simulate", "--out", str(tmp_path / long)], capsys, "File name too long")


@pytest.mark.parametrize("argv,match", [
    (["envelope", "--grid", "60", "--seeds", "4096", "--out", "x", "--dry-run"], "the envelope over 3600 points"),
    (["worst-case", "--starts", "4096", "--seeds", "65535", "--out", "x", "--dry-run"], "the worst-case ascent over 4096 starts"),
])
def test_envelope_and_worst_case_check_memory_before_the_work(tmp_path, monkeypatch, capsys, argv, match):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JDSMC_MEMORY_BYTES", "4e9")
    _one_line_error(argv, capsys, match)


# --- Ctrl-C: exit 130 with what was finished saved ------------------------------------------------


def _interrupt_at(n):
    """A progress callback that raises KeyboardInterrupt (Ctrl-C) on its n-th call."""
    calls = [0]

    def progress(*_):
        calls[0] += 1
        if calls[0] >= n:
            raise KeyboardInterrupt

    return progress


def test_interrupted_monte_carlo_carries_the_finished_chunks(small):
    from jdsmc.common import LANES

    scn = jdsmc.load_scenario(small)
    with pytest.raises(jdsmc.common.Interrupted) as err:
        jdsmc.monte_carlo(scn.key(), scn, n_seeds=3 * LANES, chunk=LANES, progress=_interrupt_at(2))
    p = err.value.partial
    assert p["seeds_done"] == 2 * LANES and p["seeds_asked"] == 3 * LANES
    full = jdsmc.monte_carlo(scn.key(), scn, n_seeds=2 * LANES, chunk=LANES)  # the same seeds, uninterrupted
    assert p["summary"]["all"]["metrics"]["iae"]["mean"] == pytest.approx(full.summary["all"]["metrics"]["iae"]["mean"], rel=1e-12)


def test_interrupted_compare_carries_the_laws_tuned(small):
    scn = jdsmc.load_scenario(small)
    with pytest.raises(jdsmc.common.Interrupted) as err:
        tuning.compare(scn.key(scn.tuning.seed), scn, ["traditional", "pid"], steps=2, cma=False, progress=_interrupt_at(1))
    assert set(err.value.partial["tuned"]) == {"traditional"}
    assert "1 of 2 laws" in str(err.value)


def test_ctrl_c_in_montecarlo_exits_130_keeps_the_previous_run_and_saves_partial(small, tmp_path, capsys, monkeypatch):
    out = tmp_path / "mc"
    assert main(["montecarlo", "--scenario", small, "--seeds", "8", "--out", str(out)]) == 0
    before = (out / "per_seed.csv").read_text()
    import jdsmc.cli.montecarlo

    monkeypatch.setattr(jdsmc.cli.montecarlo, "progress_bar", lambda label: _interrupt_at(2))
    capsys.readouterr()
    from jdsmc.common import LANES

    assert main(["montecarlo", "--scenario", small, "--seeds", str(3 * LANES), "--chunk", str(LANES), "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert f"after {2 * LANES} of {3 * LANES} seeds" in err and "partial.json" in err and "Traceback" not in err
    assert (out / "per_seed.csv").read_text() == before  # the complete run's files stay
    assert json.loads((out / "partial.json").read_text())["finished"]["seeds_done"] == 2 * LANES
    monkeypatch.undo()
    assert main(["montecarlo", "--scenario", small, "--seeds", "8", "--out", str(out)]) == 0
    assert not (out / "partial.json").exists()  # a complete run removes its interrupted run's partial


@pytest.mark.slow
def test_sigint_exits_130_not_a_crash(small, tmp_path):
    """A real SIGINT while XLA compiles or runs (the compilation cache off: the segfault came in
    the interpreter's teardown under running compile threads)."""
    import os
    import signal
    import time

    env = {**os.environ, "JDSMC_XLA_CACHE": ""}
    # after the imports (a Ctrl-C while Python imports JAX is Python's own KeyboardInterrupt, before jdsmc
    # runs): measured here, so that a loaded machine's slower start does not move the signal into them
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import jdsmc.cli, tuning"], check=True, env=env, timeout=300)
    started = time.perf_counter() - t0
    for delay in (started + 2.0, started + 5.0):
        proc = subprocess.Popen([sys.executable, "-m", "jdsmc.cli", "worst-case", "--scenario", "robust", "--out", str(tmp_path / f"w{delay}")],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode in (0, 130), (proc.returncode, err[-2000:])  # 0: it had finished first
        assert "Traceback" not in err


@pytest.mark.slow
@pytest.mark.parametrize("flags", ["garbage", "--xla_no_such_flag=1"])
def test_garbage_xla_flags_is_one_line_not_a_fatal_log(flags, tmp_path):
    import os

    proc = subprocess.run([sys.executable, "-m", "jdsmc.cli", "simulate", "--scenario", "paper-fig7", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, env={**os.environ, "XLA_FLAGS": flags}, timeout=300)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and "XLA_FLAGS" in err[0] and "unset XLA_FLAGS" in err[0], (proc.returncode, err)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_distributed_peer_that_never_joins_is_one_line(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.run([sys.executable, "-m", "jdsmc.cli", "montecarlo", "--scenario", "robust", "--seeds", "4", "--out", str(tmp_path / "o"),
                           "--distributed", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", "0",
                           "--join-timeout", "3"], capture_output=True, text=True, timeout=120)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and "did not join" in err[0] and "--join-timeout" in err[0], (proc.returncode, err)
    assert not (tmp_path / "o").exists()


def test_a_killed_runs_temporaries_are_removed_by_the_next_run_and_nothing_else(small, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    stale = out / ".checkpoint.npz.ab12_x9z.tmp"  # what atomic_path leaves when SIGKILL lands mid-write
    stale.write_bytes(b"half")
    mine = [out / "notes.tmp", out / ".draft.txt.ab12_x9z.tmp", out / ".data.json.tmp"]  # the user's, other shapes
    for p in mine:
        p.write_text("the user's own")
    assert main(["simulate", "--scenario", small, "--out", str(out)]) == 0
    assert not stale.exists()
    assert all(p.read_text() == "the user's own" for p in mine)


# --- ownership: what jdsmc did not write, or another command owns, it does not overwrite -------------


def test_a_users_file_under_a_jdsmc_name_is_refused_before_any_work(small, tmp_path, capsys):
    out = tmp_path / "U"
    out.mkdir()
    (out / "metrics.json").write_text("mine\n")
    _one_line_error(["simulate", "--scenario", small, "--out", str(out)], capsys, "metrics.json is not written by jdsmc")
    assert (out / "metrics.json").read_text() == "mine\n" and not (out / "manifest.json").exists()
    fresh = tmp_path / "V"
    assert main(["simulate", "--scenario", small, "--out", str(fresh)]) == 0
    assert main(["simulate", "--scenario", small, "--out", str(fresh)]) == 0  # its own files: a rerun replaces them
    with open(fresh / "metrics.json", "a") as f:
        f.write(" ")  # edited by hand since
    _one_line_error(["simulate", "--scenario", small, "--out", str(fresh)], capsys, "metrics.json is changed since jdsmc wrote it")


def test_two_commands_cannot_collide_in_one_out(small, tmp_path, capsys):
    out = tmp_path / "W"
    assert main(["margins", "--scenario", small, "--seeds", "0", "--out", str(out)]) == 0
    before = (out / "margins.png").read_bytes()
    _one_line_error(["envelope", "--scenario", small, "--grid", "2", "--seeds", "2", "--out", str(out)], capsys,
                    "margins.png belongs to the margins run")
    assert (out / "margins.png").read_bytes() == before


def test_a_ctrl_c_inside_a_gc_callback_reaches_the_command_silently(capsys):
    """A SIGINT that lands in JAX's garbage-collection callback is "ignored" by Python with a traceback;
    the CLI's hook delivers it to the main thread instead (where the command saves and exits 130)."""
    import gc
    import signal
    import time

    from jdsmc.cli import _interrupt_in_a_callback

    def cb(phase, info):
        if phase == "start":
            raise KeyboardInterrupt

    old = sys.unraisablehook
    sys.unraisablehook = _interrupt_in_a_callback
    # the hook raises through Python's SIGINT handler (_thread.interrupt_main does nothing where SIGINT
    # is ignored): a process starts with the default one, which an earlier test in this worker may have
    # replaced (two clean-clone runs waited in vain here); the test starts from what the CLI has
    handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    gc.callbacks.append(cb)
    try:
        with pytest.raises(KeyboardInterrupt):
            try:
                gc.collect()
            finally:
                gc.callbacks.remove(cb)
            # the interrupt arrives 0.05 s later, from a timer thread: wait for it in short sleeps
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        sys.unraisablehook = old
        signal.signal(signal.SIGINT, handler)
    assert "Traceback" not in capsys.readouterr().err


def test_ctrl_c_in_the_time_domain_margins_keeps_the_linear_margins(small, tmp_path, capsys, monkeypatch):
    """issue 35: margins on Ctrl-C said 'interrupted after 0 of 4 seeds' and kept nothing although
    its linear margins were done."""
    import tuning.simulated_margins

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(tuning.simulated_margins, "time_domain_margins", interrupted)
    out = tmp_path / "m"
    assert main(["margins", "--scenario", small, "--seeds", "2", "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "during the time-domain margins" in err and "linear margins were done" in err and "partial.json" in err and "Traceback" not in err
    part = json.loads((out / "partial.json").read_text())
    assert part["command"] == "margins" and part["finished"]["linear"]["stable"] is True
    assert part["finished"]["linear"]["gain_db"]["upper"] > 0 and part["finished"]["linear"]["phase_deg"] > 0


def test_ctrl_c_while_judging_says_how_to_resume_and_after_the_files_says_nothing_is_lost(small, tmp_path, capsys, monkeypatch):
    """issue 35: an interrupt after the tuning steps gave no resume line, and one after every file
    was written exited 130 as if the run had failed."""
    import sys

    import tuning.pipeline
    import tuning.readiness  # noqa: F401  (the module; tuning.readiness the attribute is its function)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    out = tmp_path / "t"
    argv = ["tune", "--scenario", small, "--steps", "3", "--no-baselines", "--no-margin", "--out", str(out)]
    monkeypatch.setattr(tuning.pipeline, "heldout_report", interrupted)
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert "while judging the tuned gains" in err and "continue with:" in err and "--resume" in err and not (out / "gains.json").exists()
    monkeypatch.undo()
    monkeypatch.setattr(sys.modules["tuning.readiness"], "pass_lines", interrupted)
    assert main([*argv, "--resume"]) == 130  # resumes at the saved last step, judges, writes; then Ctrl-C in the summary
    err = capsys.readouterr().err
    assert "after the run finished: every file is written" in err and (out / "gains.json").is_file()
    assert json.loads((out / "gains.json").read_text())["tuned"]


@pytest.mark.parametrize("failure", ["ctrl-c", "full-disk"])
def test_a_run_interrupted_in_its_write_phase_leaves_the_previous_runs_files_all_of_them(small, tmp_path, capsys, monkeypatch, failure):
    """issue 35: Ctrl-C (or a full disk) while montecarlo wrote its files left the new per_seed.csv
    and summary.json beside the old run's histogram.png and manifest.json. Now a run's files replace
    the previous run's all together or not at all."""
    import errno

    import jdsmc.output.plots

    out = tmp_path / "mc"
    assert main(["montecarlo", "--scenario", small, "--seeds", "4", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.name != ".jdsmc.lock"}
    assert {"per_seed.csv", "summary.json", "histogram.png", "manifest.json"} <= set(before)

    def fail(*a, **k):  # the last file of the run: the CSV and the JSON are written by then
        if failure == "ctrl-c":
            raise KeyboardInterrupt
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(jdsmc.output.plots, "save", fail)
    capsys.readouterr()
    rc = main(["montecarlo", "--scenario", small, "--seeds", "8", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == (130 if failure == "ctrl-c" else 2), err
    if failure == "ctrl-c":
        assert "interrupted while writing the montecarlo run's files" in err and "none of them replaced" in err
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file() and p.name != ".jdsmc.lock"}
    assert after == before  # every file as the complete run left it, nothing new, no temporary
    monkeypatch.undo()
    assert main(["montecarlo", "--scenario", small, "--seeds", "8", "--out", str(out)]) == 0
    assert (out / "per_seed.csv").read_bytes() != before["per_seed.csv"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/PID/maps to know JAX is being imported")
def test_ctrl_c_while_jax_is_imported_is_one_line_and_exit_130(tmp_path):
    """A Ctrl-C while ``jdsmc`` imports JAX (it used to be a traceback, an ImportError of jaxlib's
    extension, or an interrupt lost in a garbage-collection callback with the command running on):
    held until the imports are done, then exit 130 with one line. The signal is sent at the moment
    jaxlib's extension is mapped into the process, and again later in the import."""
    import os
    import signal
    import time

    for wait_after in (0.0, 0.3):
        proc = subprocess.Popen([sys.executable, "-m", "jdsmc.cli", "simulate", "--out", str(tmp_path / "o")], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env={**os.environ, "JAX_PLATFORMS": "cpu"})
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:
            try:
                maps = open(f"/proc/{proc.pid}/maps").read()
            except OSError:
                break
            if "jaxlib" in maps:
                break
            time.sleep(0.005)
        time.sleep(wait_after)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, err[-2000:]
        assert err.strip().splitlines() == ["jdsmc: interrupted before any part of the run had finished; nothing was kept or changed"], err
    import jdsmc._startup as startup

    assert signal.getsignal(signal.SIGINT) is not None and not startup._held["pending"]  # this process (pytest) keeps its own handler
