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
        (["simulate", "--gains", "c1=5,c1=6", "--out", "x"], "c1 is given twice"),
        (["simulate", "--gains", " , ", "--out", "x"], "--params is empty"),
        (["simulate", "--width", "inf", "--switching", "tanh", "--out", "x"], "--width inf: must be finite and > 0"),
        (["simulate", "--law", "improvd", "--out", "x"], "did you mean 'improved'"),
        (["simulate", "--law", "traditional", "--gains", "g=0.5", "--out", "x"], "g is fixed at 0"),
        (["simulate", "--out", str(__file__)], "is an existing file"),
        (["montecarlo", "--seeds", str(2**40), "--out", "x"], "must be < 4294967297"),
        (["bench", "--batch", "-1"], "--batch: -1 must be >= 1"),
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


@pytest.mark.parametrize(
    "prefix,match",
    [
        ("div_limit = 2.0\n", r"div_limit = 2.0 deg: must be > \|x0\[0\]\| = 3.0"),
        ("", r"horizon = 0.3021 s is not a whole number of samples"),
    ],
)
def test_scenario_values_a_user_would_not_mean(tmp_path, prefix, match, capsys):
    text = SMALL.replace("horizon = 0.5", "horizon = 0.3021") if not prefix else prefix + SMALL
    p = tmp_path / "s.toml"
    p.write_text(text)
    assert main(["simulate", "--scenario", str(p), "--out", str(tmp_path / "o")]) == 2
    import re

    assert re.search(match, capsys.readouterr().err), match


def test_every_file_a_commands_module_writes_into_out_is_declared():
    """issue 50: tune --schedule-knots wrote schedule.png, which the command's list of outputs lacked, so the
    ownership check let it overwrite a user's file of that name. Every `out / "name"` (or f-string) of a command's
    module must match the command's declared OUTPUTS or CHECKPOINTS (read by ast)."""
    import ast
    import fnmatch
    from pathlib import Path

    from jdsmc.cli.outputs import CHECKPOINTS, OUTPUTS

    cli = Path(__file__).resolve().parents[1] / "jdsmc" / "cli"
    module_command = {"tune_alpha": "tune", "tune_envelope": "tune", "worst_case": "worst-case"}
    seen = 0
    for path in sorted(cli.glob("*.py")):
        command = module_command.get(path.stem, path.stem)
        if command not in OUTPUTS:
            continue
        declared = (*OUTPUTS[command], *CHECKPOINTS.get(command, ()))
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div) and isinstance(node.left, ast.Name) and node.left.id == "out"):
                continue
            right = node.right
            if isinstance(right, ast.Constant) and isinstance(right.value, str):
                name = right.value
            elif isinstance(right, ast.JoinedStr):
                name = "".join(v.value if isinstance(v, ast.Constant) else "*" for v in right.values)
            else:
                continue
            seen += 1
            assert any(fnmatch.fnmatchcase(name, pat) or fnmatch.fnmatchcase(pat, name) for pat in declared), \
                f"{path.name}:{node.lineno}: {command} writes {name!r}, not in OUTPUTS[{command!r}]"
    assert seen > 20  # the check reads the modules' writes at all


def test_a_users_file_under_a_checkpoints_name_is_not_replaced(tmp_path, capsys):
    """issue 50: a user's checkpoint.npz (or checkpoint.partial.npz) in --out was replaced or deleted by a tune."""
    import numpy as np

    out = tmp_path / "run"
    out.mkdir()
    np.savez(out / "checkpoint.npz", mine=np.arange(3))
    p = tmp_path / "s.toml"
    p.write_text(scenario_toml())
    assert main(["tune", "--scenario", str(p), "--out", str(out), "--steps", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "checkpoint.npz is not a jdsmc checkpoint" in err[0], err
    assert sorted(np.load(out / "checkpoint.npz")) == ["mine"]
