"""Running the study: ``run-all``, ``status``, ``validate`` and one command per stage."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from hydrocli import stages
from hydrocli.cli.common import (
    ExecutorOpt,
    FigureFormat,
    IgnoreCode,
    Json,
    Manifest,
    ManifestArg,
    Output,
    Quiet,
    SchedulerOpt,
    StageForce,
    Strict,
    build_report,
    did_you_mean,
    dump,
    handle_errors,
    load,
    runs_json,
    stage_option,
)
from hydrocli.errors import EXIT_FAILED, InputError, ManifestError


def execute(
    m: Manifest,
    *,
    quiet: bool,
    as_json: bool,
    executor: str | None = None,
    scheduler: str | None = None,
    figure_formats: list[str] | None = None,
    bench: dict[str, Any] | None = None,
    **kw: Any,
) -> list[Any]:
    """Run stages (``runner.run``) with the console's progress and the command line's
    executor, figure formats and bench options."""
    # start-up boundary: running stages loads the runner and, through it, the numerics
    from hydrocli import executors, runner
    from hydrocli.console import ConsoleReporter
    from hydrocli.sources import RunOptions

    formats = tuple(f.lower() for f in figure_formats or [])
    bad = [f for f in formats if f not in runner.FIGURE_FORMATS]
    if bad:
        raise InputError(
            f"--figure-format {bad[0]!r}: expected one of {', '.join(runner.FIGURE_FORMATS)}"
        )
    # the CLI's --executor/--scheduler override the manifest's executor: section
    settings = executors.merge(m.model.executor, executor, scheduler)
    if settings.kind == "dask" and settings.scheduler and not kw.get("dry_run"):
        executors.connect(settings.scheduler, settings.timeout)  # before any stage runs
    runs = runner.run(
        m,
        reporter=ConsoleReporter(quiet or as_json),
        options=RunOptions(settings, **(bench or {})),
        figure_formats=formats,
        **kw,
    )
    if as_json:
        dump(runs_json(m, runs))
    elif kw.get("dry_run") and not quiet:
        for r in runs:
            typer.echo(f"{stages.cli_name(r.stage):16} {r.action:10} {r.reason}")
    return runs


@handle_errors
def run_all(
    manifest_path: ManifestArg = None,
    force: Annotated[
        bool, typer.Option("--force", help="Rerun all stages; '--force STAGE' reruns one.")
    ] = False,
    force_stage: Annotated[
        list[str] | None, typer.Option("--force-stage", hidden=True, help="Rerun this stage.")
    ] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Say what would run.")] = False,
    start: Annotated[str | None, typer.Option("--from", help="First stage to run.")] = None,
    until: Annotated[str | None, typer.Option("--until", help="Last stage to run.")] = None,
    inputs_from: Annotated[
        Path | None,
        typer.Option(
            "--inputs-from",
            help="Copy the artefacts the chosen stages need but do not make (with --from) "
            "from this output folder.",
        ),
    ] = None,
    output: Output = None,
    quiet: Quiet = False,
    as_json: Json = False,
    strict: Strict = False,
    ignore_code: IgnoreCode = False,
    figure_format: FigureFormat = None,
    executor: ExecutorOpt = None,
    scheduler: SchedulerOpt = None,
) -> None:
    """Run every stage of the manifest in order, skipping those already up to date."""
    m = load(manifest_path, output)
    forced: bool | set[str] = force or {
        str(stage_option(m, "--force", f)) for f in force_stage or []
    }
    runs = execute(
        m,
        quiet=quiet or as_json,
        as_json=False,
        force=forced,
        dry_run=dry_run,
        start=stage_option(m, "--from", start),
        until=stage_option(m, "--until", until),
        inputs_from=inputs_from,
        strict=strict,
        ignore_code=ignore_code,
        figure_formats=figure_format,
        executor=executor,
        scheduler=scheduler,
    )
    built = None if dry_run else build_report(m, strict=False)
    if as_json:
        dump(runs_json(m, runs, report=str(built.html) if built else None))
    elif not (quiet or dry_run):
        typer.echo(f"results in {m.output_dir}")
        if built is not None:
            typer.echo(f"report: {built.html}")


@handle_errors
def status(
    manifest_path: ManifestArg = None,
    exit_code: Annotated[
        bool, typer.Option("--exit-code", help="Exit 1 when any stage is not up to date.")
    ] = False,
    output: Output = None,
    quiet: Quiet = False,
    as_json: Json = False,
    ignore_code: IgnoreCode = False,
) -> None:
    """Show which stages are up to date, stale or missing, and why."""
    # start-up boundary: the up-to-date check reads the artefacts (h5py)
    from hydrocli import staleness

    m = load(manifest_path, output)
    rows = staleness.status(m, ignore_code=ignore_code)
    if as_json:
        dump({"experiment": m.experiment, "stages": [r.as_dict() for r in rows]})
    elif not quiet:
        for r in rows:
            typer.echo(f"{stages.cli_name(r.stage):16} {r.state:11} {r.reason}")
    if exit_code and any(r.state != staleness.UP_TO_DATE for r in rows):
        raise typer.Exit(EXIT_FAILED)


@handle_errors
def validate(
    manifest_path: ManifestArg = None, quiet: Quiet = False, as_json: Json = False
) -> None:
    """Check a manifest without running anything (and that the recordings it imports hold
    the columns it names)."""
    m = load(manifest_path)
    _check_recordings(m)
    names = [stages.cli_name(s) for s in m.stages]
    info = {
        "manifest": str(m.path),
        "experiment": m.experiment,
        "valid": True,
        "stages": names,
        "output": str(m.output_dir),
    }
    if as_json:
        dump(info)
    elif not quiet:
        typer.echo(f"{m.path}: valid; stages: {', '.join(names)}")


def _check_recordings(m: Manifest) -> None:
    """A recording datagen imports exists, and holds every column the manifest names."""
    spec = getattr(m.stages.get("datagen"), "import_", None)
    if spec is None:
        return
    # start-up boundary: reading a recording needs pandas (CSV) or h5py
    from hydrocli.artefacts import tables

    path = Path(spec.file) if Path(spec.file).is_absolute() else m.path.parent / spec.file
    key = "stages.datagen.import"
    if not path.is_file():
        raise ManifestError(
            m.path,
            f"{key}.file",
            f"{spec.file!r}: no such file (looked for {path}; a relative path starts at the "
            "manifest's folder)",
        )
    found = sorted(tables.read_signals(path))
    named = {"time": spec.time, "input": spec.input, "force": spec.force}
    if spec.command is not None:
        named["command"] = spec.command
    for field, column in named.items():
        if column not in found:
            raise ManifestError(
                m.path,
                f"{key}.{field}",
                f"{path.name} has no column {column!r}{did_you_mean(column, found)} "
                f"(columns: {', '.join(found) or 'none'})",
            )


def stage_command(name: str) -> Callable[..., None]:
    """The command that runs stage ``name`` alone (orthogonal and bench have their own)."""
    special: dict[str, Callable[..., None]] = {"orthogonal": orthogonal, "bench": bench}
    if name in special:
        return special[name]

    def command(
        manifest_path: ManifestArg = None,
        force: StageForce = False,
        output: Output = None,
        quiet: Quiet = False,
        as_json: Json = False,
        strict: Strict = False,
        ignore_code: IgnoreCode = False,
        figure_format: FigureFormat = None,
        executor: ExecutorOpt = None,
        scheduler: SchedulerOpt = None,
    ) -> None:
        m = load(manifest_path, output)
        execute(
            m,
            quiet=quiet,
            as_json=as_json,
            only=name,
            force=force,
            strict=strict,
            ignore_code=ignore_code,
            figure_formats=figure_format,
            executor=executor,
            scheduler=scheduler,
        )

    command.__doc__ = stages.summary(name)
    return handle_errors(command)


@handle_errors
def orthogonal(
    manifest_path: ManifestArg = None,
    from_table: Annotated[
        Path | None,
        typer.Option(
            "--from-table", help="Only analyse this CSV of levels/values and measured responses."
        ),
    ] = None,
    force: StageForce = False,
    output: Output = None,
    quiet: Quiet = False,
    as_json: Json = False,
    strict: Strict = False,
    ignore_code: IgnoreCode = False,
    figure_format: FigureFormat = None,
    executor: ExecutorOpt = None,
    scheduler: SchedulerOpt = None,
) -> None:
    """Orthogonal test: rank the model parameters by their effect on the step response."""
    # start-up boundary: the orthogonal analysis (numpy, scipy) and the CSV reader (pandas)
    from hydrocli.artefacts import tables
    from hydrocli.stages.orthogonal import stage as orthogonal_stage

    m = load(manifest_path, output)
    if from_table is None:
        execute(
            m,
            quiet=quiet,
            as_json=as_json,
            only="orthogonal",
            force=force,
            strict=strict,
            ignore_code=ignore_code,
            figure_formats=figure_format,
            executor=executor,
            scheduler=scheduler,
        )
        return
    params = m.stages.get("orthogonal")
    if not isinstance(params, orthogonal_stage.Params):  # no orthogonal stage in the manifest
        params = orthogonal_stage.Params()
    out = orthogonal_stage.analyse_table(tables.read_table(from_table), params)
    if as_json:
        dump(out.results)
    elif not quiet:
        typer.echo(orthogonal_stage.format_table(out.results))


@handle_errors
def bench(
    manifest_path: ManifestArg = None,
    target: Annotated[
        str | None, typer.Option("--target", help="simulator | serial (default: the manifest's).")
    ] = None,
    port: Annotated[
        str | None, typer.Option("--port", help="Serial device, pty path or socket://HOST:PORT.")
    ] = None,
    baud: Annotated[int | None, typer.Option("--baud", help="Serial baud rate.")] = None,
    force: StageForce = False,
    output: Output = None,
    quiet: Quiet = False,
    as_json: Json = False,
    strict: Strict = False,
    ignore_code: IgnoreCode = False,
    figure_format: FigureFormat = None,
) -> None:
    """Bench validation: the tuned controllers in closed loop on the simulator or a DAQ."""
    if target not in (None, "simulator", "serial"):
        raise InputError(f"--target {target!r}: expected 'simulator' or 'serial'")
    if port is not None and target == "simulator":
        raise InputError(f"--port {port!r} names a DAQ, but --target is 'simulator'; drop one")
    if port is not None:
        target = "serial"  # a given port means the real bench, never a silent simulator run
    opts = {"target": target, "port": port, "baud": baud}
    hardware = (target or "") == "serial" or port is not None  # a real bench always runs
    m = load(manifest_path, output)
    execute(
        m,
        quiet=quiet,
        as_json=as_json,
        only="bench",
        force=force or hardware,
        strict=strict,
        ignore_code=ignore_code,
        figure_formats=figure_format,
        bench=opts,
    )
