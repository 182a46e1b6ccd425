"""Memory and disk estimates, checked before a run allocates or writes anything large.

A horizon of 10^6 s or 10^9 Monte Carlo seeds is valid input that no machine can hold: without a
check, the run allocates until the operating system kills it, hours in. Each entry point that
allocates in proportion to its input (:func:`jdsmc.sim.simulate` and
:func:`jdsmc.analysis.run_seed`: N samples of every signal; :func:`jdsmc.analysis.monte_carlo`:
the per-seed metrics) estimates its peak first and refuses, with the estimate, what would not fit
in the memory available now. The CLI also checks the free space of ``--out`` against the size of
the files it will write.

``JDSMC_MEMORY_BYTES`` caps the memory a run may plan for (default: the available memory the OS
reports), for shared machines and for tests.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from jdsmc.common._errors import ConfigError

__all__ = ["PNG_BYTES", "available_memory", "require_memory", "require_disk", "trajectory_bytes", "lanes_bytes", "LANE_VALUES", "SIGNALS", "CSV_BYTES_PER_VALUE"]

#: Signals a stored trajectory holds per sample (t, r, rd, d, alpha, omega, u, u_applied, s, dhat,
#: theta, e), plus as many again for the scan's stacked outputs before they are split.
SIGNALS = 12
#: Characters per value in a CSV written with ``repr(float)`` (sign, 17 digits, exponent, comma).
CSV_BYTES_PER_VALUE = 24
#: Fraction of the available memory a run may plan to use (the rest is the interpreter, XLA, the OS).
HEADROOM = 0.8


def available_memory() -> int:
    """Bytes a run may plan for: ``JDSMC_MEMORY_BYTES`` if set, else the OS's available memory."""
    env = os.environ.get("JDSMC_MEMORY_BYTES")
    if env:
        try:
            v = float(env)
        except ValueError:
            raise ConfigError(f"JDSMC_MEMORY_BYTES = {env!r}: must be a number of bytes") from None
        if not (v > 0 and v < float("inf")):
            raise ConfigError(f"JDSMC_MEMORY_BYTES = {env!r}: must be a finite number of bytes > 0 (unset it to use the available memory)")
        return int(v)
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 2**62  # unknown: do not refuse


def _gb(n: float) -> str:
    return f"{n / 1e9:.4g} GB" if n >= 1e8 else f"{n / 1e6:.3g} MB"


def require_memory(what: str, need: float, fix: str) -> None:
    """Refuse ``what`` if its estimated peak ``need`` [bytes] exceeds the plannable memory."""
    have = available_memory()
    if need > HEADROOM * have:
        raise ConfigError(f"{what} needs about {_gb(need)} of memory, {_gb(have)} is available; {fix}")


def require_disk(out: str | os.PathLike, need: float, what: str) -> None:
    """Refuse to start if the files ``what`` will write (about ``need`` bytes) do not fit on the
    file system of ``out`` (checked at its first existing parent)."""
    probe = Path(out)
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if need > free:
        raise ConfigError(f"--out {out}: {what} writes about {_gb(need)}, only {_gb(free)} is free there; free space or choose another directory")


#: Values one lane (a seed x command x point of a batched scan) keeps live per step: the loop's
#: carry and its running sums, with room for XLA's temporaries and double buffering (an estimate,
#: on the generous side).
LANE_VALUES = 256


def lanes_bytes(lanes: int, itemsize: int, tangents: int = 0) -> int:
    """Estimated peak bytes of a scan over ``lanes`` lanes at once (``tangents`` forward-mode
    directions each carry a copy of the state)."""
    return int(lanes) * LANE_VALUES * (1 + tangents) * itemsize


def trajectory_bytes(n_samples: int, n_commands: int, itemsize: int) -> int:
    """Peak bytes of storing full trajectories: every signal, twice (scan output and its split)."""
    return 2 * SIGNALS * n_samples * n_commands * itemsize

#: A generous size for one response or histogram PNG, for the free-space check.
PNG_BYTES = 500_000
