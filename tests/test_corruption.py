"""A corruption matrix: every way a file can be damaged is refused in one line by all three readers.

Three files (a run, a sweep with a grid and draws, an experiment file) are
damaged one way at a time: a bit flipped in each dataset's stored bytes, each
attribute of every group and dataset deleted or changed, each outcome code
set to one no kind has, and each dataset replaced by one of another shape
(the file sealed again, so that the shape checks themselves are tested, not
the digest).  ``fl.load``, ``flonon info`` and ``flonon plot`` must each
refuse every case with one line naming the file; the counts are printed.

By default every root attribute and every outcome code is tried, and one in
``STRIDE`` of the other cases (every kind of case is among them; the stride
starts at a different offset for each file), to keep the suite fast;
``FLONON_FULL_MATRIX=1`` tries all of them (about 1,400 cases, a few minutes).
"""

import os
import shutil
import warnings

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import cli, store
from flonon_ti.config import parse_config
from flonon_ti.runs import run_config

SWEEP = """
n_flyers = 3
t_end = 0.5
dt = 0.01
save_every = 0.1
stats_every = 0.25

[sweep]
repeats = 2
seed = 1
chunk_size = 4

[sweep.grid]
spacing = [1.2, 1.3]
m_star = [0.16, 0.3, 0.5]

[sweep.random]
phase = {uniform = [0.0, 1.0], flyers = [2, 3]}
"""
EXPERIMENT = '''
import flonon_ti as fl
from flonon_ti.experiments import _common as C
def run(path, quick=False):
    with C.output_file(path, experiment="matrix", figure="-", quick=quick, parameters={"n": 2},
                       description="one ensemble") as f:
        C.put_result(f.create_group("ensemble"), fl.simulate(n_flyers=2, t_end=0.5, save_every=0.1,
                                                            spacing=[[0.005], [1.25]]))
def plot(h5_path, png_path):
    open(png_path, "wb").write(b"png")
def headline(h5_path):
    return {"n": 2.0}
'''
FULL = os.environ.get("FLONON_FULL_MATRIX") == "1"
STRIDE = 5
# HDF5's own bookkeeping of dimension scales (object references): not data the package reads.
SCALE_ATTRS = ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME")


@pytest.fixture(scope="module")
def files(tmp_path_factory, request):
    folder = tmp_path_factory.mktemp("matrix")
    run = folder / "run.h5"
    fl.simulate(n_flyers=3, t_end=1.0, save_every=0.1, stats_every=0.5, m_star=[0.16, 0.2],
                spacing=[[0.005, 1.2], [1.25, 1.25]]).to_hdf5(run)
    sweep = folder / "sweep.h5"
    run_config(parse_config(SWEEP), sweep, quiet=True)
    from flonon_ti.experiments import registry
    (folder / "matrix_experiment.py").write_text(EXPERIMENT)
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(folder))
    mp.setattr(registry, "EXPERIMENTS", {"matrix": registry.Experiment("matrix_experiment", "-", 1, 1)})
    registry.reproduce("matrix", folder / "exp", quick=True)
    mp.undo()
    return {"run": run, "sweep": sweep, "experiment": folder / "exp" / "matrix.h5"}


def objects(path):
    """(name, is_dataset, attribute names) of every object; datasets with their allocated bytes."""
    found = []
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            found.append((name, isinstance(obj, h5py.Dataset), sorted(obj.attrs)))
        found.append(("/", False, sorted(f.attrs)))
        f.visititems(visit)
    return found


