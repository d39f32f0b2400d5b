"""Every file hydrocli writes or reads besides the manifest: HDF5 artefacts, figures,
summaries, run records and the output-folder lock.

Artefacts are one HDF5 file per stage output.  Each dataset carries ``units`` and
``description``; the root carries provenance (hydrocli version, stage, resolved parameters and
their hash, input digests, seed, schema version) and the stage's JSON ``results``.  Files are
byte-for-byte reproducible (no timestamps) and written to a temporary file, fsynced, then
renamed into place, so a killed run never leaves a half file that looks valid.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import errno
import hashlib
import io
import json
import os
import re
import socket
import stat
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, cast

import h5py
import matplotlib
import numpy as np
import pandas as pd
import scipy.io
import yaml
from matplotlib.backends.backend_agg import FigureCanvasAgg

from hydrocli import __version__, interrupts
from hydrocli.errors import ArtefactError, EnvironmentFailure, HydroError, InputError, LockError
from hydrocli.outputs import Dataset, StageOutput

__all__ = [
    "Artefact",
    "canonical_json",
    "params_hash",
    "digest",
    "write",
    "read",
    "read_once",
    "provenance",
    "check_regular",
    "is_valid",
    "save_figure",
    "figure_bytes",
    "lay_out_once",
    "FIGURE_METADATA",
    "write_text",
    "write_bytes",
    "write_json",
    "read_json",
    "read_table",
    "OutputLock",
    "lock_owner",
    "clear_lock",
    "remove_leftovers",
    "io_message",
    "Recording",
    "keep_real_bench_recording",
    "keep_real_bench_artefact",
    "read_recording",
    "read_signals",
    "read_pngs",
    "read_yaml",
    "write_csv",
    "write_mat",
    "read_text",
    "hdf5_format",
    "pending",
    "PendingArtefact",
    "confine",
]

FORMAT = "hydrocli-artefact"
SCHEMA_VERSION = 2  # 2: the content digest covers dataset labels and root attributes

#: Results JSON longer than this goes into a dataset (HDF5 caps an attribute at 64 KiB).
RESULTS_ATTR_MAX = 48_000
RESULTS_DATASET = "_hydrocli/results"
#: A dataset that declares more bytes than this is refused unread (a crafted or damaged file).
MAX_DATASET_BYTES = 4 << 30


@dataclass
class Artefact:
    """A stage's artefact as read back: arrays, their units, provenance and results.

    ``artefact["name"]`` is the array ``name`` (an :class:`~hydrocli.errors.ArtefactError`
    naming the file if it is missing); ``"name" in artefact`` tests for it.

    Parameters
    ----------
    path : pathlib.Path
        The HDF5 file it was read from.
    stage : str
        The stage that wrote it.
    provenance : dict
        Manifest, parameters, inputs' digests and versions the stage ran with.
    results : dict
        The stage's JSON-able summary (SI unless a key names its unit).
    data : dict of str to numpy.ndarray, optional
        Dataset path -> array.
    units : dict of str to str, optional
        Dataset path -> its unit.
    descriptions : dict of str to str, optional
        Dataset path -> its one-line description.
    """

    path: Path
    stage: str
    provenance: dict[str, Any]
    results: dict[str, Any]
    data: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    descriptions: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[name]
        except KeyError:
            raise ArtefactError(
                f"{self.path}: dataset {name!r} is missing from this {self.stage} artefact"
            ) from None

    def __contains__(self, name: str) -> bool:
        return name in self.data


# --------------------------------------------------------------------------- helpers
def canonical_json(obj: Any) -> str:
    """JSON with sorted keys, ASCII only (fixed-length ASCII attributes for MATLAB).

    Parameters
    ----------
    obj : object
        JSON-able value (numpy scalars and arrays are converted).

    Returns
    -------
    str
        Compact, deterministic JSON.
    """
    return json.dumps(obj, sort_keys=True, ensure_ascii=True, separators=(",", ":"), default=_json)


def _json(o: Any) -> Any:

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def params_hash(params: Any) -> str:
    """Short content hash of a stage's parameters (first 16 hex digits of SHA-256).

    Parameters
    ----------
    params : object
        JSON-able parameters (hashed via :func:`canonical_json`).

    Returns
    -------
    str
    """
    return hashlib.sha256(canonical_json(params).encode()).hexdigest()[:16]


def digest(path: Path) -> str:
    """SHA-256 of a file's bytes (artefacts are reproducible, so this is a content id).

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    str
        Hex digest.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _ascii(s: str) -> np.bytes_:

    b = s.encode("ascii", "backslashreplace")
    # indexing a 0-d bytes array gives its np.bytes_ scalar (numpy types it as an array)
    return cast(np.bytes_, np.array(b, dtype=f"S{max(1, len(b))}")[()])


