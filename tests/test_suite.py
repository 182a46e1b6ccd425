"""`jdsmc bench --suite gpu` runs unchanged on a CPU at a small size (it never needs a GPU); `--suite compile` reports a tiny tune's budget."""

import json
import os
import sys
from pathlib import Path

from scenarios import tuning_toml

from jdsmc.cli import main


def test_gpu_suite_runs_small_on_cpu_and_names_the_device(tmp_path, capsys):
    out = tmp_path / "suite.json"
    assert main(["bench", "--suite", "gpu", "--small", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["platform"] in ("cpu", "gpu", "cuda", "rocm", "tpu") and res["device_kind"]
    assert [r["what"] for r in res["rows"]] == ["monte_carlo"] * 2 + ["gradient (fwd)"] * 2 + ["tune"]
    assert all(r["s"] > 0 for r in res["rows"])
    assert "jdsmc benchmark suite on" in capsys.readouterr().out


def test_unknown_suite_is_one_clear_error(capsys):
    assert main(["bench", "--suite", "tpu-pod"]) == 2
    assert "the suite is 'gpu'" in capsys.readouterr().err


def test_compile_suite_reports_a_tiny_tunes_budget(tmp_path, capsys, monkeypatch):
    """`jdsmc bench --suite compile` (benchmarks/compile_budget.py) on a tiny scenario: the tune runs,
    and the report's numbers add up (its programs named, the largest first, the share their sum);
    `--fast` in a process whose JAX has started already is reported as what ran, the defaults."""
    monkeypatch.setenv("JDSMC_XLA_CACHE", os.environ.get("JDSMC_XLA_CACHE", ""))  # the script points it at a fresh folder: put back after
    monkeypatch.delenv("JDSMC_XLA", raising=False)  # and --fast sets this one
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(tuning_toml(steps=2, train_seeds=2, heldout_seeds=2, restarts=1, restart_pool=0, validation_seeds=2))
    out = tmp_path / "budget.json"
    assert main(["bench", "--suite", "compile", "--scenario", str(scenario), "--fast", "--json", str(out)]) == 0
    b = json.loads(out.read_text())
    assert b["rc"] == 0 and b["xla"] == "default" and b["argv"][:2] == ["--scenario", str(scenario)]
    sizes = [p["s"] for p in b["largest"]]
    assert sizes == sorted(sizes, reverse=True) and all(p["name"] for p in b["largest"])
    assert 0 < b["compile_s"] and b["compile_share"] == b["compile_s"] / b["wall_s"]
    # the wall time spent compiling: the summed compile where nothing compiles at once, less where two threads do
    assert 0 < b["compile_wall_s"] <= b["compile_s"] * (1 + 1e-9) and b["compile_wall_share"] == b["compile_wall_s"] / b["wall_s"]
    assert b["programs"] >= len(b["largest"]) and b["programs_over_0_5_s"] >= sum(s > 0.5 for s in sizes)
    if b["programs_over_0_5_s"] < len(sizes):  # all of them among the ten largest
        assert b["programs_over_0_5_s"] == sum(s > 0.5 for s in sizes)
    assert "XLA compiling during" in capsys.readouterr().out


def test_the_compile_budget_counts_the_wall_time_of_overlapping_compiles_once():
    """Two programs compiled at once on two threads are wall time once (the union of the intervals)."""
    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    try:
        from compile_budget import covered
    finally:
        sys.path.pop(0)
    assert covered([]) == 0.0
    assert covered([(0.0, 1.0), (2.0, 3.0)]) == 2.0  # one after another: the sum
    assert covered([(0.0, 2.0), (1.0, 3.0), (2.5, 2.75)]) == 3.0  # overlapping and nested: the union
    assert covered([(5.0, 6.0), (0.0, 4.0), (1.0, 2.0)]) == 5.0  # in any order
