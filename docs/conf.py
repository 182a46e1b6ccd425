"""Sphinx settings of the docs site; ``python docs/build.py`` stages the pages and builds it."""

project = "jdsmc"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
html_theme = "alabaster"
html_extra_path = ["_extra"]  # the repository files the pages link to (figures, tables, scripts)
html_theme_options = {"description": "a differentiable simulator and gain tuner for discrete-time SMC", "page_width": "1100px"}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
exclude_patterns = ["_build"]
suppress_warnings = []
