"""One error type for bad input, and the helpers that raise it.

Every check in the project raises :class:`ConfigError` with a message that names the field, the
value and the allowed range or the fix, so that the CLI can print it as one line. Checks run on
concrete values only: inside ``jit``/``grad``/``vmap`` the leaves are tracers and validation is
skipped (it already happened at the boundary where the user handed the values in).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

import jax
import numpy as np

__all__ = ["ConfigError", "Interrupted", "concrete", "suggest", "TRACER_ERRORS", "first_line"]


class ConfigError(ValueError):
    """Bad input: the message names the field and the fix."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C in a long computation. ``partial`` is what it had finished (JSON-shaped: the
    candidates tuned, the seeds run, ...) or ``None``; the CLI writes it to ``--out/partial.json``.
    ``arrays`` is what it had finished as arrays, for a caller that resumes from them (a Monte
    Carlo's: ``(seeds done, per_seed, diverged)``), or ``None``; it is not written to ``partial.json``."""

    def __init__(self, message: str = "", partial=None, arrays=None):
        super().__init__(message)
        self.partial = partial
        self.arrays = arrays


def concrete(*values) -> list[np.ndarray] | None:
    """Return the values as NumPy arrays if all are concrete numbers, else ``None``.

    ``None`` means "being traced (or a pytree placeholder): do not validate here".
    """
    out = []
    for v in values:
        if isinstance(v, jax.core.Tracer) or isinstance(v, (bool, np.bool_)):
            return None
        if not isinstance(v, (int, float, list, tuple, np.ndarray, np.generic, jax.Array)):
            return None
        try:
            out.append(np.asarray(v, dtype=float))
        except (TypeError, ValueError):
            return None
    return out


def suggest(name: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest known name, or an empty string."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


#: What JAX raises when a user's function does with a traced array what only a concrete one allows
#: (a Python ``if`` on it, a NumPy function, ``int()``): caught where the user's function is traced
#: and re-raised as one :class:`ConfigError` naming the fix.
TRACER_ERRORS = (jax.errors.TracerBoolConversionError, jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError,
                 jax.errors.TracerIntegerConversionError)


def first_line(err: BaseException, limit: int = 200) -> str:
    """The first line of ``err``'s message (at most ``limit`` characters), for a one-line error."""
    text = str(err).strip()
    return text.splitlines()[0][:limit] if text else ""

