r"""Stability margins of a law's loop, broken at the actuator input (docs/model.md §14).

The loop is :func:`jdsmc.analysis.linearize`'s (the law's step at rest as a discrete LTI
controller, closed through the design model, a true plant or a lagged actuator).

:func:`stability_margins` gives closed-loop stability (every eigenvalue inside the unit
circle), the gain margins up and down (the gains ``k`` at which ``1 + k L`` has a root on the unit
circle nearest above and below 1), the phase margin and the delay margin (``PM / theta_c`` samples
at each gain crossover ``theta_c = omega_c T``, the smallest), and the balanced disk margin
``alpha = 1 / ||S - 1/2||_inf``, ``S = 1 / (1 + L)``, with its gain range
``[(1 - alpha/2) / (1 + alpha/2), (1 + alpha/2) / (1 - alpha/2)]`` and phase ``2 atan(alpha / 2)``.
Frequency responses are computed in JAX on a dense grid of ``theta in (0, pi]`` and crossings
refined by bisection; :func:`soft_disk_margin` is the differentiable form the tuner penalises.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.analysis._linear_loop import (
    LinearLoop,
    controller,
    design_loop,
    linearize,
    loop_response,
    minimal_controller64,
    minimal_part,
)
from jdsmc.common._compile import hot
from jdsmc.common._results import Result
from jdsmc.laws import Law
from jdsmc.plants._linear import DiscretePlant
from jdsmc.plants._truth import true_plant

__all__ = ["LinearLoop", "Margins", "linearize", "stability_margins", "sampled_margins", "paired_margins", "soft_disk_margin", "design_loop", "alpha_for",
           "frequency_grid", "MIL_GAIN_DB", "MIL_PHASE_DEG"]

#: MIL-F-9490D §3.1.3.6 (SAE AS94900): at least 6 dB of gain margin and 45 deg of phase margin.
MIL_GAIN_DB, MIL_PHASE_DEG = 6.0, 45.0
#: Grid points of theta = omega T in (0, pi] (log-spaced from THETA_MIN) where crossings are sought.
GRID, THETA_MIN = 4000, 1e-6


@dataclasses.dataclass(frozen=True)
class Margins(Result):
    """Stability margins of one loop (docs/model.md §14). ``None`` where a margin is infinite (no
    crossing) or undefined (an unstable loop has none). It reads as ``margins.json``
    (:meth:`to_json`): ``m["gain_db"]["upper"]`` is ``m.gain_db_upper``."""

    stable: bool
    spectral_radius: float
    gain_db_upper: float | None
    gain_db_lower: float | None
    phase_deg: float | None
    delay_ms: float | None
    delay_samples: float | None
    disk_alpha: float
    disk_gain_db: tuple[float | None, float | None]
    disk_phase_deg: float
    frequencies_rad_s: dict
    T: float
    time_domain: dict | None = None  # the deployed law's margins by simulation (tuning.simulated_margins.time_domain_margins)
    width: float | None = None  # the switching width of the linearisation
    boundary_layer: bool = False  # a sign law: margins inside its boundary layer

    def meets(self, gain_db: float = MIL_GAIN_DB, phase_deg: float = MIL_PHASE_DEG) -> bool:
        """Whether the loop is stable with at least ``gain_db`` both ways and ``phase_deg``."""
        if not self.stable:
            return False
        up = self.gain_db_upper is None or self.gain_db_upper >= gain_db
        down = self.gain_db_lower is None or self.gain_db_lower <= -gain_db
        return up and down and (self.phase_deg is None or self.phase_deg >= phase_deg)

    def unbounded(self) -> list[str]:
        """The margins whose ``None`` means *infinite* (no crossing: the loop tolerates any such
        change): only a stable loop has them; an unstable loop's ``None`` means *undefined*."""
        if not self.stable:
            return []
        pairs = (("gain_db.upper", self.gain_db_upper), ("gain_db.lower", self.gain_db_lower), ("phase_deg", self.phase_deg),
                 ("delay_ms", self.delay_ms), ("disk.gain_db", self.disk_gain_db[0]))
        return [k for k, v in pairs if v is None]

    def _items(self):
        """The ``margins.json`` layout (``stable``, ``gain_db``, ``phase_deg``, ``delay_ms``, ``disk``,
        ``time_domain`` are the stable keys scripts read; the rest is extra). A ``null`` margin is
        infinite when it is listed in ``unbounded`` (a stable loop with no crossing), and undefined
        otherwise (``stable`` false: an unstable loop has no margins)."""
        return iter({
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "gain_db": {"upper": self.gain_db_upper, "lower": self.gain_db_lower},
            "phase_deg": self.phase_deg,
            "delay_ms": self.delay_ms,
            "delay_samples": self.delay_samples,
            "disk": {"alpha": self.disk_alpha, "gain_db": list(self.disk_gain_db), "phase_deg": self.disk_phase_deg},
            "frequencies_rad_s": self.frequencies_rad_s,
            "unbounded": self.unbounded(),
            "meets_mil": self.meets(),
            "width": self.width,
            "boundary_layer": self.boundary_layer,
            "time_domain": self.time_domain,
        }.items())


