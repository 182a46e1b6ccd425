"""Gain schedules, the [envelope] table and tuning over the envelope (docs/model.md §11), at small sizes."""

from __future__ import annotations

import json
import tomllib

import jax.numpy as jnp
import numpy as np
import pytest

from jdsmc import laws
from jdsmc.analysis import envelope_monte_carlo, heldout_points, training_points
from jdsmc.common import ConfigError
from jdsmc.config import EnvelopeSpec, load_scenario, parse_scenario
from jdsmc.laws import Gains
from jdsmc.sim import (
    GainSchedule,
    fixed_schedule,
    log_q_knots,
    schedule_from_json,
    schedule_json,
    schedule_params,
    smoothness,
)
from tests.scenarios import PAPER, scenario_toml

LAW = laws.IMPROVED
T = 0.005
UP = {"g": 1.0}


def _schedule(K=3, seed=0):
    z0 = np.asarray(LAW.to_unconstrained(Gains(**PAPER), T, UP))
    z = z0 + 0.5 * np.random.default_rng(seed).standard_normal((K, z0.size))
    return GainSchedule(log_q=jnp.asarray(log_q_knots(2.6e3, 53.6e3, K)), z=jnp.asarray(z), upper=(("g", 1.0),))


def test_schedule_interpolates_z_linearly_in_log_q_and_clamps_at_the_ends():
    s = _schedule()
    lq, z = np.asarray(s.log_q), np.asarray(s.z)
    for i in range(3):  # at a knot: that knot's parameters
        got = LAW.to_unconstrained(schedule_params(LAW, s, np.exp(lq[i]), T), T, UP)
        np.testing.assert_allclose(got, z[i], atol=1e-9)
    mid = 0.25 * lq[0] + 0.75 * lq[1]
    got = LAW.to_unconstrained(schedule_params(LAW, s, np.exp(mid), T), T, UP)
    np.testing.assert_allclose(got, 0.25 * z[0] + 0.75 * z[1], atol=1e-9)
    for q, k in ((1.0, 0), (1e9, 2)):  # beyond the ends: the end knot
        got = LAW.to_unconstrained(schedule_params(LAW, s, q, T), T, UP)
        np.testing.assert_allclose(got, z[k], atol=1e-9)


def test_fixed_schedule_is_the_fixed_gains_everywhere_and_has_zero_roughness():
    p = Gains(**PAPER)
    s = fixed_schedule(LAW, p, log_q_knots(2.6e3, 53.6e3, 4), T, UP)
    for q in (1e3, 1.6e4, 1e5):
        np.testing.assert_allclose(list(LAW.as_dict(schedule_params(LAW, s, q, T)).values()), list(PAPER.values()), rtol=1e-9)
    assert float(smoothness(s)) == 0.0
    assert float(smoothness(_schedule())) > 0.0


def test_schedule_file_round_trip_and_its_errors():
    s = _schedule()
    data = json.loads(json.dumps(schedule_json(LAW, s, T)))
    back = schedule_from_json(data, LAW, T)
    np.testing.assert_allclose(np.asarray(back.z), np.asarray(s.z), atol=1e-9)
    np.testing.assert_allclose(np.asarray(back.log_q), np.asarray(s.log_q), atol=1e-12)
    with pytest.raises(ConfigError, match="law 'improved', not of 'pid'"):
        schedule_from_json(data, laws.get("pid"), T)
    with pytest.raises(ConfigError, match="T = 0.005 s, the scenario has T = 0.01"):
        schedule_from_json(data, LAW, 0.01)
    with pytest.raises(ConfigError, match="Q_knots_Pa"):
        schedule_from_json({**data, "Q_knots_Pa": data["Q_knots_Pa"][::-1]}, LAW, T)
    with pytest.raises(ConfigError, match=r"knots\[1\]: missing"):
        schedule_from_json({**data, "knots": [data["knots"][0], {"c1": 1.0}, data["knots"][2]]}, LAW, T)
    with pytest.raises(ConfigError, match="knots = 0"):
        log_q_knots(1.0, 2.0, 0)


