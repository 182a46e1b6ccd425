r"""Gains, switching functions and the improved discrete sliding-mode law (SPEC §3, paper eq. 4-10).

With ``Ce = [c1, 1]``, ``CeF = Ce F`` and ``R = [r, rd]``, one step of the law is, in this order::

    R1(k)    = 2 R(k) - R(k-1)                               # linear extrapolation, R(-1) := R(0)
    e(k)     = r(k) - alpha(k)
    theta(k) = theta(k-1) + c2 T e(k-1)                      # theta(0) = 0
    s(k)     = Ce (R(k) - x(k)) + theta(k)
    dhat(k)  = dhat(k-1) + g/CeF ((1-qT) s(k-1) - eps T sw(s(k-1)) - s(k))   # dhat(0) = 0
    u(k)     = -dhat(k) + (Ce R1 - Ce G x - (1-qT) s + eps T sw(s) + theta + c2 T e) / CeF

so that, without disturbance, ``s(k+1) = (1-qT) s(k) - eps T sw(s(k))`` (the discrete exponential
reaching law, eq. 7). Traditional DSMC is the special case ``c2 = 0, g = 0``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.errors import ConfigError, concrete, suggest
from jdsmc.plant import DiscretePlant

__all__ = [
    "Gains",
    "SWITCHING",
    "switch",
    "LawCoefficients",
    "law_coefficients",
    "ControllerState",
    "init_controller",
    "control_step",
    "check_feasible",
    "PAPER_IMPROVED",
    "PAPER_TRADITIONAL",
]

#: |CeF| below this is treated as singular: the law divides by CeF.
CEF_MIN = 1e-9


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Gains:
    """The five gains of the improved law.

    ``c1 > 0`` [1/s] surface slope, ``c2 >= 0`` [1/s^2] integral gain, ``q > 0`` [1/s] reaching
    rate (with ``qT < 1``, checked against a plant by :func:`check_feasible`), ``eps >= 0``
    [deg/s] switching gain, ``0 <= g < 2`` observer gain (the paper's proof assumes ``0 < g < 1``;
    the observer recursion ``dtilde(k+1) = (1-g) dtilde(k) + ...`` is stable for ``0 < g < 2``).

    Constructible from traced values (inside ``jit``/``grad``); range checks apply to concrete values.
    """

    c1: jax.Array
    c2: jax.Array
    q: jax.Array
    eps: jax.Array
    g: jax.Array

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, int) and not isinstance(v, bool):
                object.__setattr__(self, f.name, float(v))
        vals = concrete(self.c1, self.c2, self.q, self.eps, self.g)
        if vals is None:
            return
        rules = {
            "c1": (lambda v: v > 0, "> 0 (the sliding surface slope)"),
            "c2": (lambda v: v >= 0, ">= 0 (the integral gain; 0 disables the integral term)"),
            "q": (lambda v: v > 0, "> 0 (the reaching rate; also qT < 1)"),
            "eps": (lambda v: v >= 0, ">= 0 (the switching gain, deg/s)"),
            "g": (lambda v: (v >= 0) & (v < 2), "in [0, 2) (the observer gain; 0 disables the observer)"),
        }
        for (name, (ok, allowed)), v in zip(rules.items(), vals, strict=True):
            if not np.all(np.isfinite(v)):
                raise ConfigError(f"gain {name} = {v}: must be finite, {allowed}")
            if not np.all(ok(v)):
                raise ConfigError(f"gain {name} = {v}: must be {allowed}")

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: dict) -> Gains:
        names = [f.name for f in dataclasses.fields(cls)]
        for k in d:
            if k not in names:
                raise ConfigError(f"unknown gain {k!r}{suggest(k, names)}; gains are {', '.join(names)}")
        missing = [n for n in names if n not in d]
        if missing:
            raise ConfigError(f"missing gain(s) {', '.join(missing)}; give all of {', '.join(names)}")
        return cls(**{k: d[k] for k in names})

    def replace(self, **changes) -> Gains:
        return dataclasses.replace(self, **changes)


#: The paper's gains of Fig. 7 (improved) and Fig. 6 (traditional: c2 = 0, g = 0).
PAPER_IMPROVED = dict(c1=5.0, c2=1.0, q=2.0, eps=1.0, g=0.95)
PAPER_TRADITIONAL = dict(c1=5.0, c2=0.0, q=2.0, eps=1.0, g=0.0)


def check_feasible(model: DiscretePlant, gains: Gains) -> None:
    """Raise :class:`ConfigError` unless ``qT < 1`` and ``|Ce F|`` is not ~0 (concrete values only)."""
    vals = concrete(gains.q, model.T, gains.c1, model.F)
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
        if np.any(np.abs(cef) < CEF_MIN) or not np.all(np.isfinite(cef)):
            raise ConfigError(
                f"gain c1 = {c1}: CeF = c1*F[0] + F[1] = {cef} is ~0, the law divides by it;"
                " change c1 (or check that the plant's input reaches the rate)"
            )


# --- switching functions (SPEC §6) -----------------------------------------------------------

SWITCHING = ("sign", "sat", "tanh", "frac")


def switch(s: jax.Array, kind: str, width) -> jax.Array:
    """Switching function ``sw(s)``: ``sign`` (the deployed law), ``sat(s/width)``, ``tanh(s/width)``
    or ``s / (|s| + width)``. ``kind`` is static (it changes the graph); ``width`` is a traced leaf,
    so annealing it during tuning does not recompile. ``width`` is ignored by ``sign``.
    """
    if kind == "sign":
        return jnp.sign(s)
    if kind == "sat":
        return jnp.clip(s / width, -1.0, 1.0)
    if kind == "tanh":
        return jnp.tanh(s / width)
    if kind == "frac":
        return s / (jnp.abs(s) + width)
    raise ConfigError(f"switching = {kind!r}: must be one of {', '.join(SWITCHING)}")


# --- the law --------------------------------------------------------------------------------


class LawCoefficients(NamedTuple):
    """Step-invariant numbers of the law, computed once outside the scan."""

    G: jax.Array  # (2, 2) model state matrix
    Ce: jax.Array  # (2,) [c1, 1]
    CeG: jax.Array  # (2,) Ce @ G
    inv_CeF: jax.Array  # () 1 / (Ce F)
    a: jax.Array  # () 1 - qT
    b: jax.Array  # () eps T
    c2T: jax.Array  # () c2 T
    g_over_CeF: jax.Array  # () g / (Ce F)
    width: jax.Array  # () switching width


def law_coefficients(model: DiscretePlant, gains: Gains, width=1.0) -> LawCoefficients:
    """Hoist everything that does not change from step to step (``Ce``, ``CeG``, ``1/CeF``, ...)."""
    G, F, T = jnp.asarray(model.G), jnp.asarray(model.F), model.T
    c1 = jnp.asarray(gains.c1, dtype=G.dtype)
    Ce = jnp.stack([c1, jnp.ones_like(c1)])
    CeF = Ce @ F
    return LawCoefficients(
        G=G,
        Ce=Ce,
        CeG=Ce @ G,
        inv_CeF=1.0 / CeF,
        a=1.0 - gains.q * T,
        b=gains.eps * T,
        c2T=gains.c2 * T,
        g_over_CeF=gains.g / CeF,
        width=jnp.asarray(width, dtype=G.dtype),
    )


def dot(a, b):
    """``sum_j a[j] b[j]`` for short vectors given as arrays or tuples of scalars.

    Why: the simulator keeps each state component as its own scalar (a tuple, not a (2,) array),
    so that under ``vmap`` every component is a contiguous (B,) array; a per-seed ``@`` on a (2,)
    array would become strided access and tiny batched matrix products on CPU. The unrolled sum
    stays elementwise over the seed axis and fuses with the rest of the step.
    """
    out = a[0] * b[0]
    for j in range(1, len(b)):
        out = out + a[j] * b[j]
    return out


def matvec(G, z) -> tuple:
    """``G @ z`` for a small square ``G`` ((n, n) array or nested tuple) and a tuple ``z``."""
    return tuple(dot(G[i], z) for i in range(len(z)))


class ControllerState(NamedTuple):
    """What the law remembers from step k-1."""

    theta: jax.Array  # theta(k-1)
    e_prev: jax.Array  # e(k-1)
    dhat: jax.Array  # dhat(k-1)
    s_pred: jax.Array  # (1-qT) s(k-1) - eps T sw(s(k-1)): the reaching law's prediction of s(k)
    armed: jax.Array  # 0 at k = 0 (no observer update yet), 1 afterwards
    R_prev: tuple  # (r(k-1), rd(k-1))


def init_controller(R0: tuple) -> ControllerState:
    """State before step 0: ``theta = dhat = 0``, ``R(-1) := R(0)``, no observer update at k = 0.

    ``R0 = (r(0), rd(0))``.
    """
    z = jnp.zeros_like(R0[0])
    return ControllerState(theta=z, e_prev=z, dhat=z, s_pred=z, armed=z, R_prev=tuple(R0))


class LawOutput(NamedTuple):
    u: jax.Array
    s: jax.Array
    dhat: jax.Array
    theta: jax.Array


def control_step(
    coef: LawCoefficients, state: ControllerState, x: tuple, R: tuple, *, switching: str
) -> tuple[ControllerState, LawOutput]:
    """One step of the law of SPEC §3 from the measured state ``x = (alpha, omega)`` and the
    command ``R = (r, rd)`` (tuples of scalars, see :func:`dot`)."""
    R1 = (2.0 * R[0] - state.R_prev[0], 2.0 * R[1] - state.R_prev[1])
    e = R[0] - x[0]
    theta = state.theta + coef.c2T * state.e_prev
    s = dot(coef.Ce, (R[0] - x[0], R[1] - x[1])) + theta
    dhat = state.dhat + state.armed * coef.g_over_CeF * (state.s_pred - s)
    sw = switch(s, switching, coef.width)
    u = -dhat + (dot(coef.Ce, R1) - dot(coef.CeG, x) - coef.a * s + coef.b * sw + theta + coef.c2T * e) * coef.inv_CeF
    new = ControllerState(
        theta=theta,
        e_prev=e,
        dhat=dhat,
        s_pred=coef.a * s - coef.b * sw,
        armed=jnp.ones_like(state.armed),
        R_prev=tuple(R),
    )
    return new, LawOutput(u=u, s=s, dhat=dhat, theta=theta)
