"""Whether each stage is up to date: what ``hydrocli status`` says, and the runner asks.

A stage is up to date when its artefact exists, is a valid artefact of that stage, and was made
from the same resolved parameters, the same input digests, the same hydrocli version and the
same code: the source of the stage's module ``hydrocli.stages.<name>.stage`` and of every
hydrocli module it imports, the runner that writes it, and the versions of numpy, scipy,
control, numba and h5py (:mod:`hydrocli.sourcecode`; ``ignore_code`` / ``--ignore-code``
leaves the code out).

Every answer is read from the files themselves (each artefact opened and verified, each input
and source file hashed): there is no cache to go stale.  This module needs the manifest, the
artefact reader and the source scanner only, never a stage's code or the numerical stack, so
``status`` starts at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydrocli import __version__, artefacts, sourcecode, stages
from hydrocli.errors import ArtefactError
from hydrocli.manifest import Manifest

__all__ = [
    "UP_TO_DATE",
    "STALE",
    "MISSING",
    "INVALID",
    "WRITER",
    "StageStatus",
    "stage_params",
    "stage_code",
    "input_digests",
    "stage_status",
    "status",
]

UP_TO_DATE, STALE, MISSING, INVALID = "up-to-date", "stale", "missing", "invalid"
#: The module that writes every artefact; its source counts in each stage's code record.
WRITER = "hydrocli.runner"
#: Not followed when the writer's imports are collected: the registry imports every stage, and
#: a stage's code is its own module's closure (editing tune leaves sizing up to date).
REGISTRY = "hydrocli.stages.registry"


@dataclass
class StageStatus:
    """Where one stage stands: its state, the reason, and its artefact path.

    Parameters
    ----------
    stage : str
        Stage name.
    state : str
        ``up-to-date``, ``stale``, ``missing`` or ``invalid``.
    reason : str
        Why, in a few words (e.g. which input changed).
    artefact : pathlib.Path
        Where its artefact is (or would be) written.
    """

    stage: str
    state: str
    reason: str
    artefact: Path

    def as_dict(self) -> dict[str, str]:
        """JSON-able form (the artefact path as a string)."""
        return {
            "stage": self.stage,
            "state": self.state,
            "reason": self.reason,
            "artefact": str(self.artefact),
        }


def stage_params(manifest: Manifest, stage: str) -> dict[str, Any]:
    """Everything the stage's output depends on besides its inputs (hashed into the artefact).

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    stage : str
        Stage name.

    Returns
    -------
    dict
        JSON-able ``stage`` (its parameters), ``bench`` and ``controller`` sections, and the
        manifest's ``operating_pressure`` for the stages that run at it.
    """
    out: dict[str, Any] = {
        "stage": manifest.stages[stage].model_dump(mode="json"),
        "bench": manifest.bench.model_dump(mode="json"),
        "controller": manifest.controller.model_dump(mode="json"),
    }
    if stage in stages.OPERATING_STAGES:
        out["operating_pressure"] = manifest.model.operating_pressure
    return out


def stage_code(stage: str) -> dict[str, Any]:
    """The code record of a stage: its module, what it imports, and the runner that writes it.

    Parameters
    ----------
    stage : str
        Stage name.

    Returns
    -------
    dict
        See :func:`hydrocli.sourcecode.stage_code`.
    """
    # the stage's report rows (and the row types) only lay out what it wrote: editing them
    # rebuilds the report, never reruns the stage (on a DAQ bench, a rerun on hardware)
    layout = {f"hydrocli.stages.{stage}.report", "hydrocli.rows"}
    return sourcecode.stage_code(
        [f"hydrocli.stages.{stage}.stage", WRITER], skip={REGISTRY, *layout}
    )


def input_digests(manifest: Manifest, stage: str) -> dict[str, str | None]:
    """Digests of the stage's input artefacts and of the outside files it reads (a recording).

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    stage : str
        Stage name.

    Returns
    -------
    dict of str to str or None
        Artefact name, or ``file:<path>`` for an outside file -> SHA-256 (None: absent).
    """
    out: dict[str, str | None] = {}
    cfg = manifest.stages[stage]
    for name in cfg.reads:
        p = manifest.artefact_path(name)
        out[name] = artefacts.digest(p) if p.exists() else None
    for rel in cfg.external_files():
        p = manifest.path.parent / rel
        out[f"file:{rel}"] = artefacts.digest(p) if p.is_file() else None
    return out


def status(manifest: Manifest, *, ignore_code: bool = False) -> list[StageStatus]:
    """State of every stage, in execution order; staleness propagates downstream.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    ignore_code : bool, optional
        Do not count a change of hydrocli's source or of a library version
        (:mod:`hydrocli.sourcecode`) as a reason to rerun (``--ignore-code``).
    """
    result: list[StageStatus] = []
    changed: set[str] = set()
    for stage in manifest.stages:
        st = stage_status(manifest, stage, changed, ignore_code)
        if st.state != UP_TO_DATE:
            changed.add(manifest.writes(stage))
        result.append(st)
    return result


def stage_status(
    manifest: Manifest, stage: str, changed: set[str], ignore_code: bool = False
) -> StageStatus:
    """Where ``stage`` stands, given the artefacts ``changed`` that will be rewritten first.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    stage : str
        Stage name.
    changed : set of str
        Artefacts of earlier stages that are not up to date (a stage reading one is stale).
    ignore_code : bool, optional
        As for :func:`status`.
    """
    path = manifest.artefact_path(manifest.writes(stage))
    if not path.exists():
        return StageStatus(stage, MISSING, "no artefact yet", path)
    try:
        prov = artefacts.provenance(path, stage)
    except ArtefactError as exc:
        return StageStatus(stage, INVALID, exc.message, path)
    upstream = [a for a in manifest.stages[stage].reads if a in changed]
    if upstream:
        return StageStatus(stage, STALE, f"input {upstream[0]!r} will change", path)
    if prov["hydrocli_version"] != __version__:
        return StageStatus(stage, STALE, f"made by hydrocli {prov['hydrocli_version']}", path)
    params = stage_params(manifest, stage)
    if prov["params_hash"] != artefacts.params_hash(params):
        return StageStatus(stage, STALE, _changed_key(prov["params"], params), path)
    if prov["seed"] != manifest.seed:
        return StageStatus(stage, STALE, "seed changed", path)
    code = None if ignore_code else sourcecode.code_change(prov.get("code"), stage_code(stage))
    if code:
        return StageStatus(stage, STALE, code, path)
    if prov["inputs"] != input_digests(manifest, stage):
        return StageStatus(stage, STALE, "an input artefact changed", path)
    return StageStatus(stage, UP_TO_DATE, "artefact matches parameters and inputs", path)


def _changed_key(old: dict, new: dict, prefix: str = "") -> str:
    """Name the first parameter that differs (why a stage reruns)."""
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if a != b:
            if isinstance(a, dict) and isinstance(b, dict):
                return _changed_key(a, b, f"{prefix}{key}.")
            label = f"{prefix}{key}".removeprefix("stage.")
            return f"parameter {label} changed ({a!r} -> {b!r})"
    return "parameters changed"
