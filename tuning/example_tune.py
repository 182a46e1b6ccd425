"""Example gain-optimisation script: tune on `robust`, compare with the paper on held-out seeds.

    python tuning/example_tune.py
"""

import jdsmc
import tuning

scn = jdsmc.load_scenario("robust")
key = scn.key(scn.tuning.seed)  # the key every draw derives from
result = tuning.tune(key, scn, steps=100)
report = tuning.heldout_report(key, scn, {"tuned": result.params, **tuning.reference_candidates(scn)}, heldout_seeds=128)
for name, entry in report["candidates"].items():
    held = entry["heldout/sign"]
    gains = ", ".join(f"{k}={v:.3f}" for k, v in entry["gains"].items())
    print(f"{name:12s} {gains}  held-out cost (sign) {held['cost']:.4f}  diverged {held['n_diverged']}")
