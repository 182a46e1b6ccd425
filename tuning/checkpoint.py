"""A tune's checkpoint: ``z``, the optimiser state, the step, the history and the settings it
must match to be resumed, in one ``.npz`` (never pickled), written atomically.

A running tune keeps its progress in ``checkpoint.partial.npz`` (written at once, so it survives
an interruption, :func:`progress_path`); a finished one writes ``checkpoint.npz`` with its other
files, and the progress file goes when they are switched to (:func:`jdsmc.output.remove_at_commit`).
``--resume`` continues the progress, else the finished checkpoint (:func:`resumable`). Settings are
compared in one normal form, the checkpoint's JSON, and each difference is named.
"""

from __future__ import annotations

import dataclasses
import io
import json
import zipfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jdsmc.common import ConfigError
from jdsmc.config import Scenario
from jdsmc.output import atomic_path, to_jsonable
from jdsmc.output._io import sigint_deferred
from tuning.terms import term_signature

__all__ = ["is_checkpoint", "READINESS_MARK", "CHECKPOINT", "checkpoint_meta", "progress_path", "resumable", "save", "load", "save_seeds", "load_seeds"]

CHECKPOINT = "checkpoint.npz"


def checkpoint_meta(key, scn: Scenario, steps: int, train_seeds: int, init) -> dict:
    """What a checkpoint must match to be resumed: the key, the scenario, law, budget, start and
    ``[tuning]`` (less ``checkpoint_every``); the envelope tuner adds its phase and knots."""
    t = {f.name: getattr(scn.tuning, f.name) for f in dataclasses.fields(scn.tuning) if f.name not in ("checkpoint_every", "terms")}
    t["terms"] = [term_signature(x) for x in scn.tuning.terms]
    for k in ("design_fraction", "refine_restarts"):  # keys added later: a run without them matches the checkpoints written before them
        if not t[k]:
            del t[k]
    for k in ("schedule_knots", "schedule_alpha_deg", "schedule_smoothness"):  # the alpha schedule's phases record their own
        del t[k]
    return {"scenario": scn.name, "law": scn.law.name, "steps": steps, "train_seeds": train_seeds, "init": scn.law.as_dict(init), "tuning": t,
            "key": np.asarray(jax.random.key_data(key)).reshape(-1).tolist()}


def progress_path(ckpt: Path) -> Path:
    """Where a running tune keeps its progress: ``checkpoint.partial.npz`` beside ``checkpoint.npz``."""
    return ckpt.with_name(f"{ckpt.stem}.partial{ckpt.suffix}")


def resumable(ckpt: Path | None) -> Path | None:
    """The checkpoint ``--resume`` continues from: an interrupted run's progress, else a finished
    run's checkpoint (resumed with nothing left to do), else ``None``."""
    if ckpt is None:
        return None
    return next((p for p in (progress_path(ckpt), ckpt) if p.is_file()), None)


#: The key that marks a readiness run's checkpoint (``jdsmc readiness``'s finished units, JSON).
READINESS_MARK = "jdsmc_readiness_checkpoint"


def is_checkpoint(path: Path) -> bool:
    """Whether ``path`` is a checkpoint as :func:`save` writes it (an ``.npz`` with its ``z``, ``step``
    and ``meta`` entries, the meta a JSON table with the run's history), read without pickling, or a
    readiness run's (a JSON table marked :data:`READINESS_MARK`, and the ``.npz`` of its interrupted
    candidate's seeds, with a member of that name)."""
    import zipfile

    if Path(path).suffix == ".json":
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return False
        return isinstance(data, dict) and READINESS_MARK in data
    try:
        with zipfile.ZipFile(path) as zf:
            if f"{READINESS_MARK}.npy" in zf.namelist():
                return True
            if not {"z.npy", "step.npy", "meta.npy"} <= set(zf.namelist()):
                return False
            with zf.open("meta.npy") as f:
                return "history" in json.loads(str(np.load(f, allow_pickle=False)))
    except (OSError, ValueError, zipfile.BadZipFile, KeyError):
        return False


def save(path: Path, z, opt_state, step: int, history, V, meta: dict, *, immediate: bool = True) -> None:
    with sigint_deferred():
        _write(path, z, opt_state, step, history, V, meta, immediate)


