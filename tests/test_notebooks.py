"""Every benchmark notebook executes (at a small size: JDSMC_NB_SMALL=1) so none of them rots."""

import os
from pathlib import Path

import nbformat
import pytest
from conftest import compile_fast
from nbclient import NotebookClient

NB_DIR = Path(__file__).resolve().parents[1] / "benchmarks" / "notebooks"
NOTEBOOKS = sorted(NB_DIR.glob("*.ipynb"))


def test_notebooks_are_stored_without_outputs():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_notebooks", NB_DIR / "make_notebooks.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    assert {p.name for p in NOTEBOOKS} == set(maker.NOTEBOOKS)  # every notebook is generated, none is stale
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), path.name


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
@pytest.mark.slow
def test_notebook_executes(path, monkeypatch):
    import jax

    monkeypatch.setenv("JDSMC_NB_SMALL", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("XLA_FLAGS", compile_fast(os.environ.get("XLA_FLAGS", "")))  # as the suite's own process (conftest.py)
    if jax.config.jax_compilation_cache_dir:  # the kernels of this worker share a compilation cache (tests/conftest.py)
        # one folder per worker: a kernel's JAX writes its entries in place (jdsmc's whole writes need its CLI)
        monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", f"{os.environ['JDSMC_XLA_CACHE']}-kernels-{os.environ.get('PYTEST_XDIST_WORKER', 'main')}")
        monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NB_DIR)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
    os.environ.pop("JDSMC_NB_SMALL", None)
