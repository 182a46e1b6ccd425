"""The documentation is true and builds: the site builds strictly, its link check fails on a broken
link, the README's Python example runs, the names docs/design.md and the README cite exist, and no
user-facing page carries internal process words."""

import importlib
import math
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
USER_FACING = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _build_module():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        return importlib.import_module("build")
    finally:
        sys.path.pop(0)


@pytest.mark.slow
def test_docs_site_builds_with_warnings_as_errors(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "build.py"), "--out", str(tmp_path / "site")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    site = tmp_path / "site"
    for page in ("index", "README", "docs/index", "docs/model", "docs/scenarios", "docs/api", "docs/_api/reference", "benchmarks/README",
                 "benchmarks/notebooks/gain_tuning", "docs/comparison/robust"):
        assert (site / f"{page}.html").exists(), page
    ref = (site / "docs" / "_api" / "reference.html").read_text(encoding="utf-8")
    for name in ("jdsmc.monte_carlo", "tuning.tune", "tuning.heldout_report", "tuning.margins", "jdsmc.Law", "jdsmc.laws.get"):
        assert f'id="{name}"' in ref, name  # every public function is in the API reference
    assert any(p.name.startswith("robust") and p.suffix == ".png" for p in (site / "_images").iterdir())  # the figures come along
    assert "furo" in (site / "docs" / "model.html").read_text(encoding="utf-8").lower()  # the maintained theme


@pytest.mark.slow
def test_the_build_fails_on_broken_links_anchors_and_images(tmp_path):
    """The strict checks of docs/conf.py (MyST under -W) on a page with each kind of break, and the
    check of the built pages' local links."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# t\n\n[ok](other.md) [good](other.md#a-heading) [gone](nope.md)"
                                               " [bad anchor](other.md#no-such-heading) ![fig](missing.png)\n\n```{toctree}\nother\n```\n")
    (tmp_path / "docs" / "other.md").write_text("# other\n\n## A heading\n")
    (tmp_path / "conf.py").write_text(f"exec(open({str(ROOT / 'docs' / 'conf.py')!r}).read())\ninclude_patterns = ['docs/*.md']\nhtml_extra_path = []\n")
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "-c", str(tmp_path), str(tmp_path),
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    err = proc.stderr
    assert "'nope.md'" in err and "no-such-heading" in err and "missing.png" in err and "a-heading" not in err, err
    build = _build_module()
    (tmp_path / "b" / "sub").mkdir(parents=True)  # and the check of the built pages
    (tmp_path / "b" / "a.html").write_text('<a href="sub/b.html#x">b</a> <img src="gone.png"> <a href="https://x.org">x</a> <a href="#top">t</a>')
    (tmp_path / "b" / "sub" / "b.html").write_text('<a href="../a.html">a</a> <a href="a.html">wrong level</a>')
    assert build.broken_links(tmp_path / "b") == ["a.html: gone.png", "sub/b.html: a.html"]


def test_every_docs_page_is_in_the_site():
    """docs/index.md's menu lists every page of docs/ (a page in no menu also fails the build)."""
    menu = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    listed = set(re.findall(r"^([\w./-]+)$", menu, flags=re.M))
    pages = {p.stem for p in (ROOT / "docs").glob("*.md") if p.stem != "index"}
    assert pages <= listed, sorted(pages - listed)
    for extra in ("../README", "../benchmarks/README", "../CHANGELOG"):
        assert extra in listed


def test_no_issue_numbers_or_process_words_in_user_facing_text():
    bad = re.compile(r"\bissues? \d+|\bissue-\d+|\(issue\b|reliability round|\bthis round\b", re.I)
    hits = [f"{p.relative_to(ROOT)}:{i + 1}: {line.strip()}" for p in USER_FACING for i, line in enumerate(p.read_text(encoding="utf-8").splitlines()) if bad.search(line)]
    assert not hits, "\n".join(hits)


def test_the_readme_stays_one_screen_of_essentials():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 90 and len(text) < 8_000
    table = (ROOT / "docs" / "commands.md").read_text(encoding="utf-8")  # the command table is complete
    assert set(re.findall(r"^\| `jdsmc ([a-z-]+)` \|", table, flags=re.M)) == set(_commands())


def _commands() -> list[str]:
    from jdsmc.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return list(sub.choices)


def test_names_the_design_notes_cite_exist():
    """Every dotted name in backticks in docs/design.md that starts with jdsmc. or tuning. resolves
    to a module or an attribute (the notes follow the code)."""
    text = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    missing = []
    for name in sorted(set(re.findall(r"`((?:jdsmc|tuning)(?:\.[A-Za-z_]\w*)+)", text))):
        parts = name.split(".")
        for i in range(len(parts), 0, -1):  # the longest importable prefix, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:i]))
            except ImportError:
                continue
            try:
                for attr in parts[i:]:
                    obj = getattr(obj, attr)
            except AttributeError:
                missing.append(name)
            break
        else:
            missing.append(name)
    assert not missing, missing


def test_paths_the_readme_cites_exist():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for path in re.findall(r"\]\(([^)#:]+)", text):
        assert (ROOT / path).exists(), path
    for path in re.findall(r"^    ((?:jdsmc|tuning|benchmarks|docs|examples|tests)(?:/[\w.]*)*)/?\s", text, flags=re.M):
        assert (ROOT / path).exists(), path


