"""Compare the key results of two runs: the regression check behind ``pipelines/nightly.sh``.

``hydrocli compare A B`` takes two output folders (artefacts matched by their path inside the
folder) or two artefact files, and compares the ``results`` stored in each artefact:

- numbers agree when ``|b - a| <= atol + rtol * |a|`` (``numpy.isclose`` semantics, with ``A``
  the reference); NaN equals NaN; ``inf`` must match exactly;
- strings, booleans and ``null`` must be equal; a type change (number -> string) is a difference;
- lists are compared elementwise (a length change is a difference) and mappings key by key
  (a key present on one side only is a difference).

``A`` is the reference (a baseline: any earlier output folder), ``B`` the candidate.  An
artefact of ``A`` missing from ``B`` is a difference; one only in ``B`` (a stage the baseline
did not have) is listed but is not a regression.  Other HDF5 files in a folder (bench
recordings) are not compared.

Tolerances come from ``--rtol`` / ``--atol`` and optionally a YAML/JSON tolerance file::

    default: {rtol: 1e-6, atol: 1e-9}     # overrides the command-line defaults
    ignore:                                # glob patterns of keys to skip
      - "sizing.paper.*"
    keys:                                  # first matching pattern wins
      "identify.fit_percent": {atol: 0.5}
      "tune.*settling*": {rtol: 0.05}

A key is named ``<stage>.<path>``, e.g. ``sizing.omega_h`` or ``sizing.checks[0].margin``;
patterns use :mod:`fnmatch` (``*`` also matches dots).  With ``--datasets`` the arrays are
compared too, keyed ``<stage>:<dataset path>`` (``datagen:force``), under the same tolerances.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hydrocli import artefacts
from hydrocli.errors import InputError

__all__ = [
    "Tolerance",
    "Tolerances",
    "load_tolerances",
    "Difference",
    "ArtefactDiff",
    "compare",
    "format_table",
    "artefact_files",
]

DEFAULT_RTOL = 1e-9
DEFAULT_ATOL = 0.0


# --------------------------------------------------------------------------- tolerances
@dataclass(frozen=True)
class Tolerance:
    """Numbers agree when ``|a - b| <= atol + rtol * |a|``."""

    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL  # in the key's own unit


@dataclass
class Tolerances:
    """Default tolerance, per-key overrides (glob -> Tolerance) and ignored key globs."""

    default: Tolerance = field(default_factory=Tolerance)
    keys: dict[str, Tolerance] = field(default_factory=dict)
    ignore: list[str] = field(default_factory=list)

    def ignored(self, key: str) -> bool:
        """Whether ``key`` matches an ignore glob."""
        return any(fnmatch.fnmatchcase(key, p) for p in self.ignore)

    def for_key(self, key: str) -> Tolerance:
        """The tolerance of ``key``: the first matching glob's, else the default."""
        for pattern, tol in self.keys.items():
            if fnmatch.fnmatchcase(key, pattern):
                return tol
        return self.default


def load_tolerances(
    path: Path | None,
    rtol: float | None = None,
    atol: float | None = None,
    ignore: list[str] | None = None,
) -> Tolerances:
    """Tolerances from an optional file; command-line values override the file's default."""
    tol = Tolerances()
    if path is not None:
        tol = _parse_tolerances(Path(path), artefacts.read_yaml(Path(path)))
    base = tol.default
    tol.default = Tolerance(
        base.rtol if rtol is None else _nonneg(rtol, "--rtol"),
        base.atol if atol is None else _nonneg(atol, "--atol"),
    )
    tol.ignore += list(ignore or [])
    return tol


def _parse_tolerances(path: Path, data: Any) -> Tolerances:
    if data is None:
        return Tolerances()
    if not isinstance(data, dict) or set(data) - {"default", "keys", "ignore"}:
        raise InputError(f"{path}: expected a mapping with keys default, keys, ignore")
    ignore = data.get("ignore") or []
    if not isinstance(ignore, list) or not all(isinstance(p, str) for p in ignore):
        raise InputError(f"{path}: ignore: expected a list of key patterns")
    keys = data.get("keys") or {}
    if not isinstance(keys, dict):
        raise InputError(f"{path}: keys: expected a mapping of key pattern -> {{rtol, atol}}")
    default = _parse_tol(path, "default", data.get("default") or {}, Tolerance())
    return Tolerances(
        default,
        {str(k): _parse_tol(path, f"keys.{k}", v, default) for k, v in keys.items()},
        list(ignore),
    )


def _parse_tol(path: Path, where: str, raw: Any, base: Tolerance) -> Tolerance:
    if not isinstance(raw, dict) or set(raw) - {"rtol", "atol"}:
        raise InputError(f"{path}: {where}: expected {{rtol: number, atol: number}}")
    try:
        rtol, atol = float(raw.get("rtol", base.rtol)), float(raw.get("atol", base.atol))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: {where}: {exc}") from None
    return Tolerance(_nonneg(rtol, f"{where}.rtol"), _nonneg(atol, f"{where}.atol"))


