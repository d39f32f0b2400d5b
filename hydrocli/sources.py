"""What the runner injects into a stage: the files, ports and engines a stage must not open.

Stages are pure (:mod:`hydrocli.outputs`): ``run(params, ctx)`` computes from its parameters,
the artefacts it reads and what arrives in ``ctx``.  This module builds the injected part:

- :func:`imported_files`: recordings a stage's parameters name (``stages.datagen.import``),
  read and digested here -- the stage gets their columns and digest;
- :func:`bench_target`: the bench target, a :class:`~hydrocli.daq.target.SimulatorTarget` on
  the nonlinear plant or a :class:`~hydrocli.daq.serial_target.SerialTarget` (built, not
  opened: the stage opens and closes it inside its own ``try``);
- :func:`recorder`: the factory of the incremental recording a bench run writes while it runs;
- :func:`stage_context`: the whole :class:`~hydrocli.outputs.StageContext` of one stage.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hydrocli import artefacts, executors, stages
from hydrocli.artefacts import tables
from hydrocli.daq.serial_target import SerialTarget
from hydrocli.daq.target import SimulatorTarget
from hydrocli.errors import InputError
from hydrocli.manifest import Bench, ExecutorSettings, Manifest, StageConfig
from hydrocli.outputs import ImportedFile, RecordingSink, StageContext, Target, null_progress
from hydrocli.plant.nonlinear import NonlinearPlant
from hydrocli.stages import physics
from hydrocli.stages.base import Stage
from hydrocli.stages.physics import plant_params

__all__ = [
    "RunOptions",
    "bench_target",
    "imported_files",
    "operating_point",
    "recorder",
    "stage_context",
]


@dataclass(frozen=True)
class RunOptions:
    """Command-line choices that are not part of any stage's parameters.

    Attributes
    ----------
    executor : ExecutorSettings, optional
        Where batches run (default: serial; the CLI merges the manifest's ``executor:``
        section with ``--executor`` / ``--scheduler``).
    target : str, optional
        ``simulator`` or ``serial`` for the bench stage (default: the manifest's).
    port : str, optional
        Serial device, pty path or ``socket://HOST:PORT`` (default: the manifest's).
    baud : int, optional
        Serial baud rate (default: the manifest's).
    """

    executor: ExecutorSettings | None = None
    target: str | None = None
    port: str | None = None
    baud: int | None = None


def imported_files(params: StageConfig, folder: Path) -> dict[str, ImportedFile]:
    """Read the outside files a stage's parameters name (``params.external_files()``): the
    manifest's path string -> :class:`~hydrocli.outputs.ImportedFile` (InputError naming a file
    that is missing or cannot be parsed).

    Parameters
    ----------
    params : StageConfig
        The stage's parameters.
    folder : Path
        Where relative paths start (the manifest's folder).
    """
    out: dict[str, ImportedFile] = {}
    for rel in params.external_files():
        path = Path(rel)
        if not path.is_absolute():
            path = Path(folder) / path
        columns = tables.read_signals(path)
        out[rel] = ImportedFile(path, columns, artefacts.digest(path))
    return out


def bench_target(
    params: Any,
    bench: Bench,
    inputs: dict[str, Any],
    rng: np.random.Generator,
    options: RunOptions | None = None,
) -> Target:
    """The bench target the bench stage's parameters and the command line name, built but not
    opened (InputError for a serial target without a port).

    Parameters
    ----------
    params : hydrocli.stages.bench.Params
        The bench stage's parameters (``target``, ``port``, ``baud``, simulator noise).
    bench : Bench
        The manifest's bench section (the simulated plant; default sensor noise).
    inputs : dict
        The stage's input artefacts (a cylinder left to sizing comes from sizing's).
    rng : numpy.random.Generator
        The simulator's sensor-noise source.
    options : RunOptions, optional
        ``--target`` / ``--port`` / ``--baud``.
    """
    opts = options or RunOptions()
    kind = opts.target or params.target
    if kind == "simulator":
        noise = bench.sensor.noise if params.force_noise is None else params.force_noise
        plant = NonlinearPlant(plant_params(bench, inputs))
        return SimulatorTarget(plant, rng, noise, params.pressure_noise, realtime=params.realtime)

    port = opts.port or params.port
    if not port:
        raise InputError("bench: target 'serial' needs a port (--port or stages.bench.port)")
    return SerialTarget(port, int(opts.baud or params.baud))


def recorder(path: Path) -> Callable[..., RecordingSink]:
    """``factory(attrs) -> Recording`` on ``path`` (opened when the stage calls it).

    Parameters
    ----------
    path : Path
        The recording file, e.g. ``bench.recording.h5`` beside the artefact.
    """

    def factory(attrs: dict[str, Any] | None = None) -> RecordingSink:
        return artefacts.Recording(path, attrs)

    return factory


def stage_context(
    manifest: Manifest,
    stage: str,
    declared: Stage,
    inputs: dict[str, Any],
    options: RunOptions | None = None,
    progress: Callable[[str, int], Any] = null_progress,
) -> StageContext:
    """Everything ``stage`` receives besides its parameters, as the runner hands it over.

    Parameters
    ----------
    manifest : Manifest
    stage : str
    declared : hydrocli.stages.base.Stage
        The stage's declaration: ``records`` (writes a recording while it runs) and
        ``drives_target`` (drives a bench target) say what it needs; the files it imports
        are its parameters' ``external_files()``.
    inputs : dict
        Producer stage -> the artefact it wrote, already read.
    options : RunOptions, optional
    progress : callable, optional
    """
    opts = options or RunOptions()
    cfg = manifest.stages[stage]
    op = operating_point(manifest, stage, inputs)
    bench = manifest.bench if op is None else physics.bench_at(manifest.bench, op)
    controller: Any = manifest.controller  # sizing closes no loop: the section as given
    record: dict[str, Any] = {}
    if declared.closes_loop:  # checked or designed on the bench before the stage simulates
        controller, record = physics.study_controller(manifest.controller, bench, inputs)
        record = {**record, "checks": list(record["checks"])}
        if op is not None:  # above the bench's ratings only where the manifest asks
            what = f"the relief setting of the operating point (from {op.source})"
            record["checks"].append(physics.rating_check(manifest.bench, op.relief_setting, what))
    ctx = StageContext(
        stage=stage,
        bench=bench,
        controller=controller,
        controller_record=dict(record),
        seed=manifest.seed,
        inputs=inputs,
        progress=progress,
        executor=executors.get_executor({"executor": opts.executor}),
        files=imported_files(cfg, manifest.path.parent),
        operating_point=op,
    )
    out_path = manifest.artefact_path(manifest.writes(stage))
    if declared.records:
        rec = artefacts.confine(out_path.with_suffix(".recording.h5"), manifest.output_dir)
        ctx.recorder = recorder(rec)
    if declared.drives_target:
        ctx.target = bench_target(cfg, bench, inputs, ctx.rng("noise"), opts)
    return ctx


def operating_point(manifest: Manifest, stage: str, inputs: dict[str, Any]) -> Any:
    """The study's :class:`~hydrocli.plant.context.OperatingPoint` for ``stage``, or None if it
    runs at none; a relief setting the stage's own parameters give (``supply_pressure``) wins.

    Parameters
    ----------
    manifest : Manifest
    stage : str
    inputs : dict
        The stage's input artefacts (the pressure sweep's, under ``operating_pressure: sweep``).
    """
    if stage not in stages.OPERATING_STAGES:
        return None
    own = getattr(manifest.stages[stage], "supply_pressure", None)
    return physics.operating_point(
        manifest.model.operating_pressure,
        manifest.bench,
        inputs,
        override=own,
        override_key=f"stages.{stage}.supply_pressure",
    )
