"""A user's own nonlinear vehicle, end to end, without editing jdsmc (docs/add-a-vehicle.md).

The vehicle: a pitch axis with a cubic (softening) moment curve, in degrees,

    alphadot = q
    qdot     = M_a alpha + M_a3 alpha^3 + M_q q + M_d delta

trimmed at ``alpha*`` (``delta*`` solves qdot = 0), with uncertainty factors on the moment curve
(``stiffness``) and on the control power (``effectiveness``). Its design model is the Jacobian of
the same derivative function at the trim (``jax.jacfwd``); its truth integrates that function by
RK4 between samples. Registered as ``[plant] kind = "cubic-airframe"``, it then runs simulate,
Monte Carlo, tune, margins, worst case and compare like a built-in plant.

    python examples/own_vehicle.py            # full size (a few minutes on 2 cores)
    python examples/own_vehicle.py --small    # what the tests run
"""

from __future__ import annotations

import dataclasses
import sys
import tomllib
from importlib import resources

import jax
import jax.numpy as jnp

import jdsmc
import tuning
from jdsmc import plants
from jdsmc.schema import key


def derivatives(x, delta, v):
    """``(alphadot, qdot)`` in deg/s, deg/s^2 of ``x = (alpha deg, q deg/s)`` under the fin ``delta`` deg."""
    a, q = x
    return jnp.stack([q, v.M_a * a + v.M_a3 * a**3 + v.M_q * q + v.M_d * delta])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RK4Truth:
    """The truth: deviations from trim ``z = (alpha - alpha*, q)``, the fin ``delta* + u + d`` held over a sample."""

    plant: CubicAirframe
    T: jax.Array

    def initial(self, x0):
        return (x0[0], x0[1])

    def advance(self, z, u, d):
        p, h = self.plant, self.T
        f = lambda x: derivatives((x[0] + p.alpha_trim, x[1]), p.delta_trim + u + d, p)  # noqa: E731
        x = jnp.stack(z)
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return (x[0], x[1])

    def observe(self, z):
        return {"alpha_abs": z[0] + self.plant.alpha_trim}  # an extra trajectory column


@plants.register
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CubicAirframe(plants.Plant):
    kind = "cubic-airframe"
    FACTORS = (plants.Factor("stiffness", "M_a and M_a3, the moment curve"), plants.Factor("effectiveness", "M_d, the control power"))
    COLUMNS = (("alpha_abs", "deg"),)

    alpha_trim: jax.Array = key(0.0, allowed="in [-20, 20] deg (the trim angle of attack)", ok=lambda v: -20 <= v <= 20)
    M_a: jax.Array = key(-5.0, allowed="< 0 1/s^2 (static stability at alpha = 0)", ok=lambda v: v < 0)
    M_a3: jax.Array = key(0.004, allowed="1/(deg^2 s^2) (the cubic term; > 0 softens)")
    M_q: jax.Array = key(-0.5, allowed="<= 0 1/s (pitch damping)", ok=lambda v: v <= 0)
    M_d: jax.Array = key(-4.0, allowed="!= 0 1/s^2 (control power)", ok=lambda v: v != 0)

    @property
    def delta_trim(self):
        a = self.alpha_trim
        return -(self.M_a * a + self.M_a3 * a**3) / self.M_d

    def linearization(self):
        x = jnp.stack([jnp.asarray(self.alpha_trim, jnp.result_type(float)), jnp.zeros((), jnp.result_type(float))])
        A = jax.jacfwd(lambda x: derivatives(x, self.delta_trim, self))(x)
        B = jax.jacfwd(lambda d: derivatives(x, d, self))(jnp.asarray(self.delta_trim, x.dtype))
        return A, B

    def truth_at(self, T, lag_tau=None, *, norm_bound=None):
        if lag_tau is not None:
            raise jdsmc.ConfigError("cubic-airframe: no actuator lag model; remove [actuator] lag_tau")
        return RK4Truth(plant=self, T=jnp.asarray(T, jnp.result_type(float)))

    def perturbed(self, f):
        return dataclasses.replace(self, M_a=self.M_a * f["stiffness"], M_a3=self.M_a3 * f["stiffness"], M_d=self.M_d * f["effectiveness"])

    def linear(self):
        A, B = self.linearization()
        return jdsmc.LinearPlant(A=A, B=B)


def scenario(small: bool) -> jdsmc.Scenario:
    """The built-in ``robust`` scenario flown on this vehicle, trimmed at 8 deg."""
    data = tomllib.loads(resources.files("jdsmc.scenarios").joinpath("robust.toml").read_text())
    data.update(name="cubic-airframe", description="robust's commands and disturbances on the cubic airframe at alpha* = 8 deg")
    data["plant"] = {"kind": "cubic-airframe", "alpha_trim": 8.0}
    data["uncertainty"] = {"stiffness": 0.3, "effectiveness": 0.2}
    if small:
        data.update(horizon=0.5, steady_start=0.25)
        data["tuning"].update(steps=3, train_seeds=2, heldout_seeds=4, restarts=2, restart_pool=4, validation_seeds=2)
    return jdsmc.scenario.parse_scenario(data)


def main(small: bool = False) -> dict:
    scn = scenario(small)
    key = scn.key(scn.tuning.seed)
    runs = jdsmc.montecarlo.run_seed(scn.key(), scn)  # 1. simulate one seed
    print("simulate:", {label: round(float(m["iae"]), 4) for label, _, m in runs})
    mc = jdsmc.monte_carlo(jax.random.key(0), scn, n_seeds=8 if small else 256)  # 2. Monte Carlo
    print("monte carlo: mean IAE", {c: round(mc.summary[c]["metrics"]["iae"]["mean"], 4) for c in mc.commands})
    res = tuning.tune(key, scn)  # 3. tune
    print("tuned:", scn.law.as_dict(res.params))
    m = tuning.margins(scn, res.params)  # 4. margins of the tuned gains on the design model
    print(f"margins: GM {m.gain_db_upper} dB, PM {m.phase_deg} deg, disk {m.disk_alpha}")
    worst = tuning.worst_case(key, scn, res.params, starts=2 if small else 8, steps=2 if small else 30, grid=2 if small else 5,
                              mc_seeds=8 if small else 256)  # 5. worst case over the two factors
    print("worst case:", worst.to_json()["worst"]["cost_sign"])
    result = tuning.compare(key, scn, laws=("improved",) if small else ("improved", "pid"), cma=False, progress=print)  # 6. compare
    print(tuning.comparison_markdown(result))
    return {"runs": runs, "mc": mc, "tuned": res, "margins": m, "worst": worst, "compare": result}


if __name__ == "__main__":
    main(small="--small" in sys.argv)
