"""The output-folder lock: one writer per folder, and what ``hydrocli unlock`` may clear."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hydrocli import interrupts
from hydrocli.artefacts.files import io_message, write_text
from hydrocli.artefacts.folders import remove_leftovers
from hydrocli.errors import EnvironmentFailure, HydroError, LockError

__all__ = [
    "OutputLock",
    "lock_owner",
    "PROC_LOCKS",
    "local_holders",
    "clear_lock",
]


class OutputLock:
    """An exclusive lock on an output folder, held by one run at a time
    (``with OutputLock(folder): ...``).

    The lock is the kernel's (``fcntl.flock`` on ``.hydrocli.lock``): released when the holder
    exits however it exits, so a killed run never leaves a lock behind and two runs never both
    hold it.  The lock file is never deleted (not even by :func:`clear_lock`); a holder that finds
    it replaced (by hand) retries on the new one.  Who holds it (pid, host, start time) is written
    to ``.hydrocli.lock.owner``, for messages only.  Taking it removes the temporary files of
    killed writes.
    """

    NAME = ".hydrocli.lock"
    OWNER = ".hydrocli.lock.owner"

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.path = self.folder / self.NAME
        self.owner = self.folder / self.OWNER
        self.held = False
        self._fd: int | None = None

    def __enter__(self) -> OutputLock:
        for _ in range(10):
            fd = _open_lock_file(self.path)
            if not _try_flock(fd, self.path):
                os.close(fd)
                raise LockError(_held_message(self.folder, self.owner))
            if _same_file(fd, self.path):
                break
            os.close(fd)  # the lock file was replaced (by hand): lock the new one
        else:
            raise LockError(f"{self.path}: the lock file keeps changing; is 'unlock' looping?")
        self._fd, self.held = fd, True
        interrupts.on_second_signal(id(self), self._drop_owner)
        try:
            write_text(self.owner, json.dumps(_owner_record()) + "\n")
        except HydroError:  # EnvironmentFailure is an OSError too, but it is reported
            raise
        except OSError:
            pass
        try:
            remove_leftovers(self.folder)
        except BaseException:  # a tree past the walk's bounds: leave the lock as found
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._fd is None:
            return
        self._drop_owner()  # before releasing, so the next holder's record is never lost
        os.close(self._fd)  # releases the lock
        interrupts.on_second_signal(id(self), None)
        self._fd, self.held = None, False

    def _drop_owner(self) -> None:
        with contextlib.suppress(OSError):
            self.owner.unlink()


def _open_lock_file(path: Path) -> int:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # O_NOFOLLOW: a symbolic link planted as the lock file would make a run create and
        # lock a file wherever it points
        return os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except IsADirectoryError:
        raise EnvironmentFailure(
            f"{path}: the lock path is a directory; remove it (rmdir) and rerun"
        ) from None
    except OSError as exc:
        raise EnvironmentFailure(
            io_message(exc, path, "cannot create the output-folder lock")
        ) from None


def _try_flock(fd: int, path: Path) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as exc:  # ENOLCK, EOPNOTSUPP: a file system without locks
        os.close(fd)
        raise EnvironmentFailure(
            f"{path}: this file system does not support file locks ({exc.strerror}); "
            "use --output on a local disk"
        ) from None
    return True


def _same_file(fd: int, path: Path) -> bool:
    try:
        st = os.stat(path, follow_symlinks=False)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)


def _owner_record() -> dict[str, Any]:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def lock_owner(folder: Path) -> dict[str, Any] | None:
    """The owner record of a folder's lock (pid, host, started); None if absent or unreadable."""
    try:
        rec = json.loads((Path(folder) / OutputLock.OWNER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def _held_message(folder: Path, owner: Path) -> str:
    rec = lock_owner(folder)
    if rec is None:
        who = "another hydrocli run (owner not recorded yet)"
    else:
        who = (
            f"another hydrocli run (pid {rec.get('pid')} on {rec.get('host')}, "
            f"since {rec.get('started', '?')})"
        )
    return f"{folder}: {who} is using this output folder; wait for it or use another --output"


#: The kernel's table of file locks (Linux): who on this host holds which file's lock.
PROC_LOCKS = Path("/proc/locks")


def local_holders(path: Path) -> list[int] | None:
    """The pids on this host holding a lock on ``path`` (0: outside this pid namespace),
    from ``/proc/locks``; None if the kernel's lock table cannot be read (not Linux).
    """
    try:
        st = os.stat(path, follow_symlinks=False)
        table = PROC_LOCKS.read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    key = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    pids = []
    for line in table.splitlines():
        f = line.split()
        # "1: FLOCK  ADVISORY  WRITE 1234 fe:00:5678 0 EOF"; "1: -> FLOCK ..." is a waiter
        if len(f) >= 6 and f[1] != "->" and f[5] == key:
            pids.append(int(f[4]) if f[4].isdigit() else 0)
    return pids


def clear_lock(folder: Path, *, force: bool = False) -> str:
    """Clear what a run that is gone left beside a folder's lock (``hydrocli unlock``); one
    line saying what.

    The lock file itself is never removed (so no two processes ever lock different files of one
    folder), and a held lock is never broken: while any process holds it, this raises LockError,
    ``force`` or not.  A free lock is cleaned (stale owner record, leftovers) while this holds it.
    An owner record of another host, on a lock nobody here holds, may be a run on a file system
    whose locks do not reach across hosts: it is cleared only with ``force``.
    """
    folder = Path(folder)
    path = folder / OutputLock.NAME
    if not path.exists() and not path.is_symlink():
        return f"{folder}: not locked"
    fd = _open_lock_file(path)
    try:
        if not _try_flock(fd, path):
            raise LockError(_held_refusal(folder, path))
        return _clean_free_lock(folder, force)
    finally:
        with contextlib.suppress(OSError):
            os.close(fd)


def _held_refusal(folder: Path, path: Path) -> str:
    """Why a held lock is not cleared: who holds it (this host's kernel, or the owner record)."""
    rec = lock_owner(folder) or {}
    pids = local_holders(path)
    if pids is None or pids:
        pid = next((p for p in pids or [] if p), rec.get("pid", "?"))
        return (
            f"{folder}: the lock is held by pid {pid} on this host, which is running; "
            "hydrocli never breaks a held lock: wait for that run or stop it (kill)"
        )
    return (
        f"{folder}: the lock is held through the file server by pid {rec.get('pid', '?')} on "
        f"{rec.get('host', 'another host')}; hydrocli never breaks a held lock: stop that run, "
        "or if its host crashed the server releases the lock when that host's lease ends"
    )


def _clean_free_lock(folder: Path, force: bool) -> str:
    """Remove a stale owner record and leftovers of a lock this process now holds."""
    rec = lock_owner(folder)
    here = socket.gethostname()
    if rec is not None and rec.get("host") != here and not force:
        raise LockError(
            f"{folder}: nobody here holds the lock, but its owner record names pid "
            f"{rec.get('pid')} on {rec.get('host')} (since {rec.get('started', '?')}); if that "
            f"run is gone, clear it with 'hydrocli unlock --output {folder} --force'"
        )
    with contextlib.suppress(OSError):
        (folder / OutputLock.OWNER).unlink()
    left = remove_leftovers(folder)
    what = []
    if rec is not None:
        what.append(f"the owner record of pid {rec.get('pid', '?')} on {rec.get('host', '?')}")
    if left:
        what.append(f"{len(left)} temporary file{'s' if len(left) != 1 else ''} of killed writes")
    return f"{folder}: not locked" + (f"; cleared {' and '.join(what)}" if what else "")