def _nonneg(x: float, name: str) -> float:
    if not (x >= 0 and math.isfinite(x)):
        raise InputError(f"{name}: expected a finite number >= 0, got {x}")
    return float(x)


# --------------------------------------------------------------------------- comparison
@dataclass(frozen=True)
class Difference:
    """One key that differs: both values, the excess over tolerance and a reason."""

    artefact: str
    key: str
    a: Any
    b: Any
    reason: str
    abs_diff: float | None = None  # |b - a|, for numbers
    rel_diff: float | None = None  # |b - a| / |a|

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready; NaN and infinities become strings, so the output is strict JSON."""
        return _strict(
            {
                "artefact": self.artefact,
                "key": self.key,
                "a": self.a,
                "b": self.b,
                "reason": self.reason,
                "abs_diff": self.abs_diff,
                "rel_diff": self.rel_diff,
            }
        )


def _strict(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)  # "nan", "inf", "-inf"
    if isinstance(v, dict):
        return {k: _strict(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_strict(x) for x in v]
    return v


@dataclass
class ArtefactDiff:
    """The outcome of :func:`compare`: what was compared and every difference."""

    a: Path
    b: Path
    artefacts: list[str] = field(default_factory=list)  # compared (present on both sides)
    only_in_b: list[str] = field(default_factory=list)
    differences: list[Difference] = field(default_factory=list)
    compared_keys: int = 0
    ignored_keys: int = 0

    @property
    def ok(self) -> bool:
        """Whether nothing differs."""
        return not self.differences

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (strict JSON: NaN and infinities as strings)."""
        return {
            "a": str(self.a),
            "b": str(self.b),
            "ok": self.ok,
            "artefacts": self.artefacts,
            "only_in_b": self.only_in_b,
            "compared_keys": self.compared_keys,
            "ignored_keys": self.ignored_keys,
            "differences": [d.as_dict() for d in self.differences],
        }


def compare(
    a: Path, b: Path, tolerances: Tolerances | None = None, datasets: bool = False
) -> ArtefactDiff:
    """Compare two output folders, or two artefact files."""
    a, b = Path(a), Path(b)
    tol = tolerances or Tolerances()
    for p in (a, b):
        if not p.exists():
            raise InputError(f"{p}: no such file or folder")
    if a.is_dir() != b.is_dir():
        raise InputError(f"{a} and {b}: compare two output folders or two artefact files")
    result = ArtefactDiff(a, b)
    if not a.is_dir():
        _compare_files(result, a, b, a.name, tol, datasets)
        return result
    in_a, in_b = artefact_files(a), artefact_files(b, required=False)
    for rel in sorted(in_a):
        if rel not in in_b and not (b / rel).exists():  # a foreign file there fails (exit 3)
            result.differences.append(Difference(rel, "*", "present", None, "artefact missing"))
            continue
        _compare_files(result, a / rel, b / rel, rel, tol, datasets)
    result.only_in_b = sorted(set(in_b) - set(in_a))
    return result


def artefact_files(folder: Path, required: bool = True) -> list[str]:
    """Artefacts in an output folder (recursively).

    Skips hidden and temporary files, and HDF5 files that are not artefacts (bench
    recordings, imported data); an unreadable ``.h5`` is kept, so a corrupt artefact fails.
    """
    found = []
    for p in artefacts.walk(folder):
        rel = p.relative_to(folder)
        if p.suffix != ".h5" or any(part.startswith(".") for part in rel.parts):
            continue
        artefacts.check_inside(p, folder, "artefact")  # no link out of the folder, no FIFO
        if artefacts.hdf5_format(p) in (None, artefacts.FORMAT):
            found.append(rel.as_posix())
    if not found and required:
        raise InputError(f"{folder}: no artefacts (*.h5) in this folder")
    return found


def _compare_files(
    result: ArtefactDiff, pa: Path, pb: Path, label: str, tol: Tolerances, datasets: bool = False
) -> None:
    art_a, art_b = artefacts.read(pa), artefacts.read(pb)
    result.artefacts.append(label)
    if art_a.stage != art_b.stage:
        result.differences.append(
            Difference(label, "stage", art_a.stage, art_b.stage, "different stages")
        )
        return
    _walk(result, label, art_a.stage, art_a.results, art_b.results, tol)
    if datasets:
        for name in sorted(set(art_a.data) | set(art_b.data)):
            key = f"{art_a.stage}:{name}"
            if tol.ignored(key):
                result.ignored_keys += 1
                continue
            result.compared_keys += 1
            diff = _dataset(label, key, art_a, art_b, name, tol.for_key(key))
            if diff is not None:
                result.differences.append(diff)


