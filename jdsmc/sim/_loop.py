"""The closed loop: plant + disturbance observer + law as one pure ``lax.scan`` step.

``closed_loop_step(params, carry, inputs) -> (carry, outputs)`` is scan-shaped: per-step inputs
(``R = [r, rd]``, ``d``, sensor noise) are ``xs`` with a leading time axis, everything that does
not change from step to step (``Ce G``, ``1/CeF``, ``1-qT``, the true plant's ZOH matrices) is
hoisted into ``params`` before the scan. Nothing here prints, mutates or samples.

Divergence (a non-finite state or ``|alpha| > div_limit`` deg, default 90) is flagged, never
raised: from the step that would cross the limit on, the true state is frozen at its last good
value. That keeps every number finite, so a diverged seed inside a batch or a tuning objective
cannot poison the others or a gradient with NaN (the "double where" idea applied to the state).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jdsmc.laws import Law, LawInput
from jdsmc.plants._linear import DiscretePlant
from jdsmc.plants._protocol import TruePlant
from jdsmc.plants._truth import true_plant
from jdsmc.sim._actuator import Actuator, actuate
from jdsmc.sim._disturbance import BLOCK
from jdsmc.sim._tabulated import from_knot, read, to_knot

__all__ = ["Trajectory", "LoopParams", "Carry", "StepInputs", "StepOutput", "Draw", "Update", "array_draw", "rollout_accumulate", "closed_loop_step", "rollout", "loop_params"]


DIV_LIMIT = 90.0


class LoopParams(NamedTuple):
    """Everything the scan needs that does not change per step, or (a time-varying loop: the
    glide of :mod:`jdsmc.analysis`) ``coef`` and ``plant`` with a leading time axis of length N, one
    law and plant per step. The true plant's ``G`` being (N, n, n) instead of (n, n) says which,
    statically."""

    coef: Any  # the law's prepared coefficients (Law.prepare), or a jdsmc.sim.CoefTable of them
    plant: Any  # the truth (jdsmc.plants): TruePlant (linear ZOH) or VehicleTruth
    actuator: Actuator
    T: jax.Array
    div_limit: jax.Array


class Carry(NamedTuple):
    z: tuple  # the truth's state, one scalar per component; z[:2] = (alpha, omega) (jdsmc.plants)
    ctrl: Any  # the law's state
    R_prev: tuple  # (r(k-1), rd(k-1)); R(-1) := R(0)
    u_prev: jax.Array  # deflection command the limiter let through at k-1 (rate limit; the law's input)
    diverged: jax.Array  # bool, sticky
    delay: tuple = ()  # the elevator commands still in transit (actuator.delay_samples of them, oldest first)


class StepInputs(NamedTuple):
    R: tuple  # (r, rd) deg, deg/s
    d: jax.Array  # () deg
    noise: tuple | None  # sensor noise on (alpha, omega); None when the sensor is ideal


class StepOutput(NamedTuple):
    alpha: jax.Array
    omega: jax.Array
    u: jax.Array  # commanded by the law
    u_applied: jax.Array  # after rate limit and saturation
    s: jax.Array
    dhat: jax.Array
    theta: jax.Array
    e: jax.Array  # r - alpha (true, not measured)
    diverged: jax.Array
    aux: Any = None  # the truth's extra outputs (jdsmc.plants: None, or {name: value}, e.g. V, gamma, h of a vehicle)
    outside: Any = False  # the truth is outside its model's validity range at this step (False for a plant without one)


def closed_loop_step(law: Law, params: LoopParams, carry: Carry, inputs: StepInputs):
    """One sample: measure, run the law, actuate, advance the truth (:mod:`jdsmc.plants`)."""
    x = carry.z[:2]
    measured = x if inputs.noise is None else (x[0] + inputs.noise[0], x[1] + inputs.noise[1])
    limiter = params.actuator.limit is not None or params.actuator.rate_limit is not None
    ua_prev = carry.u_prev if limiter else None
    # a table (jdsmc.sim): read at the flight condition the truth measures, or at the
    # measured or commanded alpha, the law then running in deviations from the trim read there
    coef, trim = read(params.coef, params.plant, carry.z, measured, inputs.R)
    ctrl, u, sig = law.step(coef, carry.ctrl, LawInput(*to_knot(trim, measured, inputs.R, carry.R_prev, ua_prev)))
    u = from_knot(trim, u)
    act = params.actuator
    u_app = actuate(act, u, carry.u_prev, params.T)
    u_in = u_app if act.effectiveness is None else act.effectiveness * u_app
    delay = carry.delay
    if delay:  # transport delay: the plant gets the command of delay_samples samples ago
        u_in, delay = delay[0], delay[1:] + (u_in,)
    z_next = params.plant.advance(carry.z, u_in, inputs.d)
    finite = functools.reduce(jnp.logical_and, [jnp.isfinite(v) for v in z_next])
    diverged = carry.diverged | ~finite | (jnp.abs(z_next[0]) > params.div_limit)
    inside = getattr(params.plant, "inside", None)  # a vehicle's validity range (jdsmc.plants.Plant.VALIDITY)
    outside = jnp.zeros((), bool) if inside is None else ~inside(carry.z)
    if inside is not None and params.plant.outside_diverges:  # [plant] outside = "diverge"
        diverged = diverged | ~inside(z_next)
    z_next = tuple(jnp.where(diverged, zc, zn) for zc, zn in zip(carry.z, z_next, strict=True))
    out = StepOutput(
        alpha=x[0],
        omega=x[1],
        u=u,
        u_applied=u_app,
        s=sig.s,
        dhat=sig.dhat,
        theta=sig.theta,
        e=inputs.R[0] - x[0],
        diverged=diverged,
        outside=outside,
        aux=params.plant.observe(carry.z),
    )
    return Carry(z=z_next, ctrl=ctrl, R_prev=tuple(inputs.R), u_prev=u_app, diverged=diverged, delay=delay), out


class Trajectory(NamedTuple):
    """Per-step signals, each of shape (N,) (or (..., N) when batched); ``diverged`` per run.

    ``columns``: the truth's extra outputs by name (:attr:`jdsmc.plants.Plant.COLUMNS`: ``V`` ft/s,
    ``gamma`` deg, ``h`` ft for the winged-cone), ``None`` for a linear truth; ``V``, ``gamma``,
    ``h`` are the winged-cone's, kept as fields. With a vehicle truth ``alpha``, ``omega``, ``u``
    are the loop's deviations from trim (what the controller measures and commands).
    """

    t: jax.Array
    r: jax.Array
    rd: jax.Array
    d: jax.Array
    alpha: jax.Array
    omega: jax.Array
    u: jax.Array
    u_applied: jax.Array
    s: jax.Array
    dhat: jax.Array
    theta: jax.Array
    e: jax.Array
    diverged: jax.Array  # () bool: crossed |alpha| > div_limit or went non-finite
    V: jax.Array | None = None
    gamma: jax.Array | None = None
    h: jax.Array | None = None
    columns: dict | None = None
    outside: jax.Array | None = None  # (N,) bool: outside the truth's validity range; None for a plant without one


def varying(params: LoopParams) -> bool:
    """Whether ``params`` is a time-varying loop (per-step ``coef`` and ``plant``)."""
    return isinstance(params.plant, TruePlant) and jnp.ndim(params.plant.G) == 3


def _scan_layout(law: Law, params: LoopParams, x0, R0):
    """Split a linear truth's vectors into per-component scalars (see :func:`jdsmc.control.dot`
    for why). For a time-varying loop, also return its per-step part ``(coef, plant)`` (leading
    axis N, scanned with the inputs); else ``None``."""
    plant = params.plant
    per_step = None
    if isinstance(plant, TruePlant):
        G, Fu, Fd = plant
        n = G.shape[-1]
        plant = TruePlant(
            G=tuple(tuple(G[..., i, j] for j in range(n)) for i in range(n)),
            Fu=tuple(Fu[..., i] for i in range(n)),
            Fd=tuple(Fd[..., i] for i in range(n)),
        )
        per_step = (params.coef, plant) if varying(params) else None
    coef0 = params.coef if per_step is None else jax.tree.map(lambda a: a[0], params.coef)
    zero = jnp.zeros((), x0.dtype)
    z0 = plant.initial((x0[0], x0[1]))
    coef0, trim0 = read(coef0, plant, z0, z0[:2], R0)
    R0_law = to_knot(trim0, z0[:2], R0, R0, None)[1]
    carry0 = Carry(z=z0, ctrl=law.init(coef0, R0_law), R_prev=tuple(R0), u_prev=zero, diverged=jnp.zeros((), bool),
                   delay=(zero,) * params.actuator.delay_samples)
    return params._replace(plant=plant), carry0, per_step


def _at(params: LoopParams, step) -> LoopParams:
    """The loop parameters of one step: ``params``, or its time-varying part's slice ``step``."""
    return params if step is None else params._replace(coef=step[0], plant=step[1])


