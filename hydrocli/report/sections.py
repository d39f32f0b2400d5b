"""The report's per-stage content: key rows, paper comparisons and extra tables.

The sections are in :mod:`~hydrocli.report.sections_design` (sizing, pressure sweep,
orthogonal) and :mod:`~hydrocli.report.sections_loop` (datagen, identify, tune, bench), their
table helpers in :mod:`~hydrocli.report.tables`.  Edit there when a stage's results change:
every entry is a key path into the stage's ``results`` (one spelling per quantity, listed in
docs/artefacts.md), so a missing key shows as "—" instead of breaking the report.  The
paper's numbers come from :mod:`hydrocli.paper`; the paper rows and tables appear only for a
manifest with ``reference: paper``.
"""

from __future__ import annotations

from hydrocli.report.sections_design import ENGINEERING, ORTHOGONAL, PRESSURE_SWEEP, SIZING
from hydrocli.report.sections_loop import BENCH, DATAGEN, IDENTIFY, TUNE
from hydrocli.report.spec import StageSpec
from hydrocli.report.tables import METRIC_UNITS, cell, header, nested_table, rows_table
from hydrocli.stages.plotting import ZOOMABLE

__all__ = [
    "nested_table",
    "rows_table",
    "header",
    "cell",
    "spec_for",
    "SPECS",
    "ENGINEERING",
    "METRIC_UNITS",
    "ZOOMABLE",
    "SIZING",
    "PRESSURE_SWEEP",
    "ORTHOGONAL",
    "DATAGEN",
    "IDENTIFY",
    "TUNE",
    "BENCH",
]

SPECS: dict[str, StageSpec] = {
    s.name: s for s in (SIZING, PRESSURE_SWEEP, ORTHOGONAL, DATAGEN, IDENTIFY, TUNE, BENCH)
}


def spec_for(stage: str) -> StageSpec:
    """The stage's spec; a stage without one gets a generic section (all scalar results).

    Parameters
    ----------
    stage : str
        The stage's name.

    Returns
    -------
    StageSpec
    """
    return SPECS.get(stage) or StageSpec(stage, stage.replace("_", " ").capitalize())
