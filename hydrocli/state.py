"""What is known about a file while it is unchanged: its content digest and what reading it
verified, so ``status`` and a no-op ``run-all`` do not re-hash or re-open it.

Like dvc's state database: each entry is keyed by the file's real path and remembers the
file's stat signature (device, inode, size, mtime and ctime in ns).  An entry is used only
while the file's signature is the same; any write to the file changes its ctime (which no
program can set back), so a changed file is always read again, even one edited in place to
the same size with its mtime restored.  A file changed within :data:`RACY_SECONDS` of being
recorded could still share a timestamp with its earlier content (file times are coarse), so
such a file is not recorded at all (git's "racy" rule) and the next check reads it again.

The database is one SQLite file in the user's cache folder (``$HYDROCLI_STATE``, else
``$XDG_CACHE_HOME/hydrocli/state.sqlite``, else ``~/.cache/hydrocli/state.sqlite``), never in
the output folder: a no-op run touches none of its files.  The cache is an optimisation only:
when it cannot be read or written (a read-only home, a locked database) every file is simply
read again.  It stays bounded: above :data:`PRUNE_ABOVE` entries the first write of a process
drops those of files that no longer exist (:func:`_prune`).
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

__all__ = [
    "RACY_SECONDS",
    "location",
    "signature",
    "lookup",
    "record",
    "files_signature",
    "lookup_files",
    "record_files",
    "PRUNE_ABOVE",
]

#: A file whose ctime or mtime is this close to the clock is not recorded [s].
RACY_SECONDS = 2.0
#: Entries the database may hold; above it, a process's first write prunes the entries of
#: files that no longer exist, and empties the table if over half of them are left.
PRUNE_ABOVE = 50_000
_SCHEMA = "CREATE TABLE IF NOT EXISTS state (path TEXT, kind TEXT, sig TEXT, value TEXT, " \
    "PRIMARY KEY (path, kind))"  # fmt: skip
#: (database, process, thread) -> its connection; None when the database is unusable.
_connections: dict[tuple[Path, int, int], Any] = {}
#: Databases this process has checked for pruning (:func:`_prune`).
_checked: set[Path] = set()


def location() -> Path:
    """The state database's file.

    Returns
    -------
    pathlib.Path
        ``$HYDROCLI_STATE`` if set, else ``state.sqlite`` in the user's cache folder.
    """
    if os.environ.get("HYDROCLI_STATE"):
        return Path(os.environ["HYDROCLI_STATE"])
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(cache) / "hydrocli" / "state.sqlite"


def signature(path: Path) -> str | None:
    """The stat signature an entry is valid for: device, inode, size, mtime_ns, ctime_ns.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    str or None
        None when the file cannot be stat'ed.
    """
    try:
        st = os.stat(path)
    except OSError:
        return None
    return f"{st.st_dev}:{st.st_ino}:{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns}"


def _db() -> Any:
    """The open database of :func:`location`, or None when it is unusable."""

    path = location()
    # a connection serves the process and thread that opened it (never a forked copy)
    key = (path, os.getpid(), threading.get_ident())
    if key not in _connections:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            con = sqlite3.connect(path, timeout=2.0, isolation_level=None)
            con.execute("PRAGMA journal_mode=WAL")
            # a cache: no fsync per entry (a cold status records ~100); WAL stays consistent,
            # and an entry a power cut loses is only computed again
            con.execute("PRAGMA synchronous=NORMAL")
            con.execute(_SCHEMA)
            _connections[key] = con
        except (sqlite3.Error, OSError):
            _connections[key] = None
    return _connections[key]


def _key(path: Path) -> str:
    return os.path.realpath(path)


def lookup(path: Path, kind: str) -> Any:
    """What was recorded about ``path`` under ``kind``, if the file is unchanged since.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    kind : str
        What was recorded, e.g. ``"sha256"``.

    Returns
    -------
    object or None
        The JSON value recorded, or None (no entry, the file changed, or no database).
    """
    return _get(_key(path), kind, signature(path))


def record(path: Path, kind: str, value: Any, sig: str | None) -> None:
    """Remember ``value`` about ``path`` while its stat signature is ``sig``.

    Nothing is recorded when the file changed since ``sig`` was taken (before it was read),
    or when it was changed within :data:`RACY_SECONDS` of now.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    kind : str
        What ``value`` is, e.g. ``"sha256"``.
    value : object
        JSON-able.
    sig : str or None
        :func:`signature` taken before the file was read.
    """
    if sig is None or signature(path) != sig:
        return
    mtime_ns, ctime_ns = (int(x) for x in sig.split(":")[3:])
    if time.time_ns() - max(mtime_ns, ctime_ns) >= RACY_SECONDS * 1e9:
        _put(_key(path), kind, sig, value)


def files_signature(paths: Iterable[Path]) -> str | None:
    """The stat signature of a set of files: theirs (with their paths) hashed, and the newest
    of their times, so that a change to any one of them, or another set, changes it.

    Parameters
    ----------
    paths : iterable of pathlib.Path
        The files, in a fixed order.

    Returns
    -------
    str or None
        None when one of them cannot be stat'ed.
    """
    h = hashlib.sha256()
    newest = 0
    for path in paths:
        sig = signature(path)
        if sig is None:
            return None
        h.update(f"{path}\0{sig}\0".encode())
        newest = max(newest, *(int(x) for x in sig.split(":")[3:]))
    return f"{h.hexdigest()}:{newest}"


def lookup_files(key: str, kind: str, sig: str | None) -> Any:
    """What was recorded about a set of files (:func:`record_files`) while its signature is
    ``sig``.

    Parameters
    ----------
    key : str
        Names the set, e.g. ``"package:/path/to/hydrocli"``.
    kind : str
        What was recorded.
    sig : str or None
        :func:`files_signature` of the set now.

    Returns
    -------
    object or None
        The JSON value recorded, or None (no entry, a file changed, or no database).
    """
    return _get(key, kind, sig)


def record_files(key: str, kind: str, value: Any, sig: str | None) -> None:
    """Remember ``value`` about a set of files while its :func:`files_signature` is ``sig``.

    As :func:`record`: nothing is recorded when one of the files was changed within
    :data:`RACY_SECONDS` of now.

    Parameters
    ----------
    key : str
        Names the set.
    kind : str
        What ``value`` is.
    value : object
        JSON-able.
    sig : str or None
        :func:`files_signature` taken before the files were read.
    """
    if sig is not None and time.time_ns() - int(sig.rsplit(":", 1)[1]) >= RACY_SECONDS * 1e9:
        _put(key, kind, sig, value)


def _get(key: str, kind: str, sig: str | None) -> Any:
    """The value recorded under ``(key, kind)`` if it was recorded at signature ``sig``."""

    db = _db()
    if sig is None or db is None:
        return None
    try:
        row = db.execute(
            "SELECT sig, value FROM state WHERE path = ? AND kind = ?", (key, kind)
        ).fetchone()
    except sqlite3.Error:
        return None
    return json.loads(row[1]) if row and row[0] == sig else None


def _put(key: str, kind: str, sig: str, value: Any) -> None:
    """Record ``value`` under ``(key, kind)`` at signature ``sig`` (no database: nothing)."""

    db = _db()
    if db is None:
        return
    try:
        if location() not in _checked:
            _checked.add(location())
            _prune(db)
        db.execute(
            "INSERT OR REPLACE INTO state (path, kind, sig, value) VALUES (?, ?, ?, ?)",
            (key, kind, sig, json.dumps(value, sort_keys=True)),
        )
    except sqlite3.Error:
        return


def _prune(db: Any) -> None:
    """Keep the database bounded: above :data:`PRUNE_ABOVE` entries, drop those of files
    that no longer exist (an output folder deleted, a venv removed); if over half are left,
    empty it (a cache: its files are only read again)."""
    (n,) = db.execute("SELECT COUNT(*) FROM state").fetchone()
    if n <= PRUNE_ABOVE:
        return
    gone = [
        (key,)
        for (key,) in db.execute("SELECT DISTINCT path FROM state").fetchall()
        if os.path.isabs(key) and not os.path.exists(key)
    ]
    db.executemany("DELETE FROM state WHERE path = ?", gone)
    (n,) = db.execute("SELECT COUNT(*) FROM state").fetchone()
    if n > PRUNE_ABOVE // 2:
        db.execute("DELETE FROM state")