def _write(path: Path, z, opt_state, step: int, history, V, meta: dict, immediate: bool = True) -> None:
    leaves = jax.tree_util.tree_leaves(opt_state)
    buf = io.BytesIO()
    arrays = {f"opt_{i}": np.asarray(v) for i, v in enumerate(leaves)}
    if V is not None:  # minimax: the worst points
        arrays["population"] = np.asarray(V)
    np.savez(buf, z=np.asarray(z), step=np.asarray(step), meta=np.asarray(json.dumps({**meta, "history": list(history)})), **arrays)
    with atomic_path(path, immediate=immediate) as tmp, open(tmp, "wb") as f:  # progress survives the run's interruption
        f.write(buf.getvalue())


def _differences(saved, meta, prefix="") -> list[str]:
    """``name: saved -> now`` for each setting that differs (nested dicts flattened)."""
    out = []
    for k in sorted(set(saved) | set(meta)):
        a, b = saved.get(k), meta.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: {a!r} in the checkpoint, {b!r} now")
    return out


def load(path: Path, z_template, opt_state_template, meta: dict, V_template=None):
    """Read a checkpoint (never with pickling); any damage is one clear error, not a traceback."""
    unreadable = f"checkpoint {path} is unreadable or damaged"
    fix = "; delete it (or use another --out) to start afresh"
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
        saved = json.loads(str(data["meta"]))
        history = saved.pop("history")
        z, step = np.asarray(data["z"], dtype=float), int(data["step"])
    except Exception as err:  # zip, npy, json and missing-key errors all mean the same to the user
        raise ConfigError(f"{unreadable} ({type(err).__name__}: {err}){fix}") from None
    # one normal form for both sides: the checkpoint's JSON (a tuple now is a list there); comparing
    # the raw settings instead refused every resume whose settings hold a tuple, naming no difference
    diff = _differences(saved, json.loads(json.dumps(to_jsonable(meta))))
    if diff:
        raise ConfigError(
            f"checkpoint {path} was made with other settings ({'; '.join(diff)});"
            " rerun with the same settings, or delete it / use another --out to start afresh"
        )
    treedef = jax.tree_util.tree_structure(opt_state_template)
    templ = jax.tree_util.tree_leaves(opt_state_template)
    try:
        leaves = []
        for i, t in enumerate(templ):
            a = np.asarray(data[f"opt_{i}"])
            if a.shape != np.shape(t):
                raise ValueError(f"opt_{i} has shape {a.shape}, expected {np.shape(t)}")
            leaves.append(jnp.asarray(a, dtype=jnp.asarray(t).dtype))
        if z.shape != np.shape(z_template):
            raise ValueError(f"z has shape {z.shape}, expected {np.shape(z_template)}")
        if not (isinstance(history, list) and len(history) == step):
            raise ValueError(f"history has {len(history) if isinstance(history, list) else '?'} entries for step {step}")
        if not np.all(np.isfinite(z)):
            raise ValueError("z is not finite")
        V = None
        if V_template is not None:
            V = np.asarray(data["population"], dtype=float)
            if V.shape != np.shape(V_template):
                raise ValueError(f"population has shape {V.shape}, expected {np.shape(V_template)}")
            V = jnp.asarray(V, dtype=V_template.dtype)
    except (KeyError, ValueError, TypeError) as err:
        raise ConfigError(f"{unreadable} ({err}){fix}") from None
    return jnp.asarray(z, dtype=z_template.dtype), jax.tree_util.tree_unflatten(treedef, leaves), step, tuple(history), V


def save_seeds(path, arrays: dict) -> None:
    """``{candidate: (k, per_seed, diverged)}`` (:class:`jdsmc.common.Interrupted`'s ``arrays``) to
    ``path``, whole or not at all."""
    flat = {READINESS_MARK: np.asarray(1)}
    for name, (k, per_seed, diverged) in arrays.items():
        flat |= {f"{name}/k": np.asarray(k), f"{name}/diverged": np.asarray(diverged)[:k]}
        flat |= {f"{name}/per_seed/{m}": np.asarray(v)[:k] for m, v in per_seed.items()}
    with atomic_path(path, immediate=True) as tmp, open(tmp, "wb") as f:
        np.savez(f, **flat)


def load_seeds(path) -> dict:
    """What :func:`save_seeds` kept in ``path`` (``{}`` where there is none), as ``readiness`` takes it."""
    if not path.exists():
        return {}
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [k[: -len("/k")] for k in z.files if k.endswith("/k")]
            return {name: (int(z[f"{name}/k"]), {k.rsplit("/", 1)[1]: z[k] for k in z.files if k.startswith(f"{name}/per_seed/")},
                           z[f"{name}/diverged"]) for name in names}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as err:
        raise ConfigError(f"--resume: {path} cannot be read ({type(err).__name__}); remove it and resume again (its candidate's seeds are run"
                          " again)") from None