def _as_array(value: Any) -> np.ndarray:

    arr = np.asarray(value)
    if arr.dtype.kind == "U" or (arr.dtype == object and arr.size and isinstance(arr.flat[0], str)):
        items = [str(x).encode("ascii", "backslashreplace") for x in arr.ravel()]
        width = max([1, *map(len, items)])
        return np.array(items, dtype=f"S{width}").reshape(arr.shape)
    if arr.dtype == bool:
        return arr.astype(np.uint8)
    if arr.dtype == object:
        raise ArtefactError(f"cannot store an object array ({arr!r:.60})")
    return arr


def _content_digest(
    arrays: dict[str, np.ndarray], labels: dict[str, tuple[str, str]], root: dict[str, Any]
) -> str:
    """SHA-256 over every dataset (name, dtype, shape, bytes, units, description) and every
    root attribute but the digest itself, so one changed digit anywhere is detected."""

    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
        h.update(canonical_json(list(labels.get(name, ("", "")))).encode())
    h.update(canonical_json({k: v for k, v in root.items() if k != "content_digest"}).encode())
    return h.hexdigest()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def _atomic(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it into place only on success.

    An operating-system failure (read-only or full disk, a folder in the way, ...) becomes an
    :class:`~hydrocli.errors.EnvironmentFailure` naming the file and what to do.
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


# --------------------------------------------------------------------------- artefacts
def write(path: Path, stage: str, output: StageOutput, provenance: dict[str, Any]) -> None:
    """Write a stage's output atomically and reproducibly (see :func:`pending`).

    Parameters
    ----------
    path : pathlib.Path
        Destination ``.h5`` file.
    stage : str
        Stage name (stored, and checked by :func:`read`).
    output : hydrocli.stages.base.StageOutput
        Datasets and results.
    provenance : dict
        ``params`` (resolved, JSON-able), ``inputs`` (name -> digest), ``seed``.

    Raises
    ------
    hydrocli.errors.EnvironmentFailure
        If the operating system refuses the write.
    """
    with pending(path, stage, output, provenance):
        pass


@contextlib.contextmanager
def pending(
    path: Path, stage: str, output: StageOutput, provenance: dict[str, Any]
) -> Iterator[Artefact]:
    """Write the artefact to a temporary file and yield it as read back; it is renamed into
    place only when the block ends without an error.

    What the block writes from the artefact (figures, summary) therefore lands before the
    artefact itself: a run killed at any point never leaves an artefact without them, so the
    stage is never taken for up to date with its figures missing.

    Parameters
    ----------
    path : Path
        Destination ``.h5`` file.
    stage : str
        Stage name (stored, and checked by :func:`read`).
    output : StageOutput
        Datasets and results.
    provenance : dict
        ``params`` (resolved, JSON-able), ``inputs`` (name -> digest), ``seed``.

    Yields
    ------
    Artefact
        The artefact as it will be (``path`` set to the destination).
    """
    written = PendingArtefact(path, stage, output, provenance)
    try:
        yield written.artefact
    except BaseException as exc:
        written.discard(exc)
        raise
    written.commit()


class PendingArtefact:
    """An artefact written to a temporary file beside its destination, renamed into place by
    :meth:`commit` (or removed by :meth:`discard`): :func:`pending` in two steps, for a
    caller that commits it later (once its figures are drawn elsewhere).

    Parameters
    ----------
    path : Path
        Destination ``.h5`` file.
    stage : str
        Stage name.
    output : StageOutput
        Datasets and results.
    provenance : dict
        ``params``, ``inputs``, ``seed`` (and ``code``), as for :func:`pending`.

    Attributes
    ----------
    tmp : pathlib.Path
        The temporary file (complete; read it, never change it).
    artefact : Artefact
        The artefact as read back from it (``path`` set to the destination).
    """

    def __init__(
        self, path: Path, stage: str, output: StageOutput, provenance: dict[str, Any]
    ) -> None:
        self._stack = contextlib.ExitStack()
        self.tmp = self._stack.enter_context(_atomic(path))
        try:
            _write_h5(self.tmp, stage, output, provenance)
            self.artefact = read(self.tmp, stage)
        except BaseException as exc:
            self.discard(exc)
            raise
        self.artefact.path = path

    def commit(self) -> None:
        """Rename the artefact into place (synced to disk)."""
        self._stack.close()

    def discard(self, exc: BaseException | None = None) -> None:
        """Remove the temporary file: the destination is left as it was.

        Parameters
        ----------
        exc : BaseException, optional
            Why (passed to the atomic write, which then renames nothing).
        """
        exc = exc or ArtefactError(f"{self.tmp}: discarded")
        self._stack.__exit__(type(exc), exc, exc.__traceback__)


def _write_h5(tmp: Path, stage: str, output: StageOutput, provenance: dict[str, Any]) -> None:

    arrays = {name: _as_array(ds.data) for name, ds in output.datasets.items()}
    labels = {name: (ds.units, ds.description) for name, ds in output.datasets.items()}
    results = canonical_json(output.results)
    root: dict[str, Any] = {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "hydrocli_version": __version__,
        "stage": stage,
        "params": canonical_json(provenance.get("params", {})),
        "params_hash": params_hash(provenance.get("params", {})),
        "inputs": canonical_json(provenance.get("inputs", {})),
        "seed": int(provenance.get("seed", 0)),
    }
    if provenance.get("code"):  # what code made it (hydrocli.sourcecode.stage_code)
        root["code"] = canonical_json(provenance["code"])
    if len(results) <= RESULTS_ATTR_MAX:
        root["results"] = results
    root["content_digest"] = _content_digest(arrays, labels, {**root, "results": results})
    with h5py.File(tmp, "w", track_order=False) as f:
        for name in sorted(arrays):
            _write_dataset(f, name, arrays[name], output.datasets[name])
        if "results" not in root:  # too long for an attribute: a scalar string dataset
            f.create_dataset(RESULTS_DATASET, data=_ascii(results), track_times=False)
        for key, value in root.items():
            f.attrs[key] = _ascii(value) if isinstance(value, str) else value


def _write_dataset(f: h5py.File, name: str, arr: np.ndarray, ds: Dataset) -> None:
    kwargs: dict[str, Any] = {"track_times": False}
    if arr.ndim >= 1 and arr.size > 0:
        kwargs.update(chunks=True, fletcher32=True)
    d = f.create_dataset(name, data=arr, **kwargs)
    d.attrs["units"] = _ascii(ds.units)
    d.attrs["description"] = _ascii(ds.description)


_READ_ONCE: list[dict[tuple[str, str], Artefact]] = []


@contextlib.contextmanager
def read_once() -> Iterator[None]:
    """Within the block, an artefact already read and verified is not read again while its
    file is unchanged (the same stat signature): :func:`read` and :func:`provenance` give a
    copy of what was read.

    For a reader that looks at every artefact several times in a moment (the report: the
    stages' states, their sections, the paper audit), with the output folder locked.

    Yields
    ------
    None
    """
    _READ_ONCE.append({})
    try:
        yield
    finally:
        _READ_ONCE.pop()


def read(path: Path, stage: str | None = None) -> Artefact:
    """Read and verify an artefact.

    Parameters
    ----------
    path : pathlib.Path
        The artefact's HDF5 file.
    stage : str, optional
        The stage it must come from (default: any).

    Returns
    -------
    Artefact

    Raises
    ------
    ArtefactError
        If the file is missing, not a regular file, truncated, corrupt (any dataset, label or
        root attribute differs from what the content digest covers), not a hydrocli artefact,
        of another stage, or of another schema version.
    """
    path = Path(path)
    check_regular(path, "artefact", "run the stage that writes it first")
    if not _READ_ONCE:
        return _read(path, stage)
    st = path.stat()
    key = (str(path.resolve()), f"{st.st_ino}:{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns}")
    known = _READ_ONCE[-1].get(key)
    if known is None:
        known = _read(path, None)
        _READ_ONCE[-1][key] = known
    if stage is not None and known.stage != stage:
        return _read(path, stage)  # the error it raises
    art = copy.deepcopy(known)
    art.path = path
    return art


def _read(path: Path, stage: str | None) -> Artefact:

    raw: dict[str, np.ndarray] = {}
    labels: dict[str, tuple[str, str]] = {}
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: _decode(v) for k, v in f.attrs.items()}
            _check_header(path, attrs, stage)
            results = _results_text(f, attrs)
            f.visititems(lambda n, o: _collect(path, n, o, raw, labels))
        if _content_digest(raw, labels, {**attrs, "results": results}) != attrs["content_digest"]:
            raise ArtefactError(f"{path}: content digest mismatch (corrupt artefact)")
        art = Artefact(
            path=path,
            stage=attrs["stage"],
            provenance={
                "hydrocli_version": attrs["hydrocli_version"],
                "params": _json_object(attrs["params"]),
                "params_hash": attrs["params_hash"],
                "inputs": _json_object(attrs["inputs"]),
                "seed": attrs["seed"],
                "code": _json_object(attrs["code"]) if "code" in attrs else {},
            },
            results=_json_object(results),
        )
    except ArtefactError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise ArtefactError(f"{path}: unreadable or corrupt artefact ({_short(exc)})") from None
    art.data = {k: _decode_array(v) for k, v in raw.items()}
    art.units = {k: u for k, (u, _) in labels.items()}
    art.descriptions = {k: d for k, (_, d) in labels.items()}
    return art


