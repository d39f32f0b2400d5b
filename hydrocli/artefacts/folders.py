"""Reading inside a folder someone else may have written: bounded walks, regular files only.

A results folder can come from a colleague or an archive.  What hydrocli reads from one (its
artefacts, summaries and figures for ``--inputs-from``, ``report``, ``runs`` and ``compare``)
must be a regular file inside that folder: a symbolic link leading out of it (to a secret
file or folder), a FIFO (which would block a reader forever), a device or a socket is refused
with one line naming it.  Walks are iterative and bounded in depth and in entries, so a
crafted tree is one line too, never a ``RecursionError`` or a hang.
"""

from __future__ import annotations

import contextlib
import os
import stat
from pathlib import Path

from hydrocli.artefacts.files import confine, io_message, write_bytes
from hydrocli.errors import ArtefactError

__all__ = [
    "WALK_DEPTH",
    "WALK_ENTRIES",
    "TMP_GLOB",
    "walk",
    "check_inside",
    "read_inside",
    "copy_folder",
    "check_folder_inside",
    "read_pngs",
    "remove_leftovers",
]

#: A walk goes at most this many folders deep below the folder it was given.
WALK_DEPTH = 40
#: A walk lists at most this many files and folders in all.
WALK_ENTRIES = 200_000
#: Temporary files of the atomic writes are named ``.<name>.<random>.tmp``.
TMP_GLOB = ".*.tmp"


def walk(folder: Path, *, depth: int = WALK_DEPTH, entries: int = WALK_ENTRIES) -> list[Path]:
    """Every entry below ``folder`` that is not a folder, sorted, as found (check one with
    :func:`check_inside` before reading it); symlinked folders are not entered.

    Iterative and bounded in depth and entries: a crafted tree is an ArtefactError, never a
    RecursionError or a hang.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found: list[Path] = []
    todo, seen = [(folder, 0)], 0
    while todo:
        here, level = todo.pop()
        try:
            with os.scandir(here) as it:
                listed = list(it)
        except OSError as exc:
            raise ArtefactError(io_message(exc, here, "cannot list the folder")) from None
        seen += len(listed)
        if seen > entries:
            raise ArtefactError(
                f"{folder}: holds more than {entries} files and folders; "
                "move what is not hydrocli's out of it"
            )
        for e in listed:
            if not e.is_dir(follow_symlinks=False):
                found.append(Path(e.path))
            elif level >= depth:
                raise ArtefactError(
                    f"{e.path}: nested more than {depth} folders deep below {folder}; "
                    "move or remove it"
                )
            else:
                todo.append((Path(e.path), level + 1))
    return sorted(found)


def check_inside(path: Path, root: Path, what: str) -> Path:
    """The resolved path of a regular file inside ``root``, or an ArtefactError naming it.

    A link is followed only while it stays inside ``root`` (``root`` itself may be a link: the
    user's choice).
    """
    top = Path(root).resolve()
    try:
        real = Path(path).resolve(strict=True)
        mode = os.stat(real).st_mode
    except FileNotFoundError:
        raise ArtefactError(f"{path}: {what} not found (or a link to nothing)") from None
    except (OSError, RuntimeError) as exc:  # a symlink loop is a RuntimeError in pathlib
        raise ArtefactError(f"{path}: cannot read the {what} ({exc})") from None
    if not real.is_relative_to(top):
        raise ArtefactError(
            f"{path}: the {what} leads outside {root} through a symbolic link; refused"
        )
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a FIFO, device or socket"
        raise ArtefactError(f"{path}: the {what} is {kind}, not a regular file; refused")
    return real


def read_inside(path: Path, root: Path, what: str) -> bytes:
    """The bytes of a regular file inside ``root`` (see :func:`check_inside`)."""
    real = check_inside(path, root, what)
    try:  # no link and no FIFO swapped in since the check (a FIFO would block the open)
        fd = os.open(real, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise ArtefactError(io_message(exc, path, f"cannot read the {what}")) from None
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise ArtefactError(f"{path}: the {what} is not a regular file; refused")
        return f.read()


def copy_folder(src: Path, dst: Path, src_root: Path, dst_root: Path) -> list[Path]:
    """Copy the regular files of ``src`` (inside ``src_root``) to ``dst`` (inside
    ``dst_root``), each checked as by :func:`read_inside` and written atomically; hidden files
    (temporary files of killed writes) are not copied.  Returns the files written.
    """
    src, dst = Path(src), Path(dst)
    check_folder_inside(src, src_root)
    files = [p for p in walk(src) if not p.name.startswith(".")]
    data = {p: read_inside(p, src_root, "file") for p in files}  # all refused before any write
    written = []
    for p, content in data.items():
        target = dst / p.relative_to(src)
        write_bytes(confine(target, dst_root), content)
        written.append(target)
    return written


def check_folder_inside(folder: Path, root: Path) -> None:
    """Refuse (ArtefactError) a folder that leads outside ``root`` through a symbolic link."""
    top, real = Path(root).resolve(), Path(folder).resolve()
    if not real.is_relative_to(top):
        raise ArtefactError(
            f"{folder}: the folder leads outside {root} through a symbolic link; refused"
        )


def read_pngs(folder: Path, root: Path | None = None, suffix: str = ".png") -> dict[str, bytes]:
    """The figures in ``folder`` (name without suffix -> bytes), sorted by name; each a regular
    file inside ``root`` (default ``folder``).  A missing folder has none.
    """
    folder = Path(folder)
    root = folder if root is None else Path(root)
    if not folder.is_dir():
        return {}
    check_folder_inside(folder, root)
    try:
        names = sorted(e.name for e in os.scandir(folder) if e.name.endswith(suffix))
    except OSError as exc:
        raise ArtefactError(io_message(exc, folder, "cannot list the folder")) from None
    return {n[: -len(suffix)]: read_inside(folder / n, root, "figure") for n in names}


def remove_leftovers(folder: Path) -> list[Path]:
    """Delete the temporary files killed writes left in ``folder`` (call with the lock
    held); returns the files removed.
    """
    removed = []
    for p in walk(folder):
        if p.match(TMP_GLOB) and not p.is_symlink():
            with contextlib.suppress(OSError):
                p.unlink()
                removed.append(p)
    return removed
