"""examples/: a user's own law, through the public API only, at a small size."""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # subprocesses / several processes / whole notebooks or examples: not in the fast lane


def test_custom_law_example_runs_end_to_end(capsys):
    path = Path(__file__).resolve().parents[1] / "examples" / "custom_law.py"
    spec = importlib.util.spec_from_file_location("custom_law", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    result = mod.main(small=True)
    assert set(result["rows"]) == {"paper", "sat_pd", "pid"}
    assert result["rows"]["sat_pd"]["params"].keys() == {"Kp", "Kd", "umax"}
    assert result["verdict"]["best"] in ("sat_pd", "pid")
    out = capsys.readouterr().out
    assert "simulate:" in out and "monte carlo:" in out and "tuned:" in out
