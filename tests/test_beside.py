"""`jdsmc.common.beside`: independent work on a second thread (the paper's rows judged while the
tuner runs), with the results of a sequential run, stopped within one unit when the caller leaves."""

import threading
import time

import jax
import numpy as np
import pytest
from scenarios import tuning_toml

import jdsmc
import tuning
from jdsmc.common import StoppedError, beside


def test_the_work_runs_on_another_thread_and_hands_back_its_value():
    with beside(lambda check: (threading.current_thread().name, 42)) as job:
        here = threading.current_thread().name
        name, value = job.result()
    assert value == 42 and name == "jdsmc-beside" != here


def test_the_works_exception_is_raised_by_result_in_the_caller():
    def work(check):
        raise ValueError("from beside")

    with beside(work) as job, pytest.raises(ValueError, match="from beside"):
        job.result()


def test_leaving_the_body_by_an_exception_stops_the_work_at_its_next_check():
    units, started = [], threading.Event()

    def work(check):
        for k in range(10_000):
            check()
            units.append(k)
            started.set()
            time.sleep(0.001)
        return "finished"

    with pytest.raises(KeyboardInterrupt), beside(work) as job:
        started.wait(10)
        raise KeyboardInterrupt  # as a Ctrl-C in the tuner would
    assert job._thread is not None and not job._thread.is_alive()  # waited for: nothing runs on after the caller left
    assert 0 < len(units) < 10_000
    with pytest.raises(StoppedError):
        job.result()


def test_under_thread_local_jax_settings_the_work_runs_on_the_callers_thread():
    """A new thread does not inherit `with jax.numpy_dtype_promotion(...)`: the work would trace
    under other settings there, so it runs in result(), here, under the caller's."""
    seen = []

    def work(check):
        seen.append((threading.current_thread().name, jax.config.jax_numpy_dtype_promotion))
        return jax.numpy.ones(2, dtype=jax.numpy.float32) + 1.0  # a weak float: fine in either mode

    promotion = "standard" if jax.config.jax_numpy_dtype_promotion == "strict" else "strict"
    with jax.numpy_dtype_promotion(promotion), beside(work) as job:
        out = job.result()
    assert seen == [(threading.current_thread().name, promotion)] and np.array_equal(out, [2.0, 2.0])


def test_the_pipelines_report_is_the_sequential_report_bit_for_bit(tmp_path, monkeypatch):
    """tune_and_judge judges the paper's rows beside the tuner; its report equals heldout_report of
    every candidate on one thread, each cell and margin exactly, in the candidates' order."""
    path = tmp_path / "s.toml"
    path.write_text(tuning_toml(steps=2, train_seeds=2, heldout_seeds=4, restarts=1, restart_pool=0, validation_seeds=2))
    scn = jdsmc.config.load_scenario(path)
    key = scn.key(scn.tuning.seed)
    judged_on, report = {}, tuning.pipeline.heldout_report

    def recorded(key, scn, candidates, **kw):
        judged_on[tuple(candidates)] = threading.current_thread().name
        return report(key, scn, candidates, **kw)

    monkeypatch.setattr(tuning.pipeline, "heldout_report", recorded)
    run = tuning.tune_and_judge(key, scn, baselines=False, lag_margin=True)
    monkeypatch.undo()
    assert judged_on == {("paper", "traditional"): "jdsmc-beside", ("tuned",): threading.current_thread().name}
    assert list(run.report.candidates) == ["tuned", "paper", "traditional"]
    sequential = tuning.heldout_report(key, scn, run.candidates, lag_margin=True)
    assert run.report.to_json() == sequential.to_json()
