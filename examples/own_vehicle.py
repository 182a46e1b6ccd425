"""A user's vehicle from its equations, end to end (docs/add-a-vehicle.md): a cubic moment curve, alpha* = 8 deg,
uncertain. `python examples/own_vehicle.py [--small]`; CLI: `jdsmc tune --plugin examples/own_vehicle.py --scenario examples/own_vehicle.toml`."""

import sys
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp

import jdsmc
import tuning


def derivatives(x, u, p):  # x = [alpha deg, q deg/s], the fin u deg -> [deg/s, deg/s^2]
    return jnp.stack([x[1], p.M_a * x[0] + p.M_a3 * x[0] ** 3 + p.M_q * x[1] + p.M_d * u])


CubicAirframe = jdsmc.plants.from_equations(
    "cubic-airframe", derivatives, {"M_a": (-5.0, "1/s^2"), "M_a3": (0.004, "1/(deg^2 s^2)"), "M_q": (-0.5, "1/s"), "M_d": (-4.0, "1/s^2")},
    factors={"stiffness": ("M_a", "M_a3"), "effectiveness": "M_d"}, alpha_trim=8.0, alpha_range=(-20.0, 20.0))


def main(small: bool = False) -> dict:
    data = tomllib.loads(Path(__file__).with_name("own_vehicle.toml").read_text())
    data.update(dict(horizon=0.5, steady_start=0.25, tuning=dict(steps=3, train_seeds=2, heldout_seeds=4, restarts=2, restart_pool=4, validation_seeds=2)) if small else {})
    scn, n, key = jdsmc.config.parse_scenario(data), 8 if small else 256, jax.random.key(0)
    out = {"runs": jdsmc.run_seed(scn.key(), scn), "mc": jdsmc.monte_carlo(key, scn, n_seeds=n), "tuned": tuning.tune(key, scn)}
    out["margins"] = tuning.margins(scn, out["tuned"].params)
    out["worst"] = tuning.worst_case(key, scn, out["tuned"].params, starts=2, steps=2 if small else 30, grid=2 if small else 5, mc_seeds=n)
    out["compare"] = tuning.compare(key, scn, laws=("improved",) if small else ("improved", "pid"), cma=False)
    print("simulate:", {label: round(float(m["iae"]), 4) for label, _, m in out["runs"]}, "\nmonte carlo: mean IAE",
          {c: round(out["mc"].summary[c].metrics["iae"].mean, 4) for c in out["mc"].commands}, "\ntuned:", scn.law.as_dict(out["tuned"].params))
    print(f"margins: GM {out['margins'].gain_db_upper} dB, PM {out['margins'].phase_deg} deg\nworst case: {out['worst'].to_json()['worst']['cost_sign']}\n"
          + tuning.comparison_markdown(out["compare"]))
    return out


if __name__ == "__main__":
    main(small="--small" in sys.argv)
