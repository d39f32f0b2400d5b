"""The output-folder lock: one holder at a time under simultaneous starts, owner messages,
``hydrocli unlock`` and removal of leftover temporary files."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from hydrocli import artefacts, manifest
from hydrocli.artefacts import OutputLock
from hydrocli.errors import LockError

CONTENDER = r"""
import os, sys, time
from pathlib import Path
from hydrocli.artefacts import OutputLock
from hydrocli.errors import LockError
folder, go, rounds = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
print("ready", flush=True)
while not go.exists():
    time.sleep(0.001)
held = overlaps = 0
for _ in range(rounds):
    try:
        with OutputLock(folder):
            try:
                fd = os.open(folder / "holder", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                overlaps += 1
                continue
            os.close(fd)
            held += 1
            time.sleep(0.0005)
            os.unlink(folder / "holder")
    except LockError:
        pass
print(held, overlaps)
"""


@pytest.mark.parametrize("stale", [False, True])
def test_simultaneous_starts_never_have_two_holders(tmp_path, stale):
    folder = tmp_path / "out"
    folder.mkdir()
    if stale:  # a lock file left by an old hydrocli (JSON of a dead pid on this host)
        dead = subprocess.Popen([sys.executable, "-c", "pass"])
        dead.wait()
        record = {"pid": dead.pid, "host": socket.gethostname()}
        (folder / OutputLock.NAME).write_text(json.dumps(record))
    go = tmp_path / "go"
    env = {**os.environ, "PYTHONPATH": str(Path(artefacts.__file__).resolve().parents[2])}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", CONTENDER, str(folder), str(go), "150"],
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        for _ in range(5)
    ]
    for p in procs:  # every interpreter has started and waits for the go file
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
    go.touch()
    counts = [tuple(map(int, p.communicate(timeout=60)[0].split())) for p in procs]
    assert sum(c[1] for c in counts) == 0, counts  # never two holders
    assert sum(c[0] for c in counts) > 0, counts
    assert (folder / OutputLock.NAME).exists()  # never deleted


def test_a_held_lock_names_its_owner_and_how_to_clear_it(tmp_path):
    with OutputLock(tmp_path):
        owner = artefacts.lock_owner(tmp_path)
        assert owner["pid"] == os.getpid() and owner["host"] == socket.gethostname()
        with pytest.raises(LockError) as err:
            OutputLock(tmp_path).__enter__()
    msg = err.value.message
    assert f"pid {os.getpid()}" in msg and "since 20" in msg and "hydrocli unlock" in msg
    assert artefacts.lock_owner(tmp_path) is None  # owner record goes with the lock


def test_a_killed_holder_releases_the_lock(tmp_path):
    code = "import sys,time; from hydrocli.artefacts import OutputLock; "
    code += "l=OutputLock(sys.argv[1]).__enter__(); print('held', flush=True); time.sleep(60)"
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE)
    assert p.stdout.readline().strip() == b"held"
    with pytest.raises(LockError, match=f"pid {p.pid}"):
        OutputLock(tmp_path).__enter__()
    p.kill()
    p.wait()
    with OutputLock(tmp_path) as lock:  # the kernel released it; the stale owner is replaced
        assert lock.held and artefacts.lock_owner(tmp_path)["pid"] == os.getpid()


def test_unlock_command(cli, write_manifest):
    path = write_manifest()
    out = manifest.load(path).output_dir
    res = cli("unlock", str(path))
    assert res.exit_code == 0 and "not locked" in res.stdout
    with OutputLock(out):  # held by this (live) process: unlock refuses even with --force
        res = cli("unlock", str(path), "--force")
        assert res.exit_code == 4 and "running" in res.stderr
        # a holder recorded on another host (as after a crash over NFS): --force breaks it
        (out / OutputLock.OWNER).write_text(
            json.dumps({"pid": 1, "host": "elsewhere", "started": "2026-01-01T00:00:00+00:00"})
        )
        res = cli("unlock", str(path))
        assert res.exit_code == 4 and "elsewhere" in res.stderr and "--force" in res.stderr
        res = cli("unlock", str(path), "--force")
        assert res.exit_code == 0 and "cleared" in res.stdout
        with OutputLock(out) as fresh:  # a new lock file: a new run can start
            assert fresh.held


def test_leftover_temporary_files_are_removed_by_the_next_holder(tmp_path):
    (tmp_path / "figures" / "sizing").mkdir(parents=True)
    left = [tmp_path / ".sizing.h5.abc123.tmp", tmp_path / "figures/sizing/.a.png.x1y2.tmp"]
    for p in left:
        p.write_bytes(b"half")
    keep = tmp_path / "notes.tmp"
    keep.write_text("mine")
    with OutputLock(tmp_path):
        pass
    assert not any(p.exists() for p in left) and keep.exists()


def test_lock_path_that_is_a_directory_is_one_clear_line(cli, write_manifest):
    path = write_manifest()
    (manifest.load(path).output_dir / OutputLock.NAME).mkdir(parents=True)
    res = cli("run-all", str(path))
    assert res.exit_code == 6 and "lock path is a directory" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
