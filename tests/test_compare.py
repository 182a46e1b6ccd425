"""``tuning.compare`` / ``jdsmc compare`` at a small size: every law tuned alike, one held-out bank."""

import json

import pytest
from scenarios import PAPER, scenario_toml

from jdsmc.cli import main

pytestmark = pytest.mark.slow  # subprocesses / several processes / whole notebooks or examples: not in the fast lane

SMALL = scenario_toml(
    name="small-compare",
    horizon=0.3,
    commands=("sine",),
    tables={
        "disturbance.white": {"sigma": 0.1},
        "uncertainty": {"cma": 0.3},
        "tuning": {"steps": 3, "train_seeds": 2, "heldout_seeds": 4, "heldout_start": 100, "restarts": 2, "restart_pool": 4, "validation_seeds": 2},
    },
    gains=PAPER,
)


def test_compare_tunes_each_law_and_judges_all_on_the_same_heldout_seeds(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(SMALL)
    out = tmp_path / "cmp"
    assert main(["compare", "--scenario", str(p), "--laws", "improved,pid", "--no-cma", "--out", str(out)]) == 0
    res = json.loads((out / "comparison.json").read_text())
    assert set(res["rows"]) == {"paper", "improved", "pid"}
    assert res["banks"]["heldout"] == [100, 103] and res["steps"] == 3
    costs = {n: r["heldout_cost"] for n, r in res["rows"].items()}
    v = res["verdict"]
    assert v["best"] in ("improved", "pid") and v["best_cost"] == min(costs["improved"], costs["pid"])
    assert v["ranking"][0] == v["best"] and sorted(v["ranking"]) == ["improved", "pid"]
    assert res["rows"]["pid"]["params"].keys() == {"Kp", "Ki", "Kd"}
    for f in ("comparison.md", "comparison.png", "manifest.json"):
        assert (out / f).stat().st_size > 0
    md = (out / "comparison.md").read_text()
    assert f"**{v['best']}**" in md
    printed = capsys.readouterr().out
    assert "improved" in printed and "pid" in printed and "tuned in 3 steps" in printed


def test_compare_refuses_bad_laws_in_one_line(capsys):
    assert main(["compare", "--laws", "improvd", "--dry-run"]) == 2
    assert "did you mean 'improved'" in capsys.readouterr().err
    assert main(["compare", "--laws", "pid,pid", "--dry-run"]) == 2
    assert "given twice" in capsys.readouterr().err
    assert main(["compare", "--dry-run", "--out", "/tmp/jdsmc-compare-dry"]) == 0
