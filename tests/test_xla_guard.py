"""jdsmc switches off XLA:CPU's ynn fusion where the installed jaxlib has it on (jdsmc/_xla_guard.py).

Each check runs in a fresh interpreter: XLA reads XLA_FLAGS once, when JAX starts its backend.
"""

import os
import subprocess
import sys

# jax-ml/jax#39103: jit of a vmapped matrix-vector product followed by a reduction, 16 385 rows in
# float64; the last row's value is exactly (n - 1)^2 (jaxlib 0.10.2 returns 267 911 424)
REPRO = """
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
n = 16_385
i = jnp.arange(n, dtype=jnp.float64)
x = jnp.stack((i, jnp.zeros_like(i), jnp.zeros_like(i)), axis=1)
m = jnp.eye(3, dtype=jnp.float64)
f = jax.jit(lambda x: jax.vmap(lambda row: jnp.sum((m @ row) ** 2))(x))
print(float(f(x)[-1]) == float((n - 1) ** 2))
"""


def _run(code, **env):
    base = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**base, **env}, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout.strip().splitlines(), proc.stderr


def test_a_large_vmapped_batch_is_computed_right_once_jdsmc_is_imported():
    out, _ = _run("import jdsmc, os; print(os.environ.get('XLA_FLAGS', ''))" + REPRO)
    assert out[-1] == "True", out


def test_the_work_around_keeps_the_users_own_flags_and_adds_to_them():
    out, _ = _run("import jdsmc, os; print(os.environ['XLA_FLAGS'])", XLA_FLAGS="--xla_force_host_platform_device_count=2")
    from jdsmc._xla_guard import _FIRST, FLAGS, _version

    expect = "--xla_force_host_platform_device_count=2" + ("".join(" " + f for f in FLAGS) if _version("jaxlib") >= _FIRST else "")
    assert out == [expect]
    # a user's own value of the flag wins
    mine = "--xla_cpu_experimental_ynn_fusion_type=all"
    out, _ = _run("import jdsmc, os; print(os.environ['XLA_FLAGS'])", XLA_FLAGS=mine)
    assert out == [mine]


def test_jax_started_before_jdsmc_is_a_warning_with_the_fix():
    from jdsmc._xla_guard import _FIRST, _version

    out, err = _run("import jax.numpy as jnp; jnp.ones(2)\nimport jdsmc, os; print(repr(os.environ.get('XLA_FLAGS', '')))")
    if _version("jaxlib") >= _FIRST:
        assert "XLA_FLAGS='--xla_cpu_experimental_ynn_fusion_type='" in err and out == ["''"], (out, err)
    else:
        assert "ynn" not in err


def test_the_suites_fast_compile_flags_stay_in_its_own_process():
    """tests/conftest.py compiles the in-process tests for compile speed and puts XLA_FLAGS back, so the
    `jdsmc` subprocesses the tests start (with this process's environment) compile with XLA's defaults."""
    from conftest import FAST_COMPILE

    proc = subprocess.run([sys.executable, "-c", "import os; print(os.environ.get('XLA_FLAGS', ''))"],
                          capture_output=True, text=True, timeout=60, check=True)
    assert FAST_COMPILE and not any(f in proc.stdout for f in FAST_COMPILE), proc.stdout


# one program, the same in this process and in a fresh one: the persistent cache's hits are counted
_SHARED_PROGRAM = """
import jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
f = jax.jit(lambda x: jnp.sin(x) * {c!r} + jnp.cumsum(x))
f(np.linspace(0.0, 1.0, 7)).block_until_ready()  # a NumPy input: this is the only program
"""
_COUNT_HITS = """
import jax
hits = []
jax.monitoring.register_event_listener(lambda event, **kw: hits.append(event) if event == "/jax/compilation_cache/cache_hits" else None)
from jdsmc.common import enable_compilation_cache
enable_compilation_cache()
"""


def test_a_program_compiled_fast_in_this_process_is_not_loaded_by_a_subprocess():
    """The suite's process compiles with the fast flags; a `jdsmc` subprocess it starts, with this
    process's environment and so its XLA cache, must compile its own program with the defaults, not
    load the fast one (JAX keys the cache by XLA_FLAGS as read at compile time, put back after the
    backend starts: tests/conftest.py keeps the in-process programs in a folder of their own)."""
    import uuid

    program = _SHARED_PROGRAM.format(c=1.0 + uuid.uuid4().int % 10**6 / 1e7)  # new to every cache
    exec(program, {})
    child = _COUNT_HITS + program + "print(len(hits))"
    hits = [subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=300, check=True).stdout.split()[-1]
            for _ in range(2)]
    from conftest import compile_fast

    # compiling fast, the first run compiles (nothing of this process's is loaded) and the second loads
    # the first's entry, so the count does see a hit when there is one; with the defaults
    # (JDSMC_TEST_XLA=default) this process's program is the subprocess's own and is shared
    assert hits == (["0", "1"] if compile_fast("") else ["1", "1"]), hits
