"""The data generation's section of the report: the identification record and its signals."""

from __future__ import annotations

from hydrocli.rows import Row, StageReport

__all__ = ["REPORT"]

REPORT = StageReport(
    "Identification data",
    rows=(
        Row("source", "source"),
        Row("configuration", "configuration"),
        Row("excitation.kind", "excitation"),
        Row("excitation.n_steps", "random steps"),
        Row("samples", "samples"),
        Row("sample_time", "sample time", "s"),
        Row("duration", "duration", "s"),
        Row("force.min", "force min", "N"),
        Row("force.max", "force max", "N"),
        Row("u.rms", "input rms", "V"),
        Row("noise_rms", "noise rms", "N"),
        Row("tracking_rms", "tracking error rms", "N"),
        Row("reachable", "all forces reachable"),
        Row("file", "imported from"),
    ),
)
