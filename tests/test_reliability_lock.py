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
from hydrocli.errors import EnvironmentFailure, LockError
folder, go, rounds = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
drop = sys.argv[4:] == ["drop"]  # hold without an owner record (it is for messages only)
print("ready", flush=True)
while not go.exists():
    time.sleep(0.001)
held = overlaps = attempts = 0
while held + overlaps < rounds and attempts < 1000 * rounds:  # rounds in which it held the lock
    attempts += 1
    try:
        with OutputLock(folder) as lock:
            if drop and lock.owner.exists():
                os.unlink(lock.owner)
            try:
                fd = os.open(folder / "holder", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                overlaps += 1
                continue
            os.close(fd)
            held += 1
            time.sleep(0.002 if drop else 0.0005)
            os.unlink(folder / "holder")
    except LockError:
        pass
    except EnvironmentFailure:  # a second holder's start-up cleanup removed this one's file
        overlaps += 1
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


def test_a_held_lock_names_its_owner(tmp_path):
    with OutputLock(tmp_path):
        owner = artefacts.lock_owner(tmp_path)
        assert owner["pid"] == os.getpid() and owner["host"] == socket.gethostname()
        with pytest.raises(LockError) as err:
            OutputLock(tmp_path).__enter__()
    msg = err.value.message
    assert f"pid {os.getpid()}" in msg and "since 20" in msg and "wait for it" in msg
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
    elsewhere = {"pid": 1, "host": "elsewhere", "started": "2026-01-01T00:00:00+00:00"}
    with OutputLock(out):  # held by this (live) process: unlock refuses even with --force
        # even when the owner record lies (names another host): the kernel knows the holder
        (out / OutputLock.OWNER).write_text(json.dumps(elsewhere))
        for args in ((), ("--force",)):
            res = cli("unlock", str(path), *args)
            assert res.exit_code == 4 and f"pid {os.getpid()} on this host" in res.stderr
    # nobody holds the lock, but the record names another host (locks that do not cross hosts)
    (out / OutputLock.OWNER).write_text(json.dumps(elsewhere))
    res = cli("unlock", str(path))
    assert res.exit_code == 4 and "elsewhere" in res.stderr and "--force" in res.stderr
    res = cli("unlock", str(path), "--force")
    assert res.exit_code == 0 and "cleared the owner record of pid 1 on elsewhere" in res.stdout
    assert artefacts.lock_owner(out) is None and (out / OutputLock.NAME).exists()
    with OutputLock(out) as fresh:
        assert fresh.held


HOLDER = (
    "import os,sys,time; from hydrocli.artefacts import OutputLock; "
    "l=OutputLock(sys.argv[1]).__enter__(); os.unlink(l.owner); print('held', flush=True); "
    "time.sleep(60)"
)


def test_unlock_force_never_breaks_a_live_holder_whose_owner_record_is_missing(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(Path(artefacts.__file__).resolve().parents[2])}
    p = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(tmp_path)], stdout=subprocess.PIPE, env=env
    )
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == b"held"
        inode = (tmp_path / OutputLock.NAME).stat().st_ino
        with pytest.raises(LockError, match=f"held by pid {p.pid} on this host"):
            artefacts.clear_lock(tmp_path, force=True)
        assert (tmp_path / OutputLock.NAME).stat().st_ino == inode  # the same file, still there
        with pytest.raises(LockError):  # so no second writer gets in
            OutputLock(tmp_path).__enter__()
    finally:
        p.kill()
        p.wait()


def test_a_lock_held_through_the_file_server_is_not_broken(tmp_path, monkeypatch):
    """Held, but no process on this host holds it: another host's run on a shared folder."""
    table = tmp_path / "locks"
    table.write_text("")  # this kernel's lock table shows no local holder
    (tmp_path / OutputLock.OWNER).write_text(json.dumps({"pid": 7, "host": "rig-2"}))
    with OutputLock(tmp_path):
        (tmp_path / OutputLock.OWNER).write_text(json.dumps({"pid": 7, "host": "rig-2"}))
        monkeypatch.setattr(artefacts.lock, "PROC_LOCKS", table)
        with pytest.raises(LockError, match="through the file server by pid 7 on rig-2"):
            artefacts.clear_lock(tmp_path, force=True)
        assert (tmp_path / OutputLock.NAME).exists()


UNLOCKER = r"""
import sys, time
from pathlib import Path
from hydrocli.artefacts import clear_lock
from hydrocli.errors import LockError
folder, go, stop = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
print("ready", flush=True)
while not go.exists():
    time.sleep(0.001)
n = 0
while not stop.exists():
    try:
        clear_lock(folder, force=True)
    except (LockError, OSError):
        pass
    n += 1
    time.sleep(0.0002)
print(n)
"""


def test_a_looping_unlocker_never_admits_a_second_holder(tmp_path):
    folder, go, stop = tmp_path / "out", tmp_path / "go", tmp_path / "stop"
    folder.mkdir()
    env = {**os.environ, "PYTHONPATH": str(Path(artefacts.__file__).resolve().parents[2])}
    unlocker = subprocess.Popen(
        [sys.executable, "-c", UNLOCKER, str(folder), str(go), str(stop)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", CONTENDER, str(folder), str(go), "100", "drop"],
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        for _ in range(4)
    ]
    for p in [unlocker, *procs]:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
    go.touch()
    counts = [tuple(map(int, p.communicate(timeout=120)[0].split())) for p in procs]
    stop.touch()
    unlocks = int(unlocker.communicate(timeout=60)[0])
    assert sum(c[1] for c in counts) == 0, counts  # 400 rounds, never two holders
    assert sum(c[0] for c in counts) > 0 and unlocks > 0, (counts, unlocks)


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