def provenance(path: Path, stage: str | None = None) -> dict[str, Any]:
    """An artefact's provenance, verified as by :func:`read`.

    Parameters
    ----------
    path : pathlib.Path
        The artefact's HDF5 file.
    stage : str, optional
        The stage it must come from (default: any).

    Returns
    -------
    dict
        :attr:`Artefact.provenance`.

    Raises
    ------
    ArtefactError
        As :func:`read`.
    """
    return read(path, stage).provenance


def check_regular(path: Path, what: str, hint: str) -> None:
    """Refuse anything but a regular file before opening it (a FIFO would block forever).

    Parameters
    ----------
    path : pathlib.Path
        The file to check.
    what : str
        What the file is, for the message (e.g. ``"artefact"``).
    hint : str
        What to do about it, appended to the message.

    Raises
    ------
    ArtefactError
        If ``path`` is missing or is a folder, FIFO, device or socket.
    """
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise ArtefactError(f"{path}: {what} not found ({hint})") from None
    except OSError as exc:
        raise ArtefactError(io_message(exc, path, f"cannot read the {what}")) from None
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a FIFO or device, not a file"
        raise ArtefactError(f"{path}: {what} is {kind}; remove it and rerun the stage")


#: Root attributes every artefact carries, and their type once decoded.
_ROOT_TYPES: dict[str, type] = {
    "format": str,
    "schema_version": int,
    "hydrocli_version": str,
    "stage": str,
    "params": str,
    "params_hash": str,
    "inputs": str,
    "seed": int,
    "content_digest": str,
}


