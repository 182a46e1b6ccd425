"""An independent plain-NumPy loop of SPEC §3, written from the spec (not from jdsmc's code)."""

import numpy as np


def sign(s):
    return float(np.sign(s))


def simulate_numpy(Gm, Fm, Gt, Ft, T, c1, c2, q, eps, g, r, rd, d, x0, sw=sign):
    Ce = np.array([c1, 1.0])
    CeF = Ce @ Fm
    N = len(r)
    x = np.array(x0, dtype=float)
    theta = 0.0
    e_prev = 0.0
    dhat = 0.0
    s_prev = None
    R_prev = np.array([r[0], rd[0]])
    out = {k: np.zeros(N) for k in ("alpha", "omega", "u", "s", "dhat", "theta", "e")}
    for k in range(N):
        R = np.array([r[k], rd[k]])
        R1 = 2 * R - R_prev
        e = r[k] - x[0]
        theta = theta + c2 * T * e_prev
        s = Ce @ (R - x) + theta
        if k >= 1:
            dhat = dhat + g / CeF * ((1 - q * T) * s_prev - eps * T * sw(s_prev) - s)
        u = -dhat + (Ce @ R1 - Ce @ Gm @ x - (1 - q * T) * s + eps * T * sw(s) + theta + c2 * T * e) / CeF
        for name, v in (("alpha", x[0]), ("omega", x[1]), ("u", u), ("s", s), ("dhat", dhat), ("theta", theta), ("e", e)):
            out[name][k] = v
        x = Gt @ x + Ft * (u + d[k])
        e_prev, s_prev, R_prev = e, s, R
    return out
