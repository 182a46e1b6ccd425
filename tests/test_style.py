"""The project's own lint configuration (pyproject.toml [tool.ruff]) holds for the whole tree."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_check_is_clean():
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:  # the [test] extra installs it; a bare environment says so instead of passing silently
        pytest.fail("ruff is not installed: pip install -e '.[test]'")
    proc = subprocess.run([ruff, "check", "."], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_no_message_formats_an_exception_with_or():
    """issue 50: `({err or 'Ctrl-C'})` printed '()' for a Ctrl-C: an exception is always true, its text may be
    empty; `str(err) or ...` is meant. Every f-string of the package, read by ast."""
    import ast

    bad = []
    for path in [*ROOT.glob("jdsmc/**/*.py"), *ROOT.glob("tuning/**/*.py")]:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FormattedValue) and isinstance(node.value, ast.BoolOp) and isinstance(node.value.op, ast.Or):
                first = node.value.values[0]
                if isinstance(first, ast.Name) and first.id in ("err", "e", "exc", "error"):
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not bad, bad
