r"""The loop of a law at rest as a linear system (docs/model.md §14).

:func:`linearize` differentiates one step of any law (the interface of :mod:`jdsmc.laws`) at rest
(``x = 0``, ``R = 0``, its initial state, which must be an equilibrium) into a discrete LTI
controller ``K`` from the measured ``x`` to ``u``:

.. math::

    \xi(k+1) = A_k \xi(k) + B_k x(k), \qquad u(k) = C_k \xi(k) + D_k x(k),

with the switching function replaced by its smooth version at width ``w`` (``sat``, slope ``1/w``,
for a ``sign`` law: margins inside the boundary layer). With the plant ``x(k+1) = G x(k) + F u_in(k)``
(the design model, a true plant, or a plant with an actuator lag state, measured ``x = z[:2]``) the
open loop from ``u_in`` to ``u`` is ``H = K P`` and the loop transfer is ``L = -H``: closing
``u_in = u`` is negative feedback of ``L``, the closed loop's poles are the zeros of ``1 + L``.

Controller states that nothing drives or that never reach ``u`` (the observer of a law with
``g = 0``, say) are removed first (a minimal realisation, SVD of the controllability and
observability matrices in float64): their eigenvalue 1 is not an instability of the loop.
:mod:`jdsmc.analysis` computes the margins of such a :class:`LinearLoop`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jdsmc.common._errors import ConfigError, concrete
from jdsmc.laws import Law, LawInput
from jdsmc.plants._linear import DiscretePlant
from jdsmc.plants._protocol import TruePlant
from jdsmc.plants._truth import true_plant

__all__ = ["LinearLoop", "controller", "linearize", "design_loop", "minimal_controller64", "minimal_part", "loop_response"]


class LinearLoop(NamedTuple):
    """The loop at rest: controller ``(Ak, Bk, Ck, Dk)`` (minimal), plant ``(G, F)`` with the
    measured ``x = z[:2]``, sampling time ``T``. Arrays; ``Bk`` (m, 2), ``Ck`` (m,), ``Dk`` (2,)."""

    Ak: jax.Array
    Bk: jax.Array
    Ck: jax.Array
    Dk: jax.Array
    G: jax.Array
    F: jax.Array
    T: float

    def open_loop(self):
        """``(A, B, C)`` of ``H = K P`` from ``u_in`` to ``u`` (``D = 0``: the plant is strictly
        proper); ``L = -H``. States ``[z, xi]``."""
        n, m = self.G.shape[0], self.Ak.shape[0]
        Cp = jnp.eye(2, n, dtype=self.G.dtype)
        A = jnp.zeros((n + m, n + m), self.G.dtype).at[:n, :n].set(self.G).at[n:, :n].set(self.Bk @ Cp).at[n:, n:].set(self.Ak)
        B = jnp.zeros(n + m, self.G.dtype).at[:n].set(self.F)
        C = jnp.concatenate([self.Dk @ Cp, self.Ck])
        return A, B, C

    def closed_loop(self, k=1.0) -> jax.Array:
        """The closed loop's matrix with the loop gain ``k`` (``u_in = k u``)."""
        A, B, C = self.open_loop()
        return A + k * jnp.outer(B, C)

    def response(self, theta: jax.Array) -> jax.Array:
        """``L(exp(j theta))`` (complex, the shape of ``theta``)."""
        return loop_response(*self.open_loop(), jnp.asarray(theta, self.G.dtype))


