"""The manifest's cross-checks: the artefacts table, who reads what, record and array sizes.

Each takes the validated stage sections (name -> ``StageConfig``) and the key -> line map,
and raises a one-line :class:`~hydrocli.errors.ManifestError` naming the key;
:func:`hydrocli.manifest.load` runs them in order.
"""

from __future__ import annotations

import posixpath
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import Any

from pydantic import BaseModel

from hydrocli.errors import ManifestError
from hydrocli.manifest_yaml import key_at

__all__ = [
    "MAX_SAMPLES",
    "ARRAY_BUDGET_BYTES",
    "MAX_ARRAY_VALUES",
    "RESERVED_SUFFIXES",
    "check_artefacts",
    "check_record_lengths",
    "check_array_sizes",
    "execution_order",
    "check_required_inputs",
]

MAX_SAMPLES = 10_000_000  # samples in one record: duration / sample time
#: The memory rule for every count and size a manifest gives: the largest array a stage would
#: allocate from them must fit in ARRAY_BUDGET_BYTES of float64 values.  A bare count (levels,
#: evaluation points, draws, neurons, seeds, ...) sizes at least one axis, so it is held to
#: MAX_ARRAY_VALUES itself; a stage states its larger products in StageConfig.array_sizes.
ARRAY_BUDGET_BYTES = 256 << 20
MAX_ARRAY_VALUES = ARRAY_BUDGET_BYTES // 8


def _record_seconds(cfg: BaseModel) -> float:
    """How long the stage's record is: its ``duration``, or the sum of its profile's segments."""
    duration = getattr(cfg, "duration", None)
    if isinstance(duration, float):
        return duration
    segments = getattr(cfg, "profile", None) or []
    return float(sum(getattr(seg, "duration", 0.0) or 0.0 for seg in segments))


def check_record_lengths(path: Path, sample_time: float, configs: dict, lines: dict) -> None:
    """Refuse records longer than :data:`MAX_SAMPLES` at the finest sample time they use."""
    for stage, cfg in configs.items():
        steps = [sample_time, getattr(cfg, "sample_time", None)]
        step = min(s for s in steps if isinstance(s, float))
        samples = _record_seconds(cfg) / step
        if samples > MAX_SAMPLES:
            raise ManifestError(
                path,
                key_at(lines, "stages", stage, "duration"),
                f"{samples:.3g} samples at a {step:g} s sample time (at most {MAX_SAMPLES:g}); "
                "shorten the record or lengthen the sample time",
            )


def _counts(node: Any, key: tuple[str, ...]) -> dict[tuple[str, ...], int]:
    """Every integer inside a stage's validated parameters, by key path (aliases used)."""
    if isinstance(node, bool):
        return {}
    if isinstance(node, int):
        return {key: node}
    if isinstance(node, BaseModel):
        fields = type(node).model_fields
        items = [(f.alias or n, getattr(node, n)) for n, f in fields.items()]
    elif isinstance(node, dict):
        items = [(str(k), v) for k, v in node.items()]
    elif isinstance(node, list | tuple):
        items = [(str(i), v) for i, v in enumerate(node)]
    else:
        return {}
    out: dict[tuple[str, ...], int] = {}
    for k, v in items:
        out.update(_counts(v, (*key, k)))
    return out


def check_array_sizes(path: Path, sample_time: float, configs: dict, lines: dict) -> None:
    """Refuse a count or product of counts making an array over :data:`ARRAY_BUDGET_BYTES`."""
    budget = f"at most {MAX_ARRAY_VALUES} values, {ARRAY_BUDGET_BYTES >> 20} MiB of float64"
    for stage, cfg in configs.items():
        sizes = {k: (float(v), "a count sizes an array") for k, v in _counts(cfg, ()).items()}
        for dotted, size in cfg.array_sizes(sample_time).items():
            sizes[tuple(dotted.split("."))] = size
        for key, (values, what) in sizes.items():
            if values > MAX_ARRAY_VALUES:
                raise ManifestError(
                    path,
                    key_at(lines, "stages", stage, *key),
                    f"{values:.3g} values in one array ({what}); {budget}",
                )


#: Files stages write beside an artefact ``x.h5``: the bench recording ``x.recording.h5``.
RESERVED_SUFFIXES = (".recording.h5",)


