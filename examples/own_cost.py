"""A user's own term of the tuning cost, written outside the package (tuning/terms.py).

The term: a quadratic penalty on the peak commanded elevator above a soft limit, per seed (the
worst of its commands), ``weight * max(0, max|u| - soft) ^ 2 / soft ^ 2``. It reads the peak from
the metrics the scan folds (``needs_metrics``), so the tuner differentiates it with the rest of the
cost. The same scenario value, with the term attached, is then what the held-out report and the
Pareto front score.

    python examples/own_cost.py [--small]
"""

from __future__ import annotations

import dataclasses
import functools
import sys

import jax
import jax.numpy as jnp

import jdsmc
import tuning


@functools.partial(jax.tree_util.register_dataclass, data_fields=["weight", "soft"], meta_fields=[])
@dataclasses.dataclass(frozen=True)
class PeakElevator(tuning.CostTerm):
    """``weight * max(0, max_c max_k |u| - soft)^2 / soft^2`` per seed."""

    name = "peak_elevator"
    needs_metrics = True
    weight: float = 1.0
    soft: float = 12.0  # deg

    def __call__(self, batch: tuning.Rollouts) -> jax.Array:
        peak = jnp.max(batch.metrics["max_u"], axis=-1)  # (B,): the worst command of each seed
        return self.weight * jnp.maximum(peak - self.soft, 0.0) ** 2 / self.soft**2


def main(small: bool = False) -> dict:
    scn = jdsmc.load_scenario("robust")
    if small:  # the test's size: a short horizon, few seeds and steps
        t = dataclasses.replace(scn.tuning, train_seeds=4, heldout_seeds=8, restarts=2, restart_pool=8, validation_seeds=4, steps=10)
        scn = scn.replace(horizon=1.0, steady_start=0.5, tuning=t)
    key = scn.key(scn.tuning.seed)
    own = tuning.with_terms(scn, PeakElevator(weight=10.0))
    plain = tuning.tune(key, scn)
    mine = tuning.tune(key, own)
    cands = {"plain": plain.params, "with_term": mine.params, "paper": tuning.reference_candidates(scn)["paper"]}
    report = tuning.heldout_report(key, own, cands, cells=("heldout/sign",))
    peaks = {}
    for name, cand in cands.items():
        law, params = jdsmc.laws.Candidate.of(scn.law, cand)  # a candidate as the report judged it
        mc = jdsmc.monte_carlo(key, scn, params, scn.tuning.heldout_seeds, law=law, start=scn.tuning.heldout_start)
        peaks[name] = max(mc.summary[c].metrics["max_u"].max for c in mc.commands)
        print(f"{name:10s} held-out cost with the term {report.candidates[name].heldout_sign.cost:.4f}   peak |u| {peaks[name]:.2f} deg")
    front = tuning.pareto(key, own, weights=(0.3, 3.0), steps=scn.tuning.steps, cma=False)
    print(f"pareto with the term: {len(front.methods['gradient']['rows'])} rows, hypervolume {front.methods['gradient']['hypervolume']:.4g}")
    print(f"the term in the tuner's history: {mine.history[-1][PeakElevator.name]:.4g} (mean over the training seeds)")
    return {"peaks": peaks, "report": report, "front": front, "history": mine.history}


if __name__ == "__main__":
    main(small="--small" in sys.argv)