def frequency_grid(n: int = GRID, dtype=None) -> jax.Array:
    """``theta = omega T`` in ``(0, pi]``: log-spaced from :data:`THETA_MIN`, ending at ``pi``."""
    return jnp.geomspace(THETA_MIN, math.pi, n, dtype=dtype or jnp.result_type(float))


#: The real functions of ``L`` whose roots are the crossings: the phase crossovers (``Im L = 0``)
#: and the gain crossovers (``|L| = 1``).
CROSSING = {"phase": lambda L: jnp.imag(L), "gain": lambda L: jnp.abs(L) - 1.0}


@functools.partial(jax.jit, static_argnames=("iters",))
def _refine(A, B, C, lo, hi, phase, *, iters: int = 60):
    """Roots of ``CROSSING["phase" if phase else "gain"](L(theta))`` bracketed by ``[lo, hi]`` (sign
    change), by bisection; ``phase`` traced (both computed, one kept: one program for both kinds)."""

    def f(th):
        L = loop_response(A, B, C, th)
        return jnp.where(phase, CROSSING["phase"](L), CROSSING["gain"](L))

    def body(_, c):
        lo, hi, flo = c
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        left = jnp.sign(fm) == jnp.sign(flo)
        return jnp.where(left, mid, lo), jnp.where(left, hi, mid), jnp.where(left, fm, flo)

    lo, hi, _ = jax.lax.fori_loop(0, iters, body, (lo, hi, f(lo)))
    return 0.5 * (lo + hi)


#: Brackets refined at once (padded to this many, so the refinement compiles once per loop order).
MAX_CROSSINGS = 64


def _crossings(loop: LinearLoop, Lg, theta, kind: str):
    """The crossings of ``kind`` (:data:`CROSSING`) on the grid ``theta`` where ``L`` is ``Lg``,
    refined (at most :data:`MAX_CROSSINGS`)."""
    v = np.asarray(CROSSING[kind](jnp.asarray(Lg)))
    idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0][:MAX_CROSSINGS]
    if idx.size == 0:
        return np.zeros(0)
    pad = MAX_CROSSINGS - idx.size
    lo = np.concatenate([np.asarray(theta)[idx], np.full(pad, float(theta[0]))])
    hi = np.concatenate([np.asarray(theta)[idx + 1], np.full(pad, float(theta[1]))])
    return np.asarray(_refine(*loop.open_loop(), jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(kind == "phase")))[: idx.size]


@functools.partial(jax.jit, static_argnames=("iters", "lapack"))
def _disk_peak(A, B, C, lo, hi, iters: int = 60, lapack: bool = True):
    """The maximum of ``|S - 1/2|`` on ``[lo, hi]`` by golden-section search: ``(theta, value)``."""
    g = (math.sqrt(5) - 1) / 2
    f = lambda th: jnp.abs(1.0 / (1.0 + loop_response(A, B, C, th[None], lapack=lapack)[0]) - 0.5)  # noqa: E731

    def body(_, ab):
        a, b = ab
        c, d = b - g * (b - a), a + g * (b - a)
        left = f(c) > f(d)
        return jnp.where(left, a, c), jnp.where(left, d, b)

    a, b = jax.lax.fori_loop(0, iters, body, (lo, hi))
    th = 0.5 * (a + b)
    return th, f(th)


