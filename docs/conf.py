"""Sphinx settings of the docs site (``python docs/build.py``): the Markdown pages and the notebooks
are read as they are, by MyST (myst-parser, through myst-nb for the notebooks, which are shown with
their saved outputs, not executed), under the Furo theme. The source directory is the repository
(the pages link to each other and to its files by their paths there); ``docs/index.md`` holds the
menu. Any warning fails the build (``-W``): a link to a page or heading that does not exist, a
missing image, a page in no menu, a broken docstring."""

project = "jdsmc"
extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.napoleon"]
root_doc = "docs/index"
html_theme = "furo"
html_title = "jdsmc"
html_extra_path = ["site-root"]  # index.html at the site's root: a pointer to docs/index.html
#: What the site is made of (paths in the repository); nothing else there is read.
include_patterns = ["README.md", "CHANGELOG.md", "docs/*.md", "docs/*/*.md", "docs/_api/*.md", "benchmarks/README.md", "benchmarks/LOG.md",
                    "benchmarks/notebooks/*.ipynb"]
exclude_patterns = ["docs/_build/**", ".venv/**", "**/.ipynb_checkpoints/**"]
myst_heading_anchors = 4  # [text](page.md#a-heading) as GitHub writes the anchor
myst_enable_extensions = ["colon_fence"]
nb_execution_mode = "off"  # the notebooks' saved outputs (tests/test_notebooks.py runs them)
autodoc_member_order = "bysource"
autodoc_typehints = "description"
napoleon_google_docstring = True
napoleon_numpy_docstring = False


def _tables_are_orphans(app, docname, source):
    """The generated tables beside the pages (``docs/<page>/*.md``, written by the benchmarks) are
    linked from their page, not listed in the menu: mark them so."""
    if docname.startswith("docs/") and docname.count("/") == 2 and not docname.startswith("docs/_api/"):
        source[0] = "---\norphan: true\n---\n" + source[0]


def setup(app):
    app.connect("source-read", _tables_are_orphans)