def solve_small(M: jax.Array, b: jax.Array) -> jax.Array:
    """``M^-1 b`` for a small square ``M`` (n static), as LAPACK's ``getrf``/``getrs`` compute it
    (partial pivoting on ``|re| + |im|``, multipliers by the pivot's reciprocal, column-oriented
    substitution), written out in array operations: no LAPACK call in the program. A batched
    LAPACK solve over a few million frequency points sometimes never returned on XLA:CPU (every
    thread idle; docs/readiness.md); this one has nothing to wait for."""
    n = M.shape[0]
    a = jnp.concatenate([M, b[:, None]], axis=1)
    rows = jnp.arange(n)
    size = (lambda v: jnp.abs(v.real) + jnp.abs(v.imag)) if jnp.iscomplexobj(a) else jnp.abs  # noqa: E731
    for k in range(n):
        p = jnp.argmax(jnp.where(rows >= k, size(a[:, k]), -1.0))  # the first largest entry at or below row k
        a = a[jnp.where(rows == k, p, jnp.where(rows == p, k, rows))]
        f = jnp.where(rows > k, a[:, k] * (1.0 / a[k, k]), 0.0)
        a = a - f[:, None] * a[k][None, :]
    x = a[:, n]
    for k in reversed(range(n)):
        xk = x[k] / a[k, k]
        x = jnp.where(rows < k, x - xk * a[:, k], x).at[k].set(xk)
    return x


@functools.partial(jax.jit, static_argnames="lapack")
def loop_response(A, B, C, theta, *, lapack: bool = True):
    """``L(exp(j theta)) = -C (zI - A)^-1 B`` of the open loop ``(A, B, C)``, the shape of ``theta``.
    ``lapack=False`` solves by :func:`solve_small` (the batched margins over many plants): the same
    algorithm, rounded in another order (1e-6 relative apart where ``zI - A`` is nearly singular,
    about 1e-11 rad from z = 1 with the super-twisting's double integrator; the conditioning's limit)."""
    n = A.shape[0]
    ctype = jnp.complex128 if A.dtype == jnp.float64 else jnp.complex64
    solve = jnp.linalg.solve if lapack else solve_small

    def one(th):
        z = jnp.exp(1j * th.astype(ctype))
        x = solve(z * jnp.eye(n, dtype=ctype) - A.astype(ctype), B.astype(ctype))
        return -(C.astype(ctype) @ x)

    return jax.vmap(one)(jnp.ravel(theta)).reshape(jnp.shape(theta))


def _smooth(law: Law, width) -> Law:
    """The law with its switching function smooth at ``width`` (``sign`` -> ``sat``)."""
    kind = "sat" if law.switching == "sign" else law.switching
    return law.replace(switching=kind, width=width if width is not None else law.width)


def controller(law: Law, params, model: DiscretePlant, *, width=None):
    """``(Ak, Bk, Ck, Dk)`` of the law's step at rest (module docstring), full order: the state
    at rest is where the law's state settles with ``x = 0``, ``R = 0`` (within 3 steps)."""
    law = _smooth(law, width)
    coef = law.prepare(params, model)
    dtype = jnp.asarray(model.G).dtype
    zero = jnp.zeros((), dtype)
    state0 = law.init(coef, (zero, zero))
    xi0, unravel = ravel_pytree(state0)
    if xi0.size == 0:  # a law without state (a static gain): ravel gives the default float dtype
        xi0 = jnp.zeros(0, dtype)

    def step(xi, x):
        st, u, _ = law.step(coef, unravel(xi), LawInput((x[0], x[1]), (zero, zero), (zero, zero), None))
        return ravel_pytree(st)[0].astype(dtype), u

    x0 = jnp.zeros(2, dtype)
    # the state at rest: where the state settles with x = 0 (a law's first step may differ: the
    # observer is armed after step 0); three steps, checked where the values are concrete
    for _ in range(3):
        xi_prev = xi0
        xi0, u0 = step(xi0, x0)
    vals = concrete(xi0, xi_prev, u0)
    if vals is not None and not (np.allclose(vals[0], vals[1], atol=1e-12) and abs(float(vals[2])) < 1e-12):
        raise ConfigError(f"margins: law {law.name or 'user law'}: its state does not settle at rest (x = 0, r = 0) within 3 steps;"
                          " the loop cannot be linearised there")
    (Ak, Bk), (Ck, Dk) = jax.jacfwd(step, argnums=(0, 1))(xi0, x0)
    return Ak, Bk, Ck, Dk