def _check_header(path: Path, attrs: dict[str, Any], stage: str | None) -> None:
    if attrs.get("format") != FORMAT:
        raise ArtefactError(f"{path}: not a hydrocli artefact")
    if attrs.get("schema_version") != SCHEMA_VERSION:
        raise ArtefactError(
            f"{path}: schema version {attrs.get('schema_version')!r:.20} "
            f"(this hydrocli reads {SCHEMA_VERSION}); rerun the stage"
        )
    for key, kind in _ROOT_TYPES.items():
        value = attrs.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise ArtefactError(
                f"{path}: root attribute {key!r} is missing or not a {kind.__name__} "
                "(corrupt artefact)"
            )
    if stage is not None and attrs["stage"] != stage:
        raise ArtefactError(f"{path}: is a {attrs['stage']!r:.40} artefact, expected {stage!r}")


def _results_text(f: h5py.File, attrs: dict[str, Any]) -> str:
    value = attrs["results"] if "results" in attrs else _decode(f[RESULTS_DATASET][()])
    if not isinstance(value, str):
        raise TypeError("results is not a string")
    return value


def _json_object(text: str) -> dict[str, Any]:
    obj = json.loads(text)
    if not isinstance(obj, dict):
        raise TypeError("expected a JSON object")
    return obj


def _collect(
    path: Path, name: str, obj: Any, raw: dict, labels: dict[str, tuple[str, str]]
) -> None:

    if name.split("/")[0] == RESULTS_DATASET.split("/")[0] or not isinstance(obj, h5py.Dataset):
        return
    if obj.external or obj.is_virtual:
        raise ArtefactError(f"{path}: dataset {name!r} points outside the file (refused)")
    nbytes = (obj.size or 0) * obj.dtype.itemsize
    if nbytes > MAX_DATASET_BYTES:
        raise ArtefactError(
            f"{path}: dataset {name!r} declares {nbytes / 2**30:.1f} GiB (damaged or crafted)"
        )
    raw[name] = obj[()] if obj.shape == () else obj[...]
    labels[name] = (_label(obj.attrs.get("units", b"")), _label(obj.attrs.get("description", b"")))