def flip_a_bit(path, name):
    with h5py.File(path, "r") as f:
        ds = f[name]
        if ds.chunks is None or ds.id.get_num_chunks() == 0:
            return False
        info = ds.id.get_chunk_info(0)
    with open(path, "r+b") as f:
        f.seek(info.byte_offset + info.size // 2)
        byte = f.read(1)[0]
        f.seek(info.byte_offset + info.size // 2)
        f.write(bytes([byte ^ 0x04]))
    return True


def changed(value):
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str):
        return (value[:-1] + chr(ord(value[-1]) ^ 1)) if value else "x"
    arr = np.asarray(value)
    if arr.dtype.kind in "OSU":
        return "x"
    if arr.dtype.kind == "b":
        return np.logical_not(arr)
    return (arr + 1).astype(arr.dtype) if arr.size else np.zeros(1, arr.dtype)


def refused_everywhere(path, capsys, group=None):
    """The three readers' verdicts: each must be a one-line refusal naming the file."""
    path = str(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            fl.load(path, group=group)
            return "fl.load accepted it"
        except ValueError as exc:
            if "\n" in str(exc) or path not in str(exc):
                return f"fl.load: {exc}"
    for command in (["info", path], ["plot", path, "-o", path + ".png"] + (["--group", group] if group else [])):
        status = cli.main(command)
        out, err = capsys.readouterr()
        if status != 2 or err.count("\n") != 1 or not err.startswith("flonon: error:") or path not in err:
            return f"flonon {command[0]}: exit {status}: {err[-500:]}"
        if os.path.exists(path + ".png"):
            return f"flonon {command[0]}: drew a figure"
    return None


def cases(source):
    """(label, edit) pairs; edit(path) damages a copy, returning False where the case does not apply."""
    out = []
    for name, is_dataset, attrs in objects(source):
        if is_dataset:
            out.append(("data", f"bit flipped in {name}", lambda p, n=name: flip_a_bit(p, n)))
        for key in attrs:
            if key in SCALE_ATTRS:
                continue
            what = "root attribute" if name == "/" else "attribute"
            out.append((what, f"attribute {key} of {name} deleted", lambda p, n=name, k=key: _edit_attr(p, n, k, None)))
            out.append((what, f"attribute {key} of {name} changed", lambda p, n=name, k=key: _edit_attr(p, n, k, True)))
    with h5py.File(source, "r") as f:
        codes = []
        f.visititems(lambda n, o: codes.append(n) if isinstance(o, h5py.Dataset)
                     and n.rpartition("/")[2] in store.CATEGORICAL else None)
        for name in codes:
            for i in np.ndindex(f[name].shape):
                out.append(("code", f"{name}{list(i)} set to code 200", lambda p, n=name, i=i: _set(p, n, i, 200)))
        variables = []
        f.visititems(lambda n, o: variables.append(n) if isinstance(o, h5py.Dataset) and o.ndim
                     and store.NOT_A_VARIABLE not in str(o.attrs.get("NAME", b"")) else None)
    for name in variables:
        out.append(("shape", f"{name} one row longer (sealed)", lambda p, n=name: _reshape(p, n, "row")))
        out.append(("shape", f"{name} one column more (sealed)", lambda p, n=name: _reshape(p, n, "column")))
    return out


def chosen(all_cases, offset):
    if FULL:
        return all_cases
    sampled = [c for c in all_cases if c[0] not in ("root attribute", "code")]
    return [c for c in all_cases if c[0] in ("root attribute", "code")] + sampled[offset % STRIDE::STRIDE]


def _edit_attr(path, name, key, change):
    with h5py.File(path, "r+") as f:
        obj = f[name]
        if change is None:
            del obj.attrs[key]
        else:
            obj.attrs[key] = changed(obj.attrs[key])
    return True


def _set(path, name, index, value):
    with h5py.File(path, "r+") as f:
        f[name][index] = value                      # a valid checksum over a code no kind has
    return True


def _reshape(path, name, how):
    with h5py.File(path, "r+") as f:
        ds = f[name]
        data = ds[()]
        if how == "row":
            data = np.concatenate([data, data[-1:]]) if data.shape[0] else np.zeros((1,) + data.shape[1:], data.dtype)
        else:
            data = data[..., None] if data.ndim == 1 else np.concatenate([data, data[..., -1:]], axis=-1)
        attrs = {k: v for k, v in ds.attrs.items() if k not in SCALE_ATTRS}
        del f[name]
        new = f.create_dataset(name, data=data, fletcher32=True, chunks=True)
        for k, v in attrs.items():
            new.attrs[k] = v
        store.seal(f)
    return True


@pytest.mark.parametrize("offset,kind", list(enumerate(["run", "sweep", "experiment"])))
def test_every_damage_is_refused_in_one_line_by_load_info_and_plot(files, tmp_path, capsys, offset, kind):
    source = str(files[kind])
    group = "ensemble" if kind == "experiment" else None
    assert refused_everywhere(source, capsys, group) == "fl.load accepted it"     # the intact file reads
    failures, counts = [], {}
    every = cases(source)
    for kind_of_case, label, edit in chosen(every, offset):
        path = str(tmp_path / "case.h5")
        shutil.copy(source, path)
        if not edit(path):
            counts["not applicable"] = counts.get("not applicable", 0) + 1
            continue
        counts[kind_of_case] = counts.get(kind_of_case, 0) + 1
        verdict = refused_everywhere(path, capsys, group)
        if verdict:
            failures.append(f"{label}: {verdict}")
        for leftover in (path, path + ".png"):
            if os.path.exists(leftover):
                os.remove(leftover)
    with capsys.disabled():
        print(f"\n{kind}: {sum(v for k, v in counts.items() if k != 'not applicable')} of {len(every)} cases "
              f"tried, all refused by the three readers ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))})")
    assert not failures, "\n".join(failures[:20]) + f"\n({len(failures)} in all)"


def _as_format_3(path):
    """Rewrite a format-4 file as format 3 wrote it: outcome strings, no digests."""
    with h5py.File(path, "r+") as f:
        for name in store.CATEGORICAL:
            names = store.decode_kinds(f[name][()]).astype(object)
            dropped = SCALE_ATTRS + ("flag_values", "flag_meanings", "units")
            attrs = {k: v for k, v in f[name].attrs.items() if k not in dropped}
            del f[name]
            ds = f.create_dataset(name, data=names, dtype=h5py.string_dtype("utf-8"))
            for k, v in attrs.items():
                ds.attrs[k] = v
        groups = [f]
        f.visititems(lambda n, o: groups.append(o) if isinstance(o, h5py.Group) else None)
        for g in groups:
            del g.attrs[store.DIGEST_ATTR]
        f.attrs["format_version"] = 3


def test_a_format_3_file_reads_with_a_one_line_note_and_other_formats_are_refused(files, tmp_path, capsys):
    old = str(tmp_path / "old.h5")
    shutil.copy(files["run"], old)
    _as_format_3(old)
    with pytest.warns(store.OlderFormatWarning) as caught:
        res = fl.load(old)
    note = str(caught[0].message)
    assert "\n" not in note and old in note and "no attribute digest" in note
    assert res.status.tolist() == fl.load(files["run"]).status.tolist() == ["collision", "ok"]
    assert cli.main(["info", old]) == 0
    out = capsys.readouterr().out
    assert f"  note: {old}: format 3" in out and "no attribute digest" in out
    for version, words in ((2, "read it with the flonon_ti that wrote it (0.1.0)"), (5, "newer than this flonon_ti")):
        path = str(tmp_path / f"v{version}.h5")
        shutil.copy(files["run"], path)
        with h5py.File(path, "r+") as f:
            f.attrs["format_version"] = version
        with pytest.raises(ValueError, match=r"format_version'.*" + words.replace("(", r"\(").replace(")", r"\)")):
            fl.load(path)
        assert cli.main(["info", path]) == 2 and words in capsys.readouterr().err


def test_continuum_results_are_checksummed_like_the_package_files(tmp_path):
    from flonon_ti import continuum
    res = continuum.solve(continuum.Model(), continuum.Grid(n_members=20, cells_per_member=2), t_end=1.0,
                          dt=0.02, backend="numpy")
    with h5py.File(tmp_path / "c.h5", "w") as f:
        res.to_hdf5(f)
    with h5py.File(tmp_path / "c.h5", "r") as f:
        unchecked = [name for name in f if not f[name].fletcher32]
    assert unchecked == []


@pytest.mark.parametrize("name,data,words", [
    ("status", np.zeros(2, np.int64), "expected outcome codes (uint8), found int64"),
    ("flyer_status", np.array([[b"ok", b"\xff\xfe", b"ok"]] * 2), "expected outcome codes (uint8)"),
])
def test_info_and_plot_refuse_what_load_refuses(files, tmp_path, capsys, name, data, words):
    path = str(tmp_path / "bad.h5")
    shutil.copy(files["run"], path)
    with h5py.File(path, "r+") as f:
        del f[name]
        f.create_dataset(name, data=data)
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        fl.load(path)
    for command in (["info", path], ["plot", path]):
        assert cli.main(command) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err and f"/{name}" in err, err
