"""The sampled plants' margins of a readiness report, in chunks: one program for every chunk, bounded
memory whatever the seed count, and shared round robin by the processes of a ``--distributed`` run."""

from __future__ import annotations

import jax
import numpy as np

from jdsmc.common import gather_owned, process_count
from jdsmc.config import disk_metrics
from jdsmc.sim import Actuator, Uncertainty, actuator_at

__all__ = ["MARGIN_CHUNK", "margin_chunks", "chunked_margins", "seed_lags"]

#: Seeds per batch of the sampled plants' margins at most (bounded memory whatever the seed count).
MARGIN_CHUNK = 2048
_MARGIN_KEYS = ("stable", "disk_alpha", "gain_db_upper", "gain_db_lower", "phase_deg")  # what sampled_margins returns


def seed_lags(actuator: Actuator, uncertainty: Uncertainty, ua, lo: int, hi: int):
    """The actuator lag of seeds ``lo .. hi - 1`` as :func:`jdsmc.analysis.seed_loop` draws it from
    the seeds' actuator draws ``ua`` (``actuator``'s where the scenario samples none)."""
    if ua is not None and uncertainty.lag_tau is not None:
        return np.asarray(jax.vmap(lambda u: actuator_at(actuator, uncertainty, u).lag_tau)(jax.numpy.asarray(ua[lo:hi])))
    return actuator.lag_tau


def margin_chunks(B: int, chunk: int = MARGIN_CHUNK) -> list[tuple[int, int]]:
    """The ``(lo, hi)`` chunks of ``B`` plants: as few as ``chunk`` (at most :data:`MARGIN_CHUNK`) allows, all
    of one size (the last ends at ``B``, overlapping the one before by less than their count): one program serves all."""
    k = -(-B // min(chunk, MARGIN_CHUNK))
    size = -(-B // k)
    return [(min(i * size, B - size), min(i * size, B - size) + size) for i in range(k)]


def chunked_margins(B: int, n: int, part, chunk: int = MARGIN_CHUNK) -> dict[str, np.ndarray]:
    """The margins of ``B`` plants (``n``, or 1 for every seed), ``part(lo, hi)`` giving those of
    plants ``lo .. hi - 1`` (:func:`jdsmc.analysis.sampled_margins`'s arrays), in :func:`margin_chunks` of ``chunk``:
    bounded memory whatever the seed count; a multi-process run (``--distributed``) shares the chunks
    round robin and gathers them (a plant in two chunks is the later one's): the same numbers as one
    process. Returns the requirement metrics' margins (n,)."""
    chunks, owner = margin_chunks(B, chunk), np.zeros(B, int)
    local = np.zeros((len(_MARGIN_KEYS), B))  # this process's chunks; the others' are gathered below
    for i, (lo, hi) in enumerate(chunks):
        owner[lo:hi] = i % process_count()
        if owner[lo] == jax.process_index():
            got = part(lo, hi)
            local[:, lo:hi] = np.stack([np.asarray(got[k], np.float64) for k in _MARGIN_KEYS])
    m = dict(zip(_MARGIN_KEYS, gather_owned(local, owner), strict=True))
    m["stable"] = m["stable"] > 0.5
    if B != n:  # one plant for every seed
        m = {k: np.broadcast_to(v[:1], (n,)) for k, v in m.items()}
    gm = np.minimum(m["gain_db_upper"], -m["gain_db_lower"])  # the smaller of the two sizes
    return {**disk_metrics(m["disk_alpha"]), "gain_margin_db": np.where(m["stable"], gm, 0.0),
            "phase_margin_deg": np.where(m["stable"], m["phase_deg"], 0.0)}