def _label(v: Any) -> str:
    v = _decode(v)
    return v if isinstance(v, str) else repr(v)


def _decode(v: Any) -> Any:

    if isinstance(v, bytes | np.bytes_):
        return v.decode("ascii")
    if isinstance(v, np.generic):
        return v.item()
    return v


def _decode_array(a: Any) -> Any:

    if isinstance(a, np.ndarray) and a.dtype.kind == "S":
        return np.char.decode(a, "ascii")
    if isinstance(a, bytes):
        return a.decode("ascii")
    return a


def _short(exc: Exception) -> str:
    return str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__


def is_valid(path: Path, stage: str) -> bool:
    """Whether ``path`` is a readable, uncorrupted artefact of ``stage``.

    Parameters
    ----------
    path : pathlib.Path
        The artefact's HDF5 file.
    stage : str
        The stage it must come from.

    Returns
    -------
    bool
    """
    try:
        read(path, stage)
    except ArtefactError:
        return False
    return True


# --------------------------------------------------------------------------- other files
#: Figure formats: matplotlib's metadata entries that would carry a time or a version (left
#: out, so that the same figure gives the same bytes).
FIGURE_METADATA: dict[str, dict[str, None]] = {
    "png": {"Software": None},
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": None},
}


def figure_bytes(fig: Any, fmt: str = "png", dpi: int = 110, salt: str = "hydrocli") -> bytes:
    """A matplotlib figure as PNG, SVG or PDF bytes, without timestamps or version metadata.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    fmt : {"png", "svg", "pdf"}
        Format.
    dpi : int, optional
        Resolution of a PNG [dots per inch].
    salt : str, optional
        Seeds the element ids of an SVG (give each figure of one page its own).

    Returns
    -------
    bytes
    """

    lay_out_once(fig, dpi)
    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": salt}):
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=FIGURE_METADATA[fmt])
    return buf.getvalue()


def lay_out_once(fig: Any, dpi: int = 110) -> None:
    """Run a figure's layout engine (constrained, tight) once, then fix the axes where it put
    them.

    ``savefig`` of a figure with a layout engine draws it twice (a dry run for the layout,
    then the real one), and again for every further format; laid out once, each save is one
    draw.  The layout is computed on an Agg canvas at ``dpi``, as a PNG save would.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (changed in place: it has no layout engine afterwards).
    dpi : int, optional
        Resolution the layout is computed at [dots per inch].
    """

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    engine = fig.get_layout_engine()
    if engine is None:
        return
    fig.dpi = dpi
    engine.execute(fig)
    # no engine at all ("none" would leave a placeholder, and savefig dry-runs any engine)
    with matplotlib.rc_context(
        {"figure.autolayout": False, "figure.constrained_layout.use": False}
    ):
        fig.set_layout_engine(None)


def save_figure(fig: Any, path: Path, dpi: int = 110, close: bool = True) -> None:
    """Save a matplotlib figure (format from the suffix: .png, .svg, .pdf) reproducibly.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : pathlib.Path
        Destination (written atomically).
    dpi : int, optional
        Resolution [dots per inch].
    close : bool, optional
        Close the figure afterwards (False to save it in another format next).
    """
    fmt = Path(path).suffix.lstrip(".").lower()
    data = figure_bytes(fig, fmt, dpi, salt=Path(path).stem)
    with _atomic(path) as tmp:
        tmp.write_bytes(data)
    plt = sys.modules.get("matplotlib.pyplot")  # only a pyplot figure needs closing
    if close and plt is not None:
        plt.close(fig)