def test_heldout_points_lie_inside_the_box_and_never_on_the_grid():
    env = EnvelopeSpec(grid=(3, 2), heldout_points=40)
    h, M = heldout_points(env)
    gh, gm = training_points(env)
    assert h.size == 40 and np.all((30 <= h) & (h <= 45)) and np.all((5 <= M) & (M <= 8))
    assert not np.any((np.abs(h[:, None] - gh) < 1e-9) & (np.abs(M[:, None] - gm) < 1e-9))
    with pytest.raises(ConfigError, match="single grid point"):
        heldout_points(EnvelopeSpec(h_km=(35.0, 35.0), mach=(6.0, 6.0), grid=(1, 1)))


@pytest.mark.parametrize("table, match", [
    ({"h_km": [30.0, 95.0]}, r"envelope.h_km\[1\] = 95 km: outside"),
    ({"h_km": [45.0, 30.0]}, "envelope.h_km"),
    ({"mach": [0.0, 8.0]}, "envelope.mach"),
    ({"knots": 0}, "envelope.knots"),
    ({"grid": [4, 0]}, "envelope.grid"),
    ({"knot": 4}, "did you mean"),
])
def test_bad_envelope_tables_name_the_key(table, match):
    with pytest.raises(ConfigError, match=match):
        parse_scenario(tomllib.loads(scenario_toml(tables={"envelope": table})))


def test_envelope_needs_a_plant_that_can_be_flown_elsewhere():
    text = scenario_toml(tables={"plant": {"kind": "linear", "A": [[0.0, 1.0], [-1.0, -1.0]], "B": [0.0, 1.0]}, "envelope": {}})
    with pytest.raises(ConfigError, match="kind 'linear' declares no ENVELOPE"):
        parse_scenario(tomllib.loads(text))


def test_builtin_envelope_and_glide_scenarios_load_with_spec_defaults():
    env = load_scenario("envelope")
    assert env.envelope.h_km == (30.0, 45.0) and env.envelope.mach == (5.0, 8.0) and env.envelope.knots == 4
    assert env.u_limit == 20.0 and env.uncertainty.cma == 0.3
    glide = load_scenario("glide")
    assert glide.glide.start == (45.0, 8.0) and glide.glide.end == (30.0, 5.0)
    assert glide.uncertainty.cma == pytest.approx(1.33 * 0.3)


@pytest.mark.parametrize("name", ["improved", "pid"])
def test_a_schedule_reads_each_point_at_its_own_q(name):
    """Over the envelope, a schedule equals fixed gains at each point set to the schedule's value
    there, for any law of the interface (the SMC law and PID)."""
    from jdsmc.plants import operating_point

    scn = parse_scenario(tomllib.loads(scenario_toml(horizon=0.3, commands=("step",), tables={"envelope": {}})))
    law = laws.get(name)
    base = Gains(**PAPER) if name == "improved" else law.params()
    up = UP if "g" in law.free_names else {}
    z0 = np.asarray(law.to_unconstrained(base, T, up))
    z = z0 + 0.3 * np.random.default_rng(1).standard_normal((3, z0.size))
    s = GainSchedule(log_q=jnp.asarray(log_q_knots(2.6e3, 53.6e3, 3)), z=jnp.asarray(z), upper=tuple(sorted(up.items())))
    h, M = np.array([31.0, 44.0]), np.array([7.5, 5.2])
    got = envelope_monte_carlo(scn.key(), scn, s, h, M, 2, law=law)
    Q = operating_point(h, M).Q
    for i in range(2):
        fixed = law.params(**law.as_dict(schedule_params(law, s, Q[i], T)))
        one = envelope_monte_carlo(scn.key(), scn, fixed, h[i:i + 1], M[i:i + 1], 2, law=law)
        np.testing.assert_allclose(got["iae"][i], one["iae"][0], rtol=1e-9)
