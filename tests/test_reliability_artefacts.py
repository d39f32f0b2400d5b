"""Artefact integrity: the digest covers results and labels, damaged files never block
recovery (wrong-typed attributes, a folder or FIFO in place), large results are stored."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest

from hydrocli import artefacts, manifest
from hydrocli.errors import ArtefactError
from hydrocli.stages.base import Dataset, StageOutput

PROV = {"params": {"k": 1}, "inputs": {}, "seed": 7}


def _output(results: dict | None = None) -> StageOutput:
    return StageOutput(
        {"t": Dataset(np.linspace(0, 1, 50), "s", "time"), "x": Dataset(np.ones(50), "N", "x")},
        {"amplifier_gain": 0.03375} if results is None else results,
    )


def _set_attr(path, key, value) -> None:
    with h5py.File(path, "r+") as f:
        f.attrs[key] = value


def test_one_changed_digit_of_a_result_is_a_damaged_artefact(tmp_path):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    text = json.dumps({"amplifier_gain": 0.93375}, separators=(",", ":"))
    _set_attr(p, "results", np.bytes_(text))
    with pytest.raises(ArtefactError, match="digest"):
        artefacts.read(p)


def test_a_changed_unit_label_is_a_damaged_artefact(tmp_path):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    with h5py.File(p, "r+") as f:
        f["x"].attrs["units"] = np.bytes_("kN")
    with pytest.raises(ArtefactError, match="digest"):
        artefacts.read(p)


@pytest.mark.parametrize(
    ("key", "value"),
    [("seed", np.bytes_("7")), ("params", 3), ("stage", np.arange(3)), ("results", 1.5)],
)
def test_wrong_typed_root_attributes_are_damaged_not_internal_errors(tmp_path, key, value):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    _set_attr(p, key, value)
    with pytest.raises(ArtefactError):
        artefacts.read(p)


def test_results_larger_than_an_attribute_round_trip_byte_reproducibly(tmp_path):
    big = {f"scenario_{i}": {"curve": list(np.linspace(0, 1, 200) + i)} for i in range(40)}
    assert len(artefacts.canonical_json(big)) > 64 * 1024
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    artefacts.write(a, "tune", _output(big), PROV)
    artefacts.write(b, "tune", _output(big), PROV)
    art = artefacts.read(a, "tune")
    assert art.results == json.loads(artefacts.canonical_json(big))
    assert set(art.data) == {"t", "x"}  # the results dataset is not one of the stage's
    assert a.read_bytes() == b.read_bytes()
    with h5py.File(a, "r+") as f:  # the stored results are covered by the digest too
        text = f[artefacts.RESULTS_DATASET][()].replace(b"scenario_3", b"scenario_8")
        del f[artefacts.RESULTS_DATASET]
        f[artefacts.RESULTS_DATASET] = text
    with pytest.raises(ArtefactError, match="digest"):
        artefacts.read(a)


def test_a_tiny_file_declaring_gigabytes_is_refused_unread(tmp_path):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    with h5py.File(p, "r+") as f:
        f.create_dataset("zeros", shape=(1 << 31,), dtype="f8", chunks=(1 << 20,), compression=9)
    assert p.stat().st_size < 100_000
    with pytest.raises(ArtefactError, match="GiB"):
        artefacts.read(p)


def test_fifo_in_place_of_an_artefact_is_refused_without_opening_it(tmp_path):
    p = tmp_path / "a.h5"
    os.mkfifo(p)
    with pytest.raises(ArtefactError, match="FIFO"):  # opening it would block: a hang
        artefacts.read(p)


@pytest.fixture
def ran(cli, write_manifest):
    path = write_manifest()
    assert cli("run-all", str(path), "-q").exit_code == 0
    m = manifest.load(path)
    return path, m.artefact_path("sizing")


def test_changed_result_is_exit_3_and_run_all_rebuilds_it(cli, ran):
    path, art = ran
    good = art.read_bytes()
    with h5py.File(art, "r") as f:
        results = f.attrs["results"].decode()
    first = next(c for c in results if c.isdigit())
    _set_attr(art, "results", np.bytes_(results.replace(first, str((int(first) + 1) % 10), 1)))
    assert cli("show", str(art)).exit_code == 3
    row = json.loads(cli("status", str(path), "--json").stdout)["stages"][0]
    assert row["state"] == "invalid"
    assert cli("run-all", str(path), "-q").exit_code == 0
    assert art.read_bytes() == good


@pytest.mark.parametrize("kind", ["wrong-type", "fifo"])
def test_damage_never_blocks_recovery(cli, ran, kind):
    path, art = ran
    good = art.read_bytes()
    if kind == "wrong-type":
        _set_attr(art, "seed", np.bytes_("seven"))
    else:
        art.unlink()
        os.mkfifo(art)
    res = cli("show", str(art))
    assert res.exit_code == 3 and len(res.stderr.strip().splitlines()) == 1
    assert cli("status", str(path)).exit_code == 0
    assert cli("run-all", str(path), "-q").exit_code == 0
    assert art.read_bytes() == good


def test_a_folder_in_place_of_an_artefact_is_one_clear_line(cli, ran):
    path, art = ran
    art.unlink()
    art.mkdir()
    assert cli("show", str(art)).exit_code == 3
    res = cli("run-all", str(path), "-q")
    assert res.exit_code == 6 and "folder" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_show_escapes_terminal_sequences_from_a_crafted_artefact(cli, tmp_path):
    p = tmp_path / "a.h5"
    out = StageOutput({"x": Dataset(np.ones(3), "N", "red \x1b[31m alert\nsecond line")}, {})
    artefacts.write(p, "sizing", out, PROV)
    res = cli("show", str(p))
    assert res.exit_code == 0 and "\x1b" not in res.stdout and "alert\\nsecond" in res.stdout
