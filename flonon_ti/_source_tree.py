"""Run from a source checkout as from an install: ``flonon_ti.continuum`` and ``flonon_ti.experiments``.

An install (``pip install .``) puts the repository's top-level ``continuum/`` and
``experiments/`` inside the package (setuptools' package-dir mapping in
``pyproject.toml``), so ``flonon_ti`` is the only installed name.  A checkout on
``PYTHONPATH`` has them beside the package instead; this finder serves exactly
those two folders under the installed names, and nothing else.  It is not
installed when the package holds the folders itself.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys

SUBPACKAGES = ("continuum", "experiments")


class _SourceFolders(importlib.abc.MetaPathFinder):
    """Finds ``flonon_ti.<name>`` in the checkout's top-level folder ``<name>/``."""

    def __init__(self, folders: dict):
        self.folders = folders

    def find_spec(self, fullname, path=None, target=None):
        folder = self.folders.get(fullname)
        if folder is None:
            return None
        return importlib.util.spec_from_file_location(
            fullname, os.path.join(folder, "__init__.py"), submodule_search_locations=[folder])


def install(package: str, package_file: str) -> None:
    """Map the checkout's folders if ``package`` was imported from a source tree."""
    here = os.path.dirname(os.path.abspath(package_file))
    root = os.path.dirname(here)
    if not os.path.isfile(os.path.join(root, "pyproject.toml")):
        return
    folders = {f"{package}.{name}": os.path.join(root, name) for name in SUBPACKAGES
               if not os.path.isdir(os.path.join(here, name))
               and os.path.isfile(os.path.join(root, name, "__init__.py"))}
    if folders and not any(isinstance(f, _SourceFolders) for f in sys.meta_path):
        sys.meta_path.append(_SourceFolders(folders))
