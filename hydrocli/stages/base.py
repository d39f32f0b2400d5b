"""What every stage receives and returns (defined in :mod:`hydrocli.outputs`, re-exported here
for the stage modules)."""

from __future__ import annotations

from hydrocli.outputs import (
    Dataset,
    Executor,
    ImportedFile,
    RecordingSink,
    StageContext,
    StageOutput,
    Target,
    Task,
    null_progress,
)

__all__ = [
    "Dataset",
    "Executor",
    "ImportedFile",
    "RecordingSink",
    "StageContext",
    "StageOutput",
    "Target",
    "Task",
    "null_progress",
]
