"""hydrocli export: CSV folders and MATLAB .mat files that round-trip to the artefact."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io
from conftest import load_builtin

from hydrocli import artefacts, manifest, runner
from hydrocli.errors import ArtefactError, InputError
from hydrocli.export import (
    MATLAB_KEYWORDS,
    MATLAB_NAMELENGTHMAX,
    default_output,
    export,
    matlab_name,
)
from hydrocli.stages.base import Dataset, StageOutput

RESULTS = {"best": 2.5, "names": ["a", "b"], "nested": {"ok": True}}


@pytest.fixture
def art_path(tmp_path) -> Path:
    """An artefact with every kind of dataset an export meets."""
    t = np.linspace(0.0, 1.0, 7)
    ds = {
        "t": Dataset(t, "s", "time axis"),
        "force": Dataset(np.sin(t) * 1e4, "N", "measured force"),
        "step/y": Dataset(np.arange(12.0).reshape(3, 4) / 7, "V", "runs x samples"),
        "step/r": Dataset(5.0, "V", "reference"),
        "step/label": Dataset("5 kN step", "", "a string scalar"),
        "runs/overshoot": Dataset(np.array([1.5, math.nan, 0.1]), "%", "NaN: undefined"),
        "runs/flags": Dataset(np.array([0, 2, 4], dtype=np.int64), "", "bit mask"),
        "runs/passed": Dataset(np.array([True, False, True]), "", "bool"),
        "runs/name": Dataset(np.array(["L9 #1", "L9 #2", "L9 #3"]), "", "strings"),
        "runs/levels": Dataset(np.array([1.0, 2.0]), "", "different length in the same group"),
        "cube": Dataset(np.arange(24.0).reshape(2, 3, 4), "m", "3-D"),
        "2nd-order/end": Dataset(np.array([7.0]), "rad/s", "needs a valid MATLAB name"),
        # a record like tune's: the time axis one group up, per-sample gains (samples x 3)
        "unit_step/t": Dataset(np.arange(5) * 1e-3, "s", "time"),
        "unit_step/pid/y": Dataset(np.linspace(0.0, 1.0, 5), "V", "output"),
        "unit_step/pid/gains": Dataset(np.arange(15.0).reshape(5, 3), "", "per-sample gains"),
        "unit_step/bppid/y": Dataset(np.linspace(1.0, 2.0, 5), "V", "output"),
    }
    path = tmp_path / "fake.h5"
    artefacts.write(path, "fake", StageOutput(ds, RESULTS), {"params": {"k": 1}, "seed": 3})
    return path


def _csv_column(folder: Path, file: str, column: str) -> np.ndarray:
    return pd.read_csv(folder / file)[column].to_numpy()


def _assert_same(a, b) -> None:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind in "USO" or b.dtype.kind in "USO":
        assert [str(x) for x in a.ravel()] == [str(x) for x in b.ravel()]
    else:
        np.testing.assert_array_equal(a.astype(float), b.astype(float))  # NaN == NaN here


def _text(v) -> str:
    """loadmat gives an empty array for an empty MATLAB char array."""
    return v if isinstance(v, str) else "" if np.size(v) == 0 else str(v)


def test_csv_round_trip(art_path, tmp_path):
    art = artefacts.read(art_path)
    res = export(art_path, "csv")
    folder = res.output
    assert folder == default_output(art_path, "csv") == tmp_path / "fake-csv"
    index = pd.read_csv(folder / "index.csv", keep_default_na=False)
    assert set(index["dataset"]) == set(art.data)
    for row in index.itertuples():
        want = np.asarray(art.data[row.dataset])
        assert row.units == art.units[row.dataset]
        if row.file == "scalars.csv":
            sc = pd.read_csv(folder / "scalars.csv", keep_default_na=False).set_index("dataset")
            got = sc.loc[row.dataset, "value"]
            _assert_same(want, got if want.dtype.kind in "US" else float(got))
        elif want.ndim == 1:
            _assert_same(want, _csv_column(folder, row.file, row.column))
        else:
            table = pd.read_csv(folder / row.file)
            prefix = row.column.split("*")[0]
            cols = [c for c in table.columns if c.startswith(prefix)]
            _assert_same(want.reshape(want.shape[0], -1), table[cols].to_numpy())
            assert row.shape == "x".join(map(str, want.shape))
    assert json.loads((folder / "results.json").read_text()) == RESULTS
    assert json.loads((folder / "provenance.json").read_text())["seed"] == 3


def test_csv_layout_groups_by_group_and_length(art_path, tmp_path):
    folder = export(art_path, "csv", tmp_path / "x").output
    names = sorted(p.name for p in folder.iterdir())
    assert names == [
        "2nd-order.csv",
        "cube.csv",
        "data.csv",
        "index.csv",
        "provenance.json",
        "results.json",
        "runs_n2.csv",
        "runs_n3.csv",
        "scalars.csv",
        "step__y.csv",
        "unit_step__bppid.csv",
        "unit_step__pid.csv",
    ]
    assert list(pd.read_csv(folder / "data.csv").columns) == ["t [s]", "force [N]"]
    # one table per record: time first, its signals and per-sample columns beside it
    pid = pd.read_csv(folder / "unit_step__pid.csv")
    assert list(pid.columns) == ["t [s]", "y [V]", "gains_0", "gains_1", "gains_2"]
    np.testing.assert_array_equal(pid["t [s]"], np.arange(5) * 1e-3)
    np.testing.assert_array_equal(pid["gains_2"], [2.0, 5.0, 8.0, 11.0, 14.0])
    assert list(pd.read_csv(folder / "unit_step__bppid.csv").columns) == ["t [s]", "y [V]"]
    assert list(pd.read_csv(folder / "runs_n3.csv").columns) == [
        "flags",
        "name",
        "overshoot [%]",
        "passed",
    ]
    assert list(pd.read_csv(folder / "step__y.csv").columns) == [f"y_{j} [V]" for j in range(4)]
    assert "NaN" in (folder / "runs_n3.csv").read_text()


def test_mat_round_trip(art_path):
    art = artefacts.read(art_path)
    out = export(art_path, "mat").output
    assert out == art_path.with_suffix(".mat")
    m = scipy.io.loadmat(out, simplify_cells=True)
    paths = m["dataset_paths"]
    assert sorted(paths.values()) == sorted(art.data)
    for var, path in paths.items():
        assert var.isidentifier() and len(var) <= MATLAB_NAMELENGTHMAX
        want, got = np.asarray(art.data[path]), np.asarray(m[var])
        if want.dtype.kind not in "US":
            got = got.reshape(want.shape)  # 1-D were stored as columns; MATLAB has no 0-D
        _assert_same(want, got)
        assert _text(m["units"][var]) == art.units[path]
    assert m["stage"] == "fake"
    assert json.loads(m["results_json"]) == RESULTS
    assert json.loads(m["provenance_json"])["params"] == {"k": 1}
    assert paths["x2nd_order_end"] == "2nd-order/end"
    raw = scipy.io.loadmat(out)
    assert raw["force"].shape == (7, 1)  # column vectors, as MATLAB time series are


def test_matlab_names():
    taken: set[str] = set()
    assert matlab_name("step/y", taken) == "step_y"
    assert matlab_name("step-y", taken) == "step_y_2"
    assert matlab_name("_x", taken) == "x"
    assert matlab_name("9", taken) == "x9"
    assert matlab_name("units", taken) == "units_"  # never shadows the metadata structs
    for kw in MATLAB_KEYWORDS:
        assert matlab_name(kw, taken) != kw
    long = "a/" * 60
    n1, n2 = matlab_name(long, taken), matlab_name(long + "b", taken)
    assert len(n1) == len(n2) == MATLAB_NAMELENGTHMAX and n1 != n2


def test_real_stage_artefact_round_trips(tmp_path, write_manifest):
    data = load_builtin("quick")
    data["stages"] = {"sizing": data["stages"]["sizing"]}
    data["artefacts"] = {"sizing": data["artefacts"]["sizing"]}
    m = manifest.load(write_manifest(data))
    runner.run(m.with_output(tmp_path / "out"))
    path = tmp_path / "out" / "sizing.h5"
    art = artefacts.read(path)
    mat = scipy.io.loadmat(export(path, "mat").output, simplify_cells=True)
    assert mat["quantities_omega_h"] == art["quantities/omega_h"]
    assert mat["units"]["quantities_omega_h"] == "rad/s"
    folder = export(path, "csv").output
    checks = pd.read_csv(folder / "checks.csv")
    np.testing.assert_array_equal(checks["margin"], art["checks/margin"])
    assert list(checks["name"]) == list(art["checks/name"])


def test_errors_and_cli(art_path, tmp_path, cli):
    with pytest.raises(InputError):
        export(art_path, "xlsx")
    with pytest.raises(ArtefactError):
        export(tmp_path / "missing.h5", "csv")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError):
        export(art_path, "csv", tmp_path / "file")
    res = cli(
        "export", str(art_path), "--format", "mat", "--output", str(tmp_path / "o.mat"), "--json"
    )
    assert res.exit_code == 0 and json.loads(res.stdout)["files"] == [str(tmp_path / "o.mat")]
    assert "fake-csv" in cli("export", str(art_path)).output
    assert cli("export", str(art_path), "--format", "xlsx").exit_code == 2
    assert cli("export", str(tmp_path / "missing.h5")).exit_code == 3


def test_colliding_names_are_disambiguated_never_dropped(tmp_path):
    """``a/b`` (2-D) and ``a__b/y`` would share ``a__b.csv``; groups ``a/b`` and ``a__b`` too;
    a 1-D ``g/gains_0`` and the columns of a 2-D ``g/gains``: each dataset keeps its own place,
    the same on every export, and index.csv says where."""
    ds = {
        "a/b": Dataset(np.arange(8.0).reshape(4, 2), "V", "2-D, not a record"),
        "a__b/y": Dataset(np.array([10.0, 11.0, 12.0, 13.0]), "N", "record of group a__b"),
        "p/q/y": Dataset(np.array([1.0, 2.0, 3.0]), "N", "record of group p/q"),
        "p__q/y": Dataset(np.array([4.0, 5.0, 6.0]), "N", "record of group p__q"),
        "g/t": Dataset(np.arange(3.0), "s", "time"),
        "g/gains": Dataset(np.arange(6.0).reshape(3, 2), "", "per-sample"),
        "g/gains_0": Dataset(np.array([7.0, 8.0, 9.0]), "", "1-D named like a column"),
    }
    path = tmp_path / "clash.h5"
    artefacts.write(path, "fake", StageOutput(ds, {}), {})
    folder = export(path, "csv", tmp_path / "x").output
    index = pd.read_csv(folder / "index.csv", keep_default_na=False)
    assert set(index["dataset"]) == set(ds)
    places = list(zip(index["file"], index["column"], strict=True))
    assert len(set(places)) == len(places), places
    for row in index.itertuples():
        want = np.asarray(ds[row.dataset].data)
        table = pd.read_csv(folder / row.file)
        if want.ndim == 1:
            np.testing.assert_array_equal(table[row.column], want)
        else:
            cols = [row.column.replace("*", str(j)) for j in range(want.shape[1])]
            np.testing.assert_array_equal(table[cols].to_numpy(), want)
    again = export(path, "csv", tmp_path / "y").output
    for f in sorted(p.name for p in folder.iterdir()):
        assert (folder / f).read_bytes() == (again / f).read_bytes(), f


@pytest.mark.parametrize("fmt", ["csv", "mat"])
def test_the_default_destination_is_not_followed_out_of_the_folder(art_path, tmp_path, cli, fmt):
    """A folder from someone else: its ``x-csv`` (or ``x.mat``) a link to your files."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "index.csv").write_text("precious")
    folder = tmp_path / "shared"
    folder.mkdir()
    art = folder / art_path.name
    art.write_bytes(art_path.read_bytes())
    target = mine if fmt == "csv" else mine / "index.csv"
    default_output(art, fmt).symlink_to(target)
    res = cli("export", str(art), "--format", fmt)
    assert res.exit_code == 6 and "symbolic link" in res.stderr, res.output
    assert (mine / "index.csv").read_text() == "precious"
    assert [p.name for p in mine.iterdir()] == ["index.csv"]
