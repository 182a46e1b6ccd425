"""Example gain-optimisation script: tune on `robust`, compare with the paper on held-out seeds.

    python examples/tune_gains.py
"""

import jdsmc
import tuning


def main(steps: int = 100, heldout_seeds: int = 128) -> None:
    scn = jdsmc.load_scenario("robust")
    key = scn.key(scn.tuning.seed)  # the key every draw derives from
    result = tuning.tune(key, scn, steps=steps)
    report = tuning.heldout_report(key, scn, {"tuned": result.params, **tuning.reference_candidates(scn)}, heldout_seeds=heldout_seeds)
    for name, entry in report.candidates.items():
        held = entry.heldout_sign
        gains = ", ".join(f"{k}={v:.3f}" for k, v in entry.gains.items())
        print(f"{name:12s} {gains}  held-out cost (sign) {held.cost:.4f}  diverged {held.n_diverged}")


if __name__ == "__main__":
    main()
