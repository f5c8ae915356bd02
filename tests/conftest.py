"""Taichi is initialised once per test process, here, never at import; experiments run once per session."""

import pytest

import flonon_ti as fl
from flonon_ti.experiments import registry


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    fl.init("cpu")
    yield


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory):
    """Run an experiment once per session (quick size); return (numbers, folder)."""
    cache = {}

    def get(name):
        if name not in cache:
            out = tmp_path_factory.mktemp(name)
            cache[name] = (registry.reproduce(name, out, quick=True), out)
        return cache[name]

    return get
