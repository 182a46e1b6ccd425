"""CPU baselines for the throughput benchmark: the same closed loop as `robust`'s sine command
(improved law, ``sign``, 20 deg saturation, slow + white disturbance, one perturbed plant per
seed), written as a skilled user would without jdsmc. Each returns ``(B, 2)`` [IAE, TV(u)].

* :func:`numpy_loop`: plain NumPy, one seed and one step at a time (the MATLAB-style script);
* :func:`numpy_vectorised`: NumPy over seeds, one Python iteration per step;
* :func:`numba_run`: Numba ``prange`` over seeds, the time loop inside (one seed per task);
* :func:`numba_seed_inner_run`: the strongest CPU baseline a Numba user would write: ``prange`` over
  chunks of 256 seeds, the time loop outside and the seed loop innermost, so each step is one
  vectorisable loop over the chunk's small state arrays; noise pre-drawn (time-major) or drawn by
  ``np.random`` inside, a block of 128 steps x chunk at a time.

Every number they need is a named field of :class:`Problem` (float32).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

try:
    import numba
except ImportError:  # the bench extra installs it
    numba = None

__all__ = ["Problem", "numpy_loop", "numpy_vectorised", "numba_run", "numba_seed_inner_run", "numba", "CHUNK"]

#: Seeds per ``prange`` task of the seed-inner kernel.
CHUNK = 256
#: Time steps of fresh noise drawn at once per chunk by the seed-inner kernel.
NOISE_BLOCK = 128


class Problem(NamedTuple):
    """The law's step-invariant numbers, the per-seed true plants and the command, float32."""

    T: np.float32
    Ce0: np.float32  # c1
    CeG0: np.float32  # (Ce G)[0]
    CeG1: np.float32  # (Ce G)[1]
    inv_CeF: np.float32
    a: np.float32  # 1 - qT
    b: np.float32  # eps T
    c2T: np.float32
    gC: np.float32  # g / CeF
    Gt: np.ndarray  # (B, 2, 2) true plants
    Ft: np.ndarray  # (B, 2)
    r: np.ndarray  # (N,)
    rd: np.ndarray  # (N,)
    slow: np.ndarray  # (N,) slow disturbance
    sigma: np.float32  # white noise std
    limit: np.float32  # elevator saturation
    x00: np.float32
    x01: np.float32

    def seeds(self, n: int) -> Problem:
        """The first ``n`` seeds' plants only."""
        return self._replace(Gt=self.Gt[:n], Ft=self.Ft[:n])


def numpy_loop(p: Problem, noise):
    """Plain NumPy, one seed at a time, one step at a time."""
    B, N = noise.shape
    out = np.zeros((B, 2), np.float32)
    Ce, CeG = np.array([p.Ce0, 1.0], np.float32), np.array([p.CeG0, p.CeG1], np.float32)
    for i in range(B):
        x = np.array([p.x00, p.x01], np.float32)
        theta = e_prev = dhat = s_pred = np.float32(0)
        armed = np.float32(0)
        Rp = np.array([p.r[0], p.rd[0]], np.float32)
        iae = tv = np.float32(0)
        u_prev = None
        for k in range(N):
            R = np.array([p.r[k], p.rd[k]], np.float32)
            R1 = 2 * R - Rp
            e = R[0] - x[0]
            theta = theta + p.c2T * e_prev
            s = Ce @ (R - x) + theta
            dhat = dhat + armed * p.gC * (s_pred - s)
            sw = np.sign(s)
            u = -dhat + (Ce @ R1 - CeG @ x - p.a * s + p.b * sw + theta + p.c2T * e) * p.inv_CeF
            ua = min(max(u, -p.limit), p.limit)
            d = p.slow[k] + p.sigma * noise[i, k]
            x = p.Gt[i] @ x + p.Ft[i] * (ua + d)
            iae += abs(e) * p.T
            if u_prev is not None:
                tv += abs(u - u_prev)
            u_prev = u
            e_prev, s_pred, armed, Rp = e, p.a * s - p.b * sw, np.float32(1), R
        out[i] = iae, tv
    return out


