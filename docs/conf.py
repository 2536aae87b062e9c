"""Sphinx configuration of the PRT Bake manual (`make docs` builds it into out/docs).

The pages are Markdown (MyST-Parser), so they read the same on GitHub. The build runs
with ``-W --keep-going -n``: every warning fails it, a broken link among them (MyST's
``myst.xref_missing`` for a page, an anchor or a file that is not there). A link to a
file of the repository outside docs/ (``../tests/bench/x.py``) puts that file in the
site as a download, and fails the build if the file does not exist; a link to a
Markdown file outside docs/ (``../CHANGELOG.md``) is made such a download too, rather
than a page reference Sphinx cannot resolve. docs/reference/ is written by
tests/scripts/gen_docs.py first. docs/development.md says why Sphinx.
"""

import pathlib
import re
import sys

DOCS = pathlib.Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # `import prt` for the API reference (prt/ never imports bpy)

project = "PRT Bake"
author = "PRT Bake developers"
copyright = "PRT Bake developers, GPL-3.0-or-later"
release = re.search(r'^version = "(.*)"', (ROOT / "blender_manifest.toml").read_text(), re.M).group(1)
version = release

extensions = ["myst_parser", "sphinx.ext.autodoc"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["requirements.txt"]
myst_heading_anchors = 4  # GitHub's #heading-anchors resolve, and are checked
myst_enable_extensions = ["dollarmath", "deflist"]
suppress_warnings: list[str] = []  # none: every warning fails the build

autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the signatures carry them; the docstrings say what they mean

# -n: a Python cross-reference that resolves nowhere warns; the third-party types in the
# core's signatures have no pages here
nitpick_ignore_regex = [("py:class", r"(numpy|collections\.abc|typing)\..*")]

html_theme = "furo"
html_title = f"PRT Bake {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
html_theme_options = {"navigation_with_keys": True}

_OUTSIDE_MD = re.compile(r"\[([^\]\n]+)\]\((\.\./[^)\s#]+\.md)\)")


def _outside_markdown(app, docname, source):
    """[text](../X.md) -> a download of X.md (checked: a missing file warns, and fails)."""
    here = (DOCS / docname).parent

    def link(m):
        outside = DOCS not in (here / m.group(2)).resolve().parents
        return "{download}" + f"`{m.group(1)} <{m.group(2)}>`" if outside else m.group(0)

    source[0] = _OUTSIDE_MD.sub(link, source[0])


def _plain_bars(app, what, name, obj, options, lines):
    """The core's docstrings write |x| for absolute values, not reST substitutions."""
    lines[:] = [re.sub(r"(?<!\\)\|", r"\\|", line) for line in lines]


def setup(app):
    app.connect("source-read", _outside_markdown)
    app.connect("autodoc-process-docstring", _plain_bars)
