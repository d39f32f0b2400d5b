"""hydrocli compare: results of two folders / artefacts within tolerances."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import load_builtin

from hydrocli import artefacts, manifest, runner
from hydrocli.compare import Tolerance, compare, format_table, load_tolerances
from hydrocli.errors import ArtefactError, InputError
from hydrocli.stages.base import Dataset, StageOutput

RESULTS = {
    "x": 1.0,
    "n": 3,
    "s": "PID",
    "flag": True,
    "none": None,
    "nan": math.nan,
    "lst": [1.0, 2.0, 3.0],
    "nested": {"y": 2.0, "checks": [{"name": "a", "margin": 0.5}]},
}


def fake(path: Path, results: dict, stage: str = "fake") -> Path:
    out = StageOutput({"t": Dataset(np.arange(3.0), "s", "time")}, results)
    artefacts.write(path, stage, out, {"params": {}, "seed": 1})
    return path


def changed(**kv) -> dict:
    r = json.loads(json.dumps(RESULTS, allow_nan=True))
    r.update(kv)
    return r


def keys(cmp) -> list[str]:
    return [d.key for d in cmp.differences]


def test_identical_artefacts_agree(tmp_path):
    a, b = fake(tmp_path / "a.h5", RESULTS), fake(tmp_path / "b.h5", RESULTS)
    cmp = compare(a, b)
    assert cmp.ok and cmp.compared_keys == 12  # NaN == NaN, None == None
    assert "OK" in format_table(cmp)


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"s": "BP-PID"}, "fake.s"),
        ({"flag": False}, "fake.flag"),
        ({"none": 0.0}, "fake.none"),
        ({"n": "3"}, "fake.n"),
        ({"nan": 1.0}, "fake.nan"),
        ({"lst": [1.0, 2.5, 3.0]}, "fake.lst[1]"),
        ({"lst": [1.0, 2.0]}, "fake.lst"),
        (
            {"nested": {"y": 2.0, "checks": [{"name": "a", "margin": 0.6}]}},
            "fake.nested.checks[0].margin",
        ),
        ({"nested": {"y": 2.0}}, "fake.nested.checks"),
        ({"extra": 1}, "fake.extra"),
    ],
)
def test_each_kind_of_change_is_found(tmp_path, change, key):
    a = fake(tmp_path / "a.h5", RESULTS)
    b = fake(tmp_path / "b.h5", changed(**change))
    cmp = compare(a, b)
    assert not cmp.ok
    assert keys(cmp) == [key]


def test_numbers_within_relative_and_absolute_tolerance(tmp_path):
    a = fake(tmp_path / "a.h5", RESULTS)
    b = fake(tmp_path / "b.h5", changed(x=1.001, n=4))
    assert keys(compare(a, b)) == ["fake.n", "fake.x"]
    assert keys(compare(a, b, load_tolerances(None, rtol=2e-3))) == ["fake.n"]
    assert compare(a, b, load_tolerances(None, rtol=0, atol=1.0)).ok
    d = compare(a, b).differences[1]
    assert d.abs_diff == pytest.approx(1e-3) and d.rel_diff == pytest.approx(1e-3)


def test_tolerance_file_per_key_and_ignore(tmp_path):
    a = fake(tmp_path / "a.h5", RESULTS)
    b = fake(tmp_path / "b.h5", changed(x=1.05, s="other", lst=[1.0, 2.0, 3.3]))
    tol_file = tmp_path / "tol.yaml"
    tol_file.write_text(
        "default: {rtol: 1.0e-6}\nignore: ['fake.s']\n"
        "keys:\n  'fake.x': {rtol: 0.1}\n  'fake.lst*': {atol: 0.2}\n"
    )
    tol = load_tolerances(tol_file)
    assert tol.for_key("fake.x") == Tolerance(0.1, 0.0)
    assert tol.for_key("fake.lst[2]") == Tolerance(1e-6, 0.2)
    cmp = compare(a, b, tol)
    assert keys(cmp) == ["fake.lst[2]"] and cmp.ignored_keys == 1
    # command-line values override the file's default, not its per-key entries
    assert keys(compare(a, b, load_tolerances(tol_file, atol=1.0))) == ["fake.lst[2]"]


@pytest.mark.parametrize(
    "text",
    [
        "[1, 2]",
        "default: {rtol: -1}",
        "keys: {x: {bogus: 1}}",
        "default: {rtol: abc}",
        "unknown: 1",
        "ignore: 3",
        "a: [b",
    ],
)
def test_bad_tolerance_file_is_an_input_error(tmp_path, text):
    p = tmp_path / "tol.yaml"
    p.write_text(text)
    with pytest.raises(InputError):
        load_tolerances(p)


def test_folders_match_artefacts_by_path(tmp_path):
    for side in ("a", "b"):
        fake(tmp_path / side / "one.h5", RESULTS)
    fake(tmp_path / "a" / "sub" / "two.h5", RESULTS, stage="two")
    fake(tmp_path / "b" / "three.h5", RESULTS, stage="three")
    (tmp_path / "b" / ".one.h5.x.tmp").write_bytes(b"half")  # a killed run's temp file
    rec = artefacts.Recording(tmp_path / "a" / "bench.recording.h5")  # not an artefact
    rec.close("aborted", "interlock")
    cmp = compare(tmp_path / "a", tmp_path / "b")
    assert cmp.artefacts == ["one.h5"]
    assert [(d.artefact, d.reason) for d in cmp.differences] == [("sub/two.h5", "artefact missing")]
    assert cmp.only_in_b == ["three.h5"]
    # a stage only in the candidate is listed but is not a regression
    assert compare(tmp_path / "a" / "one.h5", tmp_path / "b" / "one.h5").ok


def test_bad_inputs(tmp_path):
    a = fake(tmp_path / "a.h5", RESULTS)
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError):
        compare(a, tmp_path / "missing.h5")
    with pytest.raises(InputError):
        compare(a, tmp_path / "empty")
    with pytest.raises(InputError):
        compare(tmp_path / "empty", tmp_path / "empty")
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(ArtefactError):
        compare(a, bad)


def test_cli_exit_codes_and_json(tmp_path, cli):
    a = fake(tmp_path / "a.h5", RESULTS)
    b = fake(tmp_path / "b.h5", changed(x=2.0))
    ok = cli("compare", str(a), str(a))
    assert ok.exit_code == 0 and "OK" in ok.output
    res = cli("compare", str(a), str(b), "--json")
    assert res.exit_code == 1
    data = json.loads(res.stdout)
    assert data["ok"] is False and data["differences"][0]["key"] == "fake.x"
    c = fake(tmp_path / "c.h5", changed(nan=0.0, x=0.0))
    strict = json.loads(
        cli("compare", str(c), str(a), "--json").stdout,
        parse_constant=lambda tok: pytest.fail(f"non-strict JSON {tok}"),
    )
    assert {d["key"]: d["b"] for d in strict["differences"]}["fake.nan"] == "nan"
    assert {d["key"]: d["rel_diff"] for d in strict["differences"]}["fake.x"] == "inf"
    assert "fake.x" in cli("compare", str(a), str(b)).output
    assert cli("compare", str(a), str(b), "--rtol", "1").exit_code == 0
    assert cli("compare", str(a), str(b), "--ignore", "fake.x", "--quiet").exit_code == 0
    assert cli("compare", str(a), str(tmp_path / "nope.h5")).exit_code == 2
    assert cli("compare", str(a), str(b), "--rtol", "-1").exit_code == 2
    (tmp_path / "bad.h5").write_bytes(b"\x89HDF garbage")
    assert cli("compare", str(a), str(tmp_path / "bad.h5")).exit_code == 3


def _small(bore: str | None = None) -> dict:
    data = load_builtin("quick")
    data["stages"] = {"sizing": data["stages"]["sizing"]}
    data["artefacts"] = {"sizing": data["artefacts"]["sizing"]}
    if bore:
        data["bench"]["cylinder"]["bore"] = bore
    return data


def test_a_changed_manifest_parameter_is_a_regression(tmp_path, write_manifest):
    """Same manifest twice agrees exactly; a larger bore moves the sizing results."""
    outs = []
    for name, bore in (("a", None), ("b", None), ("c", "70 mm")):
        m = manifest.load(write_manifest(_small(bore), name=f"{name}.yaml"))
        runner.run(m.with_output(tmp_path / name))
        outs.append(tmp_path / name)
    assert compare(outs[0], outs[1]).ok
    cmp = compare(outs[0], outs[2], load_tolerances(None, rtol=1e-3, ignore=["*.paper.*"]))
    assert "sizing.bore" in keys(cmp) and "sizing.max_load_pressure" in keys(cmp)


def _with_data(path: Path, **data) -> Path:
    base = {
        "t": Dataset(np.arange(3.0), "s", "time"),
        "names": Dataset(np.array(["a", "b"]), "", ""),
    }
    base.update(data)
    artefacts.write(path, "fake", StageOutput(base, {"x": 1.0}), {"params": {}, "seed": 1})
    return path


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        ({"t": Dataset(np.array([0.0, 1.0, 2.1]), "s", "")}, "outside rtol=1e-09 atol=0"),
        ({"t": Dataset(np.arange(4.0), "s", "")}, "shape differs"),
        ({"t": Dataset(np.arange(3.0), "ms", "")}, "units differ"),
        ({"names": Dataset(np.array(["a", "c"]), "", "")}, "values differ"),
        ({"extra": Dataset(1.0, "", "")}, "missing in A"),
    ],
)
def test_datasets_are_compared_on_request(tmp_path, data, reason):
    a = _with_data(tmp_path / "a.h5")
    b = _with_data(tmp_path / "b.h5", **data)
    assert compare(a, b).ok  # results alone agree
    cmp = compare(a, b, datasets=True)
    assert [(d.key, d.reason) for d in cmp.differences] == [(f"fake:{next(iter(data))}", reason)]
    assert compare(a, b, load_tolerances(None, ignore=["fake:*"]), datasets=True).ok


def test_dataset_tolerance_and_worst_difference(tmp_path):
    a = _with_data(tmp_path / "a.h5")
    b = _with_data(tmp_path / "b.h5", t=Dataset(np.array([0.0, 1.001, 2.0]), "s", ""))
    d = compare(a, b, datasets=True).differences[0]
    assert d.abs_diff == pytest.approx(1e-3) and d.rel_diff == pytest.approx(1e-3)
    assert d.b == "1 outside"
    assert compare(a, b, load_tolerances(None, rtol=1e-2), datasets=True).ok
