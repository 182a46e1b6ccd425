"""Build the docs site: ``python docs/build.py [--out DIR]`` (default ``docs/_build``; serve ``DIR``).

Sphinx reads the repository's Markdown pages and notebooks as they are, with MyST (myst-parser,
myst-nb for the notebooks) under the Furo theme (``docs/conf.py``; the menu is ``docs/index.md``).
The API reference comes from the docstrings (autodoc with napoleon's Google-style sections); this
script writes its page, ``docs/_api/reference.md``, from the modules' ``__all__``. The build is
strict: any Sphinx warning fails it (a link to a page or a heading that does not exist, a missing
image, a page in no menu, a broken docstring), and then every local link of the built pages must
name a file of the site.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
#: The public API: every name in these modules' ``__all__``.
API = ["jdsmc", "jdsmc.laws", "jdsmc.plants", "jdsmc.config", "jdsmc.analysis", "jdsmc.output", "jdsmc.common", "tuning", "tuning.losses"]
#: The generated page (this script's own folder: written on every build, not kept in git).
REFERENCE = DOCS / "_api" / "reference.md"


def reference_page() -> str:
    """The API reference as a MyST page of autodoc directives; a name re-exported by a later module
    is documented once, where it first appears."""
    import importlib

    out = ["# API reference", "", "Every public name of " + ", ".join(f"`{m}`" for m in API) + ", from its docstring.", ""]
    seen: dict[int, str] = {}
    for mod in API:
        m = importlib.import_module(mod)
        names = list(getattr(m, "__all__", []))
        again = [n for n in names if id(getattr(m, n, None)) in seen]
        seen.update({id(getattr(m, n, None)): mod for n in names if not isinstance(getattr(m, n, None), (int, float, str, tuple, dict))})
        out += [f"## {mod}", "", "```{eval-rst}", f".. automodule:: {mod}", "   :members:"]
        out += ([f"   :exclude-members: {', '.join(again)}"] if again else []) + ["```", ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DOCS / "_build"), help="output directory (default docs/_build); serve it")
    a = ap.parse_args(argv)
    out = Path(a.out)
    refused = check_out(out)
    if refused:
        print(f"docs: --out {a.out}: {refused}", file=sys.stderr)
        return 2
    try:
        REFERENCE.parent.mkdir(exist_ok=True)
        REFERENCE.write_text(reference_page(), encoding="utf-8")
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        print(f"docs: cannot write {err.filename}: {err.strerror}; choose another --out", file=sys.stderr)
        return 1
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "-c", str(DOCS), str(ROOT), str(out)],
                          cwd=ROOT, stderr=subprocess.PIPE, text=True)
    if proc.returncode:
        oserror = re.search(r"^(?:\w+\.)*(?:OSError|PermissionError|FileNotFoundError|\w*Error): \[Errno \d+\] (.+)$", proc.stderr, re.M)
        if "Exception occurred" in proc.stderr and oserror:  # Sphinx's crash report on a write that failed: one line
            saved = re.search(r"saved in (\S+)", proc.stderr)
            print(f"docs: cannot write the site to {out}: {oserror.group(1)}; choose another --out"
                  + (f" (Sphinx's report: {saved.group(1).rstrip('.')})" if saved else ""), file=sys.stderr)
        else:
            sys.stderr.write(proc.stderr)
        return proc.returncode
    broken = broken_links(out)
    if broken:
        print("docs: links in the built site that lead nowhere:\n  " + "\n  ".join(broken), file=sys.stderr)
        return 1
    return 0


def check_out(out: Path) -> str | None:
    """Why ``out`` cannot take the site (``None``: it can): the repository or a folder above it, or a
    folder of the sources (``docs``, ``jdsmc``, ...) that holds files other than an earlier build's;
    an existing file."""
    o = out.resolve()
    if o == ROOT or ROOT.is_relative_to(o):
        return "the repository itself (or a folder above it): the site would be written into the sources; choose an empty folder"
    if o.is_relative_to(ROOT) and o.is_dir() and any(o.iterdir()) and not (o / ".buildinfo").exists():
        return (f"a folder of the sources ({o.relative_to(ROOT)}) that holds files of its own, not an earlier build of the site;"
                " choose an empty or new folder (default docs/_build)")
    if o.exists() and not o.is_dir():
        return "an existing file, not a folder"
    return None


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
