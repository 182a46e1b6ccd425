"""1 vs 4 forced CPU devices agree (the seed axis is sharded with jax.sharding).

Trajectories are bit-identical because every device's share of the batch is padded to whole SIMD
lanes (jdsmc.common.LANES); metric sums and the tuner agree to rounding (reduction order).
"""

import json
import os
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from scenarios import scenario_toml

pytestmark = pytest.mark.slow  # subprocesses / several processes / whole notebooks or examples: not in the fast lane

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    import tomllib
    from jdsmc.analysis import monte_carlo, seed_trajectories
    from jdsmc.config import parse_scenario
    import tuning
    scn = parse_scenario(tomllib.loads(sys.argv[1]), name="md")
    res = monte_carlo(jax.random.key(3), scn, n_seeds=12, chunk=8)
    tr = seed_trajectories(jax.random.key(3), scn, seeds=range(8))
    t = tuning.tune(scn.key(scn.tuning.seed), scn, steps=3)
    import dataclasses
    t_rev = tuning.tune(scn.key(scn.tuning.seed), scn.replace(tuning=dataclasses.replace(scn.tuning, grad_mode="rev")), steps=3)
    # the reverse-mode gradient over a sharded seed bank, as the tuner compiles it
    from jdsmc.common import seed_mesh, shard_seeds
    from scenarios import cost_fn
    from tuning.params import to_unconstrained
    loss = cost_fn(scn)
    seeds = shard_seeds(jnp.arange(8, dtype=jnp.uint32), seed_mesh())
    hlo = jax.jit(jax.grad(loss)).lower(to_unconstrained(scn.params, scn.T, 1.0), seeds).compile().as_text()
    print(json.dumps({"devices": jax.local_device_count(), "iae": res.per_seed["iae"].tolist(),
                      "alpha": np.asarray(tr.alpha).tolist(), "u": np.asarray(tr.u).tolist(), "z": t.z.tolist(),
                      "z_rev": t_rev.z.tolist(), "grad_hlo": hlo}))
    """
)

SCN = scenario_toml(
    horizon=0.4,
    tables={"disturbance.white": {"sigma": 0.1}, "uncertainty": {"cma": 0.3, "cmd": 0.2}, "tuning": {"train_seeds": 8, "restarts": 1}},
)


def _start(devices: int) -> subprocess.Popen:
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    env["PYTHONPATH"] = os.pathsep.join([os.path.dirname(os.path.abspath(__file__)), env.get("PYTHONPATH", "")])
    return subprocess.Popen([sys.executable, "-c", SCRIPT, SCN], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _result(p: subprocess.Popen) -> dict:
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err[-2000:]
    return json.loads(out.strip().splitlines()[-1])


COLLECTIVES = ("all-reduce(", "all-gather(", "collective-permute(", "all-to-all(", "reduce-scatter(")


def collectives_in_loops(hlo: str) -> list[str]:
    """Collective ops of a compiled HLO module that sit inside a while loop (directly or in a
    computation the loop calls): those run once per time step instead of once per call."""
    comps, name = {}, None
    for line in hlo.splitlines():
        m = re.match(r"^(?:ENTRY )?%([\w.\-]+) ", line)
        if m and line.rstrip().endswith("{"):
            name = m.group(1)
            comps[name] = []
        elif name is not None:
            comps[name].append(line)
    called = lambda lines: {c for ln in lines for c in re.findall(r"(?:body|condition|calls|to_apply)=%([\w.\-]+)", ln)}  # noqa: E731
    todo = [b for lines in comps.values() for ln in lines for b in re.findall(r"body=%([\w.\-]+)", ln)]
    seen = set()
    while todo:
        c = todo.pop()
        if c not in seen and c in comps:
            seen.add(c)
            todo.extend(called(comps[c]))
    return [ln.strip()[:120] for c in sorted(seen) for ln in comps[c] if any(op in ln for op in COLLECTIVES)]


def test_one_and_four_devices_agree_bitwise():
    p1, p4 = _start(1), _start(4)  # both at once
    one, four = _result(p1), _result(p4)
    assert one["devices"] == 1 and four["devices"] == 4
    np.testing.assert_array_equal(np.asarray(four["alpha"]), np.asarray(one["alpha"]))
    np.testing.assert_array_equal(np.asarray(four["u"]), np.asarray(one["u"]))
    np.testing.assert_allclose(np.asarray(four["iae"]), np.asarray(one["iae"]), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(four["z"]), np.asarray(one["z"]), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(four["z_rev"]), np.asarray(one["z_rev"]), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(four["z_rev"]), np.asarray(one["z"]), rtol=1e-9)  # rev = fwd
    # The objective runs one program per device (jdsmc.common.per_device): left to the
    # partitioner, the reverse pass summed the gains' cotangents over the sharded seed axis at
    # every step, one all-reduce per step inside the backward loop (1.8 s instead of 23 ms per
    # gradient on 2 CPU devices).
    assert "all-reduce(" in four["grad_hlo"]  # the final sum over seeds is there, once
    assert collectives_in_loops(four["grad_hlo"]) == []