def stability_margins(loop: LinearLoop, *, grid: int = GRID) -> Margins:
    """The margins of ``loop`` (module docstring), in float64."""
    with jax.enable_x64(True):
        T = loop.T
        rho = float(np.max(np.abs(np.linalg.eigvals(np.asarray(loop.closed_loop(1.0))))))
        stable = rho < 1.0 - 1e-12
        theta = frequency_grid(grid, jnp.float64)
        L = lambda th: loop.response(th)  # noqa: E731
        Lg = np.asarray(L(theta))
        # disk margin: max |S - 1/2| over the grid, refined around its peak by a golden search
        dist = np.abs(1.0 / (1.0 + Lg) - 0.5)
        i = int(np.argmax(dist))
        lo, hi = theta[max(i - 1, 0)], theta[min(i + 1, grid - 1)]
        th_disk, peak_refined = (float(v) for v in _disk_peak(*loop.open_loop(), lo, hi))
        peak = max(peak_refined, float(dist[i]))
        alpha = 1.0 / peak
        if not stable:
            none = dict.fromkeys(("phase_crossover_upper", "phase_crossover_lower", "gain_crossover", "disk"))
            return Margins(False, rho, None, None, None, None, None, 0.0, (None, None), 0.0, none, T)
        if alpha < 2:
            glo, ghi = (1 - alpha / 2) / (1 + alpha / 2), (1 + alpha / 2) / (1 - alpha / 2)
            disk_gain = (20 * math.log10(glo), 20 * math.log10(ghi))
        else:
            disk_gain = (None, None)
        disk_phase = math.degrees(2 * math.atan(alpha / 2))
        # gain margins: 1 + k L = 0 on the unit circle <=> L real negative there, k = -1/L
        ks = []
        for th in _crossings(loop, Lg, theta, "phase"):
            v = complex(L(jnp.asarray([th]))[0])
            if v.real < 0:
                ks.append((-1.0 / v.real, th))
        for th in (math.pi,):  # L is real at z = -1
            v = complex(L(jnp.asarray([th]))[0])
            if v.real < 0:
                ks.append((-1.0 / v.real, th))
        up = [(k, th) for k, th in ks if k > 1]
        down = [(k, th) for k, th in ks if k < 1]
        k_up = min(up) if up else None
        k_down = max(down) if down else None
        # phase and delay margins at the gain crossovers |L| = 1
        pms = []
        for th in _crossings(loop, Lg, theta, "gain"):
            v = complex(L(jnp.asarray([th]))[0])
            pm = math.degrees(math.atan2(v.imag, v.real)) + 180.0
            pm = (pm + 180.0) % 360.0 - 180.0
            pms.append((pm, th))
        pm = min(pms, key=lambda p: abs(p[0])) if pms else None
        delays = [(math.radians(p) / th, th) for p, th in pms if p > 0]
        dm = min(delays) if delays else None
        freqs = {
            "phase_crossover_upper": None if k_up is None else k_up[1] / T,
            "phase_crossover_lower": None if k_down is None else k_down[1] / T,
            "gain_crossover": None if pm is None else pm[1] / T,
            "disk": th_disk / T,
        }
        return Margins(
            stable=True,
            spectral_radius=rho,
            gain_db_upper=None if k_up is None else 20 * math.log10(k_up[0]),
            gain_db_lower=None if k_down is None else 20 * math.log10(k_down[0]),
            phase_deg=None if pm is None else pm[0],
            delay_ms=None if dm is None else dm[0] * T * 1e3,
            delay_samples=None if dm is None else dm[0],
            disk_alpha=alpha,
            disk_gain_db=disk_gain,
            disk_phase_deg=disk_phase,
            frequencies_rad_s=freqs,
            T=T,
        )


#: Grid of the batched margins (the disk margin's peak then refined by a golden-section search,
#: the crossings interpolated linearly between grid points).
SAMPLED_GRID = 1000


