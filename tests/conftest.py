"""Test configuration: float64 for reference comparisons, strict promotion to catch silent casts."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
# A developer's JDSMC_XLA=fast would make the `jdsmc` subprocesses compile what runs once fast and
# move the bits the golden and bit-for-bit tests compare: the suite runs commands as they run by default.
os.environ.pop("JDSMC_XLA", None)
# An XLA compilation cache for the test session: the `jdsmc` subprocesses the tests start share
# compiled programs (a killed-and-resumed tune compiles what the uninterrupted one already did), as a
# user's reruns do, and so do the tests' own processes (in a folder of their own: below). In CI a fresh one, thrown away
# after the run (every run compiles from scratch, as a newcomer's would); locally one kept between
# runs under ~/.cache/jdsmc/xla-tests (JDSMC_TEST_XLA_CACHE moves it), so rerunning the fast lane
# skips the compiles.
# History: JAX writes an entry in place, so a process could read another's half-written entry (seen:
# "Error -5 while decompressing data: incomplete or truncated stream"), and the cache was one folder
# per xdist worker until jdsmc wrote its entries whole itself (jdsmc.common.write_cache_entries_whole,
# 2026-12-25: to a temporary name, renamed into place). Three CI runs on 2026-12-20 lost a worker to
# a segfault inside XLA's (de)serialization on the cache path, and a fourth with per-worker folders;
# later runs lost one inside the compile itself with the cache off (and with XLA's ynn fusion off,
# jdsmc/_xla_guard.py): the crash is not the cache's, and such a test is rerun once alone
# (pytest_terminal_summary, below). So in CI the cache is on (2026-12-24: a subset of the fast lane
# took 287 s with it and 388 s without), one fresh folder for the run that both workers' subprocesses
# share, removed at the end: every program still compiles from scratch once per run, as on a
# newcomer's machine, and only a repeat (the same small scenario's programs in another test on either
# worker, a resumed or rerun `jdsmc` subprocess) is loaded.
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "main")
if "JDSMC_TEST_SUBPROCESS_CACHE" not in os.environ:  # the controller, or a run without xdist: the workers inherit it
    if os.environ.get("CI"):
        import atexit
        import glob
        import shutil
        import tempfile

        os.environ["JDSMC_TEST_SUBPROCESS_CACHE"] = _cache = tempfile.mkdtemp(prefix="jdsmc-xla-tests-")
        # and its siblings: the fast-compiled folder (below), the notebook kernels' ones
        atexit.register(lambda: [shutil.rmtree(d, ignore_errors=True) for d in glob.glob(f"{_cache}*")])
    else:
        os.environ["JDSMC_TEST_SUBPROCESS_CACHE"] = os.path.join(os.environ.get("JDSMC_TEST_XLA_CACHE") or os.path.join(
            os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "jdsmc", "xla-tests"), "subprocesses")
_XLA_CACHE = os.environ["JDSMC_TEST_SUBPROCESS_CACHE"]
os.makedirs(_XLA_CACHE, exist_ok=True)
os.environ["JDSMC_XLA_CACHE"] = _XLA_CACHE

# The tests' own process compiles for compile speed: its programs are small and run a few times, and
# three quarters of a test file's time was XLA compiling them (tests/test_restarts.py, 2-core CPU:
# 51.7 s wall, 37.3 s compile; with these two flags 29.7 s and 12.1 s). LLVM's -O0 and XLA:CPU's
# loop emitters instead of its fusion emitters change no semantics, only the speed of the code and,
# at most, the last bits of a result (an FMA, an order of summation: tests that assert bits are marked
# xla_defaults and run with the defaults, below). Only this process: XLA reads XLA_FLAGS when the backend
# starts (below), and the variable is then put back, so every `jdsmc` subprocess a test starts (the
# CLI runs, the distributed workers, the export's golden run) compiles with XLA's defaults, as a
# user's does (but the notebooks' kernels, smoke runs at their smallest settings: tests/test_notebooks.py).
# JDSMC_TEST_XLA=default runs the in-process tests with the defaults too.
FAST_COMPILE = ("--xla_cpu_use_fusion_emitters=false", "--xla_backend_optimization_level=0")


def compile_fast(flags: str) -> str:
    """``flags`` (an ``XLA_FLAGS`` value) with :data:`FAST_COMPILE` added, unless ``JDSMC_TEST_XLA=default``."""
    return flags if os.environ.get("JDSMC_TEST_XLA") == "default" else " ".join([flags, *FAST_COMPILE]).strip()


def fast_compile_env(env: dict | None = None) -> dict:
    """``env`` (default: this process's) for a `jdsmc` subprocess whose test asserts nothing that depends
    on how XLA compiles (a resumed tune equals its uninterrupted run under the same flags, a killed run
    ends, a plugin's commands run): it compiles fast, as this process does (the reliability tests' tiny
    tune, cold: 50.3 s with XLA's defaults, 31.2 s so; 2-core CPU, 2026-12-25). JAX keys a cache entry by
    these flags, so a subprocess with the defaults never loads such a program. The rest (bits compared
    with a golden file, a C replay, one process against two, the README's example, the wheel) keep the
    defaults, as a user's run has them."""
    env = dict(os.environ if env is None else env)
    flags = compile_fast(env.get("XLA_FLAGS", ""))
    if flags:
        env["XLA_FLAGS"] = flags
    return env


_USERS_XLA_FLAGS = os.environ.get("XLA_FLAGS")
if compile_fast(_USERS_XLA_FLAGS or ""):
    os.environ["XLA_FLAGS"] = compile_fast(_USERS_XLA_FLAGS or "")

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")

from jdsmc.common import FAST_FLAGS, enable_compilation_cache, write_cache_entries_whole  # noqa: E402

# written out above because XLA_FLAGS is set before jdsmc is imported; they are a command's JDSMC_XLA=fast flags
assert FAST_COMPILE == FAST_FLAGS, "tests/conftest.py's FAST_COMPILE must be jdsmc.common.FAST_FLAGS"

# The API-level tests share it too: a test that rebuilds the same program in a new closure (every
# tune, worst_case and pareto call jits its own) loads it instead of compiling it again. In a folder
# of their own when they compile fast: JAX keys an entry by XLA_FLAGS as it reads it at compile time,
# which is put back below, so a fast-compiled program in the subprocesses' folder would be loaded by a
# `jdsmc` subprocess in place of its own default compile (tests/test_xla_guard.py). One folder for
# both workers (and the crash reruns), its entries written whole: JAX keys an entry by the cache
# folder's path too (it passes the folder to XLA's GPU autotuning cache, on every platform), so a
# folder per worker shared nothing (0 of 6 738 entries in a 2026-12-24 run), and a test that lands on
# the other worker in the next local run missed every program it had compiled.
if not write_cache_entries_whole():  # another JAX: each process its own folder, as before
    _XLA_CACHE = os.environ["JDSMC_XLA_CACHE"] = f"{_XLA_CACHE}-{_WORKER}"
if compile_fast(""):
    os.environ["JDSMC_XLA_CACHE"] = f"{_XLA_CACHE}-fast"
enable_compilation_cache()
os.environ["JDSMC_XLA_CACHE"] = _XLA_CACHE  # what every subprocess a test starts reads
jax.devices()  # the backend starts here, reading XLA_FLAGS (with jdsmc's own work-around added at import)
os.environ["XLA_FLAGS"] = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if f not in FAST_COMPILE)
if not os.environ["XLA_FLAGS"] and _USERS_XLA_FLAGS is None:
    del os.environ["XLA_FLAGS"]

from hypothesis import settings  # noqa: E402

# CI replays the same examples on every run (a failure there is reproducible and never flaky);
# locally each run draws new ones, so the fuzz suites keep exploring. Failures found locally are
# kept in .hypothesis/ and replayed first.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
# The example counts are written at the tests as examples(n) (tests/profiles.py): n in CI and by
# default, a tenth with HYPOTHESIS_PROFILE=dev (the fast lane while working; README).
settings.register_profile("dev")
if os.environ.get("CI"):
    settings.load_profile("ci")
elif os.environ.get("HYPOTHESIS_PROFILE") in ("dev", "ci"):
    settings.load_profile(os.environ["HYPOTHESIS_PROFILE"])


def pytest_collection_modifyitems(session, config, items):
    """Under pytest-xdist (``-n 2``, pyproject's addopts) with ``--dist loadgroup``: the tests of a
    module that uses a module- or session-scoped fixture run on one worker, so that fixture (a
    small tune, a Monte Carlo) is computed once, and so do a module's ``xla_defaults`` tests (one
    process runs them all); every other test is handed out one at a time."""
    import pytest

    fm = session._fixturemanager
    for item in items:
        if item.get_closest_marker("xla_defaults"):  # the module's marked tests share one fresh process (below)
            item.add_marker(pytest.mark.xdist_group(item.path.stem))
            continue
        for name in getattr(item, "fixturenames", ()):
            defs = fm.getfixturedefs(name, item)
            if defs and defs[-1].scope in ("module", "session") and defs[-1].baseid:
                item.add_marker(pytest.mark.xdist_group(item.path.stem))
                break
    # Longest first: xdist hands out the groups first (most tests first, --loadscope-reorder), then the
    # single tests in this order; the `slow` ones (subprocesses, notebooks: 40 tests, 740 of the suite's
    # 2 017 test-seconds on 2026-12-25) go first among them, so that the run ends on short tests and
    # neither worker waits for the other's last long one. A stable sort: any other order is kept.
    items.sort(key=lambda item: item.get_closest_marker("xdist_group") is None and item.get_closest_marker("slow") is None)


_XLA_DEFAULTS_RUNS: dict[str, dict[str, str]] = {}


def _fresh_pytest(config, args: list[str], **env: str):
    """``pytest -n 0 args`` in a fresh process at the root, with ``env`` added (not an xdist worker, no timings file)."""
    import subprocess
    import sys

    base = {k: v for k, v in os.environ.items() if k not in ("PYTEST_XDIST_WORKER", "JDSMC_TEST_TIMES")}
    return subprocess.run([sys.executable, "-m", "pytest", "-n", "0", "-p", "no:cacheprovider", *args], cwd=str(config.rootpath),
                          env={**base, **env}, capture_output=True, text=True, timeout=1800)


def _run_with_xla_defaults(item) -> dict[str, str]:
    """Run every ``xla_defaults`` test of ``item``'s module, in one fresh pytest process with XLA's
    default settings (``JDSMC_TEST_XLA=default``); returns each test's outcome line by node id."""
    ids = [i.nodeid for i in item.session.items if i.path == item.path and i.get_closest_marker("xla_defaults")]
    proc = _fresh_pytest(item.config, ["-q", "-rA", *ids], JDSMC_TEST_XLA="default")
    outcomes = {}
    for line in proc.stdout.splitlines():
        word, _, rest = line.partition(" ")
        if word in ("PASSED", "FAILED", "ERROR") and rest.split(" - ")[0] in ids:
            outcomes[rest.split(" - ")[0]] = word
    outcomes["_log"] = f"exit status {proc.returncode}:\n{proc.stdout[-6000:]}{proc.stderr[-2000:]}"
    return outcomes


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem):
    """A test marked ``xla_defaults`` asserts bits that depend on how XLA compiles (a seed's trajectory
    equal bit for bit in any batch, arrays stored by an earlier commit to 1e-12): it runs in a fresh
    pytest process with XLA's default settings, as a user's code would, instead of in this process's
    compile-fast one (one process for the marked tests of a module); its outcome there is this test's."""
    if pyfuncitem.get_closest_marker("xla_defaults") is None or os.environ.get("JDSMC_TEST_XLA") == "default":
        return None
    key = str(pyfuncitem.path)
    if pyfuncitem.nodeid not in _XLA_DEFAULTS_RUNS.get(key, {}):
        _XLA_DEFAULTS_RUNS[key] = _run_with_xla_defaults(pyfuncitem)
    run = _XLA_DEFAULTS_RUNS[key]
    if run.get(pyfuncitem.nodeid) != "PASSED":
        pytest.fail(f"{run.get(pyfuncitem.nodeid, 'not run')} with XLA's default settings in a fresh process ({run['_log']})", pytrace=False)
    return True


#: ``JDSMC_TEST_TIMES=path.json``: every test's seconds (setup + call + teardown) and the seconds XLA spent
#: compiling in the test's own process (``jax.monitoring``'s ``backend_compile`` events; a subprocess's
#: compiles are in its seconds only), written by the controller at the end of the run, slowest first
#: (``--durations`` shows only the slowest 25; the suite's budget needs all of them).
_TIMES: dict[str, dict[str, float]] = {}
_COMPILED = [0.0]
_COMPILE_START = pytest.StashKey[float]()


def _count_compile(event, duration, **kw):
    if event == "/jax/core/compile/backend_compile_duration":
        _COMPILED[0] += duration


if os.environ.get("JDSMC_TEST_TIMES"):
    jax.monitoring.register_event_duration_secs_listener(_count_compile)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    item.stash[_COMPILE_START] = _COMPILED[0]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    if call.when == "teardown" and _COMPILE_START in item.stash:
        outcome.get_result().user_properties.append(("compile_s", _COMPILED[0] - item.stash[_COMPILE_START]))


def pytest_runtest_logreport(report):
    if os.environ.get("JDSMC_TEST_TIMES"):
        t = _TIMES.setdefault(report.nodeid, {"s": 0.0, "compile_s": 0.0})
        t["s"] += report.duration
        t["compile_s"] += dict(report.user_properties).get("compile_s", 0.0)


def pytest_sessionfinish(session, exitstatus):
    path = os.environ.get("JDSMC_TEST_TIMES")
    if path and not hasattr(session.config, "workerinput") and _TIMES:
        import json

        total = {k: round(sum(t[k] for t in _TIMES.values()), 1) for k in ("s", "compile_s")}
        with open(path, "w") as f:
            json.dump({"total": total, "tests": dict(sorted(_TIMES.items(), key=lambda kv: -kv[1]["s"]))}, f, indent=0)


#: At most this many tests that lost their worker to a native crash are rerun (more is not a rare crash).
CRASH_RERUNS = 3


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """A test whose xdist worker died in native code (a segfault inside XLA's compiler: seen about
    once in two clean 2-core runs with jaxlib 0.10.2, in a different test each time, each passing
    alone; docs/reliability.md) is rerun once, alone, in a fresh process. Only such crashes: an
    assertion failure or an error anywhere fails the run as usual, and so does a crashed test that
    fails again, or more than :data:`CRASH_RERUNS` crashes. The rerun and its outcome are printed."""

    if hasattr(config, "workerinput") or exitstatus != 1:  # a worker, or nothing failed
        return
    failed = terminalreporter.stats.get("failed", [])
    crashed = [r for r in failed if "crashed while running" in str(getattr(r, "longrepr", ""))]
    if not crashed or len(crashed) != len(failed) or terminalreporter.stats.get("error") or len(crashed) > CRASH_RERUNS:
        return
    ids = [r.nodeid for r in crashed]
    tw = terminalreporter
    tw.write_sep("=", "native crashes: rerun alone in a fresh process")
    for nid in ids:
        tw.write_line(f"{nid}: its worker crashed in native code (above); rerunning it alone")
    proc = _fresh_pytest(config, ids)
    outcome = [ln for ln in proc.stdout.splitlines() if " passed" in ln or " failed" in ln or " error" in ln]
    tw.write_line(f"rerun: {outcome[-1] if outcome else f'exit status {proc.returncode}'}")
    if proc.returncode == 0:
        for r in crashed:  # counted as passed-on-rerun, not as failed, in the final line
            failed.remove(r)
            terminalreporter.stats.setdefault("passed on rerun after a native crash", []).append(r)
        terminalreporter._session.exitstatus = 0
        tw.write_line("every crashed test passed when rerun: the run passes (the crash is XLA's, not a test's; docs/reliability.md)")
    else:
        tw.write_line(proc.stdout[-4000:])
        tw.write_line("a crashed test failed again when rerun: the run fails")


@pytest.fixture
def traces():
    """The names of the functions JAX traces while the test runs (``jax.monitoring``'s trace event).

    "No recompilation" is checked by counting traces, not by a jitted function's ``_cache_size()``:
    that counts jit's C++ dispatch cache, which a call can bypass (it read 0 after two calls in a CI
    worker that had run other tests), while a cache miss always traces again."""
    from jax._src import monitoring

    names: list[str] = []

    def listen(event, duration, **kw):
        if event == "/jax/core/compile/jaxpr_trace_duration":
            names.append(str(kw.get("fun_name", "?")))

    jax.monitoring.register_event_duration_secs_listener(listen)
    yield names
    monitoring.unregister_event_duration_listener(listen)