def _inputs(r, rd, d, noise) -> StepInputs:
    return StepInputs(R=(r, rd), d=d, noise=None if noise is None else (noise[:, 0], noise[:, 1]))


def rollout(law: Law, params: LoopParams, x0: jax.Array, r, rd, d, noise) -> Trajectory:
    """Scan :func:`closed_loop_step` over the horizon (the pure core of :func:`simulate`).

    ``r, rd, d`` (N,), ``noise`` (N, 2) or ``None``, ``x0`` (2,).
    """
    params, carry0, per_step = _scan_layout(law, params, x0, (r[0], rd[0]))
    step = lambda c, xs: closed_loop_step(law, _at(params, xs[1]), c, xs[0])  # noqa: E731
    last, out = jax.lax.scan(step, carry0, (_inputs(r, rd, d, noise), per_step))
    t = jnp.arange(r.shape[0], dtype=r.dtype) * params.T
    return Trajectory(
        t=t,
        r=r,
        rd=rd,
        d=d,
        alpha=out.alpha,
        omega=out.omega,
        u=out.u,
        u_applied=out.u_applied,
        s=out.s,
        dhat=out.dhat,
        theta=out.theta,
        e=out.e,
        diverged=last.diverged,
        **_columns(out.aux),
        outside=out.outside if hasattr(params.plant, "inside") else None,
    )


