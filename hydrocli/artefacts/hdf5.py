"""Stage artefacts: one HDF5 file per stage output.

Each dataset carries ``units`` and ``description``; the root carries provenance (hydrocli
version, stage, resolved parameters and their hash, input digests, seed, schema version), the
stage's JSON ``results`` and a content digest over all of it.  Files are byte-for-byte
reproducible (no timestamps) and written to a temporary file, fsynced, then renamed into
place, so a killed run never leaves a half file that looks valid.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import h5py
import numpy as np

from hydrocli import __version__
from hydrocli.artefacts.digests import canonical_json, params_hash
from hydrocli.artefacts.files import _atomic, _short, check_regular
from hydrocli.errors import ArtefactError
from hydrocli.outputs import Dataset, StageOutput

__all__ = [
    "FORMAT",
    "SCHEMA_VERSION",
    "RESULTS_ATTR_MAX",
    "RESULTS_DATASET",
    "MAX_DATASET_BYTES",
    "Artefact",
    "write",
    "PendingArtefact",
    "h5_image",
    "fill_h5",
    "read_once",
    "read",
    "provenance",
    "is_valid",
    "hdf5_format",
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
    """A stage's artefact as read back: arrays with their units and descriptions, provenance
    and results (SI unless a key names its unit).

    ``artefact["name"]`` is an array (an ArtefactError naming the file if it is missing);
    ``"name" in artefact`` tests for one.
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
    root attribute but the digest itself, so one changed digit anywhere is detected.
    """
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
        h.update(canonical_json(list(labels.get(name, ("", "")))).encode())
    h.update(canonical_json({k: v for k, v in root.items() if k != "content_digest"}).encode())
    return h.hexdigest()


def write(path: Path, stage: str, output: StageOutput, provenance: dict[str, Any]) -> None:
    """Write a stage's output as an artefact, atomically and reproducibly."""
    PendingArtefact(path, stage, output, provenance).commit()


class PendingArtefact:
    """An artefact written to a temporary file (``tmp``, complete: read it, never change
    it) beside its destination and read back (``artefact``, its path the destination); renamed
    into place by :meth:`commit`, removed by :meth:`discard`.

    What the caller writes from it in between (summary, figures) thus lands before the artefact:
    a run killed at any point never leaves an artefact without them, which would look up to date.
    """

    def __init__(
        self, path: Path, stage: str, output: StageOutput, provenance: dict[str, Any]
    ) -> None:
        self._stack = contextlib.ExitStack()
        self.tmp = self._stack.enter_context(_atomic(path))
        try:
            # built in memory, then written as plain bytes: a full disk is an ordinary OSError
            # of the atomic write, never a failure inside HDF5 (which can crash the process)
            self.tmp.write_bytes(h5_image(stage, output, provenance))
            self.artefact = read(self.tmp, stage)
        except BaseException as exc:
            self.discard(exc)
            raise
        self.artefact.path = path

    def commit(self) -> None:
        """Rename the artefact into place (synced to disk)."""
        self._stack.close()

    def discard(self, exc: BaseException | None = None) -> None:
        """Remove the temporary file, leaving the destination as it was (``exc``: why)."""
        exc = exc or ArtefactError(f"{self.tmp}: discarded")
        self._stack.__exit__(type(exc), exc, exc.__traceback__)


def h5_image(stage: str, output: StageOutput, provenance: dict[str, Any]) -> bytes:
    """The bytes of a stage's artefact, built in memory (HDF5's core driver): the same bytes
    HDF5 would write to a file.
    """
    with h5py.File(f"{stage}.h5", "w", driver="core", backing_store=False, track_order=False) as f:
        fill_h5(f, stage, output, provenance)
        f.flush()
        return bytes(f.id.get_file_image())


def fill_h5(f: h5py.File, stage: str, output: StageOutput, provenance: dict[str, Any]) -> None:
    """Write a stage's artefact into an open, empty HDF5 file (``track_order=False``)."""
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
    file keeps its stat signature: :func:`read` gives a copy of what was read.

    For a reader that looks at every artefact several times in a moment (the report) with the
    output folder locked.
    """
    _READ_ONCE.append({})
    try:
        yield
    finally:
        _READ_ONCE.pop()


def read(path: Path, stage: str | None = None) -> Artefact:
    """Read and verify an artefact (of ``stage``, if given).

    ArtefactError if the file is missing, not a regular file, truncated, corrupt (anything the
    content digest covers differs), not a hydrocli artefact, of another stage or schema version.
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
    """An artefact's provenance, verified as by :func:`read`."""
    return read(path, stage).provenance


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
    # an artefact is self-contained: data stored elsewhere is a crafted file reaching for one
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


def is_valid(path: Path, stage: str) -> bool:
    """Whether ``path`` is a readable, uncorrupted artefact of ``stage``."""
    try:
        read(path, stage)
    except ArtefactError:
        return False
    return True


def hdf5_format(path: Path) -> str | None:
    """The root ``format`` attribute of an HDF5 file ("" if absent), None if unreadable.

    Lets ``compare`` skip HDF5 files that are not artefacts (recordings, imported data) while a
    truncated artefact still fails loudly in :func:`read`.
    """
    try:
        with h5py.File(path, "r") as f:
            return str(_decode(f.attrs.get("format", "")))
    except (OSError, ValueError):
        return None
