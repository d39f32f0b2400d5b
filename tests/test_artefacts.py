"""HDF5 artefacts: round trip, verification, reproducibility, atomic writes."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from hydrocli import artefacts
from hydrocli.errors import ArtefactError
from hydrocli.stages.base import Dataset, StageOutput


def _output(n: int = 100) -> StageOutput:
    return StageOutput(
        {
            "t": Dataset(np.linspace(0, 1, n), "s", "time"),
            "group/force": Dataset(np.sin(np.arange(n)), "N", "force"),
            "names": Dataset(["a", "bb"], "", "labels"),
            "flag": Dataset(np.array([True, False]), "", "flags"),
            "scalar": Dataset(np.float64(2.5), "Pa", "a scalar"),
        },
        {"value": 1.25, "label": "x", "nested": {"a": [1, 2]}},
    )


PROV = {"params": {"k": 1}, "inputs": {"a": "abc"}, "seed": 7}


def test_round_trip(tmp_path):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    art = artefacts.read(p, "sizing")
    assert art.stage == "sizing"
    np.testing.assert_array_equal(art["t"], np.linspace(0, 1, 100))
    assert art.units["group/force"] == "N" and art.descriptions["t"] == "time"
    assert list(art["names"]) == ["a", "bb"]
    assert art["scalar"] == 2.5
    assert art.results == {"value": 1.25, "label": "x", "nested": {"a": [1, 2]}}
    assert art.provenance["seed"] == 7 and art.provenance["inputs"] == {"a": "abc"}
    assert art.provenance["params_hash"] == artefacts.params_hash({"k": 1})


def test_attributes_are_fixed_length_ascii_for_matlab(tmp_path):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    with h5py.File(p) as f:
        for key in ("stage", "params", "results"):
            tid = f.attrs.get_id(key).get_type()
            assert isinstance(tid, h5py.h5t.TypeStringID) and not tid.is_variable_str()
        assert f["group/force"].fletcher32


def test_identical_bytes_for_identical_content(tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    artefacts.write(a, "sizing", _output(), PROV)
    time.sleep(1.1)  # a timestamp anywhere in the file would now differ
    artefacts.write(b, "sizing", _output(), PROV)
    assert a.read_bytes() == b.read_bytes()


def test_missing_foreign_wrong_stage(tmp_path):
    with pytest.raises(ArtefactError, match="not found"):
        artefacts.read(tmp_path / "none.h5")
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = [1, 2]
    with pytest.raises(ArtefactError, match="not a hydrocli artefact"):
        artefacts.read(foreign)
    text = tmp_path / "text.h5"
    text.write_text("hello")
    with pytest.raises(ArtefactError, match="unreadable or corrupt"):
        artefacts.read(text)
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    with pytest.raises(ArtefactError, match="expected 'tune'"):
        artefacts.read(p, "tune")


def test_truncated_file(tmp_path):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(5000), PROV)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ArtefactError):
        artefacts.read(p)


def test_corrupted_data_is_detected(tmp_path):
    p = tmp_path / "a.h5"
    n = 5000
    artefacts.write(p, "sizing", _output(n), PROV)
    with h5py.File(p) as f:
        offset = f["group/force"].id.get_chunk_info(0).byte_offset
    raw = bytearray(p.read_bytes())
    raw[offset + 100] ^= 0xFF
    p.write_bytes(bytes(raw))
    with pytest.raises(ArtefactError, match="corrupt"):
        artefacts.read(p)


def test_changed_values_fail_the_content_digest(tmp_path):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    with h5py.File(p, "r+") as f:
        f["scalar"][()] = 3.0
    with pytest.raises(ArtefactError, match="digest"):
        artefacts.read(p)


WRITER = """
import sys, numpy as np
from pathlib import Path
from hydrocli import artefacts
from hydrocli.stages.base import Dataset, StageOutput
big = {f"d{i}": Dataset(np.random.default_rng(i).random(2_000_000), "", "") for i in range(12)}
print("go", flush=True)
artefacts.write(Path(sys.argv[1]), "sizing", StageOutput(big, {}), {})
"""


def test_killed_mid_write_leaves_no_valid_artefact(tmp_path):
    target = tmp_path / "big.h5"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], stdout=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"go"
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not target.exists() or not artefacts.is_valid(target, "sizing")
    assert not artefacts.is_valid(target, "sizing")


def test_lock_refuses_a_live_holder_and_takes_over_a_stale_one(tmp_path):
    from hydrocli.errors import LockError

    with artefacts.OutputLock(tmp_path):
        with pytest.raises(LockError, match="another hydrocli run"):
            artefacts.OutputLock(tmp_path).__enter__()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock = Path(tmp_path) / artefacts.OutputLock.NAME
    import json
    import socket

    lock.write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname()}))
    with artefacts.OutputLock(tmp_path) as held:
        assert held.held
    assert lock.exists()  # the OS lock is released, the file stays (never deleted racily)


def test_a_real_bench_recording_is_never_overwritten(tmp_path):
    """Before: a simulated run silently replaced bench.recording.h5 from the real bench."""
    import numpy as np

    path = tmp_path / "bench.recording.h5"
    real = artefacts.Recording(path, {"target": "serial"})
    real.append("pid", {"seq": np.arange(5)}, {})
    real.close("complete")
    sim = artefacts.Recording(path, {"target": "simulator"})
    sim.close("complete")
    kept = sorted(tmp_path.glob("bench.recording.*.h5"))
    assert len(kept) == 1 and sim.kept == kept[0]
    back = artefacts.read_recording(kept[0])
    assert back["attrs"]["target"] == "serial" and back["groups"]["pid"]["seq"].size == 5
    assert artefacts.read_recording(path)["attrs"]["previous_serial_recording"] == str(kept[0])
    artefacts.Recording(path, {"target": "simulator"}).close("complete")  # sim over sim: fine
    assert len(sorted(tmp_path.glob("bench.recording.*.h5"))) == 1


def test_a_real_bench_artefact_is_kept_aside_from_a_simulated_run(tmp_path):
    """Before: a simulated run replaced bench.h5 from the real bench."""
    path = tmp_path / "bench.h5"
    artefacts.write(path, "bench", StageOutput({}, {"target": "serial"}), {"seed": 0})
    assert artefacts.keep_real_bench_artefact(path, "serial") is None  # serial over serial
    kept = artefacts.keep_real_bench_artefact(path, "simulator")
    assert kept is not None and not path.exists()
    assert artefacts.read(kept, "bench").results["target"] == "serial"
    artefacts.write(path, "bench", StageOutput({}, {"target": "simulator"}), {"seed": 0})
    assert artefacts.keep_real_bench_artefact(path, "simulator") is None


def test_read_once_reads_an_unchanged_artefact_once_and_a_changed_one_again(tmp_path, monkeypatch):
    p = tmp_path / "a.h5"
    artefacts.write(p, "sizing", _output(), PROV)
    opened: list[Path] = []
    real = artefacts.hdf5._read
    monkeypatch.setattr(
        artefacts.hdf5, "_read", lambda path, stage: opened.append(path) or real(path, stage)
    )
    with artefacts.read_once():
        first = artefacts.read(p, "sizing")
        first.results["mutated"] = True  # a copy: the next read does not see it
        first.data["t"][0] = -1.0
        again = artefacts.read(p, "sizing")
        assert artefacts.provenance(p, "sizing") == first.provenance
        assert len(opened) == 1 and "mutated" not in again.results and again["t"][0] != -1.0
        with pytest.raises(ArtefactError, match="expected .tune."):
            artefacts.read(p, "tune")  # another stage's: refused as always
        artefacts.write(p, "sizing", _output(7), PROV)  # replaced: read again
        assert len(artefacts.read(p, "sizing")["t"]) == 7
    n = len(opened)
    artefacts.read(p, "sizing")
    assert len(opened) == n + 1  # outside the block every read opens the file