def _columns(aux) -> dict:
    """The truth's extra outputs (``observe``: ``{name: value}`` or ``None``) as Trajectory fields:
    ``columns``, and ``V``, ``gamma``, ``h`` where the truth gives them."""
    if not aux:
        return {}
    return {"columns": dict(aux), **{k: aux[k] for k in ("V", "gamma", "h") if k in aux}}


#: ``draw(b, state) -> (d (BLOCK,), noise (BLOCK, 2) or None, state)``: the random inputs of
#: samples ``b BLOCK .. (b+1) BLOCK - 1`` (see :func:`jdsmc.sim.normal_block`).
Draw = Callable[[jax.Array, Any], tuple[jax.Array, jax.Array | None, Any]]


#: ``update(acc, k, out, inputs) -> acc``: fold step ``k``'s :class:`StepOutput` (and its
#: :class:`StepInputs`) into an accumulator pytree.
Update = Callable[[Any, jax.Array, StepOutput, StepInputs], Any]


def array_draw(d, noise=None) -> tuple[Draw, None]:
    """A :data:`Draw` over given arrays ``d`` (N,) and ``noise`` (N, 2) or ``None`` (zero-padded to
    whole blocks), for :func:`rollout_sums` on inputs drawn beforehand. Returns ``(draw, state0)``."""
    pad = -d.shape[0] % BLOCK
    d = jnp.pad(d, (0, pad))
    noise = None if noise is None else jnp.pad(noise, ((0, pad), (0, 0)))

    def draw(b, state):
        lo = b * BLOCK
        nz = None if noise is None else jax.lax.dynamic_slice_in_dim(noise, lo, BLOCK)
        return jax.lax.dynamic_slice_in_dim(d, lo, BLOCK), nz, state

    return draw, None


def rollout_accumulate(law: Law, params: LoopParams, x0, r, rd, draw: Draw, state0, acc0, update: Update, *, remat: bool = False):
    """:func:`rollout` folded into an accumulator (``acc0``, :data:`Update`) instead of stored per
    step, with the random inputs drawn inside the scan a block at a time by ``draw`` (from
    ``state0``): memory independent of the horizon. Returns the final accumulator.

    The horizon runs as an outer scan over the whole blocks of :data:`BLOCK` samples (an inner
    scan each), then an inner scan over the remaining ``N mod BLOCK`` samples. Forward-mode
    sensitivities need O(1) memory in N; for reverse mode, ``remat=True`` checkpoints each block,
    so the backward pass stores one carry per block plus one block's residuals instead of every
    step's.
    """
    N = r.shape[0]
    full, rem = divmod(N, BLOCK)
    params, carry0, per_step = _scan_layout(law, params, x0, (r[0], rd[0]))

    def step(c, ki):
        carry, acc = c
        k, i, ps = ki
        carry, out = closed_loop_step(law, _at(params, ps), carry, i)
        return (carry, update(acc, k, out, i)), None

    def run_block(c, b, rb, rdb, psb):
        """Samples ``b BLOCK ..`` (``len(rb)`` of them, at most ``BLOCK``)."""
        carry, acc, state = c
        d, noise, state = draw(b, state)
        n = rb.shape[0]
        xs = (b * BLOCK + jnp.arange(n), _inputs(rb, rdb, d[:n], None if noise is None else noise[:n]), psb)
        (carry, acc), _ = jax.lax.scan(step, (carry, acc), xs)
        return carry, acc, state

    if remat:
        run_block = jax.checkpoint(run_block)
    c = (carry0, acc0, state0)
    cut = full * BLOCK
    if full:
        blocks = jax.tree.map(lambda a: a[:cut].reshape(full, BLOCK, *a.shape[1:]), (r, rd, per_step))
        c, _ = jax.lax.scan(lambda c, xs: (run_block(c, *xs), None), c, (jnp.arange(full), *blocks))
    if rem:
        c = run_block(c, jnp.asarray(full), *jax.tree.map(lambda a: a[cut:], (r, rd, per_step)))
    return c[1]


def loop_params(
    law: Law, params, model: DiscretePlant, plant=None, *, actuator: Actuator | None = None, div_limit=DIV_LIMIT, coef=None
) -> LoopParams:
    """Everything the scan needs that does not change per step: the law's prepared coefficients
    for ``params`` on ``model`` (or ``coef``, prepared already: a :class:`jdsmc.sim.CoefTable`),
    and the true plant: ``None`` (= the model), a :class:`DiscretePlant`, or a continuous plant
    discretised at ``model.T``.
    """
    actuator = actuator or Actuator()
    truth = true_plant(model if plant is None else plant, model.T, actuator.lag_tau)
    dtype = jnp.asarray(model.G).dtype
    return LoopParams(
        coef=law.prepare(params, model) if coef is None else coef,
        plant=truth,
        actuator=actuator,
        T=jnp.asarray(model.T, dtype),
        div_limit=jnp.asarray(div_limit, dtype),
    )