@pytest.mark.slow
def test_the_readme_python_example_runs(tmp_path):
    """As a user runs it: `python example.py` in a fresh interpreter (float32, XLA's defaults), not
    in this process (float64, strict promotion, compiled fast: tests/conftest.py)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, flags=re.S).group(1)
    assert len(code.strip().splitlines()) <= 12
    f = tmp_path / "example.py"
    f.write_text(code)
    proc = subprocess.run([sys.executable, str(f)], cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    printed = proc.stdout.split()
    # alpha at the end, the mean IAE, the tuned gains, the upper gain margin (dB; inf where there is no bound)
    assert len(printed) >= 4 and all(math.isfinite(float(v)) for v in printed[:2]) and float(printed[-1]) > 0, proc.stdout


def test_every_public_function_documents_its_arguments_and_result():
    """As optax does: an Args section (units, shapes) and a Returns (or Raises) section."""
    import inspect

    import jdsmc
    import tuning

    missing = []
    for mod in (jdsmc, tuning):
        for name in mod.__all__:
            f = getattr(mod, name)
            if inspect.isclass(f) and (f.__doc__ or "").startswith(f.__name__ + "("):  # a dataclass's generated signature, no docstring
                missing.append(f"{mod.__name__}.{name}")
            if not inspect.isfunction(f):
                continue
            doc = f.__doc__ or ""
            if inspect.signature(f).parameters and "Args:" not in doc or not ("Returns:" in doc or "Raises:" in doc):
                missing.append(f"{mod.__name__}.{name}")
    assert not missing, missing


#: What a line of code in the docs starts with (an indented block of these must render as code).
_CODE_START = ("jdsmc ", "python", ".venv/", "pip ", "bash ", "import ", "from ", "cd ", "JDSMC_", "HYPOTHESIS_", "git ", "time ")


def _markdown_problems(text: str) -> list[str]:
    """A table row whose cell count differs from its header's (a ``|`` inside a cell must be ``\\|``), and
    an indented code block that CommonMark reads as a list item's paragraph (it needs the item's content
    indent plus four spaces, or a fence)."""
    problems, lines = [], text.split("\n")
    fenced, item_indent, header_cells, prev_blank = False, None, None, True
    for n, line in enumerate(lines, 1):
        stripped = line.strip()
        if stripped.startswith(("```", "~~~")):
            fenced = not fenced
            if item_indent is not None and len(line) - len(line.lstrip(" ")) < item_indent:
                item_indent = None  # a fence at the margin ends the list
            continue
        if fenced:
            continue
        if stripped.startswith("|"):
            cells = len(re.split(r"(?<!\\)\|", stripped.strip("|")))
            if header_cells is None:
                header_cells = cells
            elif cells != header_cells:
                problems.append(f"line {n}: a table row of {cells} cells under a header of {header_cells} (escape | inside a cell as \\|)")
        else:
            header_cells = None
        indent = len(line) - len(line.lstrip(" "))
        item = re.match(r"^(\s*)([-*+]|\d+[.)])\s+", line)
        if item:
            item_indent = len(item.group(0))
        elif stripped and item_indent is not None and indent < item_indent and not prev_blank:
            pass  # a lazy continuation line of the item
        elif stripped and item_indent is not None and indent < item_indent:
            item_indent = None  # the list ended
        if (stripped and prev_blank and item_indent is not None and not item and item_indent <= indent < item_indent + 4
                and stripped.startswith(_CODE_START)):
            problems.append(f"line {n}: an indented block after a list item is read as its paragraph, not code: fence it")
        prev_blank = not stripped
    return problems


def test_the_markdown_renders_as_written_tables_and_code_blocks():
    pages = [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    found = {p.relative_to(ROOT).as_posix(): _markdown_problems(p.read_text(encoding="utf-8")) for p in pages}
    assert {k: v for k, v in found.items() if v} == {}


def test_the_markdown_check_sees_a_split_table_row_and_a_list_swallowed_code_block():
    bad = "| a | b |\n| --- | --- |\n| `|x|` | y |\n\n- an item\n  more\n\n    jdsmc tune --out x\n"
    assert len(_markdown_problems(bad)) == 2
    good = "| a | b |\n| --- | --- |\n| `\\|x\\|` | y |\n\n- an item\n\n```\njdsmc tune --out x\n```\n\n    jdsmc tune\n"
    assert _markdown_problems(good) == []


def test_the_docs_build_refuses_to_write_the_site_into_the_sources(tmp_path):
    """issue 50: `docs/build.py --out docs` wrote the site into the sources, `--out .` too."""
    build = ROOT / "docs" / "build.py"
    for out, why in ((".", "the repository itself"), ("docs", "a folder of the sources (docs) that holds files of its own"),
                     ("jdsmc", "a folder of the sources (jdsmc)"), ("README.md", "an existing file")):
        r = subprocess.run([sys.executable, str(build), "--out", out], cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and why in r.stderr and len(r.stderr.strip().splitlines()) == 1, (out, r.stderr)
    docs_build = runpy.run_path(str(build))  # its functions, without running main
    assert docs_build["check_out"](tmp_path / "new") is None and docs_build["check_out"](tmp_path) is None
