"""The reference site builds from docs/ with warnings as errors.

A public name without a docstring, a broken cross-reference or a malformed
docstring is a warning of the build (docs/conf.py), so it fails here.
"""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")

for _module in ("sphinx", "myst_parser", "sphinxarg"):
    pytest.importorskip(_module, reason="the docs extra (sphinx, myst-parser, sphinx-argparse) is not installed")


def _build(source, out, env=None):
    return subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
                           source, str(out)], capture_output=True, text=True, timeout=600, env=env)


def test_the_site_builds_without_a_warning(tmp_path):
    out = _build(DOCS, tmp_path / "site")
    assert out.returncode == 0 and "WARNING" not in out.stderr, out.stderr[-4000:]
    for page in ("index", "api", "theory", "continuum", "cli", "files", "gallery", "running_at_scale"):
        assert (tmp_path / "site" / f"{page}.html").is_file(), page
    api = (tmp_path / "site" / "api.html").read_text()
    for name in ("simulate", "load", "sweep", "load_sweep", "SweepResult", "Result", "DC", "AC", "Impulse",
                 "Physics", "init", "estimate_memory"):
        assert f'id="flonon_ti.{name}"' in api, name


def test_a_broken_reference_or_a_missing_docstring_fails_the_build(tmp_path):
    # The same configuration on a page of two faults: the build must name both.
    source = tmp_path / "docs"
    source.mkdir()
    shutil.copy(os.path.join(DOCS, "conf.py"), source)
    (source / "index.rst").write_text(textwrap.dedent("""\
        Faults
        ======

        See :func:`flonon_ti.no_such_function`.

        .. automodule:: faulty
        """))
    (tmp_path / "faulty.py").write_text('"""A module with one public function and no docstring on it."""\n\n\n'
                                        "def undocumented():\n    return 1\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    out = _build(str(source), tmp_path / "site", env=env)
    assert out.returncode != 0
    assert "flonon_ti.no_such_function" in out.stderr, out.stderr[-4000:]
    assert "'undocumented' has no docstring" in out.stderr, out.stderr[-4000:]
