"""Every stage's declaration, in the study's order: the one registry the runner, the report
and the docs read (the CLI and ``validate`` read only :mod:`hydrocli.stages`)."""

from __future__ import annotations

from hydrocli.stages import ORDER
from hydrocli.stages import params as manifest_keys
from hydrocli.stages.base import Stage
from hydrocli.stages.bench.stage import STAGE as bench
from hydrocli.stages.datagen.stage import STAGE as datagen
from hydrocli.stages.identify.stage import STAGE as identify
from hydrocli.stages.orthogonal.stage import STAGE as orthogonal
from hydrocli.stages.pressure_sweep.stage import STAGE as pressure_sweep
from hydrocli.stages.sizing.stage import STAGE as sizing
from hydrocli.stages.tune.stage import STAGE as tune

__all__ = ["STAGES"]

#: Stage name -> its declaration, in :data:`hydrocli.stages.ORDER`.
STAGES: dict[str, Stage] = {
    s.name: s for s in (sizing, pressure_sweep, orthogonal, datagen, identify, tune, bench)
}
assert tuple(STAGES) == ORDER
assert all(s.params is manifest_keys.params_class(s.name) for s in STAGES.values())
