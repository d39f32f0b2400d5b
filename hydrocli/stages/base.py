"""What a stage is: its declaration (:class:`Stage`), what it receives and what it returns.

:class:`StageContext`, :class:`StageOutput` and the protocols of what the runner injects are
defined in :mod:`hydrocli.outputs` (the artefact layer writes them) and re-exported here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from hydrocli.manifest import StageConfig
from hydrocli.outputs import (
    Dataset,
    Executor,
    ImportedFile,
    RecordingSink,
    StageContext,
    StageOutput,
    Target,
    Task,
    collect_warnings,
    null_progress,
)
from hydrocli.rows import StageReport

__all__ = [
    "Dataset",
    "Executor",
    "ImportedFile",
    "RecordingSink",
    "ResultKey",
    "Stage",
    "StageContext",
    "StageOutput",
    "Target",
    "Task",
    "null_progress",
]


@dataclass(frozen=True)
class ResultKey:
    """One top-level key of a stage's ``results``.

    Attributes
    ----------
    unit : str
        SI unit of the value (``""``: dimensionless, text, or a mapping whose entries say).
    meaning : str
        What the value is.
    """

    unit: str
    meaning: str


@dataclass(frozen=True)
class Stage:
    """One stage of the study, as the runner, the CLI and the report see it.

    Parameters
    ----------
    name : str
        The manifest's name of the stage, e.g. ``"pressure_sweep"``.
    params : type[hydrocli.manifest.StageConfig]
        Its manifest keys.
    requires : tuple of str
        Stages whose artefacts it must read (others it reads are optional).
    run : callable
        ``run(params, ctx) -> StageOutput``: pure, no file or port I/O; what it reads comes in
        ``ctx.inputs``, what it drives (executor, target, recorder, files) in ``ctx``.
    figures : callable
        ``figures(artefact) -> {name: matplotlib.figure.Figure}`` from the artefact it wrote.
    summary : callable
        ``summary(artefact) -> str``: the Markdown summary written beside the artefact.
    result_keys : mapping of str to ResultKey
        Every top-level key of its ``results``, with unit and meaning (docs/artefacts.md is
        generated from these; a test fails on a key not listed).
    report : hydrocli.rows.StageReport
        Its section of the report: heading, key-result rows and tables.
    records : bool
        It writes a recording while it runs (``ctx.recorder``): the bench.
    drives_target : bool
        It drives a bench target (``ctx.target``, simulator or serial DAQ).
    closes_loop : bool
        It runs the study's controller (``ctx.controller``, resolved from the bench by the
        runner when the manifest gives no gains): every stage but sizing.
    """

    name: str
    params: type[StageConfig]
    requires: tuple[str, ...]
    run: Callable[[Any, StageContext], StageOutput]
    figures: Callable[[Any], dict[str, Any]]
    summary: Callable[[Any], str]
    result_keys: Mapping[str, ResultKey]
    report: StageReport
    records: bool = False
    drives_target: bool = False
    closes_loop: bool = True

    @property
    def module(self) -> str:
        """The module whose import closure is the stage's code (its staleness)."""
        return f"hydrocli.stages.{self.name}.stage"

    def execute(self, params: Any, ctx: StageContext) -> StageOutput:
        """:attr:`run`, with the :class:`~hydrocli.errors.HydroWarning` s it emits put in
        ``results["warnings"]`` (after any the stage put there itself), as the runner calls it.

        The key is written when the stage declares it in :attr:`result_keys` or warned.

        Parameters
        ----------
        params : StageConfig
            The stage's validated manifest keys.
        ctx : StageContext
            What the runner hands it.
        """
        with collect_warnings() as found:
            output = self.run(params, ctx)
        if found or "warnings" in self.result_keys:
            output.results["warnings"] = [*output.results.get("warnings", []), *found]
        return output

    def undocumented(self, results: Mapping[str, Any]) -> list[str]:
        """The keys of ``results`` that :attr:`result_keys` does not list (sorted).

        Parameters
        ----------
        results : mapping
            The stage's results.
        """
        return sorted(k for k in results if k not in self.result_keys)
