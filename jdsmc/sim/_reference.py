"""Commands ``(r, rd)`` in deg and deg/s, sampled at ``t_k = k T`` for ``k = 0 .. N-1`` (docs/model.md §4).

The law extrapolates the command one step ahead (``R1 = 2 R(k) - R(k-1)``), so a raw step inside
the horizon makes it ask for hundreds of degrees of elevator in one step; :func:`prefilter` (a
critically damped second-order filter, ``w = 4 rad/s`` by default) is the remedy a control
engineer would reach for.
"""

from __future__ import annotations

import dataclasses
import re
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common._errors import ConfigError, concrete
from jdsmc.common._schema import check_number, key, nonneg, number, positive
from jdsmc.common._zoh import zoh

__all__ = ["Reference", "CommandSpec", "sine", "step_command", "prefilter", "from_arrays", "make_command", "check_command", "COMMANDS", "LABEL"]

COMMANDS = ("sine", "step")


class Reference(NamedTuple):
    """A command: ``r`` (N,) deg and its rate ``rd`` (N,) deg/s at the sample times ``k T``."""

    r: jax.Array  # (N,) deg
    rd: jax.Array  # (N,) deg/s


def _times(N: int, T) -> tuple[jax.Array, float]:
    """The sample times ``k T`` and the checked ``T``."""
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 2:
        raise ConfigError(f"N = {N!r}: a command needs an integer number of samples N >= 2")
    T = check_number("T", T, "the sample time, > 0 s", scalar=True)
    vals = concrete(T)
    if vals is not None and not (np.all(np.isfinite(vals[0])) and np.all(vals[0] > 0)):
        raise ConfigError(f"T = {vals[0]}: the sample time must be finite and > 0 s")
    return jnp.arange(N, dtype=jnp.result_type(float)) * T, T


def sine(N: int, T, *, amplitude=0.5, frequency_hz=0.5) -> Reference:
    """A sine command ``r = amplitude sin(2 pi f t)`` with its analytic rate (default ``0.5 sin(pi t)``).

    Args:
        N: number of samples.
        T: sampling time [s].
        amplitude: [deg].
        frequency_hz: ``f`` [Hz]; at least 4 samples a period (``f T <= 0.25``) for a scenario.

    Returns:
        A :class:`Reference` ``(r [deg], rd [deg/s])``, each (N,).
    """
    amplitude = check_number("sine: amplitude", amplitude, "deg")
    w = 2.0 * jnp.pi * check_number("sine: frequency_hz", frequency_hz, ">= 0 Hz", lambda v: v >= 0)
    t, T = _times(N, T)
    return Reference(amplitude * jnp.sin(w * t), amplitude * w * jnp.cos(w * t))


def prefilter(r: jax.Array, T, *, omega_n=4.0, r0=0.0) -> Reference:
    """A critically damped second-order prefilter ``rf'' = w^2 (r - rf) - 2 w rf'``, exact ZOH, starting
    at rest at ``r0``.

    Args:
        r: the raw command [deg], shape (N,).
        T: sampling time [s].
        omega_n: the filter's natural frequency ``w`` [rad/s], ``omega_n T <= 1``.
        r0: the initial value [deg].

    Returns:
        A :class:`Reference` ``(rf, rf')`` [deg, deg/s], each (N,).
    """
    r = jnp.asarray(r)
    w = jnp.asarray(omega_n, dtype=r.dtype)
    A = jnp.array([[0.0, 1.0], [-(w**2), -2.0 * w]], dtype=r.dtype)
    B = jnp.stack([jnp.zeros_like(w), w**2])[:, None]
    G, F = zoh(A, B, T)

    def body(z, rk):
        return G @ z + F[:, 0] * rk, z

    z0 = jnp.stack([jnp.asarray(r0, dtype=r.dtype), jnp.zeros((), dtype=r.dtype)])
    _, z = jax.lax.scan(body, z0, r)
    return Reference(z[:, 0], z[:, 1])


def step_command(N: int, T, *, amplitude=1.0, t_step=0.0, filtered=False, omega_n=4.0) -> Reference:
    """A step command ``r = amplitude`` for ``t >= t_step`` (0 before), ``rd = 0``; optionally prefiltered.

    Args:
        N: number of samples.
        T: sampling time [s].
        amplitude: [deg].
        t_step: the step's time [s].
        filtered: pass it through :func:`prefilter`.
        omega_n: the prefilter's natural frequency [rad/s].

    Returns:
        A :class:`Reference` ``(r [deg], rd [deg/s])``, each (N,).
    """
    t, T = _times(N, T)
    amplitude = check_number("step: amplitude", amplitude, "deg")
    t_step = check_number("step: t_step", t_step, ">= 0 s", lambda v: v >= 0)
    # Half a sample of slack so that t_step = k T lands on sample k despite rounding.
    r = jnp.where(t >= t_step - 0.5 * T, amplitude, 0.0).astype(t.dtype)
    if filtered:
        return prefilter(r, T, omega_n=omega_n)
    return Reference(r, jnp.zeros_like(r))


