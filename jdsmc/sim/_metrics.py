r"""Metrics of docs/model.md §7, per trajectory (jittable, vmappable) and over a batch (NumPy).

Per trajectory, with ``e = r - alpha`` (deg), ``u`` the commanded elevator (deg), the steady window
``k >= k0`` (``t >= steady_start``, default 5 s) and horizon ``N T``:

* tracking: ``iae = sum |e| T``, ``ise = sum e^2 T``, ``itae = sum kT |e| T`` (whole horizon),
  ``rms_e_steady``, ``max_e_steady``;
* speed: ``t_reach`` first time ``|e| <= 10 %`` of ``|e(0)|``, ``t_settle`` the time after which
  ``|e|`` stays within ``2 %`` of ``|e(0)|`` (the horizon if it never does), ``t_s_settle`` the
  same for the sliding variable ``s`` (convergence of the surface);
* chattering: ``tv_u = sum |u(k+1) - u(k)|``, ``tv_u_per_s`` (over the horizon),
  ``tv_u_per_s_steady`` (steady window), ``rms_du_dt``, ``switch_rate_s`` (sign changes of ``s``
  per second, steady window), ``rms_s_steady`` and ``max_s_steady`` (the measured quasi-sliding band);
* effort: ``effort = sum u^2 T``, ``max_u``, ``frac_saturated`` (``|u| > u_limit``), ``max_rate``
  ``= max |u(k) - u(k-1)| / T`` (deg/s, the commanded rate);
* step response, against the command's final value ``r_f = r(N-1)`` and the net change
  ``D = r_f - alpha(0)``: ``overshoot_pct = 100 max(0, max_k sign(D) (alpha(k) - r_f)) / |D|`` and
  ``t_settle_final``, the time after which ``|alpha - r_f|`` stays within ``2 %`` of ``|D|`` (the
  requirements' settling time: unlike ``t_settle`` it does not depend on ``e(0)``, which is 0 for a
  prefiltered command); both NaN where ``D = 0``;
* observer: ``rms_obs_err`` = rms of ``dhat(k) - d(k-1)`` over the steady window.

Batched statistics exclude divergent runs (counted and reported, never silently averaged).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jdsmc.laws import Law
from jdsmc.sim._loop import Draw, LoopParams, StepInputs, StepOutput, Trajectory, rollout_accumulate

__all__ = ["trajectory_metrics", "batch_metrics", "running_metrics", "MetricSums", "RunningSums", "rollout_sums", "METRICS"]

METRICS = (
    "iae",
    "ise",
    "itae",
    "rms_e_steady",
    "max_e_steady",
    "t_reach",
    "t_settle",
    "t_s_settle",
    "tv_u",
    "tv_u_per_s",
    "tv_u_per_s_steady",
    "rms_du_dt",
    "switch_rate_s",
    "rms_s_steady",
    "max_s_steady",
    "effort",
    "max_u",
    "frac_saturated",
    "rms_obs_err",
    "max_rate",
    "overshoot_pct",
    "t_settle_final",
)


# --- the per-sample terms of the sums, defined once for the trajectory metrics, the in-scan metrics
# and the tuner's running sums -------------------------------------------------------------------


def iae_term(e, T):
    """``|e| T``: IAE = sum over samples."""
    return jnp.abs(e) * T


def ise_term(e, T):
    """``e^2 T``: ISE = sum over samples."""
    return e**2 * T


def effort_term(u, T):
    """``u^2 T``: effort = sum over samples."""
    return u**2 * T


def tv_term(u, u_prev):
    """``|u(k) - u(k-1)|``: TV(u) = sum over k >= 1."""
    return jnp.abs(u - u_prev)


def _count(m, dtype) -> jax.Array:
    return jnp.maximum(jnp.sum(m), 1).astype(dtype)


def _mean_over(x, m):
    return jnp.sum(jnp.where(m, x, 0.0)) / _count(m, x.dtype)


def _settle_time(a: jax.Array, frac: float, T) -> jax.Array:
    """Time after which ``a`` stays within ``frac * a[0]`` (the horizon if it never does)."""
    N = a.shape[0]
    outside = a > frac * a[0]
    last_out = N - 1 - jnp.argmax(outside[::-1])
    return jnp.where(jnp.any(outside), (last_out + 1).astype(a.dtype) * T, 0.0)


def trajectory_metrics(traj: Trajectory, T, *, steady_start=5.0, u_limit=20.0) -> dict[str, jax.Array]:
    """Every docs/model.md §7 metric of one trajectory (signals of shape (N,)); returns scalars."""
    e, u, s = traj.e, traj.u, traj.s
    N = e.shape[0]
    t = jnp.arange(N, dtype=e.dtype) * T
    horizon = N * T
    m = t >= steady_start - 0.5 * T
    ae = jnp.abs(e)
    du = jnp.diff(u)
    adu = tv_term(u[1:], u[:-1])
    m_du = m[1:]
    tv_steady = jnp.sum(jnp.where(m_du, adu, 0.0))
    steady_seconds = _count(m_du, e.dtype) * T
    flips = (jnp.sign(s[1:]) * jnp.sign(s[:-1])) < 0
    e0 = ae[0]
    # reach: first sample inside 10 % of the initial error; settle: after the last sample outside 2 %.
    inside10 = ae <= 0.1 * e0
    t_reach = jnp.where(jnp.any(inside10), t[jnp.argmax(inside10)], horizon)
    t_settle = _settle_time(ae, 0.02, T)
    t_s_settle = _settle_time(jnp.abs(s), 0.02, T)
    obs_err = traj.dhat[1:] - traj.d[:-1]
    r_f, a0 = traj.r[-1], traj.alpha[0]
    overshoot, t_final = _step_response(jnp.max(traj.alpha), jnp.min(traj.alpha), r_f, a0, _settle_time_final(traj.alpha, r_f, a0, T))
    return {
        "iae": jnp.sum(iae_term(e, T)),
        "ise": jnp.sum(ise_term(e, T)),
        "itae": jnp.sum(t * ae) * T,
        "rms_e_steady": jnp.sqrt(_mean_over(e**2, m)),
        "max_e_steady": jnp.max(jnp.where(m, ae, 0.0)),
        "t_reach": t_reach,
        "t_settle": t_settle,
        "t_s_settle": t_s_settle,
        "tv_u": jnp.sum(adu),
        "tv_u_per_s": jnp.sum(adu) / horizon,
        "tv_u_per_s_steady": tv_steady / steady_seconds,
        "rms_du_dt": jnp.sqrt(jnp.mean((du / T) ** 2)),
        "switch_rate_s": jnp.sum(jnp.where(m_du, flips, False)).astype(e.dtype) / steady_seconds,
        "rms_s_steady": jnp.sqrt(_mean_over(s**2, m)),
        "max_s_steady": jnp.max(jnp.where(m, jnp.abs(s), 0.0)),
        "effort": jnp.sum(effort_term(u, T)),
        "max_u": jnp.max(jnp.abs(u)),
        "frac_saturated": jnp.mean((jnp.abs(u) > u_limit).astype(e.dtype)),
        "rms_obs_err": jnp.sqrt(_mean_over(obs_err**2, m[1:])),
        "max_rate": jnp.max(adu) / T,
        "overshoot_pct": overshoot,
        "t_settle_final": t_final,
        "frac_outside": jnp.zeros((), e.dtype) if traj.outside is None else jnp.mean(traj.outside.astype(e.dtype)),
    }


def _band(alpha, r_f, a0):
    """Outside the 2 % band of the net change ``|r_f - alpha(0)|`` around the final command."""
    return jnp.abs(alpha - r_f) > 0.02 * jnp.abs(r_f - a0)


def _settle_time_final(alpha, r_f, a0, T):
    out = _band(alpha, r_f, a0)
    last = alpha.shape[0] - 1 - jnp.argmax(out[::-1])
    return jnp.where(jnp.any(out), (last + 1).astype(alpha.dtype) * T, 0.0)


def _step_response(a_max, a_min, r_f, a0, t_final):
    """``overshoot_pct`` and ``t_settle_final`` (NaN where the command has no net change ``D``)."""
    D = r_f - a0
    beyond = jnp.where(D > 0, a_max - r_f, r_f - a_min)
    none = D == 0
    safe = jnp.where(none, 1.0, jnp.abs(D))
    nan = jnp.asarray(jnp.nan, a_max.dtype)
    return jnp.where(none, nan, 100.0 * jnp.maximum(beyond, 0.0) / safe), jnp.where(none, nan, t_final)


def batch_metrics(traj: Trajectory, T, *, steady_start=5.0, u_limit=20.0) -> dict[str, jax.Array]:
    """:func:`trajectory_metrics` over any leading batch axes of ``traj``."""
    f = lambda tr: trajectory_metrics(tr, T, steady_start=steady_start, u_limit=u_limit)  # noqa: E731
    for _ in range(traj.e.ndim - 1):
        f = jax.vmap(f)
    return f(traj)


class MetricSums(NamedTuple):
    """What :func:`running_metrics` carries through the scan (one scalar each per run)."""

    e0_abs: jax.Array  # |e(0)|, |s(0)|: the reference of the reach and settle bands
    s0_abs: jax.Array
    reach_k: jax.Array  # first k with |e| <= 10 % |e(0)| (N if never)
    e_out_k: jax.Array  # last k with |e| > 2 % |e(0)| (-1 if never)
    s_out_k: jax.Array  # last k with |s| > 2 % |s(0)|
    iae: jax.Array
    ise: jax.Array
    itae: jax.Array
    e2_steady: jax.Array
    max_e_steady: jax.Array
    tv_u: jax.Array
    tv_u_steady: jax.Array
    du2: jax.Array
    flips_steady: jax.Array
    s2_steady: jax.Array
    max_s_steady: jax.Array
    effort: jax.Array
    max_u: jax.Array
    n_saturated: jax.Array
    obs2_steady: jax.Array
    max_du: jax.Array
    alpha_max: jax.Array
    alpha_min: jax.Array
    alpha0: jax.Array
    r_final: jax.Array  # the command's last value (set by acc0)
    final_out_k: jax.Array  # last k with |alpha - r_final| > 2 % |r_final - alpha(0)|
    u_prev: jax.Array
    s_prev: jax.Array
    d_prev: jax.Array
    n_outside: jax.Array  # steps outside the truth's validity range
    diverged: jax.Array


def running_metrics(N: int, T, *, steady_start=5.0, u_limit=20.0):
    """``(acc0, update, finish)`` computing :func:`trajectory_metrics` inside the scan
    (:func:`jdsmc.sim.rollout_accumulate`): memory independent of the horizon, and no
    (B, N) signals for a batch of runs to store and reduce. ``acc0(dtype, r_final)`` takes the
    command's last value (the step-response metrics' reference). ``finish(acc)`` gives the same dict
    (equal to rounding: the sums are sequential here; tested)."""
    horizon = N * T

    def steady(k, dtype):
        """The steady window ``t >= steady_start`` (the mask of :func:`trajectory_metrics`)."""
        return k.astype(dtype) * T >= steady_start - 0.5 * T

    def acc0(dtype, r_final=0.0) -> MetricSums:
        z = jnp.zeros((), dtype)
        i = jnp.zeros((), jnp.result_type(int))  # the dtype of the scan's step counter
        sums = {f: z for f in MetricSums._fields[5:-1] if f not in ("r_final", "final_out_k")}
        return MetricSums(e0_abs=z, s0_abs=z, reach_k=i + N, e_out_k=i - 1, s_out_k=i - 1, **sums,
                          r_final=jnp.asarray(r_final, dtype), final_out_k=i - 1, diverged=jnp.zeros((), bool))

    def update(a: MetricSums, k, out, inputs) -> MetricSums:
        e, u, s = out.e, out.u, out.s
        dtype = e.dtype
        t = k.astype(dtype) * T
        m = steady(k, dtype)
        later = k > 0
        ae, as_, au = jnp.abs(e), jnp.abs(s), jnp.abs(u)
        e0 = jnp.where(later, a.e0_abs, ae)
        s0 = jnp.where(later, a.s0_abs, as_)
        adu = jnp.where(later, tv_term(u, a.u_prev), 0.0)
        m_du = m & later
        flip = m_du & ((jnp.sign(s) * jnp.sign(a.s_prev)) < 0)
        obs = jnp.where(m_du, (out.dhat - a.d_prev) ** 2, 0.0)
        a0 = jnp.where(later, a.alpha0, out.alpha)
        return MetricSums(
            e0_abs=e0,
            s0_abs=s0,
            reach_k=jnp.where((a.reach_k == N) & (ae <= 0.1 * e0), k, a.reach_k),
            e_out_k=jnp.where(ae > 0.02 * e0, k, a.e_out_k),
            s_out_k=jnp.where(as_ > 0.02 * s0, k, a.s_out_k),
            iae=a.iae + iae_term(e, T),
            ise=a.ise + ise_term(e, T),
            itae=a.itae + t * ae * T,
            e2_steady=a.e2_steady + jnp.where(m, e**2, 0.0),
            max_e_steady=jnp.maximum(a.max_e_steady, jnp.where(m, ae, 0.0)),
            tv_u=a.tv_u + adu,
            tv_u_steady=a.tv_u_steady + jnp.where(m_du, adu, 0.0),
            du2=a.du2 + (adu / T) ** 2,
            flips_steady=a.flips_steady + flip.astype(dtype),
            s2_steady=a.s2_steady + jnp.where(m, s**2, 0.0),
            max_s_steady=jnp.maximum(a.max_s_steady, jnp.where(m, as_, 0.0)),
            effort=a.effort + effort_term(u, T),
            max_u=jnp.maximum(a.max_u, au),
            n_saturated=a.n_saturated + (au > u_limit).astype(dtype),
            obs2_steady=a.obs2_steady + obs,
            max_du=jnp.maximum(a.max_du, adu),
            alpha_max=jnp.where(later, jnp.maximum(a.alpha_max, out.alpha), out.alpha),
            alpha_min=jnp.where(later, jnp.minimum(a.alpha_min, out.alpha), out.alpha),
            alpha0=a0,
            r_final=a.r_final,
            final_out_k=jnp.where(_band(out.alpha, a.r_final, a0), k, a.final_out_k),
            u_prev=u,
            s_prev=s,
            d_prev=inputs.d,
            n_outside=a.n_outside + jnp.asarray(out.outside).astype(dtype),
            diverged=out.diverged,
        )

    def finish(a: MetricSums) -> dict[str, jax.Array]:
        dtype = a.iae.dtype
        settle = lambda last: jnp.where(last >= 0, (last + 1).astype(dtype) * T, 0.0)  # noqa: E731
        m = steady(jnp.arange(N), dtype)  # the window's size does not depend on the run
        n_ss = jnp.maximum(jnp.sum(m), 1).astype(dtype)
        n_du = jnp.maximum(jnp.sum(m[1:]), 1).astype(dtype)
        steady_seconds = n_du * T
        return {
            "iae": a.iae,
            "ise": a.ise,
            "itae": a.itae,
            "rms_e_steady": jnp.sqrt(a.e2_steady / n_ss),
            "max_e_steady": a.max_e_steady,
            "t_reach": jnp.where(a.reach_k < N, a.reach_k.astype(dtype) * T, horizon),
            "t_settle": settle(a.e_out_k),
            "t_s_settle": settle(a.s_out_k),
            "tv_u": a.tv_u,
            "tv_u_per_s": a.tv_u / horizon,
            "tv_u_per_s_steady": a.tv_u_steady / steady_seconds,
            "rms_du_dt": jnp.sqrt(a.du2 / (N - 1)),
            "switch_rate_s": a.flips_steady / steady_seconds,
            "rms_s_steady": jnp.sqrt(a.s2_steady / n_ss),
            "max_s_steady": a.max_s_steady,
            "effort": a.effort,
            "max_u": a.max_u,
            "frac_saturated": a.n_saturated / N,
            "rms_obs_err": jnp.sqrt(a.obs2_steady / n_du),
            "max_rate": a.max_du / T,
            **dict(zip(("overshoot_pct", "t_settle_final"),
                       _step_response(a.alpha_max, a.alpha_min, a.r_final, a.alpha0, settle(a.final_out_k)), strict=True)),
            "frac_outside": a.n_outside / N,
        }

    return acc0, update, finish


class RunningSums(NamedTuple):
    """Sums over the horizon accumulated in the scan carry (what the tuning objective needs)."""

    iae: jax.Array  # sum |e| T
    ise: jax.Array  # sum e^2 T
    tv_u: jax.Array  # sum |u(k+1) - u(k)|
    effort: jax.Array  # sum u^2 T
    over2: jax.Array  # sum max(|u| - u_limit, 0)^2
    u_last: jax.Array
    steps: jax.Array  # samples seen (float)
    diverged: jax.Array


def rollout_sums(law: Law, params: LoopParams, x0, r, rd, draw: Draw, state0, u_limit, *, remat: bool = False, also=None):
    """:func:`jdsmc.sim.rollout_accumulate` into :class:`RunningSums` (the tuner's path).
    ``also = (acc0, update)``: another accumulator carried in the same scan (e.g.
    :func:`running_metrics`, for the tuner's chance term); then the result is ``(sums, its acc)``."""
    T = params.T

    def update(acc: RunningSums, k, out: StepOutput, inputs: StepInputs) -> RunningSums:
        e, u = out.e, out.u
        return RunningSums(
            iae=acc.iae + iae_term(e, T),
            ise=acc.ise + ise_term(e, T),
            tv_u=acc.tv_u + jnp.where(acc.steps > 0, tv_term(u, acc.u_last), 0.0),
            effort=acc.effort + effort_term(u, T),
            over2=acc.over2 + jnp.maximum(jnp.abs(u) - u_limit, 0.0) ** 2,
            u_last=u,
            steps=acc.steps + 1.0,
            diverged=out.diverged,
        )

    z = jnp.zeros((), x0.dtype)
    acc0 = RunningSums(iae=z, ise=z, tv_u=z, effort=z, over2=z, u_last=z, steps=z, diverged=jnp.zeros((), bool))
    if also is not None:
        other0, other = also
        both = lambda acc, k, out, inputs: (update(acc[0], k, out, inputs), other(acc[1], k, out, inputs))  # noqa: E731
        return rollout_accumulate(law, params, x0, r, rd, draw, state0, (acc0, other0), both, remat=remat)
    return rollout_accumulate(law, params, x0, r, rd, draw, state0, acc0, update, remat=remat)


