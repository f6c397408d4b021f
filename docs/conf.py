"""Sphinx configuration of the ssmm_pin manual (MyST Markdown pages, furo theme).

Built as ``sphinx-build -W --keep-going -b html docs docs/_build/html``; ``tests/test_docs.py``
runs that build, with warnings as errors, in the test suite.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # the checkout's ssmm_pin, also when it is not installed
sys.path.insert(0, str(DOCS / "_ext"))

project = "ssmm_pin"
author = "the ssmm_pin authors"
copyright = "2026, the ssmm_pin authors"  # noqa: A001 (Sphinx's name)

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinxarg.ext",
    "live_refs",  # docs/_ext: a reference to ssmm_pin code resolves only if the object exists
]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "results"]  # results/: measured data (reports, tables) the pages cite
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

html_theme = "furo"
html_title = "ssmm_pin"
html_static_path = ["_static"]

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = False

# Every cross-reference must find its target: a renamed or removed name fails the -W build.
nitpicky = True
#: Third-party names, from type hints and docstrings, that cannot resolve: the manual has no
#: intersphinx (the build runs offline), so the Python, NumPy, CasADi, Pinocchio, ProxSuite,
#: MuJoCo and meshcat documentation is not linked (``Event``: threading's, in a type hint). ssmm_pin's own names are never ignored (docs/_ext/live_refs.py).
nitpick_ignore_regex = [
    ("py:.*", r"(pathlib\.)?Path"),
    ("py:.*", r"(abc|collections\.abc|threading|time|xml\.etree\.ElementTree|typing)\..+"),
    ("py:.*", r"(numpy|np|casadi|ca|pinocchio|pin|proxsuite|mujoco|meshcat)\..+"),
    ("py:.*", r"(threading\.)?Event"),
]

#: The pages of this manual at the top of docs/. Any other top-level page (a topic added beside
#: them) is listed under "More topics" on the front page, so that it is in a toctree.
OWN_PAGES = {"index", "getting-started", "results", "deviations", "changelog"}
MORE_TOPICS = "<!-- more topics -->"


def more_topics(app, docname, source):
    """Fill the front page's "More topics" toctree with the top-level pages not listed above."""
    if docname != "index":
        return
    extra = sorted(p.stem for p in DOCS.glob("*.md") if p.stem not in OWN_PAGES)
    block = "```{toctree}\n:caption: More topics\n:maxdepth: 1\n\n" + "\n".join(extra) + "\n```\n" if extra else ""
    source[0] = source[0].replace(MORE_TOPICS, block)


def setup(app):
    app.connect("source-read", more_topics)
