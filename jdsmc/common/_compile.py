"""How a ``jdsmc`` command has XLA compile: with XLA's defaults, or (``JDSMC_XLA=fast``) the
programs that run many times for run speed and the rest for compile speed.

A cold ``jdsmc tune`` compiles some 330 programs, and XLA's compile is more than half of its wall
time (benchmarks/compile_budget.py), most of it in programs that then run once or a few times: an
eager ``jnp`` operation (some 300 of them) once per shape, the margins of a candidate once, the
held-out cells' Monte Carlo chunks a few times each. XLA:CPU's defaults (its fusion emitters, LLVM
-O3) make fast code slowly: ``robust``'s held-out program (``batch_runs``, 32 seeds) compiles in
4.1 s and runs in 12 ms; without the fusion emitters and at -O0 it compiles in 1.1 s and runs in
38 ms. With ``JDSMC_XLA=fast`` a command (:func:`compile_fast_if_asked`, called by the CLI before
JAX starts) sets :data:`FAST_FLAGS` for the whole process, and the programs whose run time grows
with the work asked for (the tuning step, a batch of candidates, a Monte Carlo chunk, a chunk of
sampled plants: declared with :func:`hot` in place of ``jax.jit``) are compiled with
:data:`RUN_MANY`, which restores XLA's defaults for them: a ``hot`` program's bits are those of a
default compile (tests/test_compile.py compares the two), and it runs as fast.

Not the default, because what runs once feeds the results: the scenario's arrays (the ZOH
discretisation, the prefiltered commands) are eager operations, and compiled fast they differ in
their last bits; the tuner then follows another path. Measured (2-core CPU, 2026-12-25): ``robust``'s
printed table unchanged (compile 57 % -> 48 % of the wall), but the missile's tuned ``c1`` 11.233 ->
11.450 and the winged-cone's ``cma_es`` row moved. A command's numbers are a library run's numbers
unless the user asks otherwise.
"""

from __future__ import annotations

import functools
import os

import jax

from jdsmc._xla_guard import backend_started, unnamed
from jdsmc.common._errors import ConfigError

__all__ = ["FAST_FLAGS", "RUN_MANY", "XLA_MODES", "hot", "compile_fast_if_asked", "restore_xla_flags", "compiles_fast"]

#: XLA flags of a command's process: LLVM at -O0 and XLA:CPU's loop emitters instead of its fusion
#: emitters (4x faster to compile, code 1.2-4x slower; no change of semantics).
FAST_FLAGS = ("--xla_cpu_use_fusion_emitters=false", "--xla_backend_optimization_level=0")
#: Per-program options that restore XLA:CPU's defaults over :data:`FAST_FLAGS` (``jax.jit``'s
#: ``compiler_options``, applied after the process's flags).
RUN_MANY = {"xla_cpu_use_fusion_emitters": True, "xla_backend_optimization_level": 3}
#: The values ``JDSMC_XLA`` takes (unset: ``default``).
XLA_MODES = ("", "default", "fast")

_state = {"restore": False, "flags": None, "restored": False}


def compiles_fast() -> bool:
    """Whether this process compiles fast (``JDSMC_XLA=fast`` in a command) and :func:`hot` programs with :data:`RUN_MANY`."""
    return _state["restore"]


class _Hot:
    """``jax.jit(fun)``, or with :data:`RUN_MANY` where the process compiles fast (chosen per call:
    the choice is made when a command starts, after its modules are imported)."""

    def __init__(self, fun, jit_kwargs):
        self._jits = (jax.jit(fun, **jit_kwargs), jax.jit(fun, compiler_options=RUN_MANY, **jit_kwargs))
        functools.update_wrapper(self, fun)

    def _jit(self):
        # inside another trace (a hot program called by a hot program, under vmap or grad) JAX
        # takes no compiler options: the outer program's apply
        return self._jits[_state["restore"] and _top_level()]

    def __call__(self, *args, **kwargs):
        return self._jit()(*args, **kwargs)

    def lower(self, *args, **kwargs):
        """``jax.jit(...).lower`` of the program this process runs."""
        return self._jit().lower(*args, **kwargs)


def _top_level() -> bool:
    """Whether no trace is running (a call here compiles a program of its own)."""
    try:
        from jax._src.core import trace_state_clean
    except ImportError:  # a JAX without the private helper: the outer programs' options apply
        return False
    return trace_state_clean()


def hot(fun=None, **jit_kwargs):
    """``jax.jit`` for a program that runs many times (its run time grows with the seeds, steps or
    candidates asked for): compiled with XLA's defaults even where the process compiles fast.

    Args:
        fun: the function (or none, for ``@hot(static_argnames=...)``).
        **jit_kwargs: ``jax.jit``'s other arguments (``static_argnames``, ``donate_argnums``, ...).

    Returns:
        A callable with ``jax.jit``'s ``__call__`` and ``lower``.
    """
    if fun is None:
        return functools.partial(hot, **jit_kwargs)
    return _Hot(fun, jit_kwargs)


def compile_fast_if_asked() -> bool:
    """In a command, before JAX starts: with ``JDSMC_XLA=fast``, add :data:`FAST_FLAGS` to
    ``XLA_FLAGS`` and compile :func:`hot` programs with :data:`RUN_MANY`; call
    :func:`restore_xla_flags` once the backend is up, so that child processes (the export's golden
    run, a benchmark) inherit the user's flags. Returns whether it did: not without
    ``JDSMC_XLA=fast``, where ``XLA_FLAGS`` names either flag already (the user's choice holds for
    every program), or where JAX has started (the flags are read once).

    Raises:
        ConfigError: ``JDSMC_XLA`` is set to something other than ``default`` or ``fast``.
    """
    mode = os.environ.get("JDSMC_XLA", "")
    if mode not in XLA_MODES:
        raise ConfigError(f"JDSMC_XLA={mode!r}: must be 'default' (XLA's defaults for every program) or 'fast' "
                          "(run-once programs compiled fast; the last bits of a result may move); or unset it")
    if mode != "fast" or _state["restore"]:
        return _state["restore"]
    current = os.environ.get("XLA_FLAGS", "")
    if unnamed(FAST_FLAGS, current) != list(FAST_FLAGS) or backend_started():
        return False
    _state["flags"] = os.environ.get("XLA_FLAGS")
    os.environ["XLA_FLAGS"] = " ".join([current, *FAST_FLAGS]).strip()
    _state["restore"] = True
    return True


def restore_xla_flags() -> None:
    """Start JAX's backend (it reads ``XLA_FLAGS`` then) and put ``XLA_FLAGS`` back as the user had it."""
    if not _state["restore"] or _state["restored"]:
        return
    jax.devices()
    if _state["flags"] is None:
        os.environ.pop("XLA_FLAGS", None)
    else:
        os.environ["XLA_FLAGS"] = _state["flags"]
    _state["restored"] = True