def numpy_vectorised(p: Problem, noise):
    """NumPy vectorised over seeds: one Python iteration per time step."""
    B, N = noise.shape
    Ce, CeG = np.array([p.Ce0, 1.0], np.float32), np.array([p.CeG0, p.CeG1], np.float32)
    Gt, Ft = p.Gt[:B], p.Ft[:B]
    x = np.tile(np.array([p.x00, p.x01], np.float32), (B, 1))
    theta = np.zeros(B, np.float32)
    e_prev = np.zeros(B, np.float32)
    dhat = np.zeros(B, np.float32)
    s_pred = np.zeros(B, np.float32)
    armed = np.float32(0)
    Rp = np.array([p.r[0], p.rd[0]], np.float32)
    iae = np.zeros(B, np.float32)
    tv = np.zeros(B, np.float32)
    u_prev = None
    for k in range(N):
        R = np.array([p.r[k], p.rd[k]], np.float32)
        R1 = 2 * R - Rp
        e = R[0] - x[:, 0]
        theta = theta + p.c2T * e_prev
        s = (R - x) @ Ce + theta
        dhat = dhat + armed * p.gC * (s_pred - s)
        sw = np.sign(s)
        u = -dhat + (Ce @ R1 - x @ CeG - p.a * s + p.b * sw + theta + p.c2T * e) * p.inv_CeF
        ua = np.clip(u, -p.limit, p.limit)
        d = p.slow[k] + p.sigma * noise[:, k]
        x = np.einsum("bij,bj->bi", Gt, x) + Ft * (ua + d)[:, None]
        iae += np.abs(e) * p.T
        if u_prev is not None:
            tv += np.abs(u - u_prev)
        u_prev = u
        e_prev, s_pred, armed, Rp = e, p.a * s - p.b * sw, np.float32(1), R
    return np.stack([iae, tv], -1)


def _numba_kernel():
    @numba.njit(parallel=True, fastmath=False, cache=False)
    def run(p, noise, fresh, seed):
        B, N = (p.Gt.shape[0], p.r.shape[0]) if fresh else noise.shape
        out = np.zeros((B, 2), np.float32)
        for i in numba.prange(B):
            if fresh:
                np.random.seed(seed + i)
            x0, x1 = p.x00, p.x01
            theta = np.float32(0.0)
            e_prev = np.float32(0.0)
            dhat = np.float32(0.0)
            s_pred = np.float32(0.0)
            armed = np.float32(0.0)
            rp, rdp = p.r[0], p.rd[0]
            iae = np.float32(0.0)
            tv = np.float32(0.0)
            u_prev = np.float32(0.0)
            for k in range(N):
                R0, R1v = p.r[k], p.rd[k]
                e = R0 - x0
                theta = theta + p.c2T * e_prev
                s = p.Ce0 * (R0 - x0) + (R1v - x1) + theta
                dhat = dhat + armed * p.gC * (s_pred - s)
                sw = np.float32(1.0) if s > 0 else (np.float32(-1.0) if s < 0 else np.float32(0.0))
                ce_r1 = p.Ce0 * (2 * R0 - rp) + (2 * R1v - rdp)
                u = -dhat + (ce_r1 - (p.CeG0 * x0 + p.CeG1 * x1) - p.a * s + p.b * sw + theta + p.c2T * e) * p.inv_CeF
                ua = min(max(u, -p.limit), p.limit)
                w = np.float32(np.random.standard_normal()) if fresh else noise[i, k]
                dk = p.slow[k] + p.sigma * w
                nx0 = p.Gt[i, 0, 0] * x0 + p.Gt[i, 0, 1] * x1 + p.Ft[i, 0] * (ua + dk)
                nx1 = p.Gt[i, 1, 0] * x0 + p.Gt[i, 1, 1] * x1 + p.Ft[i, 1] * (ua + dk)
                x0, x1 = nx0, nx1
                iae += abs(e) * p.T
                if k > 0:
                    tv += abs(u - u_prev)
                u_prev = u
                e_prev = e
                s_pred = p.a * s - p.b * sw
                armed = np.float32(1.0)
                rp, rdp = R0, R1v
            out[i, 0] = iae
            out[i, 1] = tv
        return out

    return run


@functools.cache
def _compiled(build):
    """Each Numba kernel built once, on first use (Numba is an optional extra)."""
    if numba is None:
        raise RuntimeError("Numba is not installed: pip install -e '.[bench]'")
    return build()


def numba_run(p: Problem, noise, fresh: bool, seed: int = 12345):
    """Numba ``prange`` over seeds; ``fresh`` draws the noise with ``np.random`` inside (seeded per seed)."""
    nz = noise if not fresh else np.zeros((1, 1), np.float32)
    return _compiled(_numba_kernel)(p, nz, fresh, seed)


