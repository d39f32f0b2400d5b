"""The digest cache (hydrocli.state): an unchanged file is not hashed or opened again, a
changed one always is -- even edited in place to the same size with its mtime put back."""

from __future__ import annotations

import hashlib
import os
import shutil
import time

import h5py
import pytest

from hydrocli import artefacts, state
from hydrocli.errors import ArtefactError


@pytest.fixture
def settled(monkeypatch):
    """A short racy window (file times tick far faster than 50 ms), so a test can record a
    file once it is that old (:func:`aged`), and any later write moves its ctime."""
    monkeypatch.setattr(state, "RACY_SECONDS", 0.05)
    return aged


def aged(*paths) -> None:
    """Wait until each file's last change is older than the racy window (a condition on
    the file's own timestamps, not a timing assertion)."""
    for p in paths:
        st = os.stat(p)
        while time.time_ns() - max(st.st_mtime_ns, st.st_ctime_ns) < state.RACY_SECONDS * 1e9:
            time.sleep(0.01)


def flip_byte_in_place(path, offset: int) -> None:
    """Change one byte without changing the size, then put the mtime back."""
    st = os.stat(path)
    with open(path, "r+b") as f:
        f.seek(offset)
        b = f.read(1)
        f.seek(offset)
        f.write(bytes([b[0] ^ 0xFF]))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert os.stat(path).st_size == st.st_size
    assert os.stat(path).st_mtime_ns == st.st_mtime_ns


def chunk_offset(path) -> int:
    """Where the first chunked dataset's data starts in the file."""
    with h5py.File(path, "r") as f:
        names: list[str] = []
        f.visititems(lambda n, o: names.append(n) if getattr(o, "chunks", None) else None)
        return f[names[0]].id.get_chunk_info(0).byte_offset + 8


def test_an_unchanged_file_is_not_hashed_again(settled, tmp_path, monkeypatch):
    p = tmp_path / "a.bin"
    p.write_bytes(b"x" * 5000)
    aged(p)
    assert artefacts.digest(p) == hashlib.sha256(b"x" * 5000).hexdigest()
    assert state.lookup(p, "sha256") == artefacts.digest(p)

    def no_read(*args, **kwargs):
        raise AssertionError("the file was read again")

    monkeypatch.setattr(artefacts, "open", no_read, raising=False)
    assert artefacts.digest(p) == hashlib.sha256(b"x" * 5000).hexdigest()


def test_a_same_size_same_mtime_edit_is_detected_by_its_ctime(settled, tmp_path):
    p = tmp_path / "a.bin"
    p.write_bytes(bytes(range(256)) * 20)
    aged(p)
    before = artefacts.digest(p)
    assert state.lookup(p, "sha256") == before
    flip_byte_in_place(p, 1000)
    assert state.lookup(p, "sha256") is None  # the ctime moved: the entry no longer holds
    assert artefacts.digest(p) == hashlib.sha256(p.read_bytes()).hexdigest() != before


def test_a_replaced_file_is_hashed_again(settled, tmp_path):
    p, q = tmp_path / "a.bin", tmp_path / "b.bin"
    p.write_bytes(b"old")
    q.write_bytes(b"new")
    aged(p)
    artefacts.digest(p)
    assert state.lookup(p, "sha256") == hashlib.sha256(b"old").hexdigest()
    shutil.copystat(p, q)
    os.replace(q, p)  # another inode at the same path
    assert artefacts.digest(p) == hashlib.sha256(b"new").hexdigest()


def test_a_file_just_written_is_not_recorded(tmp_path, monkeypatch):
    """Within the racy window a later write could share the file's timestamps."""
    monkeypatch.setattr(state, "RACY_SECONDS", 1e6)  # "just": whatever the machine's load
    p = tmp_path / "a.bin"
    p.write_bytes(b"fresh")
    assert artefacts.digest(p) == hashlib.sha256(b"fresh").hexdigest()
    assert state.lookup(p, "sha256") is None


def test_a_corrupted_artefact_is_read_and_refused_again(settled, quick_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    path = out / "sizing.h5"
    aged(path)
    prov = artefacts.provenance(path, "sizing")
    assert prov == artefacts.read(path, "sizing").provenance
    assert state.lookup(path, "provenance")["provenance"] == prov
    assert artefacts.provenance(path, "sizing") == prov  # from the cache
    with pytest.raises(ArtefactError, match="is a 'sizing' artefact, expected 'tune'"):
        artefacts.provenance(path, "tune")  # a cached entry of another stage is no answer
    flip_byte_in_place(path, chunk_offset(path))
    with pytest.raises(ArtefactError, match="corrupt"):
        artefacts.provenance(path, "sizing")


def test_an_unusable_database_only_costs_time(settled, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("HYDROCLI_STATE", str(blocker / "state.sqlite"))
    p = tmp_path / "a.bin"
    p.write_bytes(b"abc")
    aged(p)
    assert artefacts.digest(p) == hashlib.sha256(b"abc").hexdigest()
    assert state.lookup(p, "sha256") is None


def test_the_database_is_pruned_of_files_that_are_gone(settled, tmp_path, monkeypatch):
    """Above PRUNE_ABOVE entries, a process's first write drops the entries of deleted files
    and keeps the others; a database still mostly live is emptied."""
    monkeypatch.setenv("HYDROCLI_STATE", str(tmp_path / "state.sqlite"))
    monkeypatch.setattr(state, "PRUNE_ABOVE", 4)
    files = [tmp_path / f"f{i}.bin" for i in range(6)]
    for p in files:
        p.write_bytes(p.name.encode())
    aged(*files)
    for p in files:
        state.record(p, "sha256", p.name, state.signature(p))
    assert all(state.lookup(p, "sha256") == p.name for p in files)
    for p in files[:4]:  # four of six gone: two left, not over half of the limit
        p.unlink()
    monkeypatch.setattr(state, "_checked", set())  # a new process
    late = tmp_path / "late.bin"
    late.write_bytes(b"late")
    aged(late)
    state.record(late, "sha256", "late", state.signature(late))
    db = state._db()
    kept = {k for (k,) in db.execute("SELECT path FROM state").fetchall()}
    assert kept == {os.path.realpath(p) for p in (*files[4:], late)}

    monkeypatch.setattr(state, "PRUNE_ABOVE", 2)  # every file alive, over the limit: emptied
    monkeypatch.setattr(state, "_checked", set())
    state.record(late, "other", 1, state.signature(late))
    assert [k for (k,) in db.execute("SELECT kind FROM state").fetchall()] == ["other"]