def _dataset(
    label: str,
    key: str,
    art_a: artefacts.Artefact,
    art_b: artefacts.Artefact,
    name: str,
    tol: Tolerance,
) -> Difference | None:
    """One dataset: present, same shape and units, values within tolerance."""
    if name not in art_a.data or name not in art_b.data:
        return Difference(
            label,
            key,
            name in art_a.data,
            name in art_b.data,
            "missing in B" if name in art_a.data else "missing in A",
        )
    x, y = np.asarray(art_a.data[name]), np.asarray(art_b.data[name])
    if x.shape != y.shape:
        return Difference(label, key, f"shape {x.shape}", f"shape {y.shape}", "shape differs")
    if art_a.units[name] != art_b.units[name]:
        return Difference(label, key, art_a.units[name], art_b.units[name], "units differ")
    if x.dtype.kind not in "biuf" or y.dtype.kind not in "biuf":
        same = x.tolist() == y.tolist()
        return None if same else Difference(label, key, "...", "...", "values differ")
    x, y = x.astype(float), y.astype(float)
    if np.allclose(y, x, rtol=tol.rtol, atol=tol.atol, equal_nan=True):
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.abs(y - x)
        finite = np.isfinite(err)
        worst = float(err[finite].max()) if finite.any() else math.inf
        rel = np.where(x != 0, err / np.abs(x), np.where(err == 0, 0.0, np.inf))
        rel_max = float(np.nanmax(rel)) if rel.size else 0.0
    n_bad = int(np.count_nonzero(~np.isclose(y, x, rtol=tol.rtol, atol=tol.atol, equal_nan=True)))
    return Difference(
        label,
        key,
        f"{x.size} values",
        f"{n_bad} outside",
        f"outside rtol={tol.rtol:g} atol={tol.atol:g}",
        worst,
        rel_max,
    )


def _walk(result: ArtefactDiff, label: str, key: str, a: Any, b: Any, tol: Tolerances) -> None:
    if tol.ignored(key):
        result.ignored_keys += 1
        return
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            sub = f"{key}.{k}"
            if k not in b or k not in a:
                if not tol.ignored(sub):
                    result.compared_keys += 1
                    result.differences.append(
                        Difference(
                            label,
                            sub,
                            a.get(k),
                            b.get(k),
                            "missing in B" if k not in b else "missing in A",
                        )
                    )
                continue
            _walk(result, label, sub, a[k], b[k], tol)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            result.compared_keys += 1
            result.differences.append(
                Difference(
                    label, key, f"length {len(a)}", f"length {len(b)}", "list length differs"
                )
            )
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _walk(result, label, f"{key}[{i}]", x, y, tol)
        return
    result.compared_keys += 1
    diff = _leaf(label, key, a, b, tol.for_key(key))
    if diff is not None:
        result.differences.append(diff)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _leaf(label: str, key: str, a: Any, b: Any, tol: Tolerance) -> Difference | None:
    if _is_number(a) and _is_number(b):
        fa, fb = float(a), float(b)
        if math.isnan(fa) or math.isnan(fb):
            return (
                None
                if math.isnan(fa) and math.isnan(fb)
                else Difference(label, key, a, b, "NaN on one side")
            )
        if math.isinf(fa) or math.isinf(fb):
            return None if fa == fb else Difference(label, key, a, b, "infinite value differs")
        err = abs(fb - fa)
        if err <= tol.atol + tol.rtol * abs(fa):
            return None
        rel = err / abs(fa) if fa else math.inf
        return Difference(
            label, key, a, b, f"outside rtol={tol.rtol:g} atol={tol.atol:g}", err, rel
        )
    if type(a) is not type(b) and not (_is_number(a) and _is_number(b)):
        return Difference(
            label, key, a, b, f"type differs ({type(a).__name__} -> {type(b).__name__})"
        )
    return None if a == b else Difference(label, key, a, b, "differs")


# --------------------------------------------------------------------------- rendering
def format_table(cmp: ArtefactDiff, limit: int = 200) -> str:
    """A plain-text table of the differences (at most ``limit`` rows), then a summary line."""
    lines = []
    if cmp.differences:
        rows = [
            (d.artefact, d.key, _short(d.a), _short(d.b), _rel(d), d.reason)
            for d in cmp.differences[:limit]
        ]
        head = ("artefact", "key", "A", "B", "rel.diff", "reason")
        widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
        for r in [head, tuple("-" * w for w in widths), *rows]:
            lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        if len(cmp.differences) > limit:
            lines.append(f"... and {len(cmp.differences) - limit} more (use --json for all)")
    for rel in cmp.only_in_b:
        lines.append(f"new in B (not compared): {rel}")
    verdict = "OK" if cmp.ok else f"{len(cmp.differences)} difference(s) outside tolerance"
    lines.append(
        f"{verdict}: {len(cmp.artefacts)} artefact(s), {cmp.compared_keys} key(s) "
        f"compared, {cmp.ignored_keys} ignored"
    )
    return "\n".join(lines)


def _short(v: Any, width: int = 24) -> str:
    text = f"{v:.10g}" if _is_number(v) else str(v)
    return text if len(text) <= width else text[: width - 3] + "..."


def _rel(d: Difference) -> str:
    return "" if d.rel_diff is None else f"{d.rel_diff:.3g}"