def from_arrays(r, rd=None, *, T=None) -> Reference:
    """A user's command.

    Args:
        r: the command [deg], shape (N,).
        rd: its rate [deg/s], shape (N,); default the backward difference ``(r(k) - r(k-1)) / T``.
        T: sampling time [s]; needed when ``rd`` is not given.

    Returns:
        A :class:`Reference` ``(r, rd)``.
    """
    r = jnp.asarray(r, dtype=jnp.result_type(float))
    vals = concrete(r)
    if vals is not None:
        if vals[0].ndim != 1 or vals[0].shape[0] < 2:
            raise ConfigError(f"command r has shape {vals[0].shape}: must be (N,) with N >= 2 samples")
        if not np.all(np.isfinite(vals[0])):
            raise ConfigError("command r contains NaN or inf: give finite samples in deg")
    if rd is None:
        if T is None:
            raise ConfigError("from_arrays: give rd, or T to differentiate r")
        rd = jnp.concatenate([jnp.zeros(1, r.dtype), jnp.diff(r) / T])
    rd = jnp.asarray(rd, dtype=r.dtype)
    if rd.shape != r.shape:
        raise ConfigError(f"command rd has shape {rd.shape}: must match r {r.shape}")
    return Reference(r, rd)


@dataclasses.dataclass(frozen=True)
class CommandSpec:
    """A command as a scenario names it: ``kind`` ``"sine"`` or ``"step"`` and its numbers."""

    kind: str = key("sine", kind="str", choices=COMMANDS)
    amplitude: float = number(None, " deg (default 0.5 for a sine, 1 for a step)")
    frequency_hz: float = nonneg(0.5, " Hz (sine only)")
    t_step: float = nonneg(0.0, " s (step only)")
    prefilter: bool = key(False, kind="bool")  # step only
    omega_n: float = positive(4.0, " rad/s (prefilter natural frequency)")
    label: str = key("", kind="str", allowed="1-64 letters, digits, '_', '-' or '.', starting with a letter or digit, unique among the commands"
                     " (default: the kind, numbered if repeated; it names output files)", ok=lambda v: v == "" or LABEL.fullmatch(v) is not None)

    def __post_init__(self):
        if self.amplitude is None:
            object.__setattr__(self, "amplitude", 0.5 if self.kind == "sine" else 1.0)
        if not self.label:
            object.__setattr__(self, "label", self.kind)


#: What a command label may be: it names files (``trajectory_<label>.csv``), so nothing that could
#: leave ``--out`` or make a subfolder (``/``, ``..``, a leading dot, spaces), at most 64 characters.
LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def check_command(spec: CommandSpec, N: int, T: float, where: str = "command") -> None:
    """A command the sampled loop can follow: a sine with at least 4 samples a period (at the
    Nyquist rate ``sin(pi k)`` is 0 at every sample), a step inside the horizon, a prefilter
    slower than the sampling (``omega_n T <= 1``)."""
    if spec.kind == "sine" and spec.frequency_hz * T > 0.25:
        raise ConfigError(
            f"{where}.frequency_hz = {spec.frequency_hz:g} Hz with T = {T:g} s: {1 / (spec.frequency_hz * T):.3g} samples a period;"
            f" a sine needs at least 4 (frequency_hz <= {0.25 / T:g}); lower it or the sampling time"
        )
    if spec.kind == "step" and spec.t_step >= N * T:
        raise ConfigError(f"{where}.t_step = {spec.t_step:g} s: beyond the horizon ({N * T:g} s); the step would never happen")
    if spec.kind == "step" and spec.prefilter and spec.omega_n * T > 1.0:
        raise ConfigError(f"{where}.omega_n = {spec.omega_n:g} rad/s with T = {T:g} s: the prefilter must be slower than the"
                          f" sampling (omega_n T <= 1, omega_n <= {1 / T:g}); lower omega_n")


def make_command(spec: CommandSpec, N: int, T) -> Reference:
    check_command(spec, N, float(T))
    if spec.kind == "sine":
        return sine(N, T, amplitude=spec.amplitude, frequency_hz=spec.frequency_hz)
    if spec.kind == "step":
        return step_command(N, T, amplitude=spec.amplitude, t_step=spec.t_step, filtered=spec.prefilter, omega_n=spec.omega_n)
    raise ConfigError(f"command kind = {spec.kind!r}: must be one of {', '.join(COMMANDS)}")