def check_artefacts(path: Path, artefacts: dict[str, str], configs: dict, lines: dict) -> None:
    """The artefacts table's paths, and that each stage writes one artefact and reads others'."""
    files: dict[str, str] = {}
    for name, rel in artefacts.items():
        norm = posixpath.normpath(rel.strip()).casefold()
        if norm in files:
            raise ManifestError(
                path,
                key_at(lines, "artefacts", name),
                f"path {rel!r} is the same file as artefact {files[norm]!r}",
            )
        if norm.endswith(RESERVED_SUFFIXES):
            raise ManifestError(
                path,
                key_at(lines, "artefacts", name),
                f"path {rel!r} ends in {RESERVED_SUFFIXES[0]!r}, reserved for bench recordings",
            )
        files[norm] = name
        p = PurePosixPath(rel)
        if p.is_absolute() or Path(rel).is_absolute() or ".." in p.parts or not rel.strip():
            raise ManifestError(
                path,
                key_at(lines, "artefacts", name),
                f"path {rel!r} must be relative and stay inside the output folder (no '..')",
            )
        if not rel.endswith(".h5"):
            raise ManifestError(
                path, key_at(lines, "artefacts", name), f"path {rel!r} must end in .h5"
            )
    writers: dict[str, str] = {}
    for stage, cfg in configs.items():
        out = cfg.writes or stage
        if out not in artefacts:
            raise ManifestError(
                path,
                key_at(lines, "stages", stage, "writes"),
                f"artefact {out!r} is not in the artefacts table (add 'artefacts.{out}: {out}.h5')",
            )
        if out in writers:
            raise ManifestError(
                path,
                key_at(lines, "stages", stage, "writes"),
                f"artefact {out!r} is already written by stage {writers[out]!r}",
            )
        writers[out] = stage
    for stage, cfg in configs.items():
        for i, a in enumerate(cfg.reads):
            if a not in artefacts:
                raise ManifestError(
                    path,
                    key_at(lines, "stages", stage, "reads", str(i)),
                    f"artefact {a!r} is not in the artefacts table",
                )
            if a not in writers:
                raise ManifestError(
                    path,
                    key_at(lines, "stages", stage, "reads", str(i)),
                    f"artefact {a!r} is not written by any stage in this manifest",
                )
            if writers[a] == stage:
                raise ManifestError(
                    path,
                    key_at(lines, "stages", stage, "reads", str(i)),
                    f"stage reads its own output {a!r}",
                )


def execution_order(path: Path, configs: dict, lines: dict, names: tuple[str, ...]) -> list[str]:
    """The stages in an order where each runs after the stages it reads (ties: ``names``)."""
    writer = {(c.writes or s): s for s, c in configs.items()}
    deps = {s: {writer[a] for a in c.reads} for s, c in configs.items()}
    rank = {n: i for i, n in enumerate(names)}
    order: list[str] = []
    state: dict[str, int] = {}

    def visit(s: str, trail: tuple[str, ...]) -> None:
        if state.get(s) == 2:
            return
        if state.get(s) == 1:
            cycle = " -> ".join((*trail[trail.index(s) :], s))
            raise ManifestError(
                path, key_at(lines, "stages", s, "reads"), f"stages form a cycle: {cycle}"
            )
        state[s] = 1
        for d in sorted(deps[s], key=rank.__getitem__):
            visit(d, (*trail, s))
        state[s] = 2
        order.append(s)

    for s in sorted(configs, key=rank.__getitem__):
        visit(s, ())
    return order


def check_required_inputs(
    path: Path,
    configs: dict,
    order: list[str],
    lines: dict,
    required_inputs: Callable[[str], tuple[str, ...]],
) -> None:
    """Every stage reads the artefacts of the stages it requires (``REQUIRES``)."""
    writer = {(c.writes or s): s for s, c in configs.items()}
    for stage in order:
        have = {writer[a] for a in configs[stage].reads}
        for needed in required_inputs(stage):
            if needed not in have:
                raise ManifestError(
                    path,
                    key_at(lines, "stages", stage, "reads"),
                    f"stage {stage!r} needs the artefact written by stage {needed!r}",
                )
