"""A user's vehicle and law reach every command the way Python plugins do: an entry point of an
installed package, a scenario's ``plugins = [...]``, ``--plugin`` or ``JDSMC_PLUGINS``; the processes
jdsmc starts (the export's golden run) load the same."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import fast_compile_env

import jdsmc
from jdsmc import ConfigError
from jdsmc.common import Registry, load_plugin

VEHICLE = '''
import jax.numpy as jnp
import jdsmc

def f(x, u, p):
    return jnp.stack([x[1], p.M_a * x[0] + p.M_q * x[1] + p.M_d * u])

Plane = jdsmc.plants.from_equations("{kind}", f, {{"M_a": -5.0, "M_q": -0.6, "M_d": -4.0}}, factors={{"power": "M_d"}}, alpha_trim=3.0, name="Plane")
'''

SCENARIO = '''
name = "{kind}-step"
{plugins}
horizon = 0.5
steady_start = 0.25
[plant]
kind = "{kind}"
[[command]]
kind = "step"
amplitude = 1.0
[uncertainty]
power = 0.2
[actuator]
limit = 20.0
[gains]
c1 = 5.0
c2 = 1.0
q = 2.0
eps = 1.0
g = 0.95
[montecarlo]
seeds = 4
[tuning]
steps = 2
train_seeds = 2
heldout_seeds = 4
restarts = 2
restart_pool = 4
validation_seeds = 2
[[requirements]]
name = "no divergence"
metric = "divergence"
why = "a test"
'''


def _write(d: Path, kind: str, plugins: str = "") -> Path:
    (d / "plane.py").write_text(VEHICLE.format(kind=kind))
    path = d / "plane.toml"
    path.write_text(SCENARIO.format(kind=kind, plugins=plugins))
    return path


def test_a_registry_loads_entry_points_on_a_miss_and_says_how_to_plug_in(tmp_path, monkeypatch):
    pkg = tmp_path / "ep_laws_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("VALUE = 'from an entry point'\n")
    dist = tmp_path / "ep_laws_pkg-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-laws-pkg\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[jdsmc.test-things]\nthing = ep_laws_pkg:VALUE\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry("thing", "jdsmc.test-things", lambda v: v.split()[0], lambda v: None if isinstance(v, str) else (_ for _ in ()).throw(ConfigError("no")))
    reg.register("builtin thing")
    assert reg.get("from") == "from an entry point"  # a miss loaded the entry point, which registered it
    assert reg.names() == ("builtin", "from")
    with pytest.raises(ConfigError, match=r"unknown thing 'nope'.*entry point in group 'jdsmc.test-things'.*--plugin"):
        reg.get("nope")


def test_a_plugin_file_registers_its_kind_and_names_itself_for_child_processes(tmp_path, monkeypatch):
    monkeypatch.setenv("JDSMC_PLUGINS", "")
    (tmp_path / "plugin_kind_a.py").write_text(VEHICLE.format(kind="plugin-kind-a"))
    mod = load_plugin(tmp_path / "plugin_kind_a.py")
    assert jdsmc.plants.get("plugin-kind-a") is mod.Plane and mod.__name__ == "plugin_kind_a"
    assert load_plugin(str(tmp_path / "plugin_kind_a.py")) is mod  # once per process
    assert str((tmp_path / "plugin_kind_a.py").resolve()) in os.environ["JDSMC_PLUGINS"].split(os.pathsep)
    with pytest.raises(ConfigError, match="no such file"):
        load_plugin(tmp_path / "missing.py")
    (tmp_path / "broken_plugin.py").write_text("raise RuntimeError('boom')\n")
    with pytest.raises(ConfigError, match="failed to import: RuntimeError: boom"):
        load_plugin(tmp_path / "broken_plugin.py")
    with pytest.raises(ConfigError, match="no module of that name"):
        load_plugin("no_such_module_of_ours")


def test_a_scenario_loads_its_plugins_relative_to_its_file(tmp_path, monkeypatch):
    monkeypatch.setenv("JDSMC_PLUGINS", "")
    sub = tmp_path / "plane_b"
    sub.mkdir()
    (sub / "plane.py").write_text(VEHICLE.format(kind="plugin-kind-b"))
    (sub / "plane.toml").write_text(SCENARIO.format(kind="plugin-kind-b", plugins='plugins = ["plane.py"]'))
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    scn = jdsmc.load_scenario(sub / "plane.toml")
    assert type(scn.plant).kind == "plugin-kind-b"
    with pytest.raises(ConfigError, match="plugins = 'plane.py': must be a list of strings"):
        jdsmc.config.parse_scenario({"name": "x", "plugins": "plane.py"})


@pytest.mark.slow
def test_every_command_runs_a_vehicle_from_a_file_outside_the_package(tmp_path):
    """simulate in a process of its own (a fresh interpreter finds the plugin from the scenario alone); tune,
    margins, readiness and export through the CLI's entry point one after the other in one more process (they
    share its compiled programs, as a user's session would not, but each parses the scenario and loads the
    plugin itself); export's golden run (another process) unpickles the plane through JDSMC_PLUGINS."""
    scn = _write(tmp_path, "file-plane", plugins='plugins = ["plane.py"]')
    env = fast_compile_env({k: v for k, v in os.environ.items() if k != "JDSMC_PLUGINS"})  # nothing here depends on XLA's bits
    runs = [["simulate", "--scenario", str(scn), "--out", "sim"]], [
        ["tune", "--scenario", str(scn), "--out", "tune", "--no-baselines"],
        ["margins", "--scenario", str(scn), "--from", "tune/gains.json", "--out", "margins"],
        ["readiness", "--scenario", str(scn), "--from", "tune/gains.json", "--seeds", "8", "--out", "ready"],
        ["export", "--scenario", str(scn), "--from", "tune/gains.json", "--out", "c"]]
    for commands in runs:
        script = ("import sys; from jdsmc.cli import main\n"
                  f"for args in {commands!r}:\n"
                  "    rc = main(args)\n"
                  "    if rc: sys.exit(f'{args[0]}: exit {rc}')\n")
        proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, (commands, proc.stdout[-2000:], proc.stderr[-3000:])
    gains = json.loads((tmp_path / "tune" / "gains.json").read_text())
    assert gains["scenario"] == "file-plane-step"
    assert (tmp_path / "c" / "jdsmc_controller.c").exists() and (tmp_path / "c" / "golden.csv").exists()


