"""Fuzzing the one validation layer: every generated input ends in exit 0 or 2 (one line), or a
:class:`ConfigError` from a constructor, never a traceback.

* 500 scenario files per run: mutations of the built-in scenarios' text (deleted, duplicated and
  swapped lines, values replaced by hostile ones, bytes that are not UTF-8, truncation) and
  documents generated key by key;
* 500 command lines per run: the eight subcommands with flags drawn from their real option set (and
  near misses), values from a hostile pool (huge, negative, non-finite, empty, non-numeric,
  non-ASCII; paths that are files, missing or not writable).

Both go through ``--dry-run``, which makes every check a run makes before its work (scenario,
options, ``--out``, memory, disk) and then stops, so 1000 inputs fit the suite's time budget. That
an accepted input then also *runs* cleanly is checked end to end on a smaller sample
(``test_reliability.test_cli_on_random_scenarios_gives_results_or_one_clear_error``) and here on
the accepted command lines of a few fixed seeds.
"""

from __future__ import annotations

import os
from importlib import resources

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from profiles import examples

from jdsmc import ConfigError
from jdsmc.cli import main

FUZZ = settings(max_examples=examples(500), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
BUILTINS = {
    f.name: f.read_text(encoding="utf-8")
    for f in resources.files("jdsmc").joinpath("scenarios").iterdir()
    if f.name.endswith(".toml")
}


@pytest.fixture(scope="module")
def outcomes():
    """Exit codes seen by this module's fuzz tests: a suite whose inputs all fail (or all pass)
    the checks would test one side only, so both must occur."""
    seen: dict[str, set] = {}
    yield seen
    for test, codes in seen.items():
        assert not codes or codes == {0, 2}, f"{test}: only exit codes {codes} were generated"


def _one_clean_outcome(argv, capsys) -> int:
    try:
        rc = main(argv)
    except SystemExit as err:  # argparse's --help/--version would exit 0; anything else is a bug
        rc = err.code
    except Exception as err:  # noqa: BLE001 -- exactly what must never happen
        pytest.fail(f"traceback-worthy {type(err).__name__}: {err}\nargv: {argv}")
    captured = capsys.readouterr()
    assert rc in (0, 2), (rc, argv, captured.err)
    if rc == 2:
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("jdsmc: error:"), (argv, captured.err)
    else:
        assert "dry run, all checks passed" in captured.out, (argv, captured.out)
    return rc


# --- scenario files -------------------------------------------------------------------------------

HOSTILE_VALUES = [
    "nan", "inf", "-inf", "-1", "0", "0.0", "1e308", "-1e308", "1e-320", "2147483648", "9223372036854775808",
    "18446744073709551616", '"5"', '""', "true", "[]", "[1, 2, 3]", "[[1]]", "{}", "1e6", "3.0", "0.0025",
    '"sign"', '"tanh"', '"nope"', "[-3.0]", "[nan, 0.0]", "4294967296", "-4294967296",
]
lines_of = st.sampled_from(sorted(BUILTINS)).map(lambda n: BUILTINS[n].splitlines())


@st.composite
def mutated_scenarios(draw) -> bytes:
    lines = list(draw(lines_of))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["value", "value", "value", "delete", "duplicate", "swap", "junk", "retable"]))
        i = draw(st.integers(0, len(lines) - 1))
        if op == "value" and "=" in lines[i]:
            k = lines[i].split("=", 1)[0]
            lines[i] = f"{k}= {draw(st.sampled_from(HOSTILE_VALUES))}"
        elif op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "junk":
            lines.insert(i, draw(st.text(max_size=12)))
        elif op == "retable":
            lines.insert(i, draw(st.sampled_from(["[gains]", "[tuning]", "[[command]]", "[plant]", "[actuator]", "[nope]", "[controller]"])))
        if not lines:
            lines = ["x = 1"]
    text = ("\n".join(lines) + "\n").encode("utf-8")
    tail = draw(st.sampled_from(["none", "none", "none", "truncate", "bytes"]))
    if tail == "truncate":
        text = text[: draw(st.integers(0, len(text)))]
    elif tail == "bytes":
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(st.binary(min_size=1, max_size=4)) + text[at:]
    return text


