import json

import pytest

from jdsmc.analysis import claims_markdown, surface_roots
from jdsmc.analysis._reproduce import trend_holds
from jdsmc.cli import main


@pytest.mark.slow
def test_reproduce_end_to_end_small(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--seeds", "2"]) == 0
    for fig in range(1, 8):
        for cmd in ("sine", "step"):
            for ext in ("png", "svg"):
                assert (out / f"fig{fig}_{cmd}.{ext}").stat().st_size > 0
    rows = json.loads((out / "claims.json").read_text())
    ids = {r["id"] for r in rows}
    # one row per claim of §5 and §6, per command (and per condition for improved vs traditional)
    for stem in ("c1-speed-t_reach", "c1-speed-t_settle", "q-speed-t_reach", "q-speed-t_settle", "c2-steady-error",
                 "g-tracking", "g-s-converges", "eps-robustness", "eps-chattering"):
        assert {f"{stem}-sine", f"{stem}-step"} <= ids
    for aspect in ("accuracy", "robustness", "convergence", "chattering", "chattering-s"):
        for cond in ("paper", "slow", "robust"):
            assert f"improved-vs-traditional-{aspect}-{cond}-sine" in ids
    for r in rows:
        assert isinstance(r["holds"], bool)
        assert (r["why_not"] == "") == r["holds"]  # an explanation exactly where a claim fails
        assert all(v is None or isinstance(v, float) for v in r["values"].values())
    md = (out / "claims.md").read_text()
    assert md.count("\n| ") == len(rows) + 2  # header, separator, one line per row
    assert "hold" in capsys.readouterr().out


def test_verdicts_follow_the_metrics():
    assert trend_holds([3.0, 2.0, 1.0], decreasing=True)
    assert not trend_holds([3.0, 2.0, 2.5], decreasing=True)
    assert trend_holds([3.0, 2.0, 2.01], decreasing=True)  # below 1 % of the largest value: flat
    assert not trend_holds([1.0, 1.0, 1.0], decreasing=True)  # no net change
    assert trend_holds([0.1, 1.0, 30.0], decreasing=False)
    rows = [{"claim": "c", "figure": 1, "disturbance": "none", "command": "sine", "metric": "m",
             "values": {"a": 1.0}, "holds": False, "why_not": "because"}]
    assert "**no**" in claims_markdown(rows) and "0 of 1 rows hold" in claims_markdown(rows)


def test_surface_roots():
    r = sorted(surface_roots(5.0, 1.0).real)
    assert abs(r[1] - (-5 + 21**0.5) / 2) < 1e-12
