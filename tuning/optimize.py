"""The optax gain tuner: common random numbers, an annealed switching width, resumable.

The decision variable is ``z`` (5,) of :mod:`tuning.params`. Each step evaluates the objective
of :mod:`tuning.objective` on a fixed bank of training seeds (common random numbers: the same
disturbances and plant samples at every step, so the cost is a deterministic function of ``z``),
with a smooth switching function whose width shrinks geometrically from ``width_start`` to
``width_final`` over the first 70 % of the steps. The update is
``apply_if_finite(chain(clip_by_global_norm, adam(cosine schedule)))``: a non-finite gradient
skips the step instead of poisoning the gains. Everything that changes between steps (``z``, the
optimiser state, the width) is a traced argument, so the step compiles once.

Checkpoints (``checkpoint.npz``, written atomically) hold ``z``, the optimiser state, the step and
the history; resuming from one continues to the same result as an uninterrupted run, because the
next step depends on nothing else.
"""

from __future__ import annotations

import dataclasses
import io
import json
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jdsmc.control import Gains
from jdsmc.errors import ConfigError
from jdsmc.io import atomic_path
from jdsmc.montecarlo import world
from jdsmc.scenario import Scenario
from jdsmc.sharding import round_up, seed_mesh, shard_seeds
from tuning.objective import batch_cost, cost_config, cvar_count
from tuning.params import from_unconstrained, to_unconstrained

__all__ = ["TuneResult", "tune", "anneal_width", "make_step", "TuneInterrupted", "CHECKPOINT"]

CHECKPOINT = "checkpoint.npz"
ANNEAL_FRACTION = 0.7


class TuneInterrupted(KeyboardInterrupt):
    """Ctrl-C during tuning: a checkpoint was saved; the message says how to resume."""


def anneal_width(step, steps: int, start: float, final: float):
    """Geometric schedule ``start -> final`` over the first 70 % of ``steps``, then ``final``."""
    frac = jnp.minimum(1.0, step / max(1.0, ANNEAL_FRACTION * steps))
    return start * (final / start) ** frac


def _optimizer(spec, steps: int) -> optax.GradientTransformation:
    sched = optax.cosine_decay_schedule(spec.lr, decay_steps=max(1, steps), alpha=0.1)
    return optax.apply_if_finite(
        optax.chain(optax.clip_by_global_norm(spec.clip_norm), optax.adam(sched)), max_consecutive_errors=10
    )


def make_step(scn: Scenario, train_seeds: np.ndarray, key, steps: int):
    """Build ``(init(z) -> opt_state, step(z, opt_state, width) -> (z, opt_state, info))``, jitted once."""
    spec = scn.tuning
    w, cfg = world(scn), cost_config(scn)
    T = scn.T
    opt = _optimizer(spec, steps)
    mesh = seed_mesh()
    seeds = jnp.asarray(train_seeds, jnp.uint32)
    if round_up(len(train_seeds), mesh, lanes=1) == len(train_seeds):  # split the bank over devices when it divides evenly
        seeds = shard_seeds(seeds, mesh)
    tail = cvar_count(len(train_seeds), spec.cvar_alpha)
    static = dict(
        switching=spec.switching, uncertain=scn.has_uncertainty, tracking=spec.tracking, how=spec.aggregate, tail=tail
    )

    def loss(z, width, w, cfg, key, seeds):
        gains = from_unconstrained(z, T, spec.g_max)
        cost, (_, terms) = batch_cost(w, cfg, gains, key, seeds, width, **static)
        return cost, terms

    def value_and_grad(z, *args):
        if spec.grad_mode == "fwd":
            # 5 tangents pushed through the scan: no per-step residuals, memory flat in N
            grad, (cost, terms) = jax.jacfwd(lambda z: (lambda c, t: (c, (c, t)))(*loss(z, *args)), has_aux=True)(z)
            return (cost, terms), grad
        return jax.value_and_grad(loss, has_aux=True)(z, *args)

    @jax.jit
    def step(z, opt_state, width, w, cfg, key, seeds):
        (cost, terms), grad = value_and_grad(z, width, w, cfg, key, seeds)
        # optax mixes int step counts with floats internally; our own code runs (and is tested)
        # under strict promotion, optax's update under the standard rules.
        with jax.numpy_dtype_promotion("standard"):
            updates, opt_state = opt.update(grad, opt_state, z)
            z_new = optax.apply_updates(z, updates)
        info = {"cost": cost, "grad_norm": jnp.linalg.norm(grad), "finite": jnp.all(jnp.isfinite(grad)), **terms}
        return z_new, opt_state, info

    def bound(z, opt_state, width):
        return step(z, opt_state, width, w, cfg, key, seeds)

    bound.jitted = step  # exposed for the no-recompilation test and the benchmarks
    bound.extra = (w, cfg, key, seeds)
    return opt.init, bound


@dataclasses.dataclass
class TuneResult:
    """Tuned gains, the per-step history, and (if evaluated) the held-out report."""

    gains: Gains
    z: np.ndarray
    history: list[dict]
    steps: int
    wall_s: float
    compile_s: float
    report: dict | None = None