@FUZZ
@given(text=mutated_scenarios())
def test_fuzzed_scenario_files_end_in_a_result_or_one_line(text, tmp_path, capsys, outcomes):
    p = tmp_path / "fuzz.toml"
    p.write_bytes(text)
    cmd = "tune" if b"[tuning]" in text else "simulate"
    rc = _one_clean_outcome([cmd, "--scenario", str(p), "--out", str(tmp_path / "o"), "--dry-run"], capsys)
    outcomes.setdefault("scenario files", set()).add(rc)


# --- command lines --------------------------------------------------------------------------------

FLAGS = {
    "simulate": ["--law", "--params", "--gains", "--from", "--switching", "--width", "--observer-input", "--seed"],
    "montecarlo": ["--law", "--params", "--switching", "--width", "--observer-input", "--seeds", "--chunk"],
    "tune": ["--law", "--params", "--switching", "--width", "--steps", "--seeds", "--heldout-seeds", "--restarts", "--init", "--resume",
             "--no-baselines", "--no-margin"],
    "worst-case": ["--law", "--params", "--from", "--seeds", "--starts", "--steps", "--grid"],
    "pareto": ["--law", "--params", "--weights", "--steps", "--no-cma"],
    "envelope": ["--law", "--params", "--from", "--h", "--mach", "--grid", "--seeds", "--fixed-model"],
    "glide": ["--law", "--params", "--from", "--seeds"],
    "reproduce": ["--seeds", "--no-svg"],
    "compare": ["--laws", "--steps", "--no-cma"],
}
SWITCHES = {"--resume", "--no-baselines", "--no-margin", "--no-svg", "--no-cma", "--fixed-model"}
NEAR_MISSES = ["--seed", "--seedz", "--gain", "--Law", "-x", "--", "--out=", "--width=1", "--steps=0"]
VALUES = st.one_of(
    st.sampled_from([
        "0", "1", "-1", "2", "7", "64", "2.5", "1e3", "nan", "inf", "-inf", "", " ", "abc", "9" * 25, str(2**32), str(2**63),
        str(2**64 + 1), "improved", "traditional", "improvd", "paper", "pid", "power_rate", "super_twisting", "improved,pid", "pid,pid",
        "Kp=3,Kd=1", "k1=2,k2=1", "p=0.7", "p=1.5", "Ki=-1", "sign", "tanh", "sat", "frac", "commanded", "applied",
        "c1=6", "c1=6,g=0.5", "c1=5,c1=6", " , ", "g=2", "q=300", "c3=1", "c1=abc", "c1=nan", "eps=-1", "c2=0,g=0",
        "é", "\u202e", "c1=1e400", "0.1,10", "0,1", "1,1", "-2", "gains.json", "30,45", "45,30", "30,95", "5,8",
    ]),
    st.text(max_size=6),
    st.integers(-(2**70), 2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


@st.composite
def argument_lists(draw, out_dir: str, file_path: str) -> list[str]:
    cmd = draw(st.sampled_from(sorted(FLAGS)))
    argv = [cmd]
    scenario = draw(st.sampled_from(["robust", "paper-fig1", "paper-fig7", "envelope", "glide", "robuts", "", "missing.toml", file_path, out_dir]))
    if draw(st.booleans()) and cmd not in ("reproduce",):
        argv += ["--scenario", scenario]
    for _ in range(draw(st.integers(0, 4))):
        flag = draw(st.sampled_from(FLAGS[cmd] + NEAR_MISSES[: draw(st.integers(0, len(NEAR_MISSES)))]))
        argv.append(flag)
        needs_value = flag not in SWITCHES and "=" not in flag and flag != "--"
        if needs_value and draw(st.integers(0, 9)):  # sometimes a flag without its value
            argv.append(draw(VALUES))
    out = draw(st.sampled_from([out_dir, file_path, "/proc/jdsmc-fuzz", os.path.join(out_dir, "new", "deeper"), ""]))
    if draw(st.integers(0, 9)) or cmd == "tune":
        argv += ["--out", out]
    return argv + ["--dry-run"]


@FUZZ
@given(data=st.data())
def test_fuzzed_command_lines_end_in_a_result_or_one_line(data, tmp_path, capsys, outcomes):
    f = tmp_path / "a_file.txt"
    f.write_text("not a directory\n")
    argv = data.draw(argument_lists(str(tmp_path / "out"), str(f)))
    outcomes.setdefault("command lines", set()).add(_one_clean_outcome(argv, capsys))


def test_accepted_command_lines_also_run(tmp_path, capsys):
    """The dry run's promise: what it accepts, the run accepts. A few small accepted lines, run."""
    out = str(tmp_path / "o")
    for argv in (
        ["simulate", "--scenario", "paper-fig1", "--gains", "c1=6,g=0.5", "--switching", "tanh", "--width", "0.02", "--out", out],
        ["montecarlo", "--scenario", "paper-fig7", "--seeds", "3", "--chunk", "2", "--law", "traditional", "--out", out],
    ):
        assert main([*argv, "--dry-run"]) == 0
        assert main(argv) == 0, capsys.readouterr().err
    capsys.readouterr()


# --- public constructors ----------------------------------------------------------------------------

ANY = st.one_of(
    st.none(), st.booleans(), st.text(max_size=3), st.integers(-10, 10), st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.floats(-5, 5), max_size=3), st.just(np.array([1.0, 2.0])), st.just(np.float32(0.5)), st.just(np.int64(3)),
    st.just(np.array(True)), st.just(object()), st.just(np.complex64(1.0)), st.just(1j),
)


def _constructors() -> dict:
    import jdsmc

    P = dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.5)
    dp = jdsmc.discretize(jdsmc.PitchPlant(), 0.005)

    def sim(**kw):
        return jdsmc.simulate(dp, jdsmc.PAPER_IMPROVED, **{"r": np.zeros(8), "rd": np.zeros(8), "x0": [0.0, 0.0], **kw})

    return {
        "Gains.c1": lambda v: jdsmc.Gains(**{**P, "c1": v}),
        "Gains.g": lambda v: jdsmc.Gains(**{**P, "g": v}),
        "PitchPlant.cma": lambda v: jdsmc.PitchPlant(cma=v),
        "PitchPlant.V": lambda v: jdsmc.PitchPlant(V=v),
        "LinearPlant.A": lambda v: jdsmc.LinearPlant(A=v, B=[0.0, 1.0]),
        "Disturbance.white_sigma": lambda v: jdsmc.Disturbance(white_sigma=v),
        "Disturbance.gm_tau": lambda v: jdsmc.Disturbance(gm_sigma=1.0, gm_tau=v),
        "Actuator.limit": lambda v: jdsmc.Actuator(limit=v),
        "Actuator.rate_limit": lambda v: jdsmc.Actuator(rate_limit=v),
        "Uncertainty.cmd": lambda v: jdsmc.Uncertainty(cmd=v),
        "Uncertainty.lag_tau": lambda v: jdsmc.Uncertainty(lag_tau=v),
        "discretize.T": lambda v: jdsmc.discretize(jdsmc.PitchPlant(), v),
        "sine.N": lambda v: jdsmc.sine(v, 0.005),
        "step.T": lambda v: jdsmc.step_command(30, v),
        "simulate.div_limit": lambda v: sim(div_limit=v),
        "simulate.x0": lambda v: sim(x0=v),
        "simulate.r": lambda v: sim(r=v),
        "law.params.eps": lambda v: jdsmc.laws.get("improved").params(eps=v),
        "law.width": lambda v: jdsmc.laws.get("improved").replace(width=v),
        "DiscretePlant.G": lambda v: jdsmc.DiscretePlant(v, [0.0, 1.0], 0.005),
    }


@settings(max_examples=examples(300), deadline=None)
@given(which=st.sampled_from(sorted(_constructors())), value=ANY)
def test_fuzzed_constructors_return_or_raise_config_error(which, value):
    try:
        _constructors()[which](value)
    except ConfigError as err:
        assert str(err) and "\n" not in str(err)
    except Exception as err:  # noqa: BLE001
        pytest.fail(f"{which} = {value!r}: {type(err).__name__}: {err}")
