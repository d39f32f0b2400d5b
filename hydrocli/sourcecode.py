"""What code made an artefact: a digest of hydrocli's own source and the library versions.

A stage's output depends on the source of its module and of everything that module imports
inside hydrocli (found statically: every ``import`` / ``from ... import`` of a ``hydrocli``
module, at module level or inside a function), on the runner that writes it, and on the
numerical libraries.  :func:`stage_code` records this; :func:`code_change` says what differs,
so ``hydrocli status`` can say "code changed: hydrocli source (stages/tune.py)" or "code
changed: numpy 2.1.0 -> 2.2.0".  The report's rebuild digest uses the same
:func:`source_digest`.

Files are hashed by content (not by time), each read once per process while its stat
signature (inode, size, mtime and ctime in ns) is unchanged, so the check costs a few
milliseconds; nothing is kept between processes.
"""

from __future__ import annotations

import functools
import hashlib
import re
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = [
    "LIBRARIES",
    "PACKAGE",
    "library_versions",
    "module_files",
    "source_digest",
    "stage_code",
    "code_change",
]

#: Libraries whose version can change a result (the numerics, and the HDF5 writer).
LIBRARIES = ("numpy", "scipy", "control", "numba", "h5py")
#: The imported hydrocli package's folder (the installed or PYTHONPATH copy that runs).
PACKAGE = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=1)
def library_versions() -> dict[str, str]:
    """Installed versions of :data:`LIBRARIES` (absent ones are left out)."""
    out: dict[str, str] = {}
    for dist in LIBRARIES:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return dict(sorted(out.items()))


def _modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> file (listed once per process)."""
    return _package_modules(PACKAGE)


@functools.lru_cache(maxsize=4)
def _package_modules(package: Path) -> dict[str, Path]:
    out = {}
    for f in package.rglob("*.py"):
        rel = f.relative_to(package.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = f
    return out


#: An import statement at the start of a line (indented or not): ``import a.b, c as d``,
#: ``from x import y`` or ``from .x import (y,\n z)``.  Read by a regular expression, not by
#: parsing the file (~100x faster, so ``status`` and a no-op ``run-all`` start at once); it
#: finds every import :mod:`ast` finds (tested over the whole package), and a docstring line
#: that looks like an import can only add a dependency, never hide one.
_IMPORT = re.compile(
    r"^[ \t]*(?:from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)|import[ \t]+([^\n]*))",
    re.MULTILINE,
)


def _imported_names(clause: str) -> list[str]:
    """``"(a, b as c)  # note"`` -> ``["a", "b"]``."""
    lines = [line.split("#", 1)[0] for line in clause.split("\n")]
    text = " ".join(lines).replace("(", " ").replace(")", " ")
    text = text.replace("\\", " ")
    return [part.split()[0] for part in text.split(",") if part.split()]


@functools.lru_cache(maxsize=1024)
def _file_info(path: Path, signature: tuple[int, ...]) -> tuple[str, frozenset[str]]:
    """:func:`_scan`, once per process while the file's stat ``signature`` is unchanged."""
    return _scan(path)


def _scan(path: Path) -> tuple[str, frozenset[str]]:
    """SHA-256 of a file and the absolute hydrocli module names it imports."""
    data = path.read_bytes()
    names: set[str] = set()
    package = _module_of(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    text = data.decode("utf-8", errors="replace").replace(";", "\n")  # one statement a line
    for m in _IMPORT.finditer(text):
        if m.group(3) is not None:
            names.update(_imported_names(m.group(3)))
            continue
        base = m.group(1)
        level = len(base) - len(base.lstrip("."))
        base = base[level:]
        if level:
            head = package[: len(package) - level + 1]
            base = ".".join([*head, *([base] if base else [])])
        names.add(base)
        names.update(f"{base}.{a}" for a in _imported_names(m.group(2)))
    return hashlib.sha256(data).hexdigest(), frozenset(n for n in names if n.startswith("hydrocli"))


def _module_of(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


def _info(path: Path) -> tuple[str, frozenset[str]]:
    st = path.stat()
    return _file_info(path, (st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns))


def module_files(modules: Iterable[str], skip: Iterable[str] = ()) -> list[Path]:
    """The files of ``modules`` and of every hydrocli module they import, transitively.

    Importing ``hydrocli.a.b`` also runs ``hydrocli/__init__.py`` and ``hydrocli/a/__init__.py``,
    so those count too.
    """
    known = _modules()
    seen: set[str] = set(skip)
    todo = list(modules)
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for i in range(1, len(parts) + 1):
            mod = ".".join(parts[:i])
            if mod in known and mod not in seen:
                seen.add(mod)
                todo.extend(_info(known[mod])[1])
    return sorted(known[m] for m in seen - set(skip) if m in known)


def source_digest(modules: Iterable[str]) -> str:
    """SHA-256 over the source of ``modules`` and everything they import within hydrocli."""
    return _digest(_file_digests(modules))


def _file_digests(modules: Iterable[str], skip: Iterable[str] = ()) -> dict[str, str]:
    """Path inside the package -> first 16 hex digits of each needed file's SHA-256."""
    return {_relative(f, PACKAGE): _info(f)[0][:16] for f in module_files(modules, skip)}


@functools.lru_cache(maxsize=1024)
def _relative(path: Path, package: Path) -> str:
    return path.relative_to(package).as_posix()


def _digest(files: dict[str, str]) -> str:
    h = hashlib.sha256(b"hydrocli-source-1\0")
    for rel in sorted(files):
        h.update(f"{rel}\0{files[rel]}\0".encode())
    return h.hexdigest()


def stage_code(modules: Iterable[str], skip: Iterable[str] = ()) -> dict[str, Any]:
    """The code record stored in an artefact's provenance: ``source`` (digest), ``files`` (path
    inside the package -> first 16 hex digits of its SHA-256) and ``libraries``.

    The paths are relative, so the record is the same wherever the package or the output
    folder lives.
    """
    files = _file_digests(modules, skip)
    return {"source": _digest(files), "files": files, "libraries": library_versions()}


def code_change(old: dict[str, Any] | None, new: dict[str, Any]) -> str | None:
    """Why the code that made an artefact is not the code that would make it now (e.g.
    ``"code changed: numpy 2.1.0 -> 2.2.0"``), or None."""
    if not old:
        return "code changed: not recorded in the artefact (made before hydrocli recorded it)"
    parts = []
    if old.get("source") != new["source"]:
        a, b = old.get("files") or {}, new["files"]
        changed = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        shown = ", ".join(changed[:3]) + (
            f" and {len(changed) - 3} more" if len(changed) > 3 else ""
        )
        parts.append(f"hydrocli source ({shown})" if shown else "hydrocli source")
    a, b = old.get("libraries") or {}, new["libraries"]
    for lib in sorted(set(a) | set(b)):
        if a.get(lib) != b.get(lib):
            parts.append(f"{lib} {a.get(lib, 'absent')} -> {b.get(lib, 'absent')}")
    return "code changed: " + "; ".join(parts) if parts else None
