"""`jdsmc bench --suite gpu` runs unchanged on a CPU at a small size (it never needs a GPU)."""

import json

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
