"""``jdsmc.simulate``: one closed loop from arrays (a discrete or continuous plant, a law, commands, a
disturbance), every argument checked before anything is traced; the loop itself is :mod:`jdsmc.sim._loop`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._budget import require_memory, trajectory_bytes
from jdsmc.common._errors import ConfigError, concrete
from jdsmc.common._schema import check_number, real_array
from jdsmc.laws import IMPROVED, Law
from jdsmc.plants._linear import DiscretePlant
from jdsmc.plants._protocol import Plant
from jdsmc.sim._actuator import Actuator
from jdsmc.sim._loop import DIV_LIMIT, Trajectory, loop_params, rollout

__all__ = ["simulate"]


_rollout_jit = jax.jit(rollout)


def _check_signal(name: str, v, shape: tuple, spec: str, N: int | None = None) -> None:
    """``v`` must have ``shape`` (``None`` entries free; shown as ``spec``) and finite entries."""
    v = real_array(name, v, f"an array of real numbers of shape ({spec})")
    vals = concrete(v)
    if vals is None:
        return
    a = vals[0]
    if a.ndim != len(shape) or any(want is not None and got != want for got, want in zip(a.shape, shape, strict=False)):
        where = f" with N = {N} (the length of r)" if N is not None else ""
        raise ConfigError(f"{name} has shape {a.shape}: must be ({spec}){where}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} contains NaN or inf: give finite samples")


def simulate(
    dp: DiscretePlant,
    params,
    *,
    r,
    rd,
    d=None,
    x0=(0.0, 0.0),
    plant: Plant | None = None,
    law: Law | None = None,
    switching: str | None = None,
    width=None,
    actuator: Actuator | None = None,
    noise=None,
    div_limit=DIV_LIMIT,
) -> Trajectory:
    """Simulate the closed loop over ``N = len(r)`` samples. jit-, vmap- and grad-compatible; the input
    checks apply to concrete values.

    Args:
        dp: the controller's model (:func:`discretize`).
        params: the law's parameters (:class:`~jdsmc.Gains` for the SMC laws).
        r: the command [deg], shape (N,).
        rd: its rate [deg/s], shape (N,).
        d: the disturbance [deg], shape (N,) (default 0).
        x0: the initial state ``[alpha0 (deg), omega0 (deg/s)]``.
        plant: the true plant (default the model): continuous, discrete or a vehicle. Required when
            ``dp`` is a nonlinear vehicle's design model (:func:`discretize` of it): ``plant=`` the
            vehicle flies its truth, ``plant=dp`` the linear model.
        law: the control law (default the paper's improved law, :data:`jdsmc.laws.IMPROVED`).
        switching: ``sign``, ``sat``, ``tanh`` or ``frac`` (overrides the law's).
        width: the boundary-layer width, in units of ``s`` (overrides the law's).
        actuator: saturation, rate limit, lag (:class:`~jdsmc.Actuator`).
        noise: added to the measured state, shape (N, 2).
        div_limit: ``|alpha|`` [deg] beyond which the run counts as diverged.

    Returns:
        A :class:`Trajectory` of (N,) signals (``t, r, rd, d, alpha, omega, u, u_applied, s, dhat,
        theta, e``; ``V, gamma, h`` for the vehicle) and ``diverged``.
    """
    law = IMPROVED if law is None else law
    if switching is not None or width is not None:
        law = law.replace(**({} if switching is None else {"switching": switching}), **({} if width is None else {"width": width}))
    dtype = jnp.asarray(dp.G).dtype
    N = np.shape(r)[0] if np.ndim(r) >= 1 else None
    _check_signal("r", r, (None,), "N")
    if N is None or N < 2:
        raise ConfigError(f"r has {N} samples: the horizon needs N >= 2")
    require_memory(
        f"simulate over N = {N} samples",
        trajectory_bytes(N, 1, dtype.itemsize),
        "shorten r; monte_carlo and the tuner compute their metrics inside the scan, with memory flat in N",
    )
    _check_signal("rd", rd, (N,), "N", N)
    if d is not None:
        _check_signal("d", d, (N,), "N", N)
    if noise is not None:
        _check_signal("noise", noise, (N, 2), "N, 2", N)
    _check_signal("x0", x0, (2,), "2,")
    vals = concrete(check_number("div_limit", div_limit, "> 0 deg", scalar=True))
    if vals is not None and not (np.all(np.isfinite(vals[0])) and np.all(vals[0] > 0)):
        raise ConfigError(f"div_limit = {vals[0]}: must be finite and > 0 deg (|alpha| beyond it counts as divergence)")
    law.check(params, dp)
    source = getattr(dp, "_linearized_from", None)
    if plant is None and source is not None:
        raise ConfigError(f"simulate: dp is the linearised design model of a {source} (a nonlinear vehicle) and no plant= is given:"
                          f" pass plant=<the {source}> to fly its nonlinear truth, or plant=dp to fly the linear model on purpose")
    lp = loop_params(law, params, dp, plant, actuator=actuator, div_limit=div_limit)
    r = jnp.asarray(r, dtype)
    rd = jnp.asarray(rd, dtype)
    d = jnp.zeros(N, dtype) if d is None else jnp.asarray(d, dtype)
    noise = None if noise is None else jnp.asarray(noise, dtype)
    return _rollout_jit(law, lp, jnp.asarray(x0, dtype), r, rd, d, noise)
