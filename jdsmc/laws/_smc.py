r"""The paper's sliding-mode laws (docs/model.md §3, paper eq. 4-10): ``improved`` and ``traditional``.

With ``Ce = [c1, 1]``, ``CeF = Ce F`` and ``R = [r, rd]``, one step of the law is, in this order::

    R1(k)    = 2 R(k) - R(k-1)                               # linear extrapolation, R(-1) := R(0)
    e(k)     = r(k) - alpha(k)
    theta(k) = theta(k-1) + c2 T e(k-1)                      # theta(0) = 0
    s(k)     = Ce (R(k) - x(k)) + theta(k)
    dhat(k)  = dhat(k-1) + g/CeF ((1-qT) s(k-1) - eps T sw(s(k-1)) - s(k))   # dhat(0) = 0
    u(k)     = -dhat(k) + (Ce R1 - Ce G x - (1-qT) s + eps T sw(s) + theta + c2 T e) / CeF

so that, without disturbance, ``s(k+1) = (1-qT) s(k) - eps T sw(s(k))`` (the discrete exponential
reaching law, eq. 7). ``traditional`` is the same law with ``c2 = 0, g = 0`` pinned.

Two options beyond the paper (static settings of the law, defaults = the paper):

* ``observer_input = "applied"``: the observer's innovation also subtracts what the limiter took
  away at the previous step, ``dhat(k) = dhat(k-1) + g ((target(k-1) - s(k)) / CeF - (u_applied(k-1)
  - u(k-1)))``. With the paper's update, a rate or position limit that cannot follow ``u`` is
  "estimated" as disturbance, fed back, and winds up (docs/design.md, "Actuator-aware observer").
  The controller is assumed to know its limiter's output, not the actuator's lag state.
* ``integral = "conditional"``: ``theta`` does not integrate while the limiter was active at
  ``k - 1`` (``u_applied(k-1) != u(k-1)``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError, concrete, suggest
from jdsmc.common._zoh import dot
from jdsmc.laws._base import OPTIONS, Law, LawInput, Signals
from jdsmc.laws._params import Param, make_params_type

if TYPE_CHECKING:  # annotations only: the laws do not depend on the plant module
    from jdsmc.plants._linear import DiscretePlant

__all__ = [
    "Gains",
    "GAIN_NAMES",
    "IMPROVED",
    "TRADITIONAL",
    "PAPER_IMPROVED",
    "PAPER_TRADITIONAL",
    "check_feasible",
    "smc_law",
    "power",
    "ReachingLaw",
    "EXPONENTIAL",
    "POWER_RATE",
    "SUPER_TWISTING",
    "POWER_RATE_LAW",
    "SUPER_TWISTING_LAW",
    "PowerRateParams",
    "SuperTwistingParams",
    "LawCoefficients",
    "ControllerState",
]

#: |CeF| below this is treated as singular: the law divides by CeF.
CEF_MIN = 1e-9


@make_params_type
class Gains:
    """The five gains of the improved law.

    ``c1 > 0`` [1/s] surface slope, ``c2 >= 0`` [1/s^2] integral gain, ``q > 0`` [1/s] reaching
    rate (with ``qT < 1``, checked against a plant by :func:`check_feasible`), ``eps >= 0``
    [deg/s] switching gain, ``0 <= g < 2`` observer gain (the paper's proof assumes ``0 < g < 1``;
    the observer recursion ``dtilde(k+1) = (1-g) dtilde(k) + ...`` is stable for ``0 < g < 2``).

    Constructible from traced values (inside ``jit``/``grad``); range checks apply to concrete values.
    """

    PARAMS = (
        Param("c1", 5.0, lower=0.0, lower_open=True, unit="1/s", doc="the sliding surface slope"),
        Param("c2", 1.0, unit="1/s^2", doc="the integral gain; 0 disables the integral term"),
        Param("q", 2.0, lower=0.0, lower_open=True, upper=1.0, per_T=True, unit="1/s", doc="the reaching rate"),
        Param("eps", 1.0, unit="deg/s", doc="the switching gain"),
        Param("g", 0.95, upper=2.0, doc="the observer gain; 0 disables the observer"),
    )

    c1: jax.Array
    c2: jax.Array
    q: jax.Array
    eps: jax.Array
    g: jax.Array

    def __post_init__(self):
        for p in self.PARAMS:
            vals = concrete(getattr(self, p.name))
            if vals is None:
                return
            for v in np.atleast_1d(vals[0]).reshape(-1):
                why = p.check(float(v))
                if why:
                    raise ConfigError(f"gain {p.name} = {float(v)}: {why} ({p.doc})")

    def as_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in GAIN_NAMES}

    @classmethod
    def from_dict(cls, d: dict) -> Gains:
        for k in d:
            if k not in GAIN_NAMES:
                raise ConfigError(f"unknown gain {k!r}{suggest(k, GAIN_NAMES)}; gains are {', '.join(GAIN_NAMES)}")
        missing = [n for n in GAIN_NAMES if n not in d]
        if missing:
            raise ConfigError(f"missing gain(s) {', '.join(missing)}; give all of {', '.join(GAIN_NAMES)}")
        return cls(**{k: d[k] for k in GAIN_NAMES})

    def replace(self, **changes) -> Gains:
        return dataclasses.replace(self, **changes)


GAIN_NAMES: tuple[str, ...] = tuple(p.name for p in Gains.PARAMS)


def check_feasible(model: DiscretePlant, gains) -> None:
    """Check that an SMC law's parameters are feasible for a model: ``qT < 1`` (laws with a ``q``) and
    ``|Ce F|`` not ~0 (the equivalent control divides by it). Concrete values only; traced values pass.

    Args:
        model: the controller's :class:`DiscretePlant`.
        gains: any SMC law's parameters (they all have ``c1``).

    Raises:
        ConfigError: naming the parameter and the fix.
    """
    vals = concrete(getattr(gains, "q", 0.0), model.T, gains.c1, model.F)
    if vals is None:
        return
    q, T, c1, F = vals
    if np.any(q * T >= 1):
        raise ConfigError(
            f"gain q = {q} with T = {T}: qT = {q * T} must be < 1 (reaching law s(k+1) = (1-qT) s(k) ...);"
            f" use q < {1 / T:g}"
        )
    if F.ndim == 1 and F.shape[0] >= 2:
        cef = c1 * F[0] + F[1]
        if np.max(np.abs(F)) < CEF_MIN:
            raise ConfigError(
                f"sampling time T = {T:g} s: the input matrix F = {F.tolist()} of the discrete plant is ~0"
                f" (|F| < {CEF_MIN:g}), so CeF = c1*F[0] + F[1] is ~0 whatever c1; use a larger T"
                " (or check the plant's input gain B)"
            )
        if np.any(np.abs(cef) < CEF_MIN) or not np.all(np.isfinite(cef)):
            raise ConfigError(
                f"gain c1 = {c1}: CeF = c1*F[0] + F[1] = {cef} is ~0, the law divides by it;"
                " change c1 (or check that the plant's input reaches the rate)"
            )


# --- scalar layout helpers ----------------------------------------------------------------------


# --- the laws: one SMC core, a reaching law each ------------------------------------------------


def power(s, p, law: Law):
    """``|s|^p sign(s)``; with a smooth switching function its docs/model.md §10 smooth variant
    ``s (s^2 + w^2)^((p-1)/2)`` (``w`` the law's width). Exact 0 at ``s = 0`` (and a zero gradient)."""
    if law.switching == "sign":
        a = jnp.abs(s)
        safe = jnp.where(a > 0, a, 1.0)
        return jnp.where(a > 0, jnp.sign(s) * safe**p, 0.0)
    w = jnp.asarray(law.width, dtype=s.dtype)
    return s * (s * s + w * w) ** ((p - 1.0) / 2.0)


class ReachingLaw(NamedTuple):
    """What distinguishes the SMC laws of docs/model.md §10: the target ``s(k+1)`` from ``s(k)``.

    ``constants(params, T)`` is hoisted out of the scan; ``target(law, constants, s, v)`` returns
    ``(linear, switching, v_next)`` with ``s(k+1) = linear - switching``, kept apart so that the
    control adds them in the paper's order (the improved law stays bit-identical to eq. 10); ``v``
    is the reaching law's own state (super-twisting's integral; the others pass it through).
    """

    constants: Callable
    target: Callable


def _exponential_target(law, k, s, v):
    a, b = k  # 1 - qT, eps T
    return a * s, b * law.switch(s), v


def _power_rate_target(law, k, s, v):
    a, b, p = k  # 1 - qT, k T, p
    return a * s, b * power(s, p, law), v


def _super_twisting_target(law, k, s, v):
    k1T, k2T, T = k
    return s + T * v, k1T * power(s, 0.5, law), v - k2T * law.switch(s)


EXPONENTIAL = ReachingLaw(lambda p, T: (1.0 - p.q * T, p.eps * T), _exponential_target)
POWER_RATE = ReachingLaw(lambda p, T: (1.0 - p.q * T, p.k * T, p.p), _power_rate_target)
SUPER_TWISTING = ReachingLaw(lambda p, T: (p.k1 * T, p.k2 * T, T), _super_twisting_target)


class LawCoefficients(NamedTuple):
    """Step-invariant numbers of the law, computed once outside the scan."""

    Ce: jax.Array  # (2,) [c1, 1]
    CeG: jax.Array  # (2,) Ce @ G
    inv_CeF: jax.Array  # () 1 / (Ce F)
    reach: tuple  # the reaching law's constants (EXPONENTIAL: 1 - qT, eps T)
    c2T: jax.Array  # () c2 T
    g_over_CeF: jax.Array  # () g / (Ce F)
    CeF: jax.Array  # () Ce F (the actuator-aware observer's correction)
    width: jax.Array  # () switching width, in the model's dtype


def _smc_prepare(reaching: ReachingLaw):
    def prepare(law: Law, params, model: DiscretePlant) -> LawCoefficients:
        """Hoist everything that does not change from step to step (``Ce``, ``CeG``, ``1/CeF``, ...)."""
        G, F, T = jnp.asarray(model.G), jnp.asarray(model.F), model.T
        c1 = jnp.asarray(params.c1, dtype=G.dtype)
        Ce = jnp.stack([c1, jnp.ones_like(c1)])
        CeF = Ce @ F
        return LawCoefficients(
            Ce=Ce,
            CeG=Ce @ G,
            inv_CeF=1.0 / CeF,
            reach=reaching.constants(params, T),
            c2T=params.c2 * T,
            g_over_CeF=params.g / CeF,
            CeF=CeF,
            width=jnp.asarray(law.width, dtype=G.dtype),
        )

    return prepare


class ControllerState(NamedTuple):
    """What the law remembers from step k-1."""

    theta: jax.Array  # theta(k-1)
    e_prev: jax.Array  # e(k-1)
    dhat: jax.Array  # dhat(k-1)
    s_pred: jax.Array  # the reaching law's target for s(k), from s(k-1)
    armed: jax.Array  # 0 at k = 0 (no observer update yet), 1 afterwards
    u_prev: jax.Array | None  # u(k-1) as commanded, for the options only (None for the paper's law)
    v: jax.Array | None  # the reaching law's own state (super-twisting's v); None where it has none


def _needs_u_prev(law: Law) -> bool:
    return law.observer_input == "applied" or law.integral == "conditional"


def _smc_init(stateful: bool):
    def init(law: Law, coef: LawCoefficients, R0: tuple) -> ControllerState:
        """``theta = dhat = 0`` (and ``v = 0``), no observer update at k = 0."""
        z = jnp.zeros_like(R0[0])
        return ControllerState(
            theta=z, e_prev=z, dhat=z, s_pred=z, armed=z, u_prev=z if _needs_u_prev(law) else None, v=z if stateful else None
        )

    return init


def _smc_step(reaching: ReachingLaw):
    def step(law: Law, coef: LawCoefficients, state: ControllerState, inp: LawInput):
        """One step of docs/model.md §3 (the module docstring), from the measured ``x`` and the command ``R``."""
        x, R, Rp = inp.x, inp.R, inp.R_prev
        R1 = (2.0 * R[0] - Rp[0], 2.0 * R[1] - Rp[1])
        e = R[0] - x[0]
        # Without a limiter (u_applied_prev is None) both options are void. With one, the aware
        # observer's correction is an exact 0 while the limiter is idle, so such runs equal the
        # paper's bit for bit (tested; docs/design.md).
        limiter = inp.u_applied_prev is not None
        e_prev = state.e_prev
        if law.integral == "conditional" and limiter:  # hold theta while the limiter was active at k-1
            e_prev = e_prev * (inp.u_applied_prev == state.u_prev).astype(e_prev.dtype)
        theta = state.theta + coef.c2T * e_prev
        s = dot(coef.Ce, (R[0] - x[0], R[1] - x[1])) + theta
        # actuator-aware: what the limiter took away at k-1 moved s(k) by CeF (u_applied - u): not disturbance
        s_pred = state.s_pred
        if law.observer_input == "applied" and limiter:
            s_pred = s_pred - coef.CeF * (inp.u_applied_prev - state.u_prev)
        dhat = state.dhat + state.armed * coef.g_over_CeF * (s_pred - s)
        linear, switching, v = reaching.target(law, coef.reach, s, state.v)
        u = -dhat + (dot(coef.Ce, R1) - dot(coef.CeG, x) - linear + switching + theta + coef.c2T * e) * coef.inv_CeF
        new = ControllerState(
            theta=theta,
            e_prev=e,
            dhat=dhat,
            s_pred=linear - switching,
            armed=jnp.ones_like(state.armed),
            u_prev=u if _needs_u_prev(law) else None,
            v=v,
        )
        return new, u, Signals(s=s, dhat=dhat, theta=theta)

    return step


def _check(law: Law, params, model: DiscretePlant) -> None:
    check_feasible(model, params)


def smc_law(name: str, params_type: type, reaching: ReachingLaw, doc: str, *, stateful: bool = False) -> Law:
    """An SMC law of docs/model.md §10: §3's surface, equivalent control and observer, with ``reaching``."""
    return Law(
        name=name,
        params_type=params_type,
        init_fn=_smc_init(stateful),
        step_fn=_smc_step(reaching),
        prepare_fn=_smc_prepare(reaching),
        check_fn=_check,
        settings=tuple((k, allowed[0]) for k, allowed in OPTIONS.items()),  # the paper's: commanded, always
        doc=doc,
    )


IMPROVED = smc_law(
    "improved", Gains, EXPONENTIAL,
    "The paper's law (docs/model.md §3): integral surface, exponential reaching law, disturbance observer.",
)
TRADITIONAL = IMPROVED.replace(
    name="traditional",
    fixed=(("c2", 0.0), ("g", 0.0)),
    doc="Traditional DSMC (docs/model.md §3): the improved law with c2 = 0 (no integral) and g = 0 (no observer).",
)


@make_params_type
class PowerRateParams:
    """``power_rate``: ``s(k+1) = (1-qT) s(k) - k T |s(k)|^p sign(s(k))`` (docs/model.md §10)."""

    PARAMS = (
        *Gains.PARAMS[:3],
        Param("k", 1.0, lower=0.0, lower_open=True, unit="deg/s^(1-p)", doc="the power-rate gain"),
        Param("p", 0.5, lower=0.0, lower_open=True, upper=1.0, doc="the power; |s|^p shrinks the band as s -> 0"),
        Gains.PARAMS[4],
    )
    c1: jax.Array
    c2: jax.Array
    q: jax.Array
    k: jax.Array
    p: jax.Array
    g: jax.Array


@make_params_type
class SuperTwistingParams:
    """``super_twisting``: ``s(k+1) = s - k1 T |s|^(1/2) sign(s) + T v``, ``v(k+1) = v - k2 T sign(s)`` (docs/model.md §10)."""

    PARAMS = (
        *Gains.PARAMS[:2],
        Param("k1", 1.5, lower=0.0, lower_open=True, unit="(deg/s)^(1/2)", doc="the square-root gain (1.5 sqrt(L))"),
        Param("k2", 1.1, lower=0.0, lower_open=True, unit="deg/s^2", doc="the integral gain (1.1 L)"),
        Gains.PARAMS[4],
    )
    c1: jax.Array
    c2: jax.Array
    k1: jax.Array
    k2: jax.Array
    g: jax.Array


POWER_RATE_LAW = smc_law(
    "power_rate", PowerRateParams, POWER_RATE,
    "Power-rate reaching law (Gao) with the exponential term, on §3's surface and observer (docs/model.md §10).",
)
SUPER_TWISTING_LAW = smc_law(
    "super_twisting", SuperTwistingParams, SUPER_TWISTING,
    "Discrete super-twisting (explicit Euler) reaching law, on §3's surface and observer (docs/model.md §10).",
    stateful=True,
)


#: The paper's gains of Fig. 7 (improved) and Fig. 6 (traditional: c2 = 0, g = 0).
PAPER_IMPROVED = Gains(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)
PAPER_TRADITIONAL = Gains(c1=5.0, c2=0.0, q=2.0, eps=1.0, g=0.0)
