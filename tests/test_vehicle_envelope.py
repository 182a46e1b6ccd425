"""The envelope on a vehicle (issue 32): the missile flown at other flight conditions, each point
trimmed with its own short-period design model, mapped and tuned with a gain schedule."""

import json

import jax
import numpy as np
import pytest

import jdsmc
from jdsmc import monte_carlo
from jdsmc.analysis import envelope_monte_carlo
from jdsmc.analysis._envelope import default_box
from jdsmc.cli import main
from jdsmc.common import ConfigError
from jdsmc.config import parse_scenario
from jdsmc.plants import flight_points
from jdsmc.plants.missile._plant import missile

#: ICAO standard atmosphere tables: static pressure at 10 000 ft (3048 m) and 20 000 ft (6096 m)
#: geopotential, Pa (the model takes geometric altitudes, 1.5 and 5.8 m lower in geopotential: 6e-4 apart in the ratio).
P_10KFT, P_20KFT = 69681.7, 46563.3


def _short(name):
    return jdsmc.load_scenario(name).replace(horizon=0.3, steady_start=0.15)


def test_a_missile_flown_elsewhere_is_trimmed_there_with_its_air_data():
    """flown_at(h, M) is missile(alpha*, M, h) with Mach held; Q = 0.7 P M^2 and V = M v_s from the
    benchmark's 973.3 lbf/ft^2 and 1036.4 ft/s at 20 000 ft, scaled by the standard atmosphere."""
    plant = jdsmc.load_scenario("missile-flight").plant
    assert plant.mach_dynamics
    here = plant.flown_at(20000 * 0.3048e-3, 3.0)
    ref = missile(0.0, 3.0, 20000.0)
    assert not here.plant.mach_dynamics  # an operating point holds its Mach
    for a, b in zip(jax.tree.leaves(here.plant), jax.tree.leaves(ref), strict=True):
        assert float(a) == pytest.approx(float(b), rel=1e-12)
    assert here.Q == pytest.approx(0.7 * 973.3 * 9.0 * 47.88025898, rel=1e-9)
    assert here.V == pytest.approx(3.0 * 1036.4 * 0.3048, rel=1e-9)
    low = plant.flown_at(10000 * 0.3048e-3, 2.0)
    assert low.Q == pytest.approx(0.7 * 973.3 * (P_10KFT / P_20KFT) * 4.0 * 47.88025898, rel=1e-3)
    assert float(low.plant.trim.mach) == 2.0 and float(low.plant.trim.h) == pytest.approx(10000.0)


def test_the_envelope_on_the_missile_is_a_monte_carlo_at_each_trimmed_point():
    """Point i of the vmapped run is the ordinary Monte Carlo of the missile trimmed at that point
    (the scheduled model: its own short period there); at the design point the fixed model is the
    same loop."""
    scn = _short("missile")
    h, M = np.array([3.048, 9.144]), np.array([2.2, 3.6])
    res = envelope_monte_carlo(scn.key(), scn, None, h, M, seeds=2)
    for i in range(2):
        at = scn.replace(plant=missile(0.0, float(M[i]), h[i] / 0.3048e-3))
        mc = monte_carlo(scn.key(), at, scn.params, 2)
        iae = np.mean([mc.summary[c]["metrics"]["iae"]["mean"] for c in mc.commands])
        assert res["iae"][i] == pytest.approx(iae, rel=1e-9)
    design = ([20000 * 0.3048e-3], [3.0])
    a = envelope_monte_carlo(scn.key(), scn, None, *design, seeds=2, scheduled=True)
    b = envelope_monte_carlo(scn.key(), scn, None, *design, seeds=2, scheduled=False)
    assert a["iae"][0] == pytest.approx(b["iae"][0], rel=1e-12)
    assert list(res["mach"]) == [2.2, 3.6] and res["V"][1] / res["V"][0] == pytest.approx(3.6 / 2.2 * 994.8 / 1077.4, rel=1e-3)
    # V = M a(h): the standard atmosphere's speed of sound, 1077.4 ft/s at 10 000 ft and 994.8 ft/s at 30 000 ft


def _own_vehicle():
    """examples/own_vehicle.py: a user's plant kind ("cubic-airframe") that declares no ENVELOPE."""
    import importlib.util
    import sys
    from pathlib import Path

    if "own_vehicle" not in sys.modules:  # it registers its plant kind once per process
        spec = importlib.util.spec_from_file_location("own_vehicle", Path(__file__).resolve().parents[1] / "examples" / "own_vehicle.py")
        sys.modules["own_vehicle"] = mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    return sys.modules["own_vehicle"]