def sampled_margins(law: Law, params, model: DiscretePlant, plants, lag_tau=None, *, width=None, grid: int = SAMPLED_GRID) -> dict:
    """The margins of the loop closed through each of a batch of true plants (the loop of
    :func:`linearize`, one controller, many plants): what a requirement on the margins of every
    sampled plant reads (docs/readiness.md).

    Args:
        law, params: the candidate; its switching function smooth at ``width`` (default the law's).
        model: the controller's design model.
        plants: a plant pytree whose leaves have a leading batch axis (B); a vehicle by its
            linearisation at trim (:meth:`jdsmc.plants.Plant.linear`).
        lag_tau: the actuator lag of each plant (B,) s, a scalar, or ``None`` (no lag state).
        width: the switching width of the linearisation.
        grid: points of ``theta`` in ``(0, pi]``: the peak of ``|S - 1/2|`` is refined around the
            grid's maximum as :func:`stability_margins` does; the phase and gain crossovers are
            interpolated between grid points (within 0.01 dB and 0.05 deg of it, tested).

    Returns:
        NumPy arrays (B,): ``stable`` (every closed-loop eigenvalue inside the unit circle),
        ``disk_alpha`` (0 where unstable), ``gain_db_upper`` and ``gain_db_lower`` (``+inf`` /
        ``-inf`` where there is no crossing), ``phase_deg`` (``inf`` where none); the classical
        margins are NaN where the loop is unstable (it has none).
    """
    with jax.enable_x64(True):
        f64 = lambda a: jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), a)  # noqa: E731
        model64, (Ak, Bk, Ck, Dk) = minimal_controller64(law, params, model, width)
        B = jax.tree.leaves(plants)[0].shape[0]
        lag = None if lag_tau is None else jnp.broadcast_to(jnp.asarray(lag_tau, jnp.float64), (B,))
        # the controller repeated per plant: the program paired_margins runs (one compile serves both)
        ctrl = tuple(jnp.broadcast_to(jnp.asarray(a, jnp.float64), (B, *jnp.shape(a))) for a in (Ak, Bk, Ck, Dk))
        out = {k: np.asarray(v) for k, v in _sampled(ctrl, f64(plants), lag, model64.T, frequency_grid(grid, jnp.float64)).items()}
        return _on_host(out)


def _on_host(out: dict) -> dict:
    """Stability on the host (NumPy's batched eigvals: the batched program holds no LAPACK call), and
    the margins of an unstable loop set to what it has (none)."""
    stable = np.max(np.abs(np.linalg.eigvals(out.pop("closed"))), axis=-1) < 1.0 - 1e-12
    out["disk_alpha"] = np.where(stable, 1.0 / out.pop("peak"), 0.0)
    for k in ("gain_db_upper", "gain_db_lower", "phase_deg"):
        out[k] = np.where(stable, out[k], np.nan)
    return {"stable": stable, **out}


def paired_margins(law: Law, params, G, F, T: float, plants, lag_tau=None, *, width=None, grid: int = SAMPLED_GRID) -> dict:
    """:func:`sampled_margins` with a controller of its own per plant: plant ``i`` closed through the
    controller of ``(law, params_i)`` designed on ``models_i`` (a controller scheduled over the flight
    conditions the plants were drawn at: readiness over the envelope as a distribution).

    Args:
        law: the law; its switching smooth at ``width`` (default the law's).
        params: the law's parameters, every leaf with a leading batch axis (B).
        G, F, T: the design models, ``G`` (B, 2, 2) and ``F`` (B, 2), and their sample time (s).
        plants, lag_tau, grid: as :func:`sampled_margins`.

    Returns:
        :func:`sampled_margins`'s arrays (B,). Each controller is reduced to its minimal part as
        :func:`linearize` does; plants whose controllers reduce to the same order share one program.
    """
    with jax.enable_x64(True):
        f64 = lambda a: jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), a)  # noqa: E731
        law64 = law.replace(width=jnp.asarray(law.width if width is None else width, jnp.float64))
        T = jnp.asarray(T, jnp.float64)
        full = jax.vmap(lambda p, g, f: controller(law64, p, DiscretePlant(g, f, T)))(f64(params), f64(G), f64(F))
        Ak, Bk, Ck, Dk = (np.asarray(a) for a in full)
        reduced = [minimal_part(Ak[i], Bk[i], Ck[i]) for i in range(Ak.shape[0])]
        order = np.array([r[0].shape[0] for r in reduced])
        B = order.size
        lag = None if lag_tau is None else np.broadcast_to(np.asarray(lag_tau, np.float64), (B,))
        theta, plants64, parts = frequency_grid(grid, jnp.float64), f64(plants), {}
        for m in np.unique(order):  # one program per controller order (almost always one)
            idx = np.flatnonzero(order == m)
            ctrl = (*(jnp.asarray(np.stack([reduced[i][j] for i in idx])) for j in range(3)), jnp.asarray(Dk[idx]))
            sub = jax.tree.map(lambda v, idx=idx: v[idx], plants64)
            part = _sampled(ctrl, sub, None if lag is None else jnp.asarray(lag[idx]), T, theta)
            parts[int(m)] = (idx, {k: np.asarray(v) for k, v in part.items() if k != "closed"}, np.asarray(part["closed"]))
        out: dict = {}
        for idx, vals, closed in parts.values():
            # the closed loops differ in size between orders: stability is decided per group
            done = _on_host({**vals, "closed": closed})
            for k, v in done.items():
                out.setdefault(k, np.zeros(B, v.dtype))[idx] = v
        return out


