"""The optax gain tuner: common random numbers, an annealed switching width, resumable.

The decision variable is ``z`` (5,) of :mod:`tuning.params`. Each step evaluates the objective
of :mod:`tuning.objective` on a fixed bank of training seeds (common random numbers: the same
disturbances and plant samples at every step, so the cost is a deterministic function of ``z``),
with a smooth switching function whose width shrinks geometrically from ``width_start`` to
``width_final`` over the first 70 % of the steps. The update is
``apply_if_finite(chain(clip_by_global_norm, adam(cosine schedule)))``: a non-finite gradient
skips the step instead of poisoning the gains. Everything that changes between steps (``z``, the
optimiser state, the width) is a traced argument, so the step compiles once.

Checkpoints (:mod:`tuning.checkpoint`) hold ``z``, the optimiser state, the step and the history;
resuming from one continues to the same result as an uninterrupted run, because the next step
depends on nothing else. A second tune interrupted in the ``--out`` of a finished one leaves that
run's ``checkpoint.npz`` beside its ``gains.json`` (its own progress is ``checkpoint.partial.npz``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jdsmc.common import ConfigError, Interrupted, Result, optional, require_memory
from jdsmc.config import Scenario, check_banks, check_count, check_key
from jdsmc.output import remove_at_commit
from jdsmc.plants import TruePlant
from jdsmc.sim import METRICS
from tuning.checkpoint import CHECKPOINT, checkpoint_meta, load, progress_path, resumable, save
from tuning.losses import Loss, check_loss, scenario_loss
from tuning.objective import problem, tuning_law
from tuning.restarts import choose, per_restart, refine, refined_rows, restart_starts
from tuning.step import TuningStep, anneal_width, design_steps, make_step
from tuning.terms import check_terms, with_terms
from tuning.worst import uncertainty_set

__all__ = ["TuneResult", "NoBoundedRunError", "tune", "descend", "tuning_law", "TuneInterrupted", "CHECKPOINT", "progress_path", "resumable", "check_tune", "checkpoint_meta"]


class TuneInterrupted(Interrupted):
    """Ctrl-C during tuning: a checkpoint was saved; the message says how to resume."""


@dataclasses.dataclass(frozen=True)
class TuneResult(Result):
    """The tuned parameters of the scenario's law, the per-step history (of the restart with the
    lowest training cost at each step) and, with restarts, one record per restart. Frozen, like
    every typed result (:class:`jdsmc.common.Result`)."""

    params: object
    z: np.ndarray
    history: list[dict]
    steps: int
    wall_s: float
    compile_s: float
    restarts: list[dict] = dataclasses.field(default_factory=list)
    chosen: int = 0  # the restart whose parameters are ``params``
    screened: int = 0  # random candidates scored to pick the restarts' starting points
    design_steps: int | None = optional()  # [tuning] design_fraction x steps: the first steps (and the scoring) on the design model
    refined: tuple[int, ...] | None = optional()  # [tuning] refine_restarts: the restarts that went on to the steps on the truth

    @property
    def evaluations(self) -> int:
        """Objective evaluations spent on the training bank: steps x restarts (after the design
        steps, x the refined restarts), plus the scored candidates (the baselines' budget)."""
        M = max(1, len(self.restarts))
        if not self.refined:
            return self.steps * M + self.screened
        first = min(self.design_steps, self.steps)
        return first * M + (self.steps - first) * len(self.refined) + self.screened

    @property
    def design_evaluations(self) -> int:
        """Those of :attr:`evaluations` spent on the design model (the baselines get the same split)."""
        if not self.design_steps:
            return 0
        return min(self.design_steps, self.steps) * max(1, len(self.restarts)) + self.screened


def _record(step: int, width, info: dict, ts: TuningStep, Z) -> dict:
    """One history row: the restart with the lowest training cost at this step (its terms and
    parameters after the update) and, with restarts, every restart's cost and divergences."""
    cost = np.where(np.isfinite(info["cost"]), info["cost"], np.inf)
    best = int(np.argmin(cost))
    rec = {"step": step, "width": float(width), **{n: float(v[best]) for n, v in info.items()}, **ts.as_dict(Z[best])}
    if len(cost) > 1:
        rec["restart"] = best
        rec.update({f"cost_r{i}": float(c) for i, c in enumerate(info["cost"])})
        rec.update({f"diverged_r{i}": float(d) for i, d in enumerate(info["diverged"])})
    return rec


def _rows_of(tree, rows):
    """The rows ``rows`` of every leaf (each with the restarts as its leading axis)."""
    return jax.tree.map(lambda a: a[rows], tree)


def _with_rows(tree, rows, sub):
    """``tree`` with its rows ``rows`` replaced by ``sub``'s."""
    return jax.tree.map(lambda a, b: a.at[rows].set(b), tree, sub)


def _spread(v, rows, n: int) -> np.ndarray:
    """Per-row values of the rows ``rows`` as ``n`` rows, NaN in the others."""
    out = np.full((n, *np.shape(v)[1:]), np.nan)
    out[rows] = v
    return out


class NoBoundedRunError(ConfigError):
    """Every training run diverged at the tuned point: there is nothing to call tuned."""


#: Peak bytes per training seed and command of one tuning step (forward mode, 5 tangents): about
#: 1.5 kB measured from the compiled step's temporaries (robust scenario, 256 and 4096 seeds), x2.7.
TUNE_BYTES_PER_SEED = 4096


def descend(ts: TuningStep, Z0, steps: int, spec, *, ckpt: Path | None = None, meta: dict | None = None, resume: bool = False,
            progress=None, stop_after: int | None = None, refine: Callable | None = None):
    """The optimiser loop over the rows of ``Z0`` (restarts, or weights): the width annealed,
    checkpointed every ``spec.checkpoint_every`` steps and on Ctrl-C to ``ckpt``'s
    :func:`progress_path`, and to ``ckpt`` itself with the run's files once all ``steps`` are done
    (module docstring). Returns ``(Z, steps done, history, compile_s, t_start)``.

    ``refine(Z, history) -> (rows, history)``, called once at the first step on the truth (after
    ``ts.design_steps``; also when resumed past it), names the rows that descend from there on; the
    others keep their point and optimiser state, and their columns of the history are NaN. It may
    add to the history's last design-model record what it chose by (so that a resume chooses the same)."""
    # The committed state is one tuple, replaced by a single assignment after each step: an
    # interrupt (or a failed checkpoint write) can never pair a new z with an old step number.
    V0 = None if ts.population is None else jnp.broadcast_to(jnp.asarray(ts.population, Z0.dtype), (Z0.shape[0], *ts.population.shape))
    state = (Z0, ts.init(Z0), 0, (), V0)
    if resume:
        src = resumable(ckpt)
        if src is None:
            raise ConfigError(f"--resume: no checkpoint at {ckpt}; run without --resume first")
        state = load(src, state[0], state[1], meta, state[4])
    partial = None if ckpt is None else progress_path(ckpt)
    k0 = state[2]
    t_start = time.perf_counter()
    compile_s = 0.0
    end = steps if stop_after is None else min(steps, k0 + stop_after)
    rows = None  # the rows descending (None: all)
    try:
        while state[2] < end:
            Z, opt_state, k, history, V = state
            if refine is not None and rows is None and k >= ts.design_steps:
                rows, history = refine(Z, history)
                state = (Z, opt_state, k, history, V)
            width = anneal_width(k, steps, spec.width_start, spec.width_final)
            t0 = time.perf_counter()
            if V is not None and k % spec.worst_every == 0:  # minimax: re-ascend the worst points for the current gains
                V = ts.refresh(Z, V, jnp.asarray(width, Z.dtype))
            if rows is None:
                Z_new, opt_new, info = ts.step(Z, opt_state, jnp.asarray(width, Z.dtype), V, k)
                info = jax.device_get(info)
            else:  # only the refined rows step; the others keep their point and optimiser state
                Z_r, opt_r, info = ts.step(Z[rows], _rows_of(opt_state, rows), jnp.asarray(width, Z.dtype), V, k)
                Z_new, opt_new = Z.at[rows].set(Z_r), _with_rows(opt_state, rows, opt_r)
                info = {n: _spread(v, rows, Z.shape[0]) for n, v in jax.device_get(info).items()}
            if k == k0:
                compile_s = time.perf_counter() - t0
            if not np.any(np.isfinite(info["cost"])):  # a diverged run costs DIVERGED_COST: only an objective makes NaN
                if ckpt is not None:
                    save(partial, *state, meta)
                parts = f" ({', '.join(meta['objective'])})" if (meta or {}).get("objective") else ""
                raise ConfigError(f"tune: the cost is not finite (NaN or inf) at step {k + 1} for every restart: the objective{parts} or a"
                                  " cost term returned it (a log of 0, a division by zero, a NaN parameter); the gains cannot descend on"
                                  " it. Fix the objective; the steps before it are kept" + (f" ({partial})" if ckpt is not None else ""))
            rec = _record(k + 1, width, info, ts, Z_new)
            if ts.design_steps:  # which model this step descended on (its cost is that model's)
                rec["design_model"] = float(k < ts.design_steps)
            state = (Z_new, opt_new, k + 1, (*history, rec), V)  # the commit
            if progress is not None:
                progress(k + 1, steps, rec)
            if ckpt is not None and ((k + 1) % spec.checkpoint_every == 0 or k + 1 == end):
                save(partial, *state, meta)
    except KeyboardInterrupt:
        if ckpt is not None:
            save(partial, *state, meta)
            raise TuneInterrupted(f"interrupted at step {state[2]}/{steps}; checkpoint saved to {partial}") from None
        raise
    if ckpt is not None and state[2] >= steps:
        # done: the checkpoint is one of the run's files (switched to with them; resumed with nothing
        # left to do, rewritten as it is, so the manifest keeps it); the progress file goes with the switch
        save(ckpt, *state, meta, immediate=False)
        remove_at_commit(partial)
    Z, _, k, history, _ = state
    return Z, k, history, compile_s, t_start


def check_tune(scn: Scenario, steps: int, n_train: int, init) -> None:
    """Everything :func:`tune` checks before it compiles (the CLI's ``--dry-run`` calls it too)."""
    spec = scn.tuning
    for name, v in (("steps", steps), ("train_seeds", n_train)):
        check_count(v, name, "tune")
    check_banks(dataclasses.replace(spec, train_seeds=n_train))
    if spec.design_fraction and spec.aggregate == "worst":
        raise ConfigError(f"tuning.design_fraction = {spec.design_fraction:g} with aggregate = 'worst': minimax searches its worst points"
                          " on the truth, so its steps cannot descend on the design model; set design_fraction = 0")
    if spec.design_fraction and isinstance(scn.plant.truth_at(scn.T), TruePlant):
        raise ConfigError(f"tuning.design_fraction = {spec.design_fraction:g}: {scn.name}'s truth is its design model already"
                          f" ([plant] kind {type(scn.plant).kind!r}); set it to 0")
    if spec.aggregate == "worst":
        uncertainty_set(scn)  # minimax needs a non-empty uncertainty set
        if spec.worst_seeds > n_train:
            raise ConfigError(f"tuning.worst_seeds = {spec.worst_seeds}: must be <= train_seeds = {n_train} (it uses the first training seeds)")
    scn.law.check(init, scn.model())
    if "g" in scn.law.free_names and float(init.g) >= spec.g_max:
        raise ConfigError(f"initial gain g = {float(init.g)}: must be < tuning.g_max = {spec.g_max}")
    C = len(scn.commands)
    require_memory(
        f"tuning on {n_train} training seeds ({spec.heldout_seeds} held out) x {C} command(s)",
        # the training bank is one batch; the held-out one is evaluated in chunks, keeping per-seed
        # metrics (all of METRICS, three copies) for each of up to 8 candidates
        TUNE_BYTES_PER_SEED * n_train * C * spec.restarts + 8 * 3 * 8 * (len(METRICS) + 1) * spec.heldout_seeds * C,
        "use fewer seeds (--seeds / [tuning] train_seeds, --heldout-seeds / [tuning] heldout_seeds)",
    )


def tune(
    key: jax.Array,
    scn: Scenario,
    *,
    steps: int | None = None,
    train_seeds: int | None = None,
    init=None,
    out: str | Path | None = None,
    resume: bool = False,
    progress: Callable[[int, int, dict], None] | None = None,
    stop_after: int | None = None,
    optimizer: optax.GradientTransformation | None = None,
    terms=None,
    objective: Loss | None = None,
) -> TuneResult:
    """Tune the parameters of ``scn``'s law on its training seeds (docs/model.md §9): ``[tuning]
    restarts`` starting points at once (the scenario's parameters and the best of a random pool),
    optax on the smoothed objective with the width annealed, the restart with the best validation
    cost kept.

    Args:
        key: the PRNG key of the training and validation banks' draws (disturbances, noise,
            plants); seed ``i`` uses ``fold_in(key, i)``. The CLI passes ``scn.key([tuning] seed)``.
        scn: the scenario (the law, the start, ``[tuning]``: objective, banks, budget, goals).
        steps: optimiser steps (default ``[tuning] steps``).
        train_seeds: the training bank's size (default ``[tuning] train_seeds``).
        init: the starting parameters (default the scenario's).
        out: a directory for ``checkpoint.npz`` (written every ``checkpoint_every`` steps and at the end).
        resume: continue from ``out``'s checkpoint (the same settings; refused otherwise).
        progress: ``progress(step, steps, record)`` after each step.
        stop_after: end after that many steps (checkpointed), as an interruption would.
        optimizer: any optax ``GradientTransformation`` on the restarts' unconstrained parameters
            (default :func:`default_optimizer`).
        terms: more cost terms (:class:`tuning.CostTerm` values) besides the scenario's:
            ``tune(key, with_terms(scn, *terms))``; pass that scenario to the reports too.
        objective: what each step minimises, a :class:`tuning.losses.Loss` (parts chained like
            ``optax.chain``; default :func:`tuning.losses.scenario_loss`, what ``[tuning]``
            declares). The restarts are still chosen on the validation bank by the scenario's cost.

    Returns:
        A :class:`TuneResult`: ``params``, ``history`` (one record per step), ``restarts``, ``steps``,
        ``wall_s``, ``compile_s``.

    Raises:
        TuneInterrupted: on Ctrl-C, after saving the checkpoint.
        NoBoundedRunError: every training run diverged at the final parameters.
    """
    check_key(key, "tune", scn)
    if terms is not None:
        scn = with_terms(scn, *check_terms(terms, "tune: terms"))
    spec = scn.tuning
    steps = spec.steps if steps is None else steps
    n_train = spec.train_seeds if train_seeds is None else train_seeds
    init = scn.params if init is None else init
    check_tune(scn, steps, n_train, init)
    M = spec.restarts
    train = np.arange(n_train)
    loss = scenario_loss(scn) if objective is None else check_loss(objective)
    # below here the tuner takes what it uses: the law, the scenario's arrays, its cost, [tuning]
    prob = problem(scn, design=design_steps(spec, steps) > 0)
    ts = make_step(prob, train, key, steps, optimizer=optimizer, objective=loss)
    z_init = ts.law.to_unconstrained(init, prob.T, ts.upper)
    # with steps on the design model the restarts' scoring is the design model's too: where to start is its question
    Z0, screened = restart_starts(key, prob.on_design() if ts.design_steps else prob, init, train)
    Z0 = jnp.asarray(Z0, z_init.dtype).at[0].set(z_init)
    ckpt = Path(out) / CHECKPOINT if out is not None else None
    meta = checkpoint_meta(key, scn, steps, n_train, init)
    if optimizer is not None:  # its state has another shape: a checkpoint of one cannot resume the other
        meta["optimizer"] = "custom"
    if objective is not None:  # another objective descends elsewhere: its checkpoint is not this run's
        meta["objective"] = loss.signature()
    refiner = refine(prob, key, ts, M) if ts.design_steps and 0 < spec.refine_restarts < M else None
    Z, k, history, compile_s, t_start = descend(ts, Z0, steps, spec, ckpt=ckpt, meta=meta, resume=resume, progress=progress, stop_after=stop_after,
                                                refine=refiner)
    runs = n_train * len(scn.commands)
    refined = refined_rows(history, ts.design_steps, M, spec.refine_restarts) if refiner is not None and k > ts.design_steps else None
    rows = range(M) if refined is None else refined
    if history and all(per_restart(history[-1], "diverged", M)[i] >= runs for i in rows):
        raise NoBoundedRunError(
            f"tuning {scn.name}: every training run diverged ({runs} of {runs}) at the final gains"
            + (f" of all {M} restarts" if M > 1 and refined is None else f" of the {len(rows)} refined on the truth" if M > 1 else "")
            + ", so no seed stayed"
            " bounded and nothing is reported as tuned; start from gains that keep the loop bounded (--init), or"
            " check x0, div_limit and the plant"
        )
    finals = [ts.params(Z[i]) for i in range(M)]
    # the restarts not refined were scored on the validation bank at the switch, where they stopped
    switch = None if refined is None else history[ts.design_steps - 1]
    known = {} if refined is None else {i: switch[f"validation_r{i}"] for i in range(M) if i not in refined}
    restarts, chosen = choose(prob, key, finals, [ts.params(z) for z in Z0], history[-1] if history else {}, known)
    return TuneResult(
        params=ts.law.params_type(**ts.law.as_dict(finals[chosen])),
        z=np.asarray(Z[chosen]),
        history=list(history),
        steps=k,
        wall_s=time.perf_counter() - t_start,
        compile_s=compile_s,
        restarts=restarts,
        chosen=chosen,
        screened=screened,
        design_steps=ts.design_steps or None,
        refined=None if refined is None else tuple(int(i) for i in refined),
    )


