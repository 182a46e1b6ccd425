"""The worst case of given parameters over a scenario's uncertainty set (docs/model.md §12).

The uncertainty set ``U`` is the box of the scenario's ``[uncertainty]``: the plant factors
``1 + p v`` on ``A[1,0]`` (``cma``), ``A[1,1]`` (``cmw``), ``B[1]`` (``cmd``) for each nonzero
half-width ``p``, and the actuator's lag and rate limit over their declared ranges. (No scenario
key declares ranges for the disturbance or the initial state yet, so they are not in ``U``.) Each
axis is normalised to ``v in [-1, 1]``.

The random parts are held fixed: ``seeds = 0`` switches the random ones off (white and
Gauss-Markov disturbance, sensor noise; the slow disturbance stays), ``seeds = K`` uses the
disturbance and noise of seeds ``0 .. K-1`` and averages the cost over them. The cost of a point
is the tuning cost (:mod:`tuning.objective`) of every command there.

:func:`worst_case` runs projected gradient ascent (Adam on ``-cost``, clipped into the box) from
``starts`` points at once (a Latin hypercube, vmapped), with the law's smooth switching at the
tuner's final width and forward-mode gradients; re-evaluates every end point with ``sign``; and,
where ``U`` has at most 3 axes, evaluates its vertices and a dense grid with ``sign`` to say
whether the ascent reached the grid's maximum. Beside it, the scenario's Monte Carlo (its own
noise) and 256 uniform samples of ``U`` (the same fixed random parts) give the sampled maximum
and CVaR that a worst case should be compared with.
"""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jdsmc.analysis import experiment, point_loop, rollout_seed_metrics, rollout_seed_sums, seed_keys
from jdsmc.common import ConfigError, Interrupted, hot, lanes_bytes, map_chunks, require_memory
from jdsmc.config import Scenario, check_key
from jdsmc.laws import Law, split_candidate
from jdsmc.sim import LINEAR_AXES, METRICS, SensorNoise, cvar, plant_axes
from tuning.objective import evaluate, objective, problem, run_costs
from tuning.worst_records import (
    Ascent,
    AscentBest,
    CostSlice,
    Evaluations,
    FoundPoint,
    MonteCarloCheck,
    SampledCheck,
    WorstCase,
    WorstPoint,
)

__all__ = ["UncertaintySet", "uncertainty_set", "check_worst_size", "point_cost", "point_cost_terms", "population", "ascend", "worst_case", "PLANT_AXES"]

#: The plant factors of a linear plant's uncertainty set (the winged-cone vehicle has seven:
#: :func:`jdsmc.sim.plant_axes`).
PLANT_AXES = LINEAR_AXES