def minimal_part(Ak, Bk, Ck, tol=1e-10):
    """The controllable and observable part of ``(Ak, Bk, Ck)`` (orthonormal projections)."""
    Ak, Bk, Ck = (np.asarray(a, dtype=np.float64) for a in (Ak, Bk, Ck))
    m = Ak.shape[0]
    if m == 0:
        return Ak, Bk, Ck
    ctrb = np.hstack([np.linalg.matrix_power(Ak, i) @ Bk for i in range(m)])
    U, S, _ = np.linalg.svd(ctrb)
    r = int(np.sum(S > tol * max(S[0], 1e-300))) if S.size else 0
    Q = U[:, :r]
    Ak, Bk, Ck = Q.T @ Ak @ Q, Q.T @ Bk, Ck @ Q
    if r == 0:
        return Ak, Bk, Ck
    obsv = np.vstack([Ck @ np.linalg.matrix_power(Ak, i) for i in range(r)])
    _, S, Vt = np.linalg.svd(obsv)
    ro = int(np.sum(S > tol * max(S[0], 1e-300))) if S.size else 0
    Q = Vt[:ro].T
    return Q.T @ Ak @ Q, Q.T @ Bk, Ck @ Q


def minimal_controller64(law: Law, params, model: DiscretePlant, width):
    """The design model and the law's minimal controller ``(Ak, Bk, Ck, Dk)`` in float64, the
    switching smooth at ``width`` (default the law's): what :func:`linearize` and
    :func:`sampled_margins` close their loops with. Call inside ``jax.enable_x64``."""
    f64 = lambda a: jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), a)  # noqa: E731
    model64 = DiscretePlant(f64(model.G), f64(model.F), f64(model.T))
    law = law.replace(width=jnp.asarray(law.width if width is None else width, jnp.float64))
    Ak, Bk, Ck, Dk = controller(law, f64(params), model64)
    Ak, Bk, Ck = minimal_part(Ak, Bk, Ck)
    return model64, (Ak, Bk, Ck, Dk)


def linearize(law: Law, params, model: DiscretePlant, plant=None, *, width=None, lag_tau=None) -> LinearLoop:
    """The loop of ``(law, params)`` on ``model`` (the controller's design model) closed through
    ``plant`` (default: the model; any plant :func:`jdsmc.plants.true_plant` takes, with a
    first-order actuator lag ``lag_tau`` s as an extra state; the winged-cone vehicle by its
    short-period linearisation), the switching function smooth at ``width`` (default: the law's)."""
    with jax.enable_x64(True):
        model64, (Ak, Bk, Ck, Dk) = minimal_controller64(law, params, model, width)
        truth = true_plant(model64 if plant is None else _linear(plant), model64.T, lag_tau)
        if not isinstance(truth, TruePlant):
            raise ConfigError("margins: this plant has no linear truth to analyse")
        return LinearLoop(Ak=jnp.asarray(Ak), Bk=jnp.asarray(Bk), Ck=jnp.asarray(Ck), Dk=jnp.asarray(Dk, jnp.float64),
                          G=jnp.asarray(truth.G, jnp.float64), F=jnp.asarray(truth.Fu, jnp.float64), T=float(model.T))


def _linear(plant):
    """A plant as linear-analysable (:meth:`jdsmc.plants.Plant.linear`: a vehicle by its
    linearisation), its numbers in float64."""
    return jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), plant.linear())


def design_loop(law: Law, params, model: DiscretePlant, width) -> LinearLoop:
    """The design-model loop at full controller order, traceable (what the tuner's margin goal
    differentiates; :func:`linearize` is the analysed, minimal form)."""
    Ak, Bk, Ck, Dk = controller(law, params, model, width=width)
    return LinearLoop(Ak=Ak, Bk=Bk, Ck=Ck, Dk=Dk, G=jnp.asarray(model.G), F=jnp.asarray(model.F), T=model.T)
