"""Several processes, one run (``jax.distributed``): the same command on every host, the same numbers.

Call :func:`initialize` first thing (``jdsmc ... --distributed`` does): it picks gloo for CPU
collectives and calls ``jax.distributed.initialize``, which finds SLURM / Open MPI by itself or
takes ``coordinator`` (``HOST:PORT``), ``num_processes`` and ``process_id``. From then on
:func:`jdsmc.common.seed_mesh` is one mesh over every process's devices: the seed axis is split
over all of them (the same ``shard_map`` as on one host), the tuner's gradient is summed across
processes once per step, and :func:`jdsmc.common.map_chunks` gathers each chunk's results to
every process. Only process 0 writes ``--out`` and prints (:func:`is_main`).

A process that dies takes the run with it: the others fail in their next collective, or at the
latest when the coordinator misses its heartbeat (``heartbeat_s``), and exit with one error line.
"""

from __future__ import annotations

import os
import sys
import threading

from jdsmc.common._errors import ConfigError

__all__ = ["initialize", "is_main", "process_count", "HEARTBEAT_S"]

#: Seconds without a heartbeat after which the coordinator declares a process dead.
HEARTBEAT_S = 20


def initialize(coordinator: str | None = None, num_processes: int | None = None, process_id: int | None = None, *,
               timeout_s: int = 120, heartbeat_s: int = HEARTBEAT_S) -> None:
    """Join (or start, as process 0) a multi-process run. Without arguments the cluster is
    detected (SLURM, Open MPI); with ``coordinator`` give all three. Must run before any JAX
    computation in the process."""
    import jax

    given = [v is not None for v in (coordinator, num_processes, process_id)]
    if any(given) and not all(given):
        raise ConfigError("--distributed: give all of --coordinator HOST:PORT, --num-processes N and --process-id I, or none (SLURM / Open MPI detection)")
    if num_processes is not None and not (isinstance(num_processes, int) and num_processes >= 1):
        raise ConfigError(f"--num-processes {num_processes}: must be an integer >= 1")
    if process_id is not None and num_processes is not None and not (0 <= process_id < num_processes):
        raise ConfigError(f"--process-id {process_id}: must be in [0, {num_processes})")
    if coordinator is not None and (":" not in coordinator or not coordinator.rsplit(":", 1)[1].isdigit()):
        raise ConfigError(f"--coordinator {coordinator!r}: give HOST:PORT, e.g. 10.0.0.1:12345")
    if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
        raise ConfigError(f"--join-timeout {timeout_s}: must be > 0 seconds")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU collectives across processes
    # XLA's client aborts the process (a fatal log and a C++ stack, "another task died") when the
    # processes do not all join in time: it is given 30 s more, and a watchdog ends the process
    # first with one line that says what happened and what to do
    watchdog = threading.Timer(timeout_s, _not_joined, args=(timeout_s, num_processes, coordinator))
    watchdog.daemon = True
    watchdog.start()
    try:
        jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id,
                                   initialization_timeout=int(timeout_s) + 30, heartbeat_timeout_seconds=heartbeat_s)
    except (RuntimeError, ValueError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ConfigError(f"--distributed: could not join the run ({first}); check the coordinator address and that every process was started") from None
    finally:
        watchdog.cancel()


def _not_joined(timeout_s: float, num_processes: int | None, coordinator: str | None) -> None:
    n = f"all {num_processes} processes" if num_processes else "every process"
    at = f" at {coordinator}" if coordinator else ""
    print(f"jdsmc: error: --distributed: {n} did not join{at} within {timeout_s:g} s; start every process (the same --coordinator and"
          " --num-processes, a distinct --process-id) or give more time with --join-timeout", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(2)


def process_count() -> int:
    import jax

    return jax.process_count()


def is_main() -> bool:
    """Process 0 (or the only process): the one that writes files and prints."""
    import jax

    return jax.process_index() == 0
