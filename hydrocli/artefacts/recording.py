"""Bench recordings: the raw HDF5 record written while a bench run goes on, and the rule
that a real bench's record is never overwritten."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from hydrocli import __version__
from hydrocli.artefacts.files import _short, io_message
from hydrocli.artefacts.hdf5 import _ascii, _decode, read
from hydrocli.errors import ArtefactError, EnvironmentFailure

__all__ = [
    "RECORDING_FORMAT",
    "SPARE_BYTES",
    "Recording",
    "keep_real_bench_artefact",
    "keep_real_bench_recording",
    "read_recording",
]

RECORDING_FORMAT = "hydrocli-recording"
#: Free space a recording keeps on its disk beyond the next block [bytes]: HDF5 cannot fail a
#: write cleanly (a full disk mid-flush can crash the process), so the recording stops first.
SPARE_BYTES = 1 << 20


class Recording:
    """An HDF5 file written while a bench run goes on, so a fault or a kill loses nothing.

    One group per controller run of chunked, resizable, ``fletcher32`` 1-D datasets; each
    :meth:`append` flushes, so a killed process leaves a file readable up to the last block, and
    :meth:`close` records ``status`` (``complete``/``aborted``) and the reason.  Unlike an artefact
    it is written in place, neither atomic nor reproducible: the raw record of what the bench did.
    """

    def __init__(self, path: Path, attrs: dict[str, Any] | None = None, chunk: int = 1024):
        self.path = Path(path)
        self.where = str(self.path)
        self.chunk = int(chunk)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.kept = keep_real_bench_recording(self.path)
        with self._writing(0):
            self.f: h5py.File | None = h5py.File(self.path, "w", track_order=False)
        root = {
            "format": RECORDING_FORMAT,
            "status": "running",
            "reason": "",
            "hydrocli_version": __version__,
            **(attrs or {}),
        }
        if self.kept is not None:
            root["previous_serial_recording"] = str(self.kept)
        try:
            for key, value in root.items():
                self.set_attr(key, value)
            with self._writing(0):
                self.f.flush()
        except EnvironmentFailure:
            self.discard()  # nothing recorded yet
            raise

    def set_attr(self, key: str, value: Any) -> None:
        """Set a root attribute (strings stored as fixed-length ASCII)."""
        if self.f is not None:
            with self._writing(1024):
                self.f.attrs[key] = _ascii(value) if isinstance(value, str) else value

    def append(self, group: str, block: dict[str, np.ndarray], units: dict[str, str]) -> None:
        """Append equal-length 1-D columns to ``group`` and flush (``units``: for new datasets)."""
        if self.f is None:
            raise ArtefactError(f"{self.path}: recording already closed")
        arrays = {name: np.asarray(values) for name, values in block.items()}
        with self._writing(sum(a.nbytes for a in arrays.values())):
            g = self.f.require_group(group)
            for name, arr in arrays.items():
                if name not in g:
                    d = g.create_dataset(
                        name,
                        shape=(0,),
                        maxshape=(None,),
                        dtype=arr.dtype,
                        chunks=(self.chunk,),
                        fletcher32=True,
                        track_times=False,
                    )
                    d.attrs["units"] = _ascii(units.get(name, ""))
                d = g[name]
                n = d.shape[0]
                d.resize((n + arr.size,))
                d[n:] = arr
            self.f.flush()

    @contextlib.contextmanager
    def _writing(self, nbytes: int | None) -> Iterator[None]:
        """Refuse a write the disk has no room for (before HDF5 tries it), and make any
        failure of HDF5 one EnvironmentFailure naming the file.
        """
        try:
            st = None if nbytes is None else os.statvfs(self.path.parent)
        except OSError:
            st = None
        if (
            st is not None
            and nbytes is not None
            and st.f_bavail * st.f_frsize < 2 * nbytes + SPARE_BYTES
        ):
            raise EnvironmentFailure(
                io_message(OSError(28, "full"), self.path, "cannot write the recording")
            )
        try:
            yield
        except (OSError, RuntimeError) as exc:  # h5py spells a full disk or an I/O error
            if isinstance(exc, EnvironmentFailure):
                raise
            failure = exc if isinstance(exc, OSError) else OSError(str(exc))
            raise EnvironmentFailure(
                io_message(failure, self.path, "cannot write the recording")
            ) from None

    def close(self, status: str, reason: str = "") -> None:
        """Mark the run ``complete`` or ``aborted`` (with the reason) and close the file."""
        if self.f is None:
            return
        f, failed = self.f, None
        try:
            self.set_attr("status", status)
            self.set_attr("reason", reason)
        except EnvironmentFailure as exc:  # no room to mark it: close it as it is
            failed = exc
        self.f = None
        with self._writing(None):
            f.close()
        if failed is not None and status != "aborted":
            raise failed

    def discard(self) -> None:
        """Close and delete (the complete data went into the artefact)."""
        f, self.f = self.f, None
        if f is not None:
            with contextlib.suppress(OSError, RuntimeError):
                f.close()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def keep_real_bench_artefact(path: Path, new_target: str) -> Path | None:
    """Move a bench artefact made on a real bench (``results.target = serial``) out
    of the way of a run on another target (to ``<name>.<modification time>.h5``); where it went, or
    None.  A serial run replaces a serial artefact as usual (its recording is kept).
    """
    path = Path(path)
    if new_target == "serial" or not path.exists():
        return None
    try:
        old = read(path)
    except ArtefactError:
        return None
    if old.results.get("target") != "serial":
        return None
    return _rename_aside(path)


def _rename_aside(path: Path) -> Path:
    stamp = datetime.fromtimestamp(path.stat().st_mtime, UTC).strftime("%Y%m%dT%H%M%S")
    kept = path.with_name(f"{path.stem}.{stamp}{path.suffix}")
    n = 1
    while kept.exists():
        kept = path.with_name(f"{path.stem}.{stamp}-{n}{path.suffix}")
        n += 1
    path.rename(kept)
    return kept


def keep_real_bench_recording(path: Path) -> Path | None:
    """Move a recording of a real bench (``target = serial``) out of the way of a
    new one, to ``<name>.<modification time>.h5`` (a real-bench record cannot be made again); where
    it went, or None.
    """
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            target = _decode(f.attrs.get("target", ""))
    except (OSError, ValueError):
        return None  # no file, or not a readable recording: nothing real to keep
    if target != "serial":
        return None
    return _rename_aside(path)


def read_recording(path: Path) -> dict[str, Any]:
    """Read a :class:`Recording`: ``{"attrs": {...}, "groups": {group: {column: array}}}``."""
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: _decode(v) for k, v in f.attrs.items()}
            if attrs.get("format") != RECORDING_FORMAT:
                raise ArtefactError(f"{path}: not a hydrocli recording")
            groups = {g: {n: d[...] for n, d in f[g].items()} for g in f}
    except ArtefactError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise ArtefactError(f"{path}: unreadable recording ({_short(exc)})") from None
    return {"attrs": attrs, "groups": groups}