def _between(f, i, j):
    """Linear interpolation weight of the root of ``f`` between grid points ``i`` and ``i + 1``."""
    return f[i] / jnp.where(f[i] == f[j], 1.0, f[i] - f[j])


@hot
def _sampled(ctrl, plants, lag, T, theta):
    """Per plant: the peak of ``|S - 1/2|`` (grid, then refined), the classical margins from the
    grid's crossings, and the closed loop's matrix; ``ctrl``, ``plants`` and ``lag`` (or ``None``)
    have a leading batch axis, one controller per plant."""
    inf = jnp.asarray(jnp.inf, theta.dtype)

    def one(ctrl, plant, lag_tau):
        truth = true_plant(plant.linear(), T, lag_tau)
        loop = LinearLoop(*ctrl, G=truth.G, F=truth.Fu, T=T)
        A, B, C = loop.open_loop()
        L = loop_response(A, B, C, theta, lapack=False)  # a batched LAPACK solve here sometimes never returned (solve_small)
        dist = jnp.abs(1.0 / (1.0 + L) - 0.5)
        i = jnp.argmax(dist)
        lo, hi = theta[jnp.maximum(i - 1, 0)], theta[jnp.minimum(i + 1, theta.shape[0] - 1)]
        peak = jnp.maximum(_disk_peak(A, B, C, lo, hi, lapack=False)[1], dist[i])
        k0, k1 = jnp.arange(theta.shape[0] - 1), jnp.arange(1, theta.shape[0])
        # gain margins: L real and negative (a phase crossover), k = -1 / L; and z = -1, where L is real
        im, re = jnp.imag(L), jnp.real(L)
        cross = jnp.sign(im[k0]) * jnp.sign(im[k1]) < 0
        w = _between(im, k0, k1)
        rc = jnp.concatenate([re[k0] + w * (re[k1] - re[k0]), re[-1:]])
        valid = jnp.concatenate([cross, jnp.ones(1, bool)]) & (rc < 0)
        k = jnp.where(valid, -1.0 / jnp.where(rc < 0, rc, -1.0), jnp.nan)
        up = jnp.min(jnp.where(valid & (k > 1), k, inf))
        down = jnp.max(jnp.where(valid & (k < 1), k, 0.0))
        # phase margin: |L| = 1 (a gain crossover), the one nearest to instability
        g = jnp.abs(L) - 1.0
        gc = jnp.sign(g[k0]) * jnp.sign(g[k1]) < 0
        wg = _between(g, k0, k1)
        Lc = L[k0] + wg.astype(L.dtype) * (L[k1] - L[k0])
        pm = jnp.degrees(jnp.angle(Lc)) + 180.0
        pm = (pm + 180.0) % 360.0 - 180.0
        pm_min = jnp.where(jnp.any(gc), pm[jnp.argmin(jnp.where(gc, jnp.abs(pm), inf))], inf)
        return {"peak": peak, "gain_db_upper": 20.0 * jnp.log10(up), "gain_db_lower": jnp.where(down > 0, 20.0 * jnp.log10(down), -inf),
                "phase_deg": pm_min, "closed": loop.closed_loop(1.0)}

    return jax.vmap(one, in_axes=(0, 0, None if lag is None else 0))(ctrl, plants, lag)


def alpha_for(gain_db: float | None = None, phase_deg: float | None = None) -> float:
    """The balanced disk margin whose guaranteed ranges give ``gain_db`` (both ways) and
    ``phase_deg``: ``alpha = 2 (r - 1) / (r + 1)`` with ``r = 10^(gain_db / 20)``, and
    ``alpha = 2 tan(phase_deg / 2)``; the larger of the two (0 for no goal)."""
    a = 0.0
    if gain_db is not None:
        r = 10.0 ** (gain_db / 20.0)
        a = max(a, 2.0 * (r - 1.0) / (r + 1.0))
    if phase_deg is not None:
        a = max(a, 2.0 * math.tan(math.radians(phase_deg) / 2.0))
    return a


def soft_disk_margin(loop: LinearLoop, theta: jax.Array, sharpness: float = 200.0) -> jax.Array:
    """A smooth lower bound on the disk margin: ``1 / softmax_theta |S - 1/2|`` (log-sum-exp with
    ``sharpness`` on the grid ``theta``), differentiable in everything ``loop`` is built from."""
    L = loop.response(theta)
    dist = jnp.abs(1.0 / (1.0 + L) - 0.5)
    smax = jax.nn.logsumexp(sharpness * dist) / sharpness
    return 1.0 / smax