def _numba_seed_inner_kernel():
    @numba.njit(fastmath=False, cache=False)
    def chunk(p, noise_t, fresh, lo, n, out):
        # the law's numbers as locals (hoisted out of the loops)
        T, Ce0, CeG0, CeG1, inv_CeF, a, b, c2T, gC = p.T, p.Ce0, p.CeG0, p.CeG1, p.inv_CeF, p.a, p.b, p.c2T, p.gC
        sigma, limit = p.sigma, p.limit
        N = p.r.shape[0]
        g00 = p.Gt[lo:lo + n, 0, 0].copy()
        g01 = p.Gt[lo:lo + n, 0, 1].copy()
        g10 = p.Gt[lo:lo + n, 1, 0].copy()
        g11 = p.Gt[lo:lo + n, 1, 1].copy()
        f0 = p.Ft[lo:lo + n, 0].copy()
        f1 = p.Ft[lo:lo + n, 1].copy()
        x0 = np.full(n, p.x00, np.float32)
        x1 = np.full(n, p.x01, np.float32)
        theta = np.zeros(n, np.float32)
        e_prev = np.zeros(n, np.float32)
        dhat = np.zeros(n, np.float32)
        s_pred = np.zeros(n, np.float32)
        iae = np.zeros(n, np.float32)
        tv = np.zeros(n, np.float32)
        u_prev = np.zeros(n, np.float32)
        block = np.zeros((NOISE_BLOCK, n), np.float32)
        rp, rdp = p.r[0], p.rd[0]
        for k in range(N):
            if fresh:
                if k % NOISE_BLOCK == 0:
                    block[:, :] = np.random.standard_normal((NOISE_BLOCK, n)).astype(np.float32)
                w = block[k % NOISE_BLOCK]
            else:
                w = noise_t[k, lo:lo + n]
            R0, R1v = p.r[k], p.rd[k]
            ce_r1 = Ce0 * (2 * R0 - rp) + (2 * R1v - rdp)
            armed = np.float32(1.0) if k > 0 else np.float32(0.0)
            sl = p.slow[k]
            for j in range(n):  # independent lanes: this loop vectorises
                e = R0 - x0[j]
                th = theta[j] + c2T * e_prev[j]
                s = Ce0 * (R0 - x0[j]) + (R1v - x1[j]) + th
                dh = dhat[j] + armed * gC * (s_pred[j] - s)
                sw = np.float32(s > 0) - np.float32(s < 0)
                u = -dh + (ce_r1 - (CeG0 * x0[j] + CeG1 * x1[j]) - a * s + b * sw + th + c2T * e) * inv_CeF
                ua = min(max(u, -limit), limit)
                dk = sl + sigma * w[j]
                nx0 = g00[j] * x0[j] + g01[j] * x1[j] + f0[j] * (ua + dk)
                nx1 = g10[j] * x0[j] + g11[j] * x1[j] + f1[j] * (ua + dk)
                x0[j] = nx0
                x1[j] = nx1
                iae[j] += abs(e) * T
                tv[j] += armed * abs(u - u_prev[j])
                u_prev[j] = u
                e_prev[j] = e
                theta[j] = th
                dhat[j] = dh
                s_pred[j] = a * s - b * sw
            rp, rdp = R0, R1v
        out[lo:lo + n, 0] = iae
        out[lo:lo + n, 1] = tv

    @numba.njit(parallel=True, fastmath=False, cache=False)
    def run(p, noise_t, fresh, seed):
        B = p.Gt.shape[0]
        out = np.zeros((B, 2), np.float32)
        n_chunks = (B + CHUNK - 1) // CHUNK
        for c in numba.prange(n_chunks):
            if fresh:
                np.random.seed(seed + c)
            lo = c * CHUNK
            chunk(p, noise_t, fresh, lo, min(CHUNK, B - lo), out)
        return out

    return run


def numba_seed_inner_run(p: Problem, noise_t, fresh: bool, seed: int = 12345):
    """The seed-inner Numba kernel (module docstring). ``noise_t`` is time-major, (N, B): the layout
    this kernel reads contiguously (ignored when ``fresh``)."""
    nz = noise_t if not fresh else np.zeros((1, 1), np.float32)
    return _compiled(_numba_seed_inner_kernel)(p, nz, fresh, seed)
