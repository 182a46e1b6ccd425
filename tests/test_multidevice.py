"""1 vs 4 forced CPU devices agree (the seed axis is sharded with jax.sharding).

Trajectories are bit-identical because every device's share of the batch is padded to whole SIMD
lanes (jdsmc.sharding.LANES); metric sums and the tuner agree to rounding (reduction order).
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
from scenarios import scenario_toml

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    import tomllib
    from jdsmc.montecarlo import monte_carlo, seed_trajectories
    from jdsmc.scenario import parse_scenario
    import tuning
    scn = parse_scenario(tomllib.loads(sys.argv[1]), name="md")
    res = monte_carlo(jax.random.key(3), scn, n_seeds=12, chunk=8)
    tr = seed_trajectories(jax.random.key(3), scn, seeds=range(8))
    t = tuning.tune(scn, steps=3)
    print(json.dumps({"devices": jax.local_device_count(), "iae": res.per_seed["iae"].tolist(),
                      "alpha": np.asarray(tr.alpha).tolist(), "u": np.asarray(tr.u).tolist(), "z": t.z.tolist()}))
    """
)

SCN = scenario_toml(
    horizon=0.4,
    tables={"disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3, "cmd": 0.2}, "tuning": {"train_seeds": 8}},
)


def _run(devices: int) -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    p = subprocess.run([sys.executable, "-c", SCRIPT, SCN], capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_one_and_four_devices_agree_bitwise():
    one, four = _run(1), _run(4)
    assert one["devices"] == 1 and four["devices"] == 4
    np.testing.assert_array_equal(np.asarray(four["alpha"]), np.asarray(one["alpha"]))
    np.testing.assert_array_equal(np.asarray(four["u"]), np.asarray(one["u"]))
    np.testing.assert_allclose(np.asarray(four["iae"]), np.asarray(one["iae"]), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(four["z"]), np.asarray(one["z"]), rtol=1e-12)
