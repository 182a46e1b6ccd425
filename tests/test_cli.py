import json
import subprocess
import sys

import pytest
from scenarios import scenario_toml

from jdsmc.cli import main

SMALL = scenario_toml(tables={"disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3}})


@pytest.fixture()
def scenario_file(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return str(p)


def test_simulate_writes_outputs(tmp_path, scenario_file, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--scenario", scenario_file, "--gains", "c1=6,g=0.5", "--out", str(out)]) == 0
    for f in ("trajectory_sine.csv", "trajectory_step.csv", "metrics.json", "response_sine.png", "response_step.png"):
        assert (out / f).stat().st_size > 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["gains"]["c1"] == 6.0 and m["gains"]["g"] == 0.5 and m["gains"]["c2"] == 1.0
    header = (out / "trajectory_sine.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["t", "r", "rd", "d", "alpha", "omega"] and "dhat" in header
    assert "IAE" in capsys.readouterr().out


def test_montecarlo_writes_outputs(tmp_path, scenario_file, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", "--scenario", scenario_file, "--seeds", "10", "--chunk", "4", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["summary"]["sine"]["n"] == 10
    rows = (out / "per_seed.csv").read_text().splitlines()
    assert len(rows) == 1 + 10 * 2
    assert (out / "histogram.png").stat().st_size > 0
    assert "diverged 0/10" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv,match",
    [
        (["simulate", "--scenario", "robuts", "--out", "x"], "did you mean 'robust'"),
        (["simulate", "--gains", "q=300", "--out", "x"], "qT = 1.5 must be < 1"),
        (["simulate", "--gains", "c3=1", "--out", "x"], "unknown gain 'c3'"),
        (["simulate", "--gains", "c1=abc", "--out", "x"], "not a number"),
        (["simulate", "--gains", "g=2", "--out", "x"], r"gain g = 2.0: must be in \[0, 2\)"),
        (["montecarlo", "--seeds", "0", "--out", "x"], "--seeds: 0 must be >= 1"),
        (["montecarlo", "--seeds", "-3", "--out", "x"], "must be >= 1"),
        (["simulate", "--out", "x", "--frobnicate"], "unrecognized arguments"),
        (["simulate"], "required: --out"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("jdsmc: error:")
    import re

    assert re.search(match, err), err


def test_console_script_no_traceback(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "jdsmc.cli", "simulate", "--scenario", "nope", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
