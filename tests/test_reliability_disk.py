"""A disk that fills during a run: one line and exit 6, never a crash inside HDF5; artefacts
are built in memory and written with the ordinary atomic write, byte for byte as before."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from hydrocli import artefacts
from hydrocli.artefacts import hdf5
from hydrocli.outputs import Dataset, StageOutput

ROOT = str(Path(artefacts.__file__).resolve().parents[2])


@pytest.fixture
def small_disk(tmp_path):
    """Mount a tmpfs of a given size on a fresh folder (root only; skipped otherwise)."""
    mounted: list[Path] = []

    def mount(size: str) -> Path:
        where = tmp_path / f"disk-{size}"
        where.mkdir()
        res = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
            capture_output=True,
            text=True,
        )
        if res.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip() or res.returncode}")
        mounted.append(where)
        return where

    yield mount
    for where in mounted:
        subprocess.run(["umount", str(where)], check=False)


# 600k fills during an artefact write, 4100k during the bench's recording (written in place)
@pytest.mark.parametrize("size", ["600k", "4100k"])
def test_run_all_on_a_disk_that_fills_is_one_line_exit_6(small_disk, size):
    out = small_disk(size) / "out"
    for attempt in ("first", "rerun with the disk still full"):
        res = subprocess.run(
            [sys.executable, "-m", "hydrocli", "run-all", "quick", "--output", str(out), "-q"],
            capture_output=True,
            text=True,
            env={**os.environ, "PYTHONPATH": ROOT},
        )
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 6, (attempt, res.returncode, res.stderr[-2000:])
        assert len(lines) == 1 and "the disk is full; free space and rerun" in lines[0], lines
        assert not list(out.rglob(artefacts.TMP_GLOB)), attempt  # no partial temporary file


def _output() -> StageOutput:
    rng = np.random.default_rng(3)
    return StageOutput(
        datasets={
            "t": Dataset(np.arange(500) * 1e-3, "s", "time"),
            "run/force": Dataset(rng.normal(size=500), "N", "force"),
            "names": Dataset(np.array(["a", "bb"]), "", "labels"),
            "scalar": Dataset(2.5, "m", "a scalar"),
        },
        results={"x": 1.0, "long": "y" * 60_000},  # the results dataset too
    )


def test_the_artefact_built_in_memory_has_the_bytes_hdf5_writes_to_disk(tmp_path):
    prov = {"params": {"a": 1}, "inputs": {}, "seed": 4}
    with h5py.File(tmp_path / "disk.h5", "w", track_order=False) as f:
        hdf5.fill_h5(f, "sizing", _output(), prov)
    artefacts.write(tmp_path / "a.h5", "sizing", _output(), prov)
    assert (tmp_path / "a.h5").read_bytes() == (tmp_path / "disk.h5").read_bytes()
    assert artefacts.read(tmp_path / "a.h5", "sizing").results["x"] == 1.0
