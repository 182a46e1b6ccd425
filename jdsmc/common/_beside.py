"""Independent work on a second thread while this one works: :func:`beside`.

XLA:CPU runs a device's loop on one thread, so a ``jdsmc tune`` on one CPU device keeps one core
busy while the tuner steps, and the paper's gains, which do not depend on the tune, can be judged
on the other core meanwhile (their programs compiled there too). The results are the ones a
sequential run gives, bit for bit: the same programs on the same inputs, only on another thread.

The work runs on the thread only where that holds: in a one-process run (in a multi-process run
every process must issue its collective programs in the same order) and where the caller's
thread-local JAX settings (``with jax.enable_x64(True):`` and the like, which a new thread does not
inherit) are the new thread's; otherwise :meth:`Beside.result` runs it on the caller's thread.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from jdsmc.common._distributed import process_count

try:
    from jax._src.config import trace_context as _jax_trace_context
except ImportError:  # a JAX without the private helper: the work runs on the caller's thread
    _jax_trace_context = None

__all__ = ["Beside", "StoppedError", "beside"]

T = TypeVar("T")


class StoppedError(Exception):
    """Raised by the ``check`` a :func:`beside` work calls, once its result is no longer wanted."""


def _trace_context():
    """The JAX settings a program is traced under, as this thread sees them (``None``: unknown)."""
    return None if _jax_trace_context is None else _jax_trace_context()


class Beside(Generic[T]):
    """A work running beside the caller (:func:`beside`)."""

    def __init__(self, work: Callable[[Callable[[], None]], T]):
        self._work, self._stop, self._out = work, threading.Event(), None
        self._thread = None
        context = _trace_context()
        if context is not None and process_count() == 1:
            self._thread = threading.Thread(target=self._run, args=(context,), name="jdsmc-beside", daemon=False)
            self._thread.start()

    def check(self) -> None:
        """What the work calls between its units: raises :class:`StoppedError` once its result is not wanted."""
        if self._stop.is_set():
            raise StoppedError("the work beside was stopped")

    def _run(self, context) -> None:
        if _trace_context() != context:  # the caller traces under settings this thread does not have
            return
        try:
            self._out = (True, self._work(self.check))
        except BaseException as err:  # noqa: BLE001  (handed to the caller by result())
            self._out = (False, err)

    def result(self) -> T:
        """The work's value, once it is done (its exception, raised here, if it raised one)."""
        if self._thread is not None:
            self._thread.join()
        if self._out is None:  # not run beside (or the thread declined): run it here
            self._out = (True, self._work(self.check))
        ok, value = self._out
        if not ok:
            raise value
        return value

    def stop(self) -> None:
        """Stop the work at its next ``check()`` and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()


@contextlib.contextmanager
def beside(work: Callable[[Callable[[], None]], T]) -> Iterator[Beside[T]]:
    """Run ``work(check)`` on a second thread while the ``with`` body runs.

    Args:
        work: the independent work; it calls ``check()`` between its units (a cell, a margin), which
            raises :class:`StoppedError` once its result is not wanted, so that it stops within one unit.

    Yields:
        A :class:`Beside`: ``result()`` waits for the work and returns its value (or raises its
        exception). Leaving the body (normally or by an exception, a Ctrl-C among them) stops
        the work at its next ``check()`` and waits for it; a result taken before is kept.
    """
    job = Beside(work)
    try:
        yield job
    finally:
        job.stop()
