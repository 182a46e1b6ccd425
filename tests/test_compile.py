"""How a command has XLA compile (jdsmc/common/_compile.py): everything fast, the ``hot`` programs with
XLA's defaults restored, bit for bit as a default compile."""

import json
import os
import platform
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jdsmc.cli import main
from jdsmc.common import ConfigError, _compile
from jdsmc.common._compile import FAST_FLAGS, RUN_MANY, hot

# A program whose bits depend on how it is compiled: fused multiply-adds (LLVM contracts them at -O3
# on a CPU with FMA, not at -O0) and a transcendental, then a sum.
PROGRAM = textwrap.dedent("""
    import json, os, sys
    import jax, jax.numpy as jnp, numpy as np
    from jdsmc.common import _compile

    def f(x, y):
        z = x
        for _ in range(6):
            z = z * y + x
        return jnp.tanh(z) * y

    mode = sys.argv[1]
    before = os.environ.get("XLA_FLAGS")
    took = _compile.compile_fast_if_asked() if mode == "command" else False
    _compile.restore_xla_flags()
    x, y = (jnp.asarray(np.random.default_rng(i).normal(size=4096), jnp.float32) for i in (0, 1))
    from jax._src import compiler
    level = compiler.get_compile_options(1, 1).executable_build_options.debug_options.xla_backend_optimization_level
    out = {"took": took, "flags_back": os.environ.get("XLA_FLAGS") == before, "level": int(level),
           "plain": np.asarray(jax.jit(f)(x, y)).tobytes().hex(), "hot": np.asarray(_compile.hot(f)(x, y)).tobytes().hex()}
    print(json.dumps(out))
""")


def _run(mode: str, **env) -> dict:
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JDSMC_XLA")}
    p = subprocess.run([sys.executable, "-c", PROGRAM, mode], env={**base, **env}, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _has_fma() -> bool:
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return True  # aarch64 always has it
    try:
        with open("/proc/cpuinfo") as f:
            return " fma " in f" {f.read().replace(chr(10), ' ')} "
    except OSError:
        return False


@pytest.mark.slow
def test_a_command_compiles_fast_only_when_asked_and_its_hot_programs_as_xla_defaults():
    """A library process and a plain command compile with XLA's defaults; a command with
    JDSMC_XLA=fast (the CLI's compile_fast_if_asked) at -O0 without the fusion emitters, except a
    ``hot`` program, whose bits are the default compile's; the command's children get the user's
    XLA_FLAGS back."""
    default = _run("library")
    assert default["took"] is False and default["level"] == 3 and default["plain"] == default["hot"]
    plain = _run("command")  # JDSMC_XLA unset: a command's numbers are a library run's
    assert plain["took"] is False and plain["level"] == 3 and plain["plain"] == default["plain"] == plain["hot"]
    command = _run("command", JDSMC_XLA="fast")
    assert command["took"] is True and command["flags_back"] is True
    assert command["level"] == 0  # the process compiles fast ...
    assert command["hot"] == default["plain"]  # ... and a hot program as XLA's defaults, bit for bit
    if _has_fma():  # the fast compile is really another compile (no FMA contraction at -O0)
        assert command["plain"] != default["plain"]
    # a user's own choice of either flag, or JDSMC_XLA=default, keeps every program as the user has it
    for env in ({"XLA_FLAGS": FAST_FLAGS[0], "JDSMC_XLA": "fast"}, {"JDSMC_XLA": "default"}):
        kept = _run("command", **env)
        assert kept["took"] is False and kept["flags_back"] is True and kept["hot"] == kept["plain"]


def test_a_misspelt_jdsmc_xla_is_one_error_that_names_the_values(monkeypatch):
    monkeypatch.setenv("JDSMC_XLA", "fsat")
    with pytest.raises(ConfigError, match=r"JDSMC_XLA='fsat': must be 'default' .* or 'fast'"):
        _compile.compile_fast_if_asked()
    assert _compile.compiles_fast() is False


def test_hot_takes_the_outer_programs_options_inside_a_trace(monkeypatch):
    """JAX takes compiler options only on a top-level jit: a hot program called inside another trace
    (jit, vmap, grad) is staged into it plainly, and at top level gets RUN_MANY."""
    monkeypatch.setitem(_compile._state, "restore", True)
    inner = hot(lambda x: jnp.sin(x) * 2.0)
    x = jnp.linspace(0.0, 1.0, 8)
    assert inner._jit() is inner._jits[1]
    np.testing.assert_allclose(jax.jit(lambda x: inner(x) + 1.0)(x), np.sin(np.asarray(x)) * 2.0 + 1.0, rtol=1e-6)
    np.testing.assert_allclose(jax.vmap(inner)(x), np.sin(np.asarray(x)) * 2.0, rtol=1e-6)
    np.testing.assert_allclose(jax.grad(lambda x: inner(x).sum())(x), 2.0 * np.cos(np.asarray(x)), rtol=1e-6)
    assert set(RUN_MANY) == {f.partition("=")[0].lstrip("-") for f in FAST_FLAGS}  # it restores what the fast flags change
    assert inner.lower(x).compile() is not None


def test_the_cli_says_a_misspelt_jdsmc_xla_in_one_line_and_runs_nothing(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("JDSMC_XLA", "fsat")
    assert main(["simulate", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jdsmc: error: JDSMC_XLA='fsat': must be 'default'"), err
    assert not (tmp_path / "run").exists()
