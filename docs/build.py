"""Build the docs site: ``python docs/build.py [--out DIR]`` (default ``docs/_build``; serve ``DIR``).

The guide pages are the Markdown files of ``docs/`` (and the benchmarks' README), the notebooks
are ``benchmarks/notebooks/*.ipynb``, the API reference comes from the docstrings (Sphinx autodoc
with the Google/NumPy-style sections of napoleon). Each Markdown page is converted with
Python-Markdown and handed to Sphinx as a page of its own, so the site has one toctree, one search
and one theme. The build is strict: a relative link to a file that does not exist, a link to a
heading that does not exist, an image that is missing, or any Sphinx warning (a broken docstring
among them) fails it with the list of what is wrong.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
#: The guide, in reading order: (source relative to the repository, page name); the menu shows each page's title.
PAGES = [
    ("docs/model.md", "model"),
    ("docs/commands.md", "commands"),
    ("docs/scenarios.md", "scenarios"),
    ("docs/api.md", "api"),
    ("docs/laws.md", "laws"),
    ("docs/reproduction.md", "reproduction"),
    ("docs/robust-tuning.md", "robust-tuning"),
    ("docs/comparison.md", "comparison"),
    ("docs/envelope.md", "envelope"),
    ("docs/actuator.md", "actuator"),
    ("docs/margins.md", "margins"),
    ("docs/readiness.md", "readiness"),
    ("docs/nonlinear.md", "nonlinear"),
    ("docs/missile.md", "missile"),
    ("docs/add-a-vehicle.md", "add-a-vehicle"),
    ("docs/export.md", "export"),
    ("docs/performance.md", "performance"),
    ("docs/reliability.md", "reliability"),
    ("docs/design.md", "design"),
    ("benchmarks/README.md", "benchmarks"),
    ("benchmarks/LOG.md", "benchmarks-log"),
    ("CHANGELOG.md", "changelog"),
]
#: The public API: every name in these modules' ``__all__``.
API = ["jdsmc", "jdsmc.laws", "jdsmc.plants", "jdsmc.requirements", "jdsmc.probability", "jdsmc.export", "jdsmc.golden", "jdsmc.interop", "jdsmc.truth", "jdsmc.margins", "jdsmc.results", "jdsmc.errors", "tuning"]


def slug(text: str) -> str:
    """A heading's anchor as GitHub makes it (lower case, punctuation dropped, spaces to hyphens)."""
    text = re.sub(r"<[^>]+>", "", text).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def headings(md: str) -> set[str]:
    body = re.sub(r"```.*?```", "", md, flags=re.S)
    return {slug(m.group(2)) for m in re.finditer(r"^(#{1,6})\s+(.*?)\s*#*\s*$", body, flags=re.M)}


