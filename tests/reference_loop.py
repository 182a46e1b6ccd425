"""An independent plain-NumPy loop of docs/model.md §3, written from the spec (not from jdsmc's code)."""

import numpy as np


def sign(s):
    return float(np.sign(s))


def simulate_numpy(Gm, Fm, Gt, Ft, T, c1, c2, q, eps, g, r, rd, d, x0, sw=sign):
    """A time-varying loop when the matrices carry a leading time axis (Gm (N, 2, 2), Fm (N, 2),
    ...) and the gains are arrays (N,): step k uses entry k of each."""
    per_step = {name: np.ndim(v) == nd + 1 for name, v, nd in
                (("Gm", Gm, 2), ("Fm", Fm, 1), ("Gt", Gt, 2), ("Ft", Ft, 1), ("c1", c1, 0), ("c2", c2, 0), ("q", q, 0), ("eps", eps, 0), ("g", g, 0))}
    if any(per_step.values()):
        values = dict(Gm=Gm, Fm=Fm, Gt=Gt, Ft=Ft, c1=c1, c2=c2, q=q, eps=eps, g=g)
        at = lambda k: {n: (np.asarray(v)[k] if per_step[n] else v) for n, v in values.items()}  # noqa: E731
        return _loop(at, T, r, rd, d, x0, sw)
    return _loop(lambda k: dict(Gm=Gm, Fm=Fm, Gt=Gt, Ft=Ft, c1=c1, c2=c2, q=q, eps=eps, g=g), T, r, rd, d, x0, sw)


def _loop(at, T, r, rd, d, x0, sw):
    N = len(r)
    x = np.array(x0, dtype=float)
    theta = 0.0
    e_prev = 0.0
    dhat = 0.0
    R_prev = np.array([r[0], rd[0]])
    s_target = 0.0  # set at the end of step 0, first used at step 1
    out = {k: np.zeros(N) for k in ("alpha", "omega", "u", "s", "dhat", "theta", "e")}
    for k in range(N):
        p = at(k)
        Gm, Fm, Gt, Ft, c1, c2, q, eps, g = (p[n] for n in ("Gm", "Fm", "Gt", "Ft", "c1", "c2", "q", "eps", "g"))
        Ce = np.array([c1, 1.0])
        CeF = Ce @ Fm
        R = np.array([r[k], rd[k]])
        R1 = 2 * R - R_prev
        e = r[k] - x[0]
        theta = theta + c2 * T * e_prev
        s = Ce @ (R - x) + theta
        if k >= 1:  # the observer compares s with the reaching law's target set at k-1 (with k-1's q, eps)
            dhat = dhat + g / CeF * (s_target - s)
        u = -dhat + (Ce @ R1 - Ce @ Gm @ x - (1 - q * T) * s + eps * T * sw(s) + theta + c2 * T * e) / CeF
        for name, v in (("alpha", x[0]), ("omega", x[1]), ("u", u), ("s", s), ("dhat", dhat), ("theta", theta), ("e", e)):
            out[name][k] = v
        x = Gt @ x + Ft * (u + d[k])
        e_prev, R_prev = e, R
        s_target = (1 - q * T) * s - eps * T * sw(s)
    return out
