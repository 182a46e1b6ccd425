"""python-control interop: the linearised loop of the margins (docs/margins.md) as ``control.StateSpace``.

    loop = tuning.margins.loop_of(scn, scn.law, scn.params)
    ss = jdsmc.output.to_statespace(loop)        # .controller, .plant, .loop, each with dt = T
    gm, pm, wcg, wcp = control.margin(ss.loop)    # python-control's own margins of the same loop

python-control is optional at run time: without it, one clear error says how to install it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from jdsmc.common._errors import ConfigError

__all__ = ["LoopStateSpace", "to_statespace"]


class LoopStateSpace(NamedTuple):
    """``controller`` K: measured ``(alpha, omega)`` -> ``u``; ``plant`` P: ``u`` -> ``(alpha, omega)``;
    ``loop`` L = -K P, the return ratio at the actuator input in python-control's negative-feedback
    convention (the closed loop is ``u = K P u``). Discrete, ``dt = T``."""

    controller: Any
    plant: Any
    loop: Any


def to_statespace(loop) -> LoopStateSpace:
    """The :class:`jdsmc.analysis.LinearLoop` ``loop`` as python-control state-space systems.

    Args:
        loop: a :class:`~jdsmc.analysis.LinearLoop` (``tuning.margins.loop_of``).

    Returns:
        A :class:`LoopStateSpace` of ``control.StateSpace`` objects with ``dt = loop.T``.

    Raises:
        ConfigError: python-control is not installed.
    """
    try:
        import control
    except ImportError:
        raise ConfigError("jdsmc.output._interop needs python-control: pip install control (or pip install 'jdsmc[test]')") from None
    Ak, Bk, Ck, Dk = (np.asarray(a, float) for a in (loop.Ak, loop.Bk, loop.Ck, loop.Dk))
    G, F = np.asarray(loop.G, float), np.asarray(loop.F, float)
    n, m = G.shape[0], Ak.shape[0]
    K = control.StateSpace(Ak.reshape(m, m), Bk.reshape(m, 2), Ck.reshape(1, m), Dk.reshape(1, 2), loop.T)
    P = control.StateSpace(G, F.reshape(n, 1), np.eye(2, n), np.zeros((2, 1)), loop.T)
    A, B, C = (np.asarray(a, float) for a in loop.open_loop())
    L = control.StateSpace(A, B.reshape(-1, 1), -C.reshape(1, -1), np.zeros((1, 1)), loop.T)
    return LoopStateSpace(controller=K, plant=P, loop=L)