@dataclasses.dataclass(frozen=True)
class UncertaintySet:
    """The active axes of ``U`` and their physical ranges (plant factors, lag s, rate deg/s)."""

    axes: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    plant_axes: tuple[str, ...] = PLANT_AXES  # the plant's factors, in the order of a plant point

    @property
    def dim(self) -> int:
        return len(self.axes)

    def split(self, v: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``v`` (dim,) in ``[-1, 1]`` -> plant ``u`` (one per plant factor) in ``[-1, 1]`` and
        actuator ``u`` (2,) in ``[0, 1]``."""
        at = {a: v[i] for i, a in enumerate(self.axes)}
        zero = jnp.zeros((), v.dtype)
        plant = jnp.stack([at.get(a, zero) for a in self.plant_axes])
        act = jnp.stack([(at[a] + 1.0) / 2.0 if a in at else zero for a in ("lag_tau", "rate_limit")])
        return plant, act

    def named(self, v) -> dict[str, float]:
        """The physical value of each axis at ``v``: plant factors, lag (s), rate limit (deg/s)."""
        v = np.asarray(v, dtype=float)
        return {a: float(lo + (hi - lo) * (x + 1) / 2) for a, lo, hi, x in zip(self.axes, self.lo, self.hi, v, strict=True)}


def uncertainty_set(scn: Scenario) -> UncertaintySet:
    """``U`` of ``scn``; an empty set is refused with the keys that declare it."""
    unc = scn.uncertainty
    axes, lo, hi = [], [], []
    factors = plant_axes(scn.plant)
    for a in factors:
        p = float(unc.half_width(a))
        if p > 0:
            axes.append(a), lo.append(1 - p), hi.append(1 + p)
    for a in ("lag_tau", "rate_limit"):
        r = getattr(unc, a)
        if r is not None and r[1] > r[0]:
            axes.append(a), lo.append(float(r[0])), hi.append(float(r[1]))
    if not axes:
        raise ConfigError(
            f"worst case of {scn.name}: its uncertainty set is empty; declare [uncertainty] {', '.join(factors)}"
            " (relative half-widths > 0) or lag_tau / rate_limit ranges [lo, hi] with lo < hi"
        )
    return UncertaintySet(tuple(axes), tuple(lo), tuple(hi), factors)


def fixed_random_parts(scn: Scenario, seeds: int) -> Scenario:
    """``scn`` with its random inputs off (``seeds = 0``) or as it is (seeds ``0 .. K-1`` are used)."""
    if seeds > 0:
        return scn
    dist = dataclasses.replace(scn.disturbance, white_sigma=None, gm_sigma=None, gm_tau=None)
    return scn.replace(disturbance=dist, sensor=SensorNoise())


def point_cost(exp, obj, law: Law, params, uset: UncertaintySet, v: jax.Array, keys: jax.Array) -> jax.Array:
    """The cost at ``v``: the mean over commands and the fixed seeds ``keys`` (K,)."""
    return point_cost_terms(exp, obj, law, params, uset, v, keys)[0]


def point_cost_terms(exp, obj, law: Law, params, uset: UncertaintySet, v: jax.Array, keys: jax.Array):
    """:func:`point_cost` and the mean cost terms there (for the tuner's log)."""
    u_plant, u_act = uset.split(v)
    lp = point_loop(exp, law, params, u_plant, u_act)
    acc = jax.vmap(lambda k: rollout_seed_sums(exp, law, params, k, lp=lp))(keys)  # each (K, C)
    run, terms = run_costs(acc, exp, obj)
    return jnp.mean(run), terms


def population(uset: UncertaintySet, n: int, seed: int) -> tuple[np.ndarray, int]:
    """Minimax's worst points to start from: ``n`` Latin-hypercube points (the ones the ascent
    moves), then the box's vertices where it has at most 3 axes (kept). Returns ``(V, n)``."""
    V = _lhs(n, uset.dim, seed)
    if uset.dim <= 3:
        V = np.concatenate([V, np.array(list(itertools.product((-1.0, 1.0), repeat=uset.dim)))])
    return V, n


def ascend(cost, V0: jax.Array, steps: int, lr: float):
    """Projected gradient ascent of ``cost(v)`` from each row of ``V0`` (P, dim) inside ``[-1, 1]``:
    ``(paths (steps + 1, P, dim), costs (steps + 1, P))``, the last cost at the final point."""
    opt = optax.adam(lr)
    grad = jax.vmap(_fwd_value_and_grad(cost))

    def step(carry, _):
        V, state = carry
        c, g = grad(V)
        with jax.numpy_dtype_promotion("standard"):
            upd, state = opt.update(-g, state, V)
            V_new = jnp.clip(optax.apply_updates(V, upd), -1.0, 1.0)
        return (V_new, state), (V, c)

    (V, _), (path, costs) = jax.lax.scan(step, (V0, opt.init(V0)), None, length=steps)
    last = jax.vmap(cost)(V)
    return jnp.concatenate([path, V[None]]), jnp.concatenate([costs, last[None]])


def _fwd_value_and_grad(f):
    """Value and gradient by forward mode (a few axes: no residuals stored, memory flat in N)."""

    def vg(v):
        g, c = jax.jacfwd(lambda v: (lambda c: (c, c))(f(v)), has_aux=True)(v)
        return c, g

    return vg


def _lhs(n: int, dim: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = (np.stack([rng.permutation(n) for _ in range(dim)], axis=1) + rng.uniform(size=(n, dim))) / n
    return 2 * u - 1


def check_worst_size(scn: Scenario, starts: int, seeds: int) -> None:
    """Refuse an ascent whose starts x seeds x commands lanes (each with one tangent per axis of U)
    would not fit in memory."""

    dim = uncertainty_set(scn).dim
    C = len(scn.commands)
    require_memory(f"the worst-case ascent over {starts} starts x {max(seeds, 1)} seed(s) x {C} command(s) at once",
                   lanes_bytes(starts * max(seeds, 1) * C, jnp.dtype(jnp.result_type(float)).itemsize, tangents=dim),
                   "use fewer --starts or --seeds")


def worst_case(
    key: jax.Array,
    scn: Scenario,
    params=None,
    *,
    law: Law | None = None,
    seeds: int = 0,
    starts: int = 8,
    steps: int = 30,
    lr: float = 0.2,
    grid: int = 9,
    mc_seeds: int = 256,
    seed: int = 0,
) -> WorstCase:
    """The worst case of ``params`` over the uncertainty set ``U`` (docs/model.md §12): projected
    gradient ascent of the smoothed cost from Latin-hypercube starts, checked with ``sign`` against
    the vertices and a grid (where ``U`` has at most 3 axes) and against uniform samples.

    Args:
        key: the PRNG key of the random parts and the Monte Carlo beside the search (the CLI
            passes ``scn.key([tuning] seed)``).
        scn: the scenario (its ``[uncertainty]`` is ``U``).
        params: the law's parameters (default the scenario's).
        law: the law (default the scenario's).
        seeds: random parts averaged per point (0: disturbance and noise off).
        starts: ascent starts.
        steps: ascent steps.
        lr: the ascent's step size in the normalised box.
        grid: grid points per axis.
        mc_seeds: seeds of the Monte Carlo and uniform samples beside it.
        seed: the starts' and samples' seed.

    Returns:
        A :class:`WorstCase` (``worst.json``): ``worst`` (the highest cost among every point evaluated,
        ``found_by``), ``grid_max``, ``vertex_max``, ``monte_carlo``, ``sampled``, ``evaluations``.

    Raises:
        Interrupted: on Ctrl-C, with the evaluations so far and the worst among them.
    """
    check_key(key, "worst_case", scn)
    law, params = split_candidate(law, params, "worst_case")
    law = scn.law if law is None else law
    params = scn.params if params is None else params
    law.check_type(params, "worst_case")
    for name, v, lo in (("seeds", seeds, 0), ("starts", starts, 1), ("steps", steps, 1), ("grid", grid, 2), ("mc_seeds", mc_seeds, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ConfigError(f"worst case: {name} = {v!r}: must be an integer >= {lo}")
    if not (np.isfinite(lr) and lr > 0):
        raise ConfigError(f"worst case: lr = {lr!r}: must be finite and > 0")
    law.check(params, scn.model())
    uset = uncertainty_set(scn)
    check_worst_size(scn, starts, seeds)
    fixed = fixed_random_parts(scn, seeds)
    exp = experiment(fixed).replace(uncertain=False)
    obj = objective(scn).replace(aggregate="mean", tail=None)
    t = scn.tuning
    keys = seed_keys(key, jnp.arange(max(seeds, 1), dtype=jnp.uint32))
    dtype = exp.r.dtype
    smooth = law.replace(switching=t.switching, width=jnp.asarray(t.width_final, dtype))
    sign = law.replace(switching="sign")

    def batch(run_law):
        f = hot(jax.vmap(lambda v, p: point_cost(exp, obj, run_law, p, uset, v, keys), in_axes=(0, None)))

        def run(V):
            # fewer than 64 points padded to 8, 16 or 32: the ascent's ends, the vertices, the grid,
            # the slice and the samples share a few compiled programs instead of one per size
            bucket = 1 << max(3, (len(V) - 1).bit_length())
            return map_chunks(lambda Vb: f(Vb, params), np.asarray(V, dtype), 64, mesh=None, lanes=1, min_size=bucket, unit="candidate plants")

        return run

    cost_sign = batch(sign)
    V0 = jnp.asarray(_lhs(starts, uset.dim, seed), dtype)
    paths, costs = hot(lambda V0, p: ascend(lambda v: point_cost(exp, obj, smooth, p, uset, v, keys), V0, steps, lr))(V0, params)
    paths, costs = np.asarray(paths), np.asarray(costs)
    ends = paths[-1]
    end_sign = cost_sign(ends)
    i = int(np.argmax(end_sign))
    # every point evaluated with sign is a candidate: the worst case is the highest of them all
    # (the ascent's best end, the vertices and the grid where U has <= 3 axes, the uniform samples)
    found = [("ascent", ends[i], float(end_sign[i]))]
    out = {
        "scenario": scn.name,
        "law": law.name,
        "params": law.as_dict(params),
        "uncertainty_set": {a: [lo, hi] for a, lo, hi in zip(uset.axes, uset.lo, uset.hi, strict=True)},
        "random_parts": "off (white, Gauss-Markov disturbance and sensor noise)" if seeds == 0 else f"seeds 0..{seeds - 1} (cost averaged)",
        "ascent": {"starts": starts, "steps": steps, "lr": lr, "switching": f"{smooth.switching} (width {t.width_final:g})",
                   "end_costs_sign": end_sign.tolist(), "best": {"point": uset.named(ends[i]), "cost_sign": float(end_sign[i]),
                                                                "cost_smooth": float(costs[-1, i])}},
        "evaluations": {"ascent_gradients": starts * steps, "sign": starts},
    }
    try:
        if uset.dim <= 3:
            vertices = np.array(list(itertools.product((-1.0, 1.0), repeat=uset.dim)))
            axis = np.linspace(-1.0, 1.0, grid)
            G = np.array(list(itertools.product(axis, repeat=uset.dim)))
            cv, cg = cost_sign(vertices), cost_sign(G)
            out["vertex_max"] = {"cost": float(cv.max()), "point": uset.named(vertices[int(np.argmax(cv))])}
            out["grid_max"] = {"cost": float(cg.max()), "point": uset.named(G[int(np.argmax(cg))]), "per_axis": grid}
            out["ascent_reached_grid_max"] = bool(end_sign[i] >= cg.max() * (1 - 0.01))
            out["ascent_minus_grid_max_rel"] = float(end_sign[i] / cg.max() - 1)
            out["evaluations"].update(vertices=len(vertices), grid=len(G))
            found += [("vertex", vertices[int(np.argmax(cv))], float(cv.max())), ("grid", G[int(np.argmax(cg))], float(cg.max()))]
        # what sampling says: the scenario's Monte Carlo (its own noise) and uniform samples of U (same fixed parts)
        per_seed, div = evaluate(problem(scn), params, key, np.arange(mc_seeds), law=sign)
        out["monte_carlo"] = {"seeds": mc_seeds, "max": float(per_seed.max()), "cvar": cvar(per_seed, t.cvar_alpha), "cvar_alpha": t.cvar_alpha,
                              "mean": float(per_seed.mean()), "n_diverged": int(np.sum(div)), "noise": "the scenario's own"}
        samples = np.random.default_rng(seed + 1).uniform(-1, 1, size=(mc_seeds, uset.dim))
        cs = cost_sign(samples)
        out["sampled"] = {"points": mc_seeds, "max": float(cs.max()), "cvar": cvar(cs, t.cvar_alpha), "mean": float(cs.mean()),
                          "noise": out["random_parts"]}
        found.append(("sampled", samples[int(np.argmax(cs))], float(cs.max())))
        source, worst_v, worst_cost = max(found, key=lambda f: f[2])
        worst_v = np.asarray(worst_v, float)
        out["worst"] = {
            "point": uset.named(worst_v),
            "v": worst_v.tolist(),
            "cost_sign": worst_cost,
            "cost_smooth": float(costs[-1, i]) if source == "ascent" else float(batch(smooth)(worst_v[None])[0]),
            "found_by": source,
            "metrics": _metrics(exp, sign, params, uset, worst_v, keys, scn.command_labels),
        }
        out["slice"] = _slice(cost_sign, worst_v, uset, grid)
        out["evaluations"]["figure"] = out["slice"]["evaluations"]
        out["sampling_misses_by_rel"] = float(worst_cost / cs.max() - 1)
    except KeyboardInterrupt:  # what was evaluated so far, and the highest point among it
        source, v, cost = max(found, key=lambda f: f[2])
        partial = {k: out[k] for k in out if k not in ("paths", "costs")}
        partial["worst_so_far"] = {"point": uset.named(np.asarray(v, float)), "cost_sign": cost, "found_by": source}
        raise Interrupted(f"interrupted after the {', '.join(dict.fromkeys(f[0] for f in found))} evaluations", partial=partial) from None
    out["paths"], out["costs"] = paths.tolist(), costs.tolist()
    asc = out["ascent"]
    out["ascent"] = Ascent(**{**asc, "best": AscentBest(**asc["best"])})
    out["evaluations"] = Evaluations(**out["evaluations"])
    for name in ("vertex_max", "grid_max"):
        if name in out:
            out[name] = FoundPoint(**out[name])
    out["monte_carlo"], out["sampled"] = MonteCarloCheck(**out["monte_carlo"]), SampledCheck(**out["sampled"])
    out["worst"], out["slice"] = WorstPoint(**out["worst"]), CostSlice(**out["slice"])
    return WorstCase(**out)


def _slice(cost_sign, v, uset: UncertaintySet, n: int, side: int = 15) -> dict:
    """The cost over the two most sensitive axes through ``v`` (``side`` x ``side``, ``sign``); an
    axis's sensitivity is the range of the cost along it (``n`` points through ``v``)."""
    axis = np.linspace(-1.0, 1.0, n)
    ranges = []
    for j in range(uset.dim):
        V = np.repeat(v[None], n, axis=0)
        V[:, j] = axis
        c = cost_sign(V)
        ranges.append(float(c.max() - c.min()))
    order = [int(j) for j in np.argsort(ranges)[::-1][:2]]
    xs = np.linspace(-1.0, 1.0, side)
    if len(order) == 1:
        V = np.repeat(v[None], side, axis=0)
        V[:, order[0]] = xs
        grid_cost = cost_sign(V)[None]
    else:
        a, b = order
        V = np.repeat(v[None], side * side, axis=0)
        V[:, a] = np.repeat(xs, side)
        V[:, b] = np.tile(xs, side)
        grid_cost = cost_sign(V).reshape(side, side).T  # rows: axis b, columns: axis a
    return {"axes": [uset.axes[j] for j in order], "index": order, "v": xs.tolist(), "cost": grid_cost.tolist(),
            "sensitivity": dict(zip(uset.axes, ranges, strict=True)), "evaluations": n * uset.dim + V.shape[0]}


def _metrics(exp, law, params, uset, v, keys, labels) -> dict:
    u_plant, u_act = uset.split(jnp.asarray(v, exp.r.dtype))
    lp = point_loop(exp, law, params, u_plant, u_act)
    m, div = hot(jax.vmap(lambda k: rollout_seed_metrics(exp, law, params, k, lp=lp)))(keys)
    m = jax.device_get(m)
    res = {lab: {k: float(np.mean(m[k][:, c])) for k in METRICS} for c, lab in enumerate(labels)}
    res["n_diverged"] = int(np.sum(np.asarray(div)))
    return res
