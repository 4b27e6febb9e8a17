"""Sphinx configuration of the API reference, built from the docstrings (numpydoc).

Build it with ``python -m sphinx -W -b html docs/api docs/api/_build`` (warnings are errors);
``tests/test_api_docs.py`` does so on every test run.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))

from adrswarm._version import __version__  # noqa: E402

project = "adrswarm"
author = "the adrswarm developers"
copyright = "the adrswarm developers"
release = version = __version__

extensions = ["sphinx.ext.autodoc", "numpydoc"]
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the docstrings state shapes and units
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
exclude_patterns = ["_build"]
html_theme = "alabaster"


# The docstrings' convention for parameters and fields is one line per name, ``name : what it
# is [units]``, continuation lines indented (docs/architecture.md); as reStructuredText those are
# definition lists, written out here before numpydoc reads the docstring.
_ITEM = re.compile(
    r"^(?P<indent> *)(?P<term>[A-Za-z_][\w.]*(?:\([^()]*\))?(?:(?:, | / )[A-Za-z_][\w.]*)*) : (?P<text>.*)$"
)


def _definition_lists(app, what, name, obj, options, lines):
    out: list[str] = []
    item = None  # indentation of the definition list being written
    for line in lines:
        m = _ITEM.match(line)
        if m is not None:
            if item is None and out and out[-1].strip():
                out.append("")
            out += [m["indent"] + m["term"], m["indent"] + "    " + m["text"]]
            item = len(m["indent"])
            continue
        if item is not None:
            text = line.strip()
            if text and len(line) - len(line.lstrip()) > item:  # a continuation of the definition
                out.append(" " * (item + 4) + text)
                continue
            if text:
                out.append("")
            item = None
        out.append(line)
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", _definition_lists, priority=400)  # before numpydoc (500)