def _fingerprint(scn: Scenario, steps: int, train_seeds: int, init: Gains) -> dict:
    t = dataclasses.asdict(scn.tuning)
    t.pop("checkpoint_every")
    return {"scenario": scn.name, "steps": steps, "train_seeds": train_seeds, "init": init.as_dict(), "tuning": t}


def _save(path: Path, z, opt_state, step: int, history: list[dict], meta: dict) -> None:
    leaves = jax.tree_util.tree_leaves(opt_state)
    buf = io.BytesIO()
    arrays = {f"opt_{i}": np.asarray(v) for i, v in enumerate(leaves)}
    np.savez(buf, z=np.asarray(z), step=np.asarray(step), meta=np.asarray(json.dumps({**meta, "history": history})), **arrays)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(buf.getvalue())


def _load(path: Path, opt_state_template, meta: dict):
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except (OSError, ValueError) as err:
        raise ConfigError(f"checkpoint {path} is unreadable ({err}); delete it to start afresh") from None
    saved = json.loads(str(data["meta"]))
    history = saved.pop("history")
    if saved != meta:
        diff = [k for k in meta if saved.get(k) != meta.get(k)]
        raise ConfigError(
            f"checkpoint {path} was made with other settings ({', '.join(diff)} differ);"
            " rerun with the same settings, or delete it / use another --out to start afresh"
        )
    treedef = jax.tree_util.tree_structure(opt_state_template)
    n = treedef.num_leaves
    templ = jax.tree_util.tree_leaves(opt_state_template)
    leaves = [jnp.asarray(data[f"opt_{i}"], dtype=jnp.asarray(templ[i]).dtype) for i in range(n)]
    return jnp.asarray(data["z"]), jax.tree_util.tree_unflatten(treedef, leaves), int(data["step"]), history


def tune(
    scn: Scenario,
    *,
    steps: int | None = None,
    train_seeds: int | None = None,
    init: Gains | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    progress: Callable[[int, int, dict], None] | None = None,
    stop_after: int | None = None,
) -> TuneResult:
    """Tune the gains of ``scn`` (defaults from its ``[tuning]`` section; start from its gains).

    With ``out``, a checkpoint is written every ``checkpoint_every`` steps and at the end, and
    ``resume=True`` continues from it. ``stop_after`` ends the run early after that many steps
    (checkpointed), as an interruption would. Ctrl-C saves a checkpoint and raises
    :class:`TuneInterrupted`.
    """
    spec = scn.tuning
    steps = spec.steps if steps is None else steps
    n_train = spec.train_seeds if train_seeds is None else train_seeds
    for name, v in (("steps", steps), ("train_seeds", n_train)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"{name} = {v!r}: must be an integer >= 1")
    init = scn.gains if init is None else init
    if float(init.g) >= spec.g_max:
        raise ConfigError(f"initial gain g = {float(init.g)}: must be < tuning.g_max = {spec.g_max}")
    key = jax.random.key(spec.seed)
    train = np.arange(n_train)
    opt_init, step_fn = make_step(scn, train, key, steps)
    z = to_unconstrained(init, scn.T, spec.g_max)
    opt_state = opt_init(z)
    k0, history = 0, []
    ckpt = Path(out) / CHECKPOINT if out is not None else None
    meta = _fingerprint(scn, steps, n_train, init)
    if resume:
        if ckpt is None or not ckpt.exists():
            raise ConfigError(f"--resume: no checkpoint at {ckpt}; run without --resume first")
        z, opt_state, k0, history = _load(ckpt, opt_state, meta)
    t_start = time.perf_counter()
    compile_s = 0.0
    k = k0
    end = steps if stop_after is None else min(steps, k0 + stop_after)
    try:
        while k < end:
            width = anneal_width(k, steps, spec.width_start, spec.width_final)
            t0 = time.perf_counter()
            z, opt_state, info = step_fn(z, opt_state, jnp.asarray(width, z.dtype))
            info = jax.device_get(info)
            if k == k0:
                compile_s = time.perf_counter() - t0
            k += 1
            g = from_unconstrained(z, scn.T, spec.g_max).as_dict()
            rec = {"step": k, "width": float(width), **{n: float(v) for n, v in info.items()}, **g}
            history.append(rec)
            if progress is not None:
                progress(k, steps, rec)
            if ckpt is not None and (k % spec.checkpoint_every == 0 or k == end):
                _save(ckpt, z, opt_state, k, history, meta)
    except KeyboardInterrupt:
        if ckpt is not None:
            _save(ckpt, z, opt_state, k, history, meta)
            raise TuneInterrupted(f"interrupted at step {k}/{steps}; checkpoint saved to {ckpt}; continue with --resume") from None
        raise
    gains = from_unconstrained(z, scn.T, spec.g_max)
    return TuneResult(
        gains=Gains(**gains.as_dict()),
        z=np.asarray(z),
        history=history,
        steps=k,
        wall_s=time.perf_counter() - t_start,
        compile_s=compile_s,
    )
