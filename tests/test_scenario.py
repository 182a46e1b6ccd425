import tomllib

import pytest
from scenarios import scenario_toml

from jdsmc import ConfigError
from jdsmc.config import builtin_scenarios, load_scenario, parse_scenario

BASE = scenario_toml(horizon=1.0, commands=("sine",))


def parse(extra: str = "", base: str = BASE):
    return parse_scenario(tomllib.loads(base + extra))


def test_builtins_load():
    names = builtin_scenarios()
    missiles = ["missile", "missile-alpha", "missile-envelope", "missile-envelope-alpha", "missile-flight", "missile-linear"]
    assert names == ["envelope", "glide", *missiles] + [f"paper-fig{i}" for i in range(1, 8)] + ["robust", "robust-actuator", "winged-cone",
                                                                                                 "winged-cone-linear"]
    for n in names:
        s = load_scenario(n)
        if n in missiles:  # the missile's short period is fast: 3 s (30 s coasting), from its trim
            assert s.N == (6000 if n == "missile-flight" else 600) and s.x0 == (0.0, 0.0)
            assert s.command_labels == ("step5", "step10", "step15", "sine10") and float(s.uncertainty.half_width("cn")) == 0.2
            continue
        assert s.N == 2000 and s.x0 == (-3.0, 0.0)
    r = load_scenario("robust")
    assert r.command_labels == ("sine", "step")
    assert r.has_uncertainty and float(r.uncertainty.cma) == 0.3 and float(r.actuator.limit) == 20.0
    assert float(r.disturbance.white_sigma) == 0.1 and float(r.disturbance.slow_bias) == 0.5
    w = load_scenario("winged-cone")
    assert w.command_labels == ("sine", "step", "pullup") and w.plant.truth == "nonlinear"
    assert load_scenario("winged-cone-linear").plant.truth == "linear" and float(w.uncertainty.iyy) == 0.1
    f4 = load_scenario("paper-fig4")
    assert f4.sweep == ("g", (0.0, 0.3, 0.6, 0.95))
    assert float(load_scenario("paper-fig7").params.g) == 0.95


def test_file_scenario(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(BASE + '[plant]\nkind = "linear"\nA = [[0.0, 1.0], [0.0, -25.0]]\nB = [0.0, 133.0]\n')
    s = load_scenario(p)
    assert s.name == "mine" and s.N == 200
    assert s.model().G.shape == (2, 2)


@pytest.mark.parametrize(
    "extra,match",
    [
        ("horizn = 2.0\n", r"unknown key 'horizn' \(did you mean 'horizon'\?\)"),
        ("[disturbance.white]\nsigm = 1.0\n", r"unknown key 'disturbance.white.sigm' \(did you mean 'sigma'\?\)"),
        ("[disturbance.white]\nsigma = -1.0\n", r"disturbance.white.sigma = -1.0: must be >= 0 deg"),
        ("[disturbance.white]\nsigma = 'big'\n", r"disturbance.white.sigma = 'big': must be a number"),
        ("[uncertainty]\ncma = 1.5\n", r"uncertainty.cma = 1.5: must be in \[0, 1\)"),
        ("[actuator]\nlimit = 0.0\n", r"actuator.limit = 0.0: must be > 0 deg"),
        ("switching = 'sgn'\n", r"switching = 'sgn': must be one of .*\(did you mean 'sign'\?\)"),
        ("[montecarlo]\nseeds = 0\n", r"montecarlo.seeds = 0: must be >= 1"),
        ("[montecarlo]\nseeds = 2.5\n", r"montecarlo.seeds = 2.5: must be an integer"),
        ("[sweep]\ngain = 'q'\nvalues = [1.0, 300.0]\n", r"sweep.values: gain q = 300.0 .* qT = 1.5 must be < 1"),
        ("[tuning]\nwidth_start = 0.01\nwidth_final = 0.1\n", "width_final = 0.1: must be <= tuning.width_start"),
        ("[plant]\nkind = 'linear'\nA = [[0.0, 1.0], [0.0, -25.0]]\n", "needs plant.A"),
        ("[plant]\nA = [[0.0, 1.0], [0.0, -25.0]]\n", "plant.A is only for kind = 'linear'"),
        ("x0 = [1.0]\n", r"x0 = \[1.0\]: must be a list \[alpha0 deg, omega0 deg/s\]"),
    ],
)
def test_validation_messages(extra, match):
    # keys before the first table header must come first in TOML
    text = (extra + BASE) if not extra.startswith("[") else BASE + extra
    with pytest.raises(ConfigError, match=match):
        parse_scenario(tomllib.loads(text))


def test_infeasible_gains():
    with pytest.raises(ConfigError, match=r"\[gains\]: gain q = 250.0 .*qT = 1.25 must be < 1"):
        parse(base=BASE.replace("q = 2.0", "q = 250.0"))
    with pytest.raises(ConfigError, match=r"gains.g = 2.5: must be in \[0, 2\)"):
        parse(base=BASE.replace("g = 0.95", "g = 2.5"))
    with pytest.raises(ConfigError, match=r"\[gains\] is missing eps"):
        parse(base=BASE.replace("eps = 1.0\n", ""))


def test_steady_start_and_horizon():
    with pytest.raises(ConfigError, match="steady_start = 0.5 s: must be < horizon = 0.2 s"):
        parse(base=BASE.replace("horizon = 1.0", "horizon = 0.2"))


def test_unknown_and_bad_files(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown scenario 'robutst' \(did you mean 'robust'\?\)"):
        load_scenario("robutst")
    with pytest.raises(ConfigError, match="not found"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("T = = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)


def test_docs_scenarios_md_is_up_to_date():
    from pathlib import Path

    from jdsmc.config import schema_markdown

    doc = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"
    assert doc.read_text() == schema_markdown(), "regenerate: python -c 'from jdsmc.config import schema_markdown; ...'"


def test_a_files_schedule_knots_has_the_flags_limit():
    """issue 50: --schedule-knots refused > 64, the file's key had no bound (16 TB out of memory after the first phase)."""
    import pytest

    from jdsmc import ConfigError
    from jdsmc.config import parse_scenario

    G = dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)
    with pytest.raises(ConfigError, match=r"tuning.schedule_knots = 65: must be in \[1, 64\]"):
        parse_scenario({"name": "x", "gains": G, "tuning": {"schedule_knots": 65}})
    assert parse_scenario({"name": "x", "gains": G, "tuning": {"schedule_knots": 64}}).tuning.schedule_knots == 64


def test_refine_restarts_without_a_design_phase_is_refused():
    """issue 50: refine_restarts without design_fraction was accepted and did nothing."""
    import pytest

    from jdsmc import ConfigError
    from jdsmc.config import parse_scenario

    G = dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)
    with pytest.raises(ConfigError, match=r"tuning.refine_restarts = 2: .*with design_fraction = 0 every step is on the truth"):
        parse_scenario({"name": "x", "gains": G, "tuning": {"refine_restarts": 2, "restarts": 4}})
    assert parse_scenario({"name": "x", "gains": G, "tuning": {"refine_restarts": 2, "restarts": 4, "design_fraction": 0.5}}).tuning.refine_restarts == 2
