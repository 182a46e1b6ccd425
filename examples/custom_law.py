"""A user's own control law, end to end through jdsmc's public API only.

The law: a PD with a smooth output limit, ``u = sb umax tanh((Kp e + Kd (rd - omega)) / umax)``,
``sb = sign(F[1])``. It is defined here, outside the package, then simulated, Monte-Carlo'd, tuned
and compared with the built-in laws.

    python examples/custom_law.py            # full size (about a minute on 2 cores)
    python examples/custom_law.py --small    # what the tests run
"""

from __future__ import annotations

import dataclasses
import sys
from typing import NamedTuple

import jax
import jax.numpy as jnp

import jdsmc
import tuning
from jdsmc import laws


@laws.make_params_type
class SatPDParams:
    PARAMS = (
        laws.Param("Kp", 4.0, unit="deg/deg", doc="proportional gain"),
        laws.Param("Kd", 1.5, unit="s", doc="derivative gain (on the measured rate)"),
        laws.Param("umax", 15.0, lower=0.0, lower_open=True, unit="deg", doc="the smooth output limit"),
    )
    Kp: jax.Array
    Kd: jax.Array
    umax: jax.Array


class Coef(NamedTuple):
    sb: jax.Array
    Kp: jax.Array
    Kd: jax.Array
    umax: jax.Array


def prepare(law, p, model):
    F = jnp.asarray(model.F)
    return Coef(jnp.where(F[1] < 0, -1.0, 1.0).astype(F.dtype), p.Kp, p.Kd, p.umax)


def init(law, coef, R0):
    return jnp.zeros_like(R0[0])  # this law keeps no state; a scalar placeholder


def step(law, coef, state, inp):
    e = inp.R[0] - inp.x[0]
    v = coef.Kp * e + coef.Kd * (inp.R[1] - inp.x[1])
    u = coef.sb * coef.umax * jnp.tanh(v / coef.umax)
    return state, u, laws.Signals(s=e, dhat=jnp.zeros_like(e), theta=jnp.zeros_like(e))


SAT_PD = laws.Law(name="sat_pd", params_type=SatPDParams, init_fn=init, step_fn=step, prepare_fn=prepare,
                  doc="PD with a smooth (tanh) output limit: a user's law from examples/custom_law.py")


def main(small: bool = False) -> dict:
    scn = jdsmc.load_scenario("robust")
    if small:
        scn = scn.replace(horizon=0.5, steady_start=0.25, tuning=dataclasses.replace(scn.tuning, steps=3, train_seeds=2, heldout_seeds=4, restarts=2, restart_pool=4, validation_seeds=2))
    mine = tuning.law_scenario(scn, SAT_PD)  # the scenario, with this law and its default parameters
    # 1. simulate one seed
    runs = jdsmc.analysis.run_seed(mine.key(), mine)
    print("simulate:", {label: round(float(m["iae"]), 4) for label, _, m in runs})
    # 2. Monte Carlo
    mc = jdsmc.monte_carlo(jax.random.key(0), mine, n_seeds=8 if small else 256)
    print("monte carlo: mean IAE", {c: round(mc.summary[c].metrics["iae"].mean, 4) for c in mc.commands})
    # 3. tune
    res = tuning.tune(mine.key(mine.tuning.seed), mine)
    print("tuned:", SAT_PD.as_dict(res.params))
    # 4. compare with two built-in laws, on the same seeds
    result = tuning.compare(scn.key(scn.tuning.seed), scn, laws=(SAT_PD, "pid") if small else (SAT_PD, "improved", "pid"), cma=not small, progress=print)
    print(tuning.comparison_markdown(result))
    return result


if __name__ == "__main__":
    main(small="--small" in sys.argv)
