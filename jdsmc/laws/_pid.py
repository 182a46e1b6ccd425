r"""``pid``: the industry baseline of docs/model.md §10 (not a sliding-mode law).

.. math::

    e(k) = r(k) - \alpha(k), \quad I(k) = I(k-1) + T e(k-1), \; I(0) = 0,

    u(k) = s_b \left(K_p e(k) + K_i I(k) + K_d (\dot r(k) - \omega(k))\right), \quad s_b = \mathrm{sign}(F_1),

with the derivative on the measured rate (no derivative kick) and ``s_b = -1`` for the pitch plant,
so that positive gains stabilise.

**Anti-windup: conditional integration** (``integral = "conditional"``, this law's default): the
integrator holds, ``I(k) = I(k-1)``, when the flight software's limiter was active at ``k - 1``
(``u_applied(k-1) != u(k-1)``), the same rule as the SMC laws' ``integral = "conditional"``. Without
a limiter the rule is void and the law is the plain PID above. ``integral = "always"`` switches the
anti-windup off (to show what it prevents; tests/test_new_laws.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

from jdsmc.laws._base import Law, LawInput, Signals
from jdsmc.laws._params import Param, make_params_type

if TYPE_CHECKING:  # annotations only: the laws do not depend on the plant module
    from jdsmc.plants._linear import DiscretePlant

__all__ = ["PidParams", "PID", "PidCoefficients", "PidState"]


@make_params_type
class PidParams:
    """``Kp`` [deg/deg], ``Ki`` [1/s], ``Kd`` [s], all ``>= 0``."""

    PARAMS = (
        Param("Kp", 5.0, unit="deg/deg", doc="the proportional gain"),
        Param("Ki", 5.0, unit="1/s", doc="the integral gain"),
        Param("Kd", 2.0, unit="s", doc="the derivative gain (on the measured rate)"),
    )
    Kp: jax.Array
    Ki: jax.Array
    Kd: jax.Array


class PidCoefficients(NamedTuple):
    sb_Kp: jax.Array
    sb_Ki: jax.Array
    sb_Kd: jax.Array
    T: jax.Array


class PidState(NamedTuple):
    I: jax.Array  # noqa: E741 -- I(k-1)
    e_prev: jax.Array  # e(k-1)
    u_prev: jax.Array  # u(k-1) as commanded (the anti-windup compares it with the limiter's output)


def _prepare(law: Law, params: PidParams, model: DiscretePlant) -> PidCoefficients:
    F = jnp.asarray(model.F)
    sb = jnp.where(F[1] < 0, -1.0, 1.0).astype(F.dtype)
    return PidCoefficients(sb_Kp=sb * params.Kp, sb_Ki=sb * params.Ki, sb_Kd=sb * params.Kd, T=jnp.asarray(model.T, F.dtype))


def _init(law: Law, coef: PidCoefficients, R0: tuple) -> PidState:
    z = jnp.zeros_like(R0[0])
    return PidState(I=z, e_prev=z, u_prev=z)


def _step(law: Law, coef: PidCoefficients, state: PidState, inp: LawInput):
    x, R = inp.x, inp.R
    e = R[0] - x[0]
    inc = coef.T * state.e_prev
    if law.integral == "conditional" and inp.u_applied_prev is not None:
        inc = inc * (inp.u_applied_prev == state.u_prev).astype(inc.dtype)
    integral = state.I + inc
    u = coef.sb_Kp * e + coef.sb_Ki * integral + coef.sb_Kd * (R[1] - x[1])
    return PidState(I=integral, e_prev=e, u_prev=u), u, Signals(s=e, dhat=jnp.zeros_like(e), theta=integral)


PID = Law(
    name="pid",
    params_type=PidParams,
    init_fn=_init,
    step_fn=_step,
    prepare_fn=_prepare,
    settings=(("integral", "conditional"),),  # no observer: no observer_input
    switches=False,
    doc="PID on the tracking error, derivative on the measured rate, conditional-integration anti-windup (docs/model.md §10).",
)
