"""gains.json finds its scenario again: a scenario loaded from a file is recorded by path and content
hash, `jdsmc export --from` exports on that file (not on a built-in of the same name), and says when
the file moved or changed."""

import json

import jdsmc
from jdsmc.cli import main
from jdsmc.config import gains_header

TOML = """name = "robust"
horizon = 0.5
steady_start = 0.25
[plant]
kind = "linear"
A = [[0.0, 1.0], [0.0, -25.0]]
B = [0.0, 133.0]
[[command]]
kind = "step"
amplitude = 1.0
[gains]
c1 = 5.0
c2 = 1.0
q = 2.0
eps = 1.0
g = 0.95
"""


def _gains(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(TOML)
    scn = jdsmc.load_scenario(f)
    assert scn.file == str(f.resolve()) and len(scn.file_sha256) == 64
    assert jdsmc.load_scenario("robust").file is None and "scenario_file" not in gains_header(jdsmc.load_scenario("robust"), scn.law, scn.params)
    g = tmp_path / "gains.json"
    g.write_text(json.dumps(gains_header(scn, scn.law, scn.params)))
    return f, g


def test_export_from_gains_uses_the_scenario_file_not_the_builtin_of_its_name(tmp_path, capsys):
    f, g = _gains(tmp_path)
    assert main(["export", "--from", str(g), "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "on robust's design model" in out and "changed since" not in out
    rows = (tmp_path / "c" / "golden.csv").read_text().splitlines()
    assert len(rows) == 1 + 100  # the file's 0.5 s horizon, not the built-in robust's 10 s
    f.write_text(TOML.replace("amplitude = 1.0", "amplitude = 2.0"))
    assert main(["export", "--from", str(g), "--out", str(tmp_path / "c2")]) == 0
    out = capsys.readouterr().out
    assert f"note: the scenario file {f.resolve()} changed since these gains were tuned on it" in out


def test_export_from_gains_whose_scenario_file_is_gone_is_one_clear_error(tmp_path, capsys):
    f, g = _gains(tmp_path)
    f.unlink()
    assert main(["export", "--from", str(g), "--out", str(tmp_path / "c")]) == 2
    assert "which is not there any more; pass --scenario FILE" in capsys.readouterr().err
