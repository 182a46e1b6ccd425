"""Fuzzing the input classes a shared file or a script hands jdsmc: command labels, commands against
the sampling time, gains files (with schedules and controller options), manifests in ``--out``, and
the Python API's argument types. Every example ends in a result or one clear error (exit 2 with
one line; a ConfigError from the API), nothing is written outside ``--out``, and nothing jdsmc did
not write is deleted. A new command or input inherits these checks by being added to a strategy."""

import json
import math
from pathlib import Path

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from profiles import examples
from scenarios import PAPER, scenario_toml

import jdsmc
from jdsmc.cli import main
from jdsmc.common import ConfigError


def fuzz(n: int):
    return settings(max_examples=examples(n), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.integers(-5, 400), st.just(0.0))
junk = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=6), st.lists(numbers, max_size=3),
                 st.dictionaries(st.text(max_size=3), numbers, max_size=2))
labels = st.one_of(st.text(max_size=12), st.sampled_from(["/../../../escaped", "a b/c", "..", ".", "ok-1", "x" * 70, "sine", "-x"]))


def _tree(root: Path, skip: Path) -> dict:
    """Every file under ``root`` outside ``skip``, with its content."""
    return {p: p.read_bytes() for p in root.rglob("*") if p.is_file() and skip not in p.parents}


def _one_clear_outcome(rc: int, capsys) -> str:
    err = capsys.readouterr().err.strip()
    event(f"exit {rc}")  # --hypothesis-show-statistics: how often each outcome was drawn
    assert rc in (0, 2), (rc, err)
    if rc == 2:
        assert len(err.splitlines()) == 1 and err.startswith("jdsmc: error:"), err
    return err


@fuzz(30)
@given(kind=st.sampled_from(["sine", "step", "ramp"]), label=st.one_of(st.none(), labels), T=st.sampled_from([0.001, 0.005, 0.05, 1.0]),
       freq=st.one_of(st.none(), st.floats(-1, 200)), t_step=st.one_of(st.none(), st.floats(-1, 60)),
       omega_n=st.one_of(st.none(), st.floats(0, 1e6)), prefilter=st.one_of(st.none(), st.booleans()))
def test_commands_and_labels_are_sampled_or_refused_and_write_inside_out(kind, label, T, freq, t_step, omega_n, prefilter, tmp_path, capsys):
    cmd = {"kind": kind} | {k: v for k, v in (("label", label), ("frequency_hz", freq), ("t_step", t_step), ("omega_n", omega_n), ("prefilter", prefilter)) if v is not None}
    text = scenario_toml(horizon=2.0, commands=()).replace("T = 0.005", f"T = {T!r}")
    text += "[[command]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in cmd.items())
    work = tmp_path / "work"
    work.mkdir(exist_ok=True)
    (work / "fuzz.toml").write_text(text)
    before = _tree(tmp_path, tmp_path / "o")
    rc = main(["simulate", "--scenario", str(work / "fuzz.toml"), "--out", str(tmp_path / "o")])
    _one_clear_outcome(rc, capsys)
    assert _tree(tmp_path, tmp_path / "o") == before  # nothing written (or removed) outside --out
    out = tmp_path / "o"
    if out.exists():
        assert all(p.parent == out for p in out.rglob("*")), sorted(out.rglob("*"))  # no subfolders
    if rc == 0:  # what was accepted can be sampled
        if kind == "sine":
            assert (1.0 if freq is None else freq) * T <= 0.25
        if kind == "step":
            assert (0.0 if t_step is None else t_step) < 2.0
        assert label is None or label == "" or jdsmc.sim.LABEL.fullmatch(label)


schedules = st.fixed_dictionaries(
    {"law": st.sampled_from(["improved", "pid", 3]), "Q_knots_Pa": st.one_of(st.lists(numbers, max_size=3), junk),
     "knots": st.one_of(st.lists(st.dictionaries(st.sampled_from(["c1", "c2", "q", "eps", "g", "Kp"]), numbers, max_size=5), max_size=3), junk)},
    optional={"variable": st.sampled_from(["log_Q", "h_km", 5, "alpha", "alpha_command"]), "alpha_knots_deg": st.one_of(st.lists(numbers, max_size=3), junk),
              "T": numbers, "upper": junk},
)
# the paper's table with some of its entries dropped, changed or added: about half of them valid
edited_paper = st.builds(lambda drop, change, add: {k: change.get(k, v) for k, v in PAPER.items() if k not in drop} | add,
                         st.sets(st.sampled_from(list(PAPER)), max_size=1), st.dictionaries(st.sampled_from(list(PAPER)), numbers, max_size=1),
                         st.dictionaries(st.sampled_from(["Kp", "x"]), numbers, max_size=1))