def test_the_envelope_refuses_what_cannot_be_flown_elsewhere():
    _own_vehicle()
    base = {"plant": {"kind": "missile"}, "gains": {"c1": 5.0, "c2": 1.0, "q": 2.0, "eps": 1.0, "g": 0.95}}
    own = parse_scenario({**base, "plant": {"kind": "cubic-airframe"}}, name="own")
    with pytest.raises(ConfigError, match="plant kind 'cubic-airframe' cannot be flown at other flight conditions"):
        envelope_monte_carlo(own.key(), own, None, [30.0], [6.0], seeds=1)
    with pytest.raises(ConfigError, match="kind 'cubic-airframe' declares no ENVELOPE"):
        parse_scenario({**base, "plant": {"kind": "cubic-airframe"}, "envelope": {}}, name="x")
    with pytest.raises(ConfigError, match=r"\[glide\] needs a plant whose flight condition is prescribed"):
        parse_scenario({**base, "glide": {}}, name="x")
    with pytest.raises(ConfigError, match=r"mach = \[2.0, 6.0\] leaves the missile model: missile: plant.mach = 6"):
        parse_scenario({**base, "envelope": {"h_km": [3.0, 9.0], "mach": [2.0, 6.0]}}, name="x")
    with pytest.raises(ConfigError, match="plant.h_ft = 98425"):
        flight_points(missile(), [30.0], [3.0])
    ms = jdsmc.load_scenario("missile")
    assert default_box(ms.envelope, ms.plant) == ((3.048, 9.144), (2.0, 4.0))


def test_cli_envelope_on_the_coasting_missile(tmp_path, capsys):
    """jdsmc envelope --scenario missile-flight: the maps over the missile's own box (each point at
    held Mach), their margins, and a box outside its fits refused with one line."""
    out = tmp_path / "e"
    assert main(["envelope", "--scenario", "missile-flight", "--grid", "2", "--seeds", "1", "--out", str(out)]) == 0
    res = json.loads((out / "envelope.json").read_text())
    assert res["mach"] == [2.0, 4.0, 2.0, 4.0] and len(res["margins"]["disk_alpha"]) == 4
    assert all(np.isfinite(res["iae"])) and (out / "envelope.png").stat().st_size > 0
    assert "margins (design loop at each point)" in capsys.readouterr().out
    assert main(["envelope", "--scenario", "missile", "--mach", "2,6", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plant.mach = 6" in err[0] and not (tmp_path / "x").exists()


def test_every_corner_of_the_box_is_checked_before_anything_runs(tmp_path, capsys):
    """The winged-cone's level trim at 36 km needs more alpha* at Mach 8 than its fits hold, while
    both ends of the box's diagonal trim: only the box's other corner is outside. The CLI and the
    scenario both refuse it in one line naming the box and the corner's reason, nothing written."""
    from jdsmc.plants import check_box

    plant = jdsmc.load_scenario("winged-cone").plant
    flight_points(plant, [30.0, 36.0], [8.0, 16.0])  # the diagonal alone trims
    with pytest.raises(ConfigError, match=r"envelope: the box h_km = \[30.0, 36.0\], mach = \[8.0, 16.0\] leaves the winged-cone model: .*h = 118110 ft"):
        check_box(plant, (30.0, 36.0), (8.0, 16.0))
    assert main(["envelope", "--scenario", "winged-cone", "--h", "30,36", "--mach", "8,16", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the box h_km = [30.0, 36.0]" in err[0] and "118110 ft" in err[0] and not (tmp_path / "x").exists()


def test_the_winged_cone_is_flown_over_v_and_h_from_its_own_trims():
    """The winged-cone's envelope (100 000-120 000 ft x Mach 12-16): each point its level trim at
    V = M a(h) (the ICAO speed of sound), Q = 0.5 rho V^2 with the model's own atmosphere; a point of
    the vmapped run equals the ordinary Monte Carlo of the vehicle trimmed there."""
    import jdsmc.plants.winged_cone._aero as wcv
    from jdsmc.plants.winged_cone._plant import winged_cone

    scn = _short("winged-cone")
    assert default_box(scn.envelope, scn.plant) == ((30.48, 36.576), (12.0, 16.0))
    here = scn.plant.flown_at(110000 * 0.3048e-3, 15.0)
    # the ICAO speed of sound at 110 000 ft (33 528 m geometric, 33 352 m geopotential: T = 228.65 + 2.8 (33.352 - 32) K)
    a = np.sqrt(1.4 * 287.05287 * (228.65 + 2.8 * (33528 * 6356766 / (6356766 + 33528) / 1000 - 32)))
    assert here.V == pytest.approx(15.0 * a, rel=1e-5)
    rho = 0.00238 * np.exp(-110000 / 24000)
    assert here.Q == pytest.approx(0.5 * rho * (here.V / 0.3048) ** 2 * 47.88025898, rel=1e-9)
    h, M = np.array([30.48, 36.576]), np.array([12.5, 15.5])
    res = envelope_monte_carlo(scn.key(), scn, None, h, M, seeds=2)
    for i in range(2):
        hf = h[i] * 1000 / 0.3048
        mc = monte_carlo(scn.key(), scn.replace(plant=winged_cone(M[i] * wcv.speed_of_sound_fps(hf), hf)), scn.params, 2)
        assert res["iae"][i] == pytest.approx(np.mean([mc.summary[c]["metrics"]["iae"]["mean"] for c in mc.commands]), rel=1e-9)
    with pytest.raises(ConfigError, match="no trim|outside the curve fits"):
        scn.plant.flown_at(39.6, 10.0)  # 130 000 ft at Mach 10: no level trim inside the fits
