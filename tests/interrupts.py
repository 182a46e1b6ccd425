"""A Ctrl-C for the resume tests: a progress callback that raises ``KeyboardInterrupt`` once, at the first
finished chunk, and then passes progress on as the wrapped one would."""

from __future__ import annotations


def ctrl_c_once():
    """``wrap(progress)``: the progress callback to hand on; the first call of any wrapped one raises."""
    armed = [True]

    def wrap(progress):
        def ctrl_c_after_a_chunk(done, total):
            if armed:
                armed.clear()
                raise KeyboardInterrupt
            if progress is not None:
                progress(done, total)

        return ctrl_c_after_a_chunk

    return wrap