@pytest.mark.slow
def test_the_cli_option_and_an_installed_entry_point_find_the_vehicle(tmp_path):
    plain = _write(tmp_path, "option-plane")  # no plugins key: the option names the file
    env = fast_compile_env({k: v for k, v in os.environ.items() if k != "JDSMC_PLUGINS"})  # nothing here depends on XLA's bits
    proc = subprocess.run([sys.executable, "-m", "jdsmc.cli", "simulate", "--plugin", "plane.py", "--scenario", str(plain), "--out", "o"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    proc = subprocess.run([sys.executable, "-m", "jdsmc.cli", "simulate", "--scenario", str(plain), "--out", "o2"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2 and "unknown plant kind 'option-plane'" in proc.stderr and "--plugin" in proc.stderr
    site = tmp_path / "site"  # an installed package: its dist-info declares the entry point
    (site / "ep_plane").mkdir(parents=True)
    (site / "ep_plane" / "__init__.py").write_text(VEHICLE.format(kind="ep-plane"))
    dist = site / "ep_plane-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-plane\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(textwrap.dedent("""\
        [jdsmc.plants]
        ep-plane = ep_plane
        """))
    ep_scn = tmp_path / "ep.toml"
    ep_scn.write_text(SCENARIO.format(kind="ep-plane", plugins=""))
    proc = subprocess.run([sys.executable, "-m", "jdsmc.cli", "simulate", "--scenario", str(ep_scn), "--out", "o3"], cwd=tmp_path,
                          env={**env, "PYTHONPATH": os.pathsep.join([str(site), env.get("PYTHONPATH", "")])}, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_a_plant_class_that_is_not_a_pytree_is_refused_at_registration_with_the_fix():
    """issue 50 item 7: a plant class without jax.tree_util.register_dataclass used to fail deep inside a compiled
    program ('Error interpreting argument to <function batch_metrics> ... path exp.plant')."""
    import dataclasses

    import jax.numpy as jnp

    @dataclasses.dataclass(frozen=True)
    class Bare(jdsmc.plants.Plant):
        kind = "test-bare-plant"
        M_a: float = -5.0

        def linearization(self):
            return jnp.array([[0.0, 1.0], [self.M_a, -0.5]]), jnp.array([0.0, -4.0])

    with pytest.raises(ConfigError, match=r"Bare is not a JAX pytree.*@jax.tree_util.register_dataclass.*from_equations"):
        jdsmc.plants.register(Bare)
    assert "test-bare-plant" not in jdsmc.plants.PLANTS


@pytest.mark.parametrize("declared, message", [((), r"returns mach, not declared in COLUMNS"), ((("q_bar", "psf"),), r"returns mach, not declared")])
def test_the_truths_columns_must_be_the_declared_ones(declared, message):
    """issue 50 item 7: columns observe() returns but COLUMNS does not declare went unchecked (fewer are fine: a
    vehicle's linear stand-in returns none of its columns)."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from jdsmc.plants import TruePlant

    class Observed(TruePlant):  # the linear truth with one extra output
        def observe(self, z):
            return {"mach": 6.0 + 0.0 * z[0]}

    @jax.tree_util.register_dataclass
    @dataclasses.dataclass(frozen=True)
    class Columned(jdsmc.plants.Plant):
        COLUMNS = declared

        def linearization(self):
            return jnp.array([[0.0, 1.0], [-5.0, -0.5]]), jnp.array([0.0, -4.0])

        def truth_at(self, T, lag_tau=None, *, norm_bound=None):
            t = super().truth_at(T, lag_tau, norm_bound=norm_bound)
            return Observed(*t)

    with pytest.raises(ConfigError, match=message):
        jdsmc.plants.true_plant(Columned(), 0.01)
    ok = type("Declared", (Columned,), {"COLUMNS": (("mach", "-"), ("q_bar", "psf"))})
    jdsmc.plants.true_plant(ok(), 0.01)  # the declared ones (or fewer): accepted
    jdsmc.plants.true_plant(jdsmc.load_scenario("missile-linear").plant, 0.005)  # the missile's linear truth: no mach, accepted


def test_a_users_plant_cannot_take_a_built_in_kind_by_accident():
    """issue 50: registering a user plant of kind 'missile' succeeded and broke every later load (the built-in was
    registered lazily); the built-ins are registered when jdsmc.plants is imported, so the clash is refused at once."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    @jax.tree_util.register_dataclass
    @dataclasses.dataclass(frozen=True)
    class Impostor(jdsmc.plants.Plant):
        kind = "missile"

        def linearization(self):
            return jnp.eye(2), jnp.ones(2)

    with pytest.raises(ConfigError, match="a plant kind 'missile' is already registered; pass replace=True"):
        jdsmc.plants.register(Impostor)
    assert jdsmc.plants.get("missile").__name__ == "MissilePlant" and jdsmc.load_scenario("missile").plant.kind == "missile"


def test_the_golden_run_of_a_plant_defined_in_main_says_why_it_is_op_by_op():
    """issue 50 item 3: with the plant defined in the script that runs export, the golden child could not import it
    and the export fell back to op by op without saying why (a failed child looked like any other)."""
    import dataclasses

    import jax
    import numpy as np

    from jdsmc.output._golden import _unimportable

    @jax.tree_util.register_dataclass
    @dataclasses.dataclass(frozen=True)
    class ScriptPlant(jdsmc.PitchPlant):
        pass

    ScriptPlant.__module__ = "__main__"
    why = _unimportable({"plant": ScriptPlant(), "x0": np.zeros(2)})
    assert why is not None and "ScriptPlant is defined in __main__" in why and "plugin" in why
    assert _unimportable({"plant": jdsmc.PitchPlant()}) is None


def test_a_static_plant_key_is_a_scenario_key_and_a_static_pytree_field(tmp_path):
    """key(..., static=True): a graph-changing [plant] key (here a substep count) that a scenario sets
    like any key, that is not a traced leaf, and whose values compile their own programs."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from jdsmc.common import key

    @jax.tree_util.register_dataclass
    @dataclasses.dataclass(frozen=True)
    class Stepped:
        gain: float = key(2.0, allowed="a number")
        steps: int = key(2, kind="int", allowed="in [1, 8]", ok=lambda v: 1 <= v <= 8, static=True)

        def run(self, x):
            for _ in range(self.steps):  # Python control flow on a static field: fine under jit
                x = self.gain * x
            return x

    p = Stepped()
    assert jax.tree.leaves(p) == [2.0]  # steps is not a leaf
    f = jax.jit(lambda p, x: p.run(x))
    assert float(f(p, jnp.asarray(1.0))) == 4.0 and float(f(dataclasses.replace(p, steps=3), jnp.asarray(1.0))) == 8.0
    fields = {fl.name: fl for fl in dataclasses.fields(Stepped)}
    assert fields["steps"].metadata["static"] is True and fields["steps"].metadata["key"].kind == "int"
    assert "static" not in fields["gain"].metadata