def write_text(path: Path, text: str) -> None:
    """Write a UTF-8 text file atomically (a temporary file renamed into place).

    Parameters
    ----------
    path : pathlib.Path
        Destination.
    text : str
        The content.

    Raises
    ------
    hydrocli.errors.EnvironmentFailure
        If the operating system refuses the write (read-only or full disk, permissions).
    """
    with _atomic(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes(path: Path, data: bytes) -> None:
    """Write a binary file atomically (a temporary file renamed into place).

    Parameters
    ----------
    path : pathlib.Path
        Destination.
    data : bytes
        The content.

    Raises
    ------
    hydrocli.errors.EnvironmentFailure
        If the operating system refuses the write (read-only or full disk, permissions).
    """
    with _atomic(path) as tmp:
        tmp.write_bytes(data)


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON with sorted keys, atomically.

    Parameters
    ----------
    path : pathlib.Path
        Destination.
    obj : object
        JSON-able value (numpy values are converted).

    Raises
    ------
    hydrocli.errors.EnvironmentFailure
        If the operating system refuses the write (read-only or full disk, permissions).
    """
    write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json) + "\n")


def read_json(path: Path) -> Any:
    """Read a JSON file; ``None`` if it does not exist.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    object or None

    Raises
    ------
    ArtefactError
        If the file exists but cannot be read or parsed.
    """
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise ArtefactError(f"{path}: unreadable JSON ({_short(exc)})") from None


def read_table(path: Path) -> Any:
    """Read a CSV table (an imported recording, ``orthogonal --from-table``) into a DataFrame.

    Data loggers write CSV in more than one dialect; accepted are leading metadata lines
    starting with ``#`` (skipped), a comma, semicolon or tab delimiter (the header line
    decides), and with a semicolon or tab delimiter a decimal comma (``1,25``), as
    spreadsheet exports in many locales write it.

    Parameters
    ----------
    path : pathlib.Path
        The CSV file (optional ``#`` lines, then the header row, then the data).

    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    hydrocli.errors.InputError
        If the file is missing or cannot be parsed as CSV.
    """

    try:
        dialect = _csv_dialect(path)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeError) as exc:
        raise InputError(f"{path}: cannot read as CSV ({_short(exc)})") from None
    try:
        return pd.read_csv(path, **dialect)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except Exception as exc:  # pandas raises many parser errors
        raise InputError(f"{path}: cannot read as CSV ({_short(exc)})") from None


def _csv_dialect(path: Path) -> dict[str, Any]:
    """``pandas.read_csv`` keywords for this file's dialect (see :func:`read_table`); refuse
    a header naming a column twice (pandas would rename the second ``x.1``)."""

    skip = 0
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        line = f.readline(1 << 20)
        while line.lstrip().startswith("#"):
            skip += 1
            line = f.readline(1 << 20)
        sample = f.readline(1 << 20)
    sep = max((",", ";", "\t"), key=line.count) if line.strip() else ","
    header = next(csv.reader([line], delimiter=sep), [])
    seen: dict[str, int] = {}
    for i, name in enumerate(header, 1):
        if name in seen:
            raise InputError(
                f"{path}: column {name!r} appears twice in the header (columns {seen[name]} "
                f"and {i}); rename one"
            )
        seen[name] = i
    decimal = "," if sep != "," and re.search(r"\d,\d", sample) else "."
    return {"skiprows": skip, "sep": sep, "decimal": decimal}


# --------------------------------------------------------------------------- lock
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
    import fcntl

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


#: Temporary files of :func:`_atomic` are named ``.<name>.<random>.tmp``.
TMP_GLOB = ".*.tmp"


def remove_leftovers(folder: Path) -> list[Path]:
    """Delete the temporary files killed writes left in ``folder`` (call with the lock held).

    Parameters
    ----------
    folder : pathlib.Path
        The output folder (searched recursively, symlinked folders not followed).

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    removed = []
    for root, dirs, files in os.walk(folder):  # does not follow symlinked folders
        for name in files:
            p = Path(root) / name
            if p.match(TMP_GLOB) and not p.is_symlink():
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
        dirs[:] = [d for d in dirs if not (Path(root) / d).is_symlink()]
    return removed


def io_message(exc: OSError, path: Path | str, what: str) -> str:
    """One line for an operating-system failure: what failed, where, and what to do.

    Parameters
    ----------
    exc : OSError
        The failure.
    path : pathlib.Path or str
        The file concerned (the exception's own file name wins when it has one).
    what : str
        What was being done, e.g. ``"cannot write"``.

    Returns
    -------
    str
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


# --------------------------------------------------------------------------- recordings
RECORDING_FORMAT = "hydrocli-recording"


class Recording:
    """An HDF5 file written while a bench run goes on, so a fault or a kill loses nothing.

    Each group (one per controller run) holds chunked, resizable, ``fletcher32`` 1-D datasets;
    :meth:`append` adds a block of rows and flushes, so a killed process leaves a file that
    is readable up to the last block.  :meth:`close` records ``status`` (``complete`` or
    ``aborted``) and the reason.  Unlike artefacts this file is not atomic or reproducible:
    it is the raw record of what the bench did, written in place.

    Parameters
    ----------
    path : Path
        The file (e.g. ``bench.partial.h5`` beside the bench artefact).
    attrs : dict, optional
        Root attributes (strings or numbers), e.g. the target and its identity.
    chunk : int
        Rows per chunk.
    """

    def __init__(self, path: Path, attrs: dict[str, Any] | None = None, chunk: int = 1024):

        self.path = Path(path)
        self.where = str(self.path)
        self.chunk = int(chunk)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.kept = keep_real_bench_recording(self.path)
        self.f: h5py.File | None = h5py.File(self.path, "w", track_order=False)
        for key, value in {
            "format": RECORDING_FORMAT,
            "status": "running",
            "reason": "",
            "hydrocli_version": __version__,
            **(attrs or {}),
        }.items():
            self.set_attr(key, value)
        if self.kept is not None:
            self.set_attr("previous_serial_recording", str(self.kept))
        self.f.flush()

    def set_attr(self, key: str, value: Any) -> None:
        """Set a root attribute (strings stored as fixed-length ASCII).

        Parameters
        ----------
        key : str
            Attribute name.
        value : str or float or int
            Attribute value.
        """
        if self.f is not None:
            self.f.attrs[key] = _ascii(value) if isinstance(value, str) else value

    def append(self, group: str, block: dict[str, np.ndarray], units: dict[str, str]) -> None:
        """Append equal-length 1-D columns to ``group`` and flush.

        Parameters
        ----------
        group : str
            Group name (one per controller run).
        block : dict of str to numpy.ndarray
            Column name -> the new rows.
        units : dict of str to str
            Column name -> unit, stored with a new dataset.

        Raises
        ------
        ArtefactError
            If the recording is already closed.
        """

        if self.f is None:
            raise ArtefactError(f"{self.path}: recording already closed")
        g = self.f.require_group(group)
        for name, values in block.items():
            arr = np.asarray(values)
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

    def close(self, status: str, reason: str = "") -> None:
        """Mark the run ``complete`` or ``aborted`` (with the reason) and close the file.

        Parameters
        ----------
        status : str
            ``"complete"`` or ``"aborted"``.
        reason : str, optional
            Why the run was aborted.
        """
        if self.f is None:
            return
        self.set_attr("status", status)
        self.set_attr("reason", reason)
        self.f.close()
        self.f = None

    def discard(self) -> None:
        """Close and delete (the complete data went into the artefact)."""
        if self.f is not None:
            self.f.close()
            self.f = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def keep_real_bench_artefact(path: Path, new_target: str) -> Path | None:
    """Move a bench artefact made on a real bench (``results.target = serial``) out of the
    way before a run on another target replaces it (``<name>.<modification time>.h5``).

    Parameters
    ----------
    path : Path
        The artefact about to be written.
    new_target : str
        The target of the run about to write it; a serial run replaces a serial artefact as
        usual (its recording is kept by :func:`keep_real_bench_recording`).

    Returns
    -------
    Path or None
        Where the old artefact now is, or None if nothing was kept.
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
    """Move a recording of a real bench (``target = serial``) out of the way of a new one.

    A real-bench record cannot be made again, so it is never overwritten: it is renamed to
    ``<name>.<modification time>.h5`` beside it (e.g. ``bench.recording.20260101T120000.h5``).

    Parameters
    ----------
    path : Path
        Where the new recording is about to be written.

    Returns
    -------
    Path or None
        Where the old recording now is, or None if there was none to keep.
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
    """Read a :class:`Recording`: ``{"attrs": {...}, "groups": {group: {column: array}}}``.

    Parameters
    ----------
    path : pathlib.Path
        The recording file.

    Returns
    -------
    dict

    Raises
    ------
    ArtefactError
        If the file is missing or not a hydrocli recording.
    """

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


# --------------------------------------------------------------------------- imported data
def read_signals(path: Path) -> dict[str, np.ndarray]:
    """Read the columns of a recorded data file (CSV with a header row, or HDF5).

    CSV: one column per header name (pandas).  HDF5: every 1-D dataset, keyed by its path
    inside the file (``"force"``, ``"run1/force"``).  Values are returned as read; the caller
    checks names, types and sampling.

    Parameters
    ----------
    path : pathlib.Path
        The data file (``.csv``, ``.h5`` or ``.hdf5``).

    Returns
    -------
    dict of str to numpy.ndarray

    Raises
    ------
    InputError
        If the file is missing or cannot be parsed.
    """

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: data file not found")
    if path.suffix.lower() in (".h5", ".hdf5", ".hdf"):
        cols: dict[str, np.ndarray] = {}
        try:
            with h5py.File(path, "r") as f:
                f.visititems(lambda n, o: _imported_column(path, n, o, cols))
        except ArtefactError as exc:
            raise InputError(exc.message) from None
        except (OSError, ValueError, TypeError) as exc:
            raise InputError(f"{path}: cannot read as HDF5 ({_short(exc)})") from None
        return cols
    table = read_table(path)
    return {str(c): table[c].to_numpy() for c in table.columns}


def _imported_column(path: Path, name: str, obj: Any, cols: dict[str, np.ndarray]) -> None:
    """Collect a 1-D dataset of an imported file; never read data stored outside the file
    (external storage, virtual datasets: an untrusted recording could point at any file)."""

    if not isinstance(obj, h5py.Dataset) or obj.ndim != 1:
        return
    if obj.external or obj.is_virtual:
        raise ArtefactError(f"{path}: dataset {name!r} is stored outside the file (refused)")
    if (obj.size or 0) * obj.dtype.itemsize > MAX_DATASET_BYTES:
        raise ArtefactError(f"{path}: dataset {name!r} is larger than the import limit")
    cols[name] = obj[...]


def confine(path: Path, root: Path) -> Path:
    """Refuse a write that would leave ``root`` through a symbolic link.

    ``path`` itself must not be a symlink, and its folder, with every link resolved, must lie
    inside ``root`` (resolved too: a symlinked output folder itself is the user's choice).

    Parameters
    ----------
    path : pathlib.Path
        The file about to be written.
    root : pathlib.Path
        The output folder it must stay in.

    Returns
    -------
    pathlib.Path
        ``path``, unchanged.

    Raises
    ------
    EnvironmentFailure
        Naming the link to remove.
    """

    top = Path(root).resolve()
    if path.is_symlink():
        raise EnvironmentFailure(
            f"{path}: is a symbolic link; hydrocli does not write through links in the output "
            "folder (remove it)"
        )
    real = path.parent.resolve()
    if real != top and top not in real.parents:
        raise EnvironmentFailure(
            f"{path}: its folder leads outside the output folder {root} through a symbolic "
            f"link (to {real}); remove the link"
        )
    return path


# --------------------------------------------------------------------------- report inputs
def read_pngs(folder: Path) -> dict[str, bytes]:
    """The PNG figures in ``folder`` (name without suffix -> bytes), sorted by name.

    A missing folder gives an empty dict (the stage made no figures, or has not run).

    Parameters
    ----------
    folder : pathlib.Path
        A stage's figure folder.

    Returns
    -------
    dict of str to bytes
    """
    folder = Path(folder)
    if not folder.is_dir():
        return {}
    return {p.stem: p.read_bytes() for p in sorted(folder.glob("*.png"))}


# --------------------------------------------------------------------------- compare / export
def read_yaml(path: Path) -> Any:
    """Read a small YAML (or JSON) file safely, e.g. a ``compare`` tolerance file.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    object
        The parsed content.

    Raises
    ------
    hydrocli.errors.InputError
        If the file is missing or cannot be parsed.
    """

    try:
        return yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: cannot read as YAML ({_short(exc)})") from None


def write_csv(path: Path, frame: Any) -> None:
    """Write a pandas DataFrame as CSV atomically (shortest round-trip floats, NaN as "NaN").

    Parameters
    ----------
    path : pathlib.Path
        Destination.
    frame : pandas.DataFrame
        The table.
    """
    with _atomic(path) as tmp:
        frame.to_csv(tmp, index=False, na_rep="NaN", lineterminator="\n")


def write_mat(path: Path, variables: dict[str, Any]) -> None:
    """Write a MATLAB .mat (v5) file atomically with :func:`scipy.io.savemat`.

    Parameters
    ----------
    path : pathlib.Path
        Destination.
    variables : dict
        MATLAB variable name -> value.
    """

    with _atomic(path) as tmp:
        with open(tmp, "wb") as f:
            scipy.io.savemat(
                f, variables, long_field_names=True, oned_as="column", do_compression=True
            )


def read_text(path: Path) -> str | None:
    """A UTF-8 text file's content, or None if it does not exist (generated docs).

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    str or None
    """
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return None


def hdf5_format(path: Path) -> str | None:
    """The root ``format`` attribute of an HDF5 file ("" if absent), None if not readable.

    Lets ``compare`` skip HDF5 files in an output folder that are not artefacts (bench
    recordings, imported data) while a truncated artefact still fails loudly in :func:`read`.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    str or None
    """

    try:
        with h5py.File(path, "r") as f:
            return str(_decode(f.attrs.get("format", "")))
    except (OSError, ValueError):
        return None
