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
from hydrocli.artefacts.files import (
    io_message,
    remove_leftovers,
    write_text,
)
from hydrocli.errors import EnvironmentFailure, HydroError, LockError


class OutputLock:
    """An exclusive lock on an output folder, held by one run at a time.

    The lock is the operating system's (``fcntl.flock`` on ``.hydrocli.lock``): the kernel
    releases it when the holder exits however it exits, so a killed run never leaves a lock
    behind and two runs can never both hold it.  The lock file itself is never deleted (only
    ``hydrocli unlock --force`` does, see :func:`clear_lock`); a holder that finds the file
    replaced under it retries on the new one.  Who holds the lock (pid, host, start time) is
    written atomically to ``.hydrocli.lock.owner`` for messages only.  On taking the lock,
    leftover temporary files of killed writes (``.*.tmp``) are removed.

    Parameters
    ----------
    folder : pathlib.Path
        The output folder to lock (``with OutputLock(folder): ...``).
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
            os.close(fd)  # the lock file was replaced (hydrocli unlock --force): lock the new one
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
        remove_leftovers(self.folder)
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
    """The owner record of a folder's lock (pid, host, started), None if absent or unreadable.

    Parameters
    ----------
    folder : pathlib.Path
        The output folder.

    Returns
    -------
    dict or None
    """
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
    return (
        f"{folder}: {who} is using this output folder; wait for it, use --output, or if that "
        f"run is gone (another host crashed) clear it with "
        f"'hydrocli unlock --output {folder} --force'"
    )


def clear_lock(folder: Path, *, force: bool = False) -> str:
    """Clear a folder's lock: what ``hydrocli unlock`` does.

    A lock no process holds is simply cleaned (owner record, leftover temporary files).  A held
    lock is only broken with ``force``, and never when its owner is a live process on this
    host: the lock file is then deleted, so later runs lock a fresh file.

    Parameters
    ----------
    folder : pathlib.Path
        The output folder.
    force : bool, optional
        Break a lock held by a process that is not alive on this host.

    Returns
    -------
    str
        One line saying what was done.

    Raises
    ------
    LockError
        If the lock is held and ``force`` is not given, or its owner is alive on this host.
    """
    folder = Path(folder)
    path = folder / OutputLock.NAME
    if not path.exists() and not path.is_symlink():
        return f"{folder}: not locked"
    try:
        with OutputLock(folder):
            pass
        return f"{folder}: not locked (cleaned up)"
    except LockError:
        pass
    rec = lock_owner(folder) or {}
    if rec.get("host") == socket.gethostname() and _pid_alive(rec.get("pid")):
        raise LockError(
            f"{folder}: held by pid {rec.get('pid')} on this host, which is running; "
            "stop it (kill) instead of clearing its lock"
        )
    if not force:
        raise LockError(_held_message(folder, folder / OutputLock.OWNER))
    path.unlink()
    with contextlib.suppress(OSError):
        (folder / OutputLock.OWNER).unlink()
    return f"{folder}: lock of pid {rec.get('pid', '?')} on {rec.get('host', '?')} cleared"


def _pid_alive(pid: Any) -> bool:
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, TypeError, OverflowError):
        return True
    return True