class Site:
    def __init__(self):
        self.problems: list[str] = []
        self.page_of = {(ROOT / src).resolve(): name for src, name in PAGES}
        self.assets: set[Path] = set()

    def link(self, src: Path, target: str) -> str:
        """The site's URL for ``target`` as written in ``src``; records what is broken."""
        if re.match(r"^[a-z]+:", target) or target.startswith("//"):
            return target
        path, _, anchor = target.partition("#")
        dest = (src.parent / path).resolve() if path else src.resolve()
        if path and not dest.exists():
            self.problems.append(f"{src.relative_to(ROOT)}: link to {target}: no such file")
            return target
        if anchor and dest.suffix == ".md" and anchor not in headings(dest.read_text(encoding="utf-8")):
            self.problems.append(f"{src.relative_to(ROOT)}: link to {target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
        if dest in self.page_of:
            return f"{self.page_of[dest]}.html" + (f"#{anchor}" if anchor else "")
        if dest.suffix == ".ipynb":
            return f"notebooks/{dest.stem}.html"
        if dest.is_file():
            self.assets.add(dest)  # a figure, a source file, a table: copied into the site at its path in the repository
        return "_repo/" + str(dest.relative_to(ROOT)) + ("/" if dest.is_dir() else "")

    def markdown_html(self, src: Path, text: str, *, depth: int = 0) -> str:
        """``text`` (Markdown written in ``src``) as HTML for a page ``depth`` folders below the site's root."""
        import markdown

        def repl(m):
            url = self.link(src, m.group(2))
            if depth and not re.match(r"^([a-z]+:|//|#)", url):
                url = "../" * depth + url
            return f"{m.group(1)}({url})"

        # rewrite the targets of [text](target) and ![alt](target), outside code
        parts = re.split(r"(```.*?```|`[^`\n]*`)", text, flags=re.S)
        parts = [p if p.startswith("`") else re.sub(r"(!?\[[^\]]*\])\(([^)\s]+)\)", repl, p) for p in parts]
        md = markdown.Markdown(extensions=["tables", "fenced_code", "toc", "sane_lists"], extension_configs={"toc": {"slugify": lambda v, sep: slug(v)}})
        return md.convert("".join(parts))


def rst_page(title: str, html: str) -> str:
    body = "\n".join("   " + line for line in html.splitlines())
    bar = "=" * max(len(title), 3)
    return f"{title}\n{bar}\n\n.. raw:: html\n\n{body}\n"


def notebook_html(nb_path: Path, site: Site) -> str:
    from pygments import highlight
    from pygments.formatters import HtmlFormatter
    from pygments.lexers import PythonLexer

    nb = json.loads(nb_path.read_text(encoding="utf-8"))
    out = []
    for cell in nb["cells"]:
        src = "".join(cell["source"])
        if cell["cell_type"] == "markdown":
            out.append(site.markdown_html(nb_path, src, depth=1))
        elif cell["cell_type"] == "code":
            out.append(highlight(src, PythonLexer(), HtmlFormatter(cssclass="highlight")))
            for o in cell.get("outputs", []):
                text = "".join(o.get("text", "")) or "".join(o.get("data", {}).get("text/plain", ""))
                if text:
                    out.append("<pre class=\"output\">" + text.replace("&", "&amp;").replace("<", "&lt;") + "</pre>")
    return "\n".join(out)


def stage(dest: Path) -> Site:
    """Write the Sphinx source tree into ``dest``."""
    site = Site()
    if dest.exists():
        shutil.rmtree(dest)
    (dest / "notebooks").mkdir(parents=True)
    toc = []
    for src, name in PAGES:
        path = ROOT / src
        text = path.read_text(encoding="utf-8")
        m = re.match(r"#\s+(.*)\n", text)
        title = m.group(1).strip() if m else name
        body = text[m.end():] if m else text
        (dest / f"{name}.rst").write_text(rst_page(title, site.markdown_html(path, body)), encoding="utf-8")
        toc.append(name)
    nbs = sorted((ROOT / "benchmarks" / "notebooks").glob("*.ipynb"))
    for nb in nbs:
        (dest / "notebooks" / f"{nb.stem}.rst").write_text(rst_page(f"Notebook: {nb.stem.replace('_', ' ')}", notebook_html(nb, site)), encoding="utf-8")
    readme = ROOT / "README.md"
    site.page_of[readme.resolve()] = "index"
    intro = site.markdown_html(readme, readme.read_text(encoding="utf-8").split("\n", 1)[1])
    api = ["API reference", "=============", "", "Every public name of " + ", ".join(f"``{m}``" for m in API) + ", from its docstring.", ""]
    import importlib

    seen: dict[int, str] = {}
    for mod in API:  # a name re-exported by a later module is documented once, where it first appears
        m = importlib.import_module(mod)
        names = list(getattr(m, "__all__", []))
        again = [n for n in names if id(getattr(m, n, None)) in seen]
        seen.update({id(getattr(m, n, None)): mod for n in names if not isinstance(getattr(m, n, None), (int, float, str, tuple, dict))})
        api += [mod, "-" * len(mod), "", f".. automodule:: {mod}", "   :members:"] + ([f"   :exclude-members: {', '.join(again)}"] if again else []) + [""]
    (dest / "reference.rst").write_text("\n".join(api), encoding="utf-8")
    index = ["jdsmc", "=====", "", ".. toctree::", "   :maxdepth: 1", "   :caption: Guide", ""]
    index += [f"   {n}" for n in toc] + ["", ".. toctree::", "   :maxdepth: 1", "   :caption: Notebooks", ""]
    index += [f"   notebooks/{nb.stem}" for nb in nbs] + ["", ".. toctree::", "   :maxdepth: 2", "   :caption: Reference", "", "   reference", ""]
    index += [".. raw:: html", ""] + ["   " + line for line in intro.splitlines()] + [""]
    (dest / "index.rst").write_text("\n".join(index), encoding="utf-8")
    for asset in site.assets:
        target = dest / "_extra" / "_repo" / asset.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(asset, target)
    (dest / "_extra").mkdir(exist_ok=True)
    shutil.copy2(DOCS / "conf.py", dest / "conf.py")
    return site


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DOCS / "_build"), help="output directory (default docs/_build); serve it")
    a = ap.parse_args(argv)
    out = Path(a.out)
    src = out.parent / (out.name + "-src")
    site = stage(src)
    if site.problems:
        print("docs: broken links:\n  " + "\n  ".join(site.problems), file=sys.stderr)
        return 1
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(src), str(out)], cwd=ROOT)
    if proc.returncode:
        return proc.returncode
    broken = broken_links(out)
    if broken:
        print("docs: links in the built site that lead nowhere:\n  " + "\n  ".join(broken), file=sys.stderr)
        return 1
    return 0


def broken_links(site: Path) -> list[str]:
    """Every local ``href`` and ``src`` of the built pages that names no file of the site."""
    bad = []
    for page in site.rglob("*.html"):
        for url in re.findall(r'(?:href|src)="([^"]*)"', page.read_text(encoding="utf-8")):
            path = url.split("#")[0].split("?")[0]
            if not path or re.match(r"^([a-z]+:|//)", url):
                continue
            if not (page.parent / path).exists():
                bad.append(f"{page.relative_to(site)}: {url}")
    return sorted(set(bad))


if __name__ == "__main__":
    sys.exit(main())
