"""Sphinx configuration of the flonon_ti reference site.

Build it from the repository root with

    python -m sphinx -W --keep-going -b html docs /tmp/site

(``pip install -e ".[docs]"`` brings what it needs).  ``tests/test_docs.py``
runs the same build with warnings as errors.
"""

import inspect
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)        # a checkout serves flonon_ti without an install

import flonon_ti  # noqa: E402

project = "flonon_ti"
author = "flonon_ti contributors"
copyright = "2026, flonon_ti contributors"
release = version = flonon_ti.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinxarg.ext",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
templates_path = []
html_theme = "alabaster"
html_static_path = []

# numpy-style sections of the existing docstrings, rendered as field lists.
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
# An "Attributes" section is a list like "Parameters" (names in bold, no
# object entries): autodoc documents the members themselves once.
napoleon_custom_sections = [("Attributes", "params_style")]
napoleon_preprocess_types = False

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True}

myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# Broken cross-references fail the build.  Free-form types in docstrings
# ("array_like", "(E, N)", "default None") are not names, so only a class
# reference that names this package is checked; every other role is.
nitpicky = True
nitpick_ignore_regex = [("py:class", r"(?!flonon_ti\.|fl\.).*")]


def _resolve_package_name(app, env, node, contnode):
    """``fl.X`` is ``flonon_ti.X``; a name re-exported by a package resolves to its documented entry."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    if target.startswith("fl."):
        target = "flonon_ti." + target[3:]
    last = target.rsplit(".", 1)[-1]
    domain = env.get_domain("py")
    for candidate in (target, f"flonon_ti.{last}", f"flonon_ti.continuum.{last}"):
        if candidate in domain.objects:
            return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], candidate, node, contnode)
    return None


def _undocumented(app, what, name, obj, skip, options):
    """A public member without a docstring is a warning (so an error under -W), not a silent omission."""
    if not name.startswith("_") and what in ("module", "class") and skip \
            and (inspect.isfunction(obj) or inspect.isclass(obj)) and not inspect.getdoc(obj):
        from sphinx.util import logging
        logging.getLogger(__name__).warning("public %s member %r has no docstring", what, name)
    return None


SECTIONS = {"Parameters", "Other Parameters", "Attributes", "Returns", "Yields", "Raises", "Warns"}
ENTRY = re.compile(r"^(\s*)([A-Za-z_*][\w*, ]*) : (.*)$")
PROSE = re.compile(r"\b(the|a|an|if|for|where|each|what|when|is|are)\b")


def _is_prose(text):
    text = text.strip()
    return (text.endswith((".", ";", ",", ":")) or "``" in text or len(text.split()) > 8
            or PROSE.search(text) is not None)


def _house_entries(app, what, name, obj, options, lines):
    """Entries written ``name : what it is`` on one line become numpy's name line and description.

    Many docstrings here give an attribute's or parameter's meaning on its name
    line; numpy style would read that text as a type.
    """
    section, base = None, None
    out = []
    for i, line in enumerate(lines):
        following = lines[i + 1] if i + 1 < len(lines) else ""
        if following.strip() and set(following.strip()) == {"-"} and line.strip():
            section, base = line.strip(), len(line) - len(line.lstrip())
            out.append(line)
            continue
        m = ENTRY.match(line)
        if section in SECTIONS and m and len(m.group(1)) == base and _is_prose(m.group(3)):
            out += [m.group(1) + m.group(2), m.group(1) + "    " + m.group(3)]
        else:
            out.append(line)
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", _house_entries, priority=100)     # before napoleon
    app.connect("missing-reference", _resolve_package_name)
    app.connect("autodoc-skip-member", _undocumented)
