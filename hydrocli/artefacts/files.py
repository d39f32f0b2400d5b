"""Plain files: atomic writes (a temporary file renamed into place), reads of JSON, YAML and
text, the checks that keep a read or a write inside its folder, and the one-line message of an
operating-system failure.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

from hydrocli.artefacts.digests import json_default
from hydrocli.errors import ArtefactError, EnvironmentFailure, HydroError, InputError

__all__ = [
    "io_message",
    "check_regular",
    "write_text",
    "write_bytes",
    "write_json",
    "read_json",
    "read_yaml",
    "read_text",
    "confine",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def _atomic(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it into place only on success.

    An OS failure (read-only or full disk, a folder in the way) becomes an EnvironmentFailure
    naming the file and what to do.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise _env_failure(exc, path) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp_path, path)
        with contextlib.suppress(OSError):
            dfd = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
    except OSError as exc:
        if isinstance(exc, HydroError) or _errno(exc) is None:  # ours (LockError, ...) as is
            raise
        raise _env_failure(exc, path) from None
    finally:
        with contextlib.suppress(OSError):
            tmp_path.unlink()


def _errno(exc: OSError) -> int | None:
    """The errno of an OSError, also when HDF5 only spells it in the message."""
    if exc.errno:
        return exc.errno

    m = re.search(r"errno = (\d+)", str(exc))
    return int(m.group(1)) if m else None


def _env_failure(exc: OSError, path: Path) -> Exception:
    return EnvironmentFailure(io_message(exc, path, "cannot write"))


def io_message(exc: OSError, path: Path | str, what: str) -> str:
    """One line for an OS failure: ``"<file>: <what>: <hint>"`` (the exception's own file
    name wins over ``path``).
    """
    hints = {
        errno.EROFS: "the file system is read-only; use --output on a writable folder",
        errno.EACCES: "permission denied; use --output on a folder you can write",
        errno.EPERM: "operation not permitted; use --output on a folder you can write",
        errno.ENOSPC: "the disk is full; free space and rerun",
        errno.EDQUOT: "the disk quota is exceeded; free space and rerun",
        errno.ENAMETOOLONG: "the path is too long; use a shorter --output or artefact name",
        errno.ENOTDIR: "a part of the path is a file, not a folder",
        errno.EEXIST: "a file is in the way",
        errno.EISDIR: "a folder is in the way",
        errno.ELOOP: "too many symbolic links (or a symlink where none is allowed)",
    }
    code = _errno(exc) or 0
    hint = hints.get(code) or (os.strerror(code) if code else _short(exc))
    where = path if exc.filename is None else exc.filename
    return f"{where}: {what}: {hint}"


def _short(exc: Exception) -> str:
    return str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__


def check_regular(path: Path, what: str, hint: str) -> None:
    """Refuse anything but a regular file before opening it (a FIFO would block it forever)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise ArtefactError(f"{path}: {what} not found ({hint})") from None
    except OSError as exc:
        raise ArtefactError(io_message(exc, path, f"cannot read the {what}")) from None
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a FIFO or device, not a file"
        raise ArtefactError(f"{path}: {what} is {kind}; remove it and rerun the stage")


def write_text(path: Path, text: str) -> None:
    """Write a UTF-8 text file atomically."""
    write_bytes(path, text.encode("utf-8"))


def write_bytes(path: Path, data: bytes) -> None:
    """Write a binary file atomically (EnvironmentFailure if the OS refuses)."""
    with _atomic(path) as tmp:
        tmp.write_bytes(data)


def remove(path: Path) -> None:
    """Delete a file if it is there (EnvironmentFailure if the OS refuses)."""
    try:
        path.unlink(missing_ok=True)
    except OSError as exc:
        raise _env_failure(exc, path) from None


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON with sorted keys, atomically (numpy values converted)."""
    write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=json_default) + "\n")


def read_json(path: Path) -> Any:
    """A JSON file's content; None if it does not exist, ArtefactError if unreadable."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise ArtefactError(f"{path}: unreadable JSON ({_short(exc)})") from None


def read_yaml(path: Path) -> Any:
    """A small YAML (or JSON) file's content, read safely (e.g. a ``compare`` tolerance file)."""
    try:
        return yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: cannot read as YAML ({_short(exc)})") from None


def read_text(path: Path) -> str | None:
    """A UTF-8 text file's content, or None if it does not exist."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return None


def confine(path: Path, root: Path) -> Path:
    """Refuse (EnvironmentFailure) a write that would leave ``root`` through a symbolic link.

    ``path`` itself must not be a link, and its folder, links resolved, must lie inside ``root``
    (resolved too: a symlinked output folder itself is the user's choice).
    """
    top = Path(root).resolve()
    if path.is_symlink():
        raise EnvironmentFailure(
            f"{path}: is a symbolic link; hydrocli does not write through links in the output "
            "folder (remove it)"
        )
    real = path.parent.resolve()
    if not real.is_relative_to(top):
        raise EnvironmentFailure(
            f"{path}: its folder leads outside the output folder {root} through a symbolic "
            f"link (to {real}); remove the link"
        )
    return path
