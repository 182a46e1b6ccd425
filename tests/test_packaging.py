"""The wheel as a user installs it: built, installed without ``-e`` into a fresh venv, run from outside the checkout.

Every other test imports the editable install; this one is the only check that the wheel carries
every package (``jdsmc.cli``, ``jdsmc.plants``, ``jdsmc.vehicles``, ...), the built-in scenarios and
``py.typed``. The fresh venv gets the dependencies of the test environment through a ``.pth``
file naming its site-packages (no download, and the editable jdsmc is not visible: a ``.pth``
entry's own ``.pth`` files are not processed), so what it imports as jdsmc is the wheel alone.
"""

import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # subprocesses: not in the fast lane

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
                   check=True, capture_output=True, cwd=out)
    (whl,) = out.glob("jdsmc-*.whl")
    return whl


def test_the_wheel_carries_every_package_and_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    packages = {str(p.parent.relative_to(ROOT)) for p in ROOT.glob("jdsmc/**/__init__.py")} | {"tuning"}
    for pkg in packages:
        assert f"{pkg}/__init__.py" in names, pkg
    assert "jdsmc/py.typed" in names and "tuning/py.typed" in names
    scenarios = {p.name for p in (ROOT / "jdsmc" / "scenarios").glob("*.toml")}
    assert scenarios and all(f"jdsmc/scenarios/{s}" in names for s in scenarios)
    assert not any(n.startswith(("tests/", "examples/", "benchmarks/")) for n in names)


def test_the_wheel_installs_and_runs_outside_the_checkout(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)  # ensurepip: offline, from the interpreter's own bundle
    py = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "test-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)], check=True, capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {"PATH": f"{env_dir / 'bin'}:/usr/bin:/bin", "HOME": str(tmp_path), "JAX_PLATFORMS": "cpu"}
    where = subprocess.run([str(py), "-c", "import jdsmc, tuning, jdsmc.cli; print(jdsmc.__file__); print(tuning.__file__);"
                            " print(len(jdsmc.plants.names()))"], check=True, capture_output=True, text=True, cwd=work, env=env)
    files = where.stdout.split()
    assert all(str(site) in f for f in files[:2]), where.stdout  # the wheel's, not the checkout's
    main = [str(env_dir / "bin" / "jdsmc")]  # the console script the wheel installs
    help_ = subprocess.run([*main, "--help"], capture_output=True, text=True, cwd=work, env=env)
    assert help_.returncode == 0 and "simulate" in help_.stdout, help_.stderr
    sim = subprocess.run([*main, "simulate", "--scenario", "paper-fig7", "--out", str(work / "sim")], capture_output=True, text=True,
                         cwd=work, env=env, timeout=300)
    assert sim.returncode == 0, sim.stderr
    assert (work / "sim" / "metrics.json").is_file()
