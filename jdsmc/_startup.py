"""A Ctrl-C while jdsmc starts: held until its imports are done, then honoured.

Importing jdsmc imports JAX (a second or two). A Ctrl-C in that window used to land anywhere: inside
an import (a 24-line traceback), inside jaxlib's extension start-up (an ``ImportError`` that hides
the interrupt), or in a garbage-collection callback, where Python prints "Exception ignored" and the
interrupt is lost and the command runs on. While the imports run, SIGINT only notes the Ctrl-C
(where its handler is Python's default, in the main thread; someone else's handler is left alone).
An ordinary ``import jdsmc`` then raises :class:`KeyboardInterrupt` as it returns; the ``jdsmc``
command keeps the note until its :func:`jdsmc.cli.main` takes it (:func:`take`), inside the
handling that exits 130 with one line.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

__all__ = ["hold", "release", "take", "is_command"]

_held = {"previous": None, "pending": False}


def is_command() -> bool:
    """Whether this process is the ``jdsmc`` command (its console script, or ``python -m jdsmc.cli``)."""
    if os.path.basename(sys.argv[0] if sys.argv else "") in ("jdsmc", "jdsmc.exe"):
        return True
    argv = list(getattr(sys, "orig_argv", []))
    return "-m" in argv[:-1] and argv[argv.index("-m") + 1] in ("jdsmc.cli", "jdsmc")


def hold() -> None:
    """From here on a Ctrl-C is noted, not raised (module docstring)."""
    if threading.current_thread() is not threading.main_thread() or _held["previous"] is not None:
        return
    try:
        previous = signal.getsignal(signal.SIGINT)
    except (ValueError, OSError):  # no signals here (an embedded interpreter)
        return
    if previous is not signal.default_int_handler:
        return

    def note(signum, frame):
        _held["pending"] = True

    signal.signal(signal.SIGINT, note)
    _held["previous"] = previous


def take() -> bool:
    """Python's own SIGINT handler back, and whether a Ctrl-C came while it was held."""
    previous, _held["previous"] = _held["previous"], None
    if previous is not None:
        signal.signal(signal.SIGINT, previous)
    pending, _held["pending"] = _held["pending"], False
    return pending


def release() -> None:
    """The end of ``import jdsmc``: for the ``jdsmc`` command nothing yet (its ``main`` takes the
    note); for any other importer the handler back and a held Ctrl-C raised now."""
    if is_command():
        return
    if take():
        raise KeyboardInterrupt("interrupted while jdsmc was being imported")