controllers = st.dictionaries(st.sampled_from(["observer_input", "integral", "foo"]), st.sampled_from(["commanded", "applied", "sat", "conditional", 1]), max_size=2)
gains_files = st.one_of(st.fixed_dictionaries({"law": st.just("improved"), "tuned": edited_paper}, optional={"controller": controllers}), st.fixed_dictionaries(
    {"law": st.one_of(st.just("improved"), st.just("improved"), st.sampled_from(["traditional", "pid", "improvd"]), junk),
     "tuned": st.one_of(edited_paper, edited_paper, st.dictionaries(st.sampled_from(["c1", "c2", "q", "eps", "g", "Kp", "Ki", "Kd", "x"]), numbers, max_size=6), junk)},
    optional={"controller": st.one_of(controllers, junk), "schedule": schedules},
))


@fuzz(60)
@given(data=gains_files)
def test_gains_files_run_as_written_or_are_refused(data, tmp_path, capsys):
    f = tmp_path / "gains.json"
    f.write_text(json.dumps(data, allow_nan=True))
    rc = main(["simulate", "--scenario", "paper-fig7", "--from", str(f), "--out", str(tmp_path / "o"), "--dry-run"])
    _one_clear_outcome(rc, capsys)
    assert f.exists()  # the input is never touched
    if rc == 0:  # accepted: a complete table of one law's parameters, nothing silently dropped or defaulted
        law = jdsmc.laws.get(data["law"])
        assert set(law.free_names) <= set(data["tuned"]) <= set(law.param_names)
        assert all(isinstance(v, int | float) and math.isfinite(v) for v in data["tuned"].values())


manifests = st.one_of(
    st.fixed_dictionaries({"files": st.lists(st.sampled_from(["notes.txt", "data.csv", "../outside.txt", "/etc/x", "", "."]), max_size=4)},
                          optional={"written_by": st.sampled_from(["jdsmc", "jdsmc", "jdsmc", "someone", 1]), "name": st.text(max_size=5),
                                    "runs": st.dictionaries(st.sampled_from(["simulate", "tune"]),
                                                            st.fixed_dictionaries({"files": st.lists(st.sampled_from(["notes.txt", "../outside.txt", "data.csv"]), max_size=3)}),
                                                            max_size=2)}),
    junk,
)


@fuzz(30)
@given(manifest=manifests)
def test_files_jdsmc_did_not_write_are_never_deleted(manifest, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir(exist_ok=True)
    for name in ("notes.txt", "data.csv"):
        (out / name).write_text("the user's own")
    (tmp_path / "outside.txt").write_text("the user's own")
    (out / "manifest.json").write_text(json.dumps(manifest))
    small = tmp_path / "s.toml"
    small.write_text(scenario_toml(horizon=0.1, commands=("step",)))
    rc = main(["simulate", "--scenario", str(small), "--out", str(out)])
    _one_clear_outcome(rc, capsys)
    for p in (out / "notes.txt", out / "data.csv", tmp_path / "outside.txt"):
        assert p.read_text() == "the user's own", p


@pytest.fixture(scope="module")
def tiny_scn():
    import tomllib

    from jdsmc.config import parse_scenario

    return parse_scenario(tomllib.loads(scenario_toml(horizon=0.05, commands=("step",))), name="tiny")


@fuzz(60)
@given(which=st.sampled_from(["key", "scenario", "params", "n_seeds", "law", "start", "chunk"]), value=junk)
def test_api_arguments_of_any_type_give_a_result_or_a_config_error(which, value, tiny_scn):
    args = {"key": jax.random.key(0), "scenario": tiny_scn, "params": None, "n_seeds": 2, "law": None, "start": 0, "chunk": None}
    args[which] = value
    try:
        res = jdsmc.monte_carlo(args["key"], args["scenario"], args["params"], args["n_seeds"], law=args["law"], start=args["start"], chunk=args["chunk"])
    except ConfigError:
        return
    except Exception as err:  # noqa: BLE001 -- exactly what must never happen
        pytest.fail(f"monte_carlo({which}={value!r}): {type(err).__name__}: {err}")
    assert np.all(np.isfinite(res.per_seed["iae"]) | res.diverged)
