"""Every registered experiment at its smoke size, and the runtimes the docs quote.

Each name in ``registry.EXPERIMENTS`` runs once (its own smoke size, or its quick
size where that already takes a few seconds: the quick run is shared with the
other experiment tests of the session), writes DIR/NAME.{h5,png,json}, and is
read back: every Result group with ``fl.load``, the file with ``flonon info``,
the headline again from the file alone.  A registered name whose smoke run is
slow or missing fails here.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import re

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.experiments import registry

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = ("experiments/GALLERY.md", "experiments/GALLERY_LARGE.md", "README.md")


@pytest.fixture(scope="session")
def smoked(tmp_path_factory, reproduced):
    """``smoked(name) -> (numbers, folder)``: one smoke run per name and session."""
    cache = {}

    def get(name):
        if name not in cache:
            if registry.EXPERIMENTS[name].smoke_s is None:
                cache[name] = reproduced(name)          # the quick run is the smoke run
            else:
                out = tmp_path_factory.mktemp(f"smoke_{name}")
                cache[name] = (registry.reproduce(name, out, size="smoke"), out)
        return cache[name]

    return get


def test_every_registered_experiment_has_a_smoke_size():
    slow = {name: registry.smoke_runtime(name) for name in registry.names()
            if registry.smoke_runtime(name) > registry.SMOKE_LIMIT_S}
    assert not slow, f"register a smoke size (smoke_s) for: {slow}"
    for name in registry.names():
        exp = registry.EXPERIMENTS[name]
        run = registry.load_module(name).run
        if exp.smoke_s is not None:
            assert "smoke" in inspect.signature(run).parameters, name
            assert exp.smoke_s <= exp.quick_s <= exp.full_s, name


def test_size_is_checked():
    with pytest.raises(ValueError, match="size='tiny'"):
        registry.reproduce("pair", "unused", size="tiny")


def _result_groups(h5):
    found = []
    with h5py.File(h5, "r") as f:
        f.visititems(lambda path, obj: found.append(path)
                     if isinstance(obj, h5py.Group) and obj.attrs.get("kind") == "result" else None)
    return found


@pytest.mark.parametrize("name", registry.names())
def test_smoke_run_writes_and_reads_back(name, smoked, check_experiment_outputs, flonon):
    numbers, out = smoked(name)
    stored, h5 = check_experiment_outputs(name, out, runtime_limit_s=120.0)
    assert stored.keys() == numbers.keys()
    with h5py.File(h5, "r") as f:
        expected = "smoke" if registry.EXPERIMENTS[name].smoke_s is not None else "quick"
        assert f.attrs["size"] == expected
    groups = _result_groups(h5)
    for group in groups:
        res = fl.load(h5, group=group)
        assert res.status.shape == (res.n_formations,)
        assert res.failed.shape == res.invalid.shape == res.status.shape
    status, text, err = flonon("info", h5)
    assert status == 0, err
    assert name in text
    for group in groups:
        assert f"/{group}:" in text
    module = registry.load_module(name)
    again = module.headline(h5)
    assert again.keys() == {k for k in stored if k != "runtime_s"}
    for key, value in again.items():
        assert value == pytest.approx(stored[key], nan_ok=True), key
    with open(os.path.join(out, f"{name}.json")) as fh:
        assert json.load(fh) == stored


# ---- runtimes quoted in the docs --------------------------------------------------

def _tables(text):
    """Markdown tables of ``text`` as lists of rows (lists of cell texts), header first."""
    tables, rows = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                rows.append(cells)
        elif rows:
            tables.append(rows)
            rows = []
    return tables


def _name_of(row):
    """The registered experiment a row is about: ``reproduce NAME`` or a leading `NAME`."""
    for cell in row:
        m = re.search(r"reproduce (\w+)", cell)
        if m and m.group(1) in registry.EXPERIMENTS:
            return m.group(1)
    m = re.fullmatch(r"`(\w+)`", row[0])
    return m.group(1) if m and m.group(1) in registry.EXPERIMENTS else None


def quoted_runtimes(text):
    """``[(name, size, cell text)]`` for every runtime cell of every table naming an experiment."""
    found = []
    for table in _tables(text):
        header = [h.lower() for h in table[0]]
        columns = {i: ("full" if "full" in h else "quick") for i, h in enumerate(header)
                   if h in ("quick", "full", "full runtime", "runtime")}
        for row in table[1:]:
            name = _name_of(row)
            if name is None:
                continue
            found.extend((name, size, row[i]) for i, size in columns.items())
    return found


def test_quoted_runtime_parser_sees_a_disagreement():
    exp = registry.EXPERIMENTS["solo"]
    table = (f"| figure | command | full runtime |\n|---|---|---|\n"
             f"| 3 | `flonon reproduce solo -o out` | {exp.full_s + 1:g} s |\n")
    assert quoted_runtimes(table) == [("solo", "full", f"{exp.full_s + 1:g} s")]


@pytest.mark.parametrize("doc", DOCS)
def test_quoted_runtimes_are_the_registry_s(doc):
    with open(os.path.join(HERE, doc), encoding="utf-8") as f:
        quotes = quoted_runtimes(f.read())
    assert quotes or doc == "README.md", f"{doc} quotes no runtime"   # the README may leave its gallery out
    wrong = []
    for name, size, cell in quotes:
        exp = registry.EXPERIMENTS[name]
        value = exp.full_s if size == "full" else exp.quick_s
        if cell != f"{value:g} s":
            wrong.append(f"{name} {size}: {cell!r}, registry {value:g} s")
    assert not wrong, f"{doc}: " + "; ".join(wrong)


def test_registry_runtimes_are_plain_positive_numbers():
    for name in registry.names():
        exp = registry.EXPERIMENTS[name]
        for value in (exp.quick_s, exp.full_s, registry.smoke_runtime(name)):
            assert isinstance(value, (int, float)) and math.isfinite(value) and value > 0, name


# ---- the paper ledger -------------------------------------------------------------

def _ledger():
    with open(os.path.join(HERE, "experiments", "PAPER.md"), encoding="utf-8") as f:
        return f.read()


def ledger_label_errors(text):
    """Rows of the ledger's table whose last column does not start with the header's kinds."""
    kinds = set(re.findall(r"^- \*\*(.+?)\*\*:", text, flags=re.M))
    table = next(t for t in _tables(text) if t[0][0] == "fig.")
    wrong = []
    for row in table[1:]:
        last = row[-1]
        labels = re.findall(r"\*\*(.+?)\*\*", last.split(":")[0])
        if len(row) != len(table[0]) or not last.startswith("**") or not labels or not set(labels) <= kinds:
            wrong.append(f"{row[0]} | {row[1][:40]}")
    return kinds, wrong


def test_ledger_labels_are_the_ledger_s_kinds():
    kinds, wrong = ledger_label_errors(_ledger())
    assert {"none", "protocol", "model limit", "paper's inconsistency"} <= kinds
    assert not wrong, wrong
    bad = "| fig. | a | b | c | d | e |\n|---|---|---|---|---|---|\n| 3 | x | y | z | w | a difference |\n"
    assert ledger_label_errors("- **none**: agree\n\n" + bad)[1] == ["3 | x"]


# ---- the demo ---------------------------------------------------------------------

def test_demo_running_mean_matches_the_discrete_closed_form():
    from flonon_ti.experiments.demo import running_mean
    dt, period = 0.05, 2.12                   # the bond's period, in flaps
    t = np.arange(0.0, 20.0, dt)
    omega = 2 * np.pi / period
    x = np.sin(omega * t)[:, None]
    got = running_mean(t, x)[:, 0]
    w = int(round(1.0 / dt))
    # mean of sin(omega t_j) over the w samples j = i - w/2 ... i + w/2 - 1
    expected = (np.sin(omega * (t - dt / 2)) * np.sin(omega * w * dt / 2) / (w * np.sin(omega * dt / 2)))
    inner = np.isfinite(got)
    assert inner.sum() == t.size - w + 1
    np.testing.assert_allclose(got[inner], expected[inner], atol=1e-12)


def test_demo_runs_without_warnings(tmp_path):
    import warnings

    from flonon_ti.experiments import demo
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        demo.run(str(tmp_path / "demo.h5"))
        demo.plot(str(tmp_path / "demo.h5"), str(tmp_path / "demo.png"))
    assert os.path.getsize(tmp_path / "demo.png") > 0
    assert "flonon" in demo.__doc__.splitlines()[0].lower() and "longitudinal wave" in demo.__doc__
