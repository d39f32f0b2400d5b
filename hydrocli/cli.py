"""The ``hydrocli`` command line: thin commands over the library.

Each command parses options, calls one library function and prints the result.  Errors from
the library (:class:`~hydrocli.errors.HydroError`) become one line on stderr and the error's
exit code; only this module knows about exit codes.

Exit codes (named in :mod:`hydrocli.errors`, ``EXIT_*``; this module writes no literal one):
0 ok; 1 a stage failed, or ``status --exit-code`` found stale stages; 2 bad manifest, input or
option; 3 bad artefact; 4 output folder locked by another run; 5 bench/DAQ fault or interlock;
6 the operating system refused (read-only or full disk, permissions, a path in the way);
130 interrupted; 141 stdout closed by its reader.
"""

from __future__ import annotations

import functools
import gc
import json
import math
import os
import re
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from hydrocli import __version__, interrupts, stages
from hydrocli.errors import (
    EXIT_BROKEN_PIPE,
    EXIT_ENVIRONMENT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    HydroError,
    InputError,
    Interrupted,
)


class _Lazy:
    """A module imported on first use: ``hydrocli --help`` never loads the manifest schemas
    (pydantic), ``validate`` never the artefact layer (h5py, numpy) or the runner."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        import importlib

        return getattr(importlib.import_module(self._name), attr)


if TYPE_CHECKING:
    from hydrocli import artefacts, manifest, runner, staleness

    _Reporter = runner.Reporter
else:
    artefacts, runner = _Lazy("hydrocli.artefacts"), _Lazy("hydrocli.runner")
    manifest = _Lazy("hydrocli.manifest")
    staleness = _Lazy("hydrocli.staleness")  # status imports no stage
    _Reporter = object  # runner.Reporter's interface (runner.run only calls its methods)

_SETTINGS: dict[str, Any] = {
    "name": "hydrocli",
    "help": "Reproducible experiment pipeline for electro-hydraulic force servo test benches.",
    "no_args_is_help": True,
    "add_completion": False,
    "pretty_exceptions_enable": False,
    "rich_markup_mode": None,  # plain help: --help loads no rich (the CLI starts at once)
    "context_settings": {"help_option_names": ["-h", "--help"]},
}
app = typer.Typer(**_SETTINGS)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _root(
    show_version: Annotated[
        bool,
        typer.Option(
            "--version",
            "-V",
            callback=_print_version,
            is_eager=True,
            help="Print the hydrocli version and exit.",
        ),
    ] = False,
) -> None:
    """Reproducible experiment pipeline for electro-hydraulic force servo test benches."""


ManifestArg = Annotated[
    str | None,
    typer.Argument(help="YAML manifest, or 'paper' / 'quick' (built-in). Default: paper."),
]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")]
Json = Annotated[bool, typer.Option("--json", help="Print a JSON result on stdout.")]
Output = Annotated[
    Path | None, typer.Option("--output", "-o", help="Override the manifest's output folder.")
]
Strict = Annotated[bool, typer.Option("--strict", help="A failed design check is an error.")]
FigureFormat = Annotated[
    list[str] | None,
    typer.Option(
        "--figure-format",
        help="png | svg | pdf: also write each figure in this format into figures/ "
        "(repeatable; the PNG is always written).",
    ),
]
IgnoreCode = Annotated[
    bool,
    typer.Option(
        "--ignore-code",
        help="A changed hydrocli source or numpy/scipy/control/numba/h5py version alone "
        "does not make a stage stale.",
    ),
]
ExecutorOpt = Annotated[
    str | None,
    typer.Option(
        "--executor",
        help="serial | processes | dask: where batch simulations run "
        "(default: the manifest's executor.kind, else serial).",
    ),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler", help="Dask scheduler address, tcp://host:8786 (implies --executor dask)."
    ),
]


_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")


def _printable(text: str) -> str:
    """Control characters (newlines, terminal escapes from a crafted file) shown escaped."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


def _echo(text: str) -> None:
    typer.echo(_printable(text))


def _err(msg: str) -> None:
    typer.echo(f"hydrocli: error: {_printable(msg)}", err=True)


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Map library errors to one line on stderr and the error's exit code."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except HydroError as exc:
            _err(exc.message)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            _err(Interrupted("interrupted").message)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except (typer.Exit, typer.Abort):
            raise
        except BrokenPipeError:  # the reader went away (``show | head``): quiet, like Unix tools
            _silence_stdout()
            raise typer.Exit(EXIT_BROKEN_PIPE) from None
        except OSError as exc:
            _err(artefacts.io_message(exc, getattr(exc, "filename", None) or "?", "failed"))
            raise typer.Exit(EXIT_ENVIRONMENT) from None
        except Exception as exc:
            if interrupts.requested():  # a signal broke something mid-way (e.g. an import):
                _err(Interrupted("interrupted").message)  # the interrupt, not a bug
                raise typer.Exit(EXIT_INTERRUPTED) from None
            if os.environ.get("HYDROCLI_DEBUG"):
                raise
            _err(f"internal error: {type(exc).__name__}: {exc} (set HYDROCLI_DEBUG=1 for details)")
            raise typer.Exit(EXIT_FAILED) from None

    return wrapper


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _formats(given: list[str] | None) -> tuple[str, ...]:
    """``--figure-format`` values, checked (one-line error, exit 2)."""
    out = tuple(f.lower() for f in given or [])
    bad = [f for f in out if f not in runner.FIGURE_FORMATS]
    if bad:
        raise InputError(
            f"--figure-format {bad[0]!r}: expected one of {', '.join(runner.FIGURE_FORMATS)}"
        )
    return out


def _load(arg: str | None, output: Path | None = None) -> manifest.Manifest:
    from hydrocli.stages import params  # start-up boundary: the manifest keys, not for --help

    m = manifest.load(arg, stages=params)
    return m.with_output(output.resolve()) if output else m


def _strict_json(obj: Any) -> Any:
    """NaN/inf (e.g. 'not settled') become null so that --json output is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _strict_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_strict_json(v) for v in obj]
    return obj


def _dump(obj: Any) -> None:
    text = json.dumps(_strict_json(obj), indent=2, sort_keys=True, default=str, allow_nan=False)
    typer.echo(text)


class ConsoleReporter(_Reporter):
    """Prints why each stage runs, and progress bars when stderr is a terminal."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.bars = not quiet and sys.stderr.isatty()

    def stage_start(self, stage: str, reason: str) -> None:
        if not self.quiet:
            typer.echo(f"> {stages.cli_name(stage)}: running ({reason})", err=True)

    def stage_done(self, run: runner.StageRun) -> None:
        if self.quiet:
            return
        name = stages.cli_name(run.stage)
        if run.action == "skipped":
            typer.echo(f"  {name}: up to date", err=True)
        else:
            typer.echo(f"  {name}: done in {run.seconds:.2f} s -> {run.artefact}", err=True)

    @contextmanager
    def progress(self, description: str, total: int) -> Iterator[Any]:
        if not self.bars:
            with runner.null_progress(description, total) as task:
                yield task
            return
        from rich.progress import Progress

        with Progress(transient=True, console=_stderr_console()) as bar:
            task_id = bar.add_task(description, total=total)

            class _Task:
                def advance(self, n: int = 1) -> None:
                    bar.advance(task_id, n)

            yield _Task()


@functools.lru_cache(maxsize=1)
def _stderr_console() -> Any:
    from rich.console import Console

    return Console(stderr=True)


def _runs_json(m: manifest.Manifest, runs: list[runner.StageRun], **extra: Any) -> dict:
    return {
        "experiment": m.experiment,
        "output": str(m.output_dir),
        "stages": [r.as_dict() for r in runs],
        **extra,
    }


def _execute(
    m: manifest.Manifest,
    *,
    quiet: bool,
    as_json: bool,
    executor: str | None = None,
    scheduler: str | None = None,
    **kw: Any,
) -> list[runner.StageRun]:
    from hydrocli.executors import merge
    from hydrocli.sources import RunOptions

    # the CLI's --executor/--scheduler override the manifest's executor: section
    bench = kw.pop("bench", {})
    kw["options"] = RunOptions(merge(m.model.executor, executor, scheduler), **bench)
    runs = runner.run(m, reporter=ConsoleReporter(quiet or as_json), **kw)
    if as_json:
        _dump(_runs_json(m, runs))
    elif kw.get("dry_run") and not quiet:
        for r in runs:
            typer.echo(f"{stages.cli_name(r.stage):16} {r.action:10} {r.reason}")
    return runs


@app.command("run-all")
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
    m = _load(manifest_path, output)
    forced: bool | set[str] = force or {f.replace("-", "_") for f in force_stage or []}
    runs = _execute(
        m,
        quiet=quiet or as_json,
        as_json=False,
        force=forced,
        dry_run=dry_run,
        start=start and start.replace("-", "_"),
        until=until and until.replace("-", "_"),
        inputs_from=inputs_from,
        strict=strict,
        ignore_code=ignore_code,
        figure_formats=_formats(figure_format),
        executor=executor,
        scheduler=scheduler,
    )
    built = None if dry_run else _build_report(m, strict=False)
    if as_json:
        _dump(_runs_json(m, runs, report=str(built.html) if built else None))
    elif not (quiet or dry_run):
        typer.echo(f"results in {m.output_dir}")
        if built is not None:
            typer.echo(f"report: {built.html}")


@app.command()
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
    m = _load(manifest_path, output)
    rows = staleness.status(m, ignore_code=ignore_code)
    if as_json:
        _dump({"experiment": m.experiment, "stages": [r.as_dict() for r in rows]})
    elif not quiet:
        for r in rows:
            typer.echo(f"{stages.cli_name(r.stage):16} {r.state:11} {r.reason}")
    if exit_code and any(r.state != staleness.UP_TO_DATE for r in rows):
        raise typer.Exit(EXIT_FAILED)


@app.command()
@handle_errors
def validate(
    manifest_path: ManifestArg = None, quiet: Quiet = False, as_json: Json = False
) -> None:
    """Check a manifest without running anything."""
    m = _load(manifest_path)
    names = [stages.cli_name(s) for s in m.stages]
    info = {
        "manifest": str(m.path),
        "experiment": m.experiment,
        "valid": True,
        "stages": names,
        "output": str(m.output_dir),
    }
    if as_json:
        _dump(info)
    elif not quiet:
        typer.echo(f"{m.path}: valid; stages: {', '.join(names)}")


@app.command()
@handle_errors
def schema(quiet: Quiet = False, as_json: Json = False) -> None:
    """Print the manifest's JSON Schema (for editors); it is JSON with or without --json."""
    if not quiet:
        from hydrocli.stages import params  # start-up boundary: the manifest keys

        _dump(manifest.json_schema(stages=params))


@app.command()
@handle_errors
def show(
    artefact: Annotated[Path, typer.Argument(help="An artefact (.h5) written by a stage.")],
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """Print what an artefact holds: provenance, results and datasets."""
    art = artefacts.read(artefact)  # with --quiet: only the check that it is a valid artefact
    if quiet and not as_json:
        return
    if as_json:
        _dump(
            {
                "stage": art.stage,
                "provenance": art.provenance,
                "results": art.results,
                "datasets": {
                    k: {"shape": list(getattr(v, "shape", ())), "units": art.units[k]}
                    for k, v in art.data.items()
                },
            }
        )
        return
    _echo(
        f"{artefact}: stage {art.stage}, hydrocli {art.provenance['hydrocli_version']}, "
        f"seed {art.provenance['seed']}, params {art.provenance['params_hash']}"
    )
    for name, digest in art.provenance["inputs"].items():
        _echo(f"  input {name}: {digest}")
    _echo("datasets:")
    for name in sorted(art.data):
        shape = getattr(art.data[name], "shape", ())
        _echo(f"  {name:40} {str(shape):14} {art.units[name]:8} {art.descriptions[name]}")
    _echo("results:")
    for key, value in art.results.items():
        text = json.dumps(value, default=str)
        _echo(f"  {key}: {text[:100]}{'...' if len(text) > 100 else ''}")


@app.command()
@handle_errors
def unlock(
    manifest_path: ManifestArg = None,
    output: Output = None,
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Also clear another host's owner record of a lock nobody holds."
        ),
    ] = False,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """Clean the output folder's lock left by a run that is gone (a held lock is never broken)."""
    m = _load(manifest_path, output)
    message = artefacts.clear_lock(m.output_dir, force=force)
    if as_json:
        _dump({"output": str(m.output_dir), "message": message})
    elif not quiet:
        _echo(message)


@app.command()
@handle_errors
def version(quiet: Quiet = False, as_json: Json = False) -> None:
    """Print the hydrocli version (also: hydrocli --version)."""
    if as_json:
        _dump({"version": __version__})
    elif not quiet:
        typer.echo(__version__)


@app.command()
@handle_errors
def compare(
    a: Annotated[Path, typer.Argument(help="Reference: output folder (a baseline) or artefact.")],
    b: Annotated[Path, typer.Argument(help="Candidate: output folder or artefact.")],
    rtol: Annotated[
        float | None, typer.Option("--rtol", help="Relative tolerance (default 1e-9).")
    ] = None,
    atol: Annotated[
        float | None, typer.Option("--atol", help="Absolute tolerance (default 0).")
    ] = None,
    tolerances: Annotated[
        Path | None,
        typer.Option(
            "--tolerances", "-t", help="YAML/JSON tolerance file (default, keys, ignore)."
        ),
    ] = None,
    ignore: Annotated[
        list[str] | None,
        typer.Option("--ignore", help="Skip keys matching this glob, e.g. 'sizing.paper.*'."),
    ] = None,
    datasets: Annotated[
        bool, typer.Option("--datasets", help="Also compare the arrays (keys '<stage>:<dataset>').")
    ] = False,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """Compare the results of two output folders or artefacts; exit 1 outside tolerance."""
    from hydrocli import compare as cmp

    result = cmp.compare(a, b, cmp.load_tolerances(tolerances, rtol, atol, ignore), datasets)
    if as_json:
        _dump(result.as_dict())
    elif not quiet:
        typer.echo(cmp.format_table(result))
    if not result.ok:
        raise typer.Exit(EXIT_FAILED)


@app.command()
@handle_errors
def runs(
    folders: Annotated[
        list[Path], typer.Argument(help="Output folders, one row each (e.g. results/nightly/*).")
    ],
    key: Annotated[
        list[str] | None,
        typer.Option(
            "--key",
            "-k",
            help="Result key or glob, e.g. 'tune.metrics.*.pid.step.settling_time_2' "
            "(repeatable; default: a few key results of every stage).",
        ),
    ] = None,
    as_csv: Annotated[bool, typer.Option("--csv", help="Print CSV instead of a table.")] = False,
    trend: Annotated[
        Path | None,
        typer.Option("--trend", help="Also draw the numeric keys over the runs into this PNG."),
    ] = None,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """Key results across output folders: rows = runs, columns = result keys."""
    from hydrocli import runs as across

    table = across.collect(list(folders), key)
    if trend is not None:
        artefacts.save_figure(across.trend_figure(table), trend.with_suffix(".png"))
    if as_json:
        _dump(table.as_dict())
    elif as_csv:
        typer.echo(table.to_csv(), nl=False)
    elif not quiet:
        for line in table.to_text().splitlines():
            _echo(line)


@app.command()
@handle_errors
def dag(
    manifest_path: ManifestArg = None,
    fmt: Annotated[
        str, typer.Option("--format", "-f", help="text | dot | mermaid | json")
    ] = "text",
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """Print the stage graph (stages, and the artefacts on their edges); --json = --format json."""
    from hydrocli import dag as graph

    text = graph.render(graph.build(_load(manifest_path)), "json" if as_json else fmt)
    if as_json or not quiet:
        typer.echo(text)


@app.command()
@handle_errors
def export(
    artefact: Annotated[Path, typer.Argument(help="An artefact (.h5) written by a stage.")],
    fmt: Annotated[str, typer.Option("--format", "-f", help="csv (a folder) | mat")] = "csv",
    output: Annotated[
        Path | None,
        typer.Option(
            "--output", "-o", help="Folder (csv) or file (mat); default beside the artefact."
        ),
    ] = None,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """Export an artefact as CSV files (with units) or a MATLAB .mat file."""
    from hydrocli import export as exporter

    result = exporter.export(artefact, fmt, output)
    if as_json:
        _dump(result.as_dict())
    elif not quiet:
        typer.echo(f"{artefact} -> {result.output} ({len(result.files)} file(s))")


def _build_report(
    m: manifest.Manifest, *, strict: bool = True, force: bool = False, to: Path | None = None
) -> Any:
    """Build the report; after ``run-all`` (``strict=False``) a failure only warns, since the
    stages' artefacts are already written."""
    from hydrocli import report

    if strict:
        return report.build(m, force=force, to=to)
    try:
        return report.build(m)
    except Exception as exc:  # noqa: BLE001 - the run itself succeeded
        _err(f"report not written: {getattr(exc, 'message', None) or exc}")
        return None


@app.command()
@handle_errors
def report(
    manifest_path: ManifestArg = None,
    output: Output = None,
    quiet: Quiet = False,
    as_json: Json = False,
    force: Annotated[
        bool, typer.Option("--force", help="Rewrite it even when nothing it shows changed.")
    ] = False,
    to: Annotated[
        Path | None,
        typer.Option(
            "--to",
            help="Write the report into this folder instead (created; the output folder is "
            "only read, no lock: e.g. a read-only archive).",
        ),
    ] = None,
) -> None:
    """Write report.html (self-contained) and report.md into the output folder (or --to)."""
    built = _build_report(_load(manifest_path, output), force=force, to=to)
    if as_json:
        _dump(built.as_dict())
    elif not quiet:
        typer.echo(f"report: {built.html}")
        typer.echo(f"summary: {built.markdown}")


@app.command()
@handle_errors
def docs(
    check: Annotated[
        bool,
        typer.Option("--check", help="Only compare; exit 1 if a generated doc is out of date."),
    ] = False,
    folder: Annotated[Path, typer.Option("--dir", help="Docs folder.")] = Path("docs"),
    no_artefacts: Annotated[
        bool, typer.Option("--no-artefacts", help="Only the manifest reference (no quick run).")
    ] = False,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """Generate docs/manifest.md (from the schema) and docs/artefacts.md (from a quick run)."""
    from hydrocli import docgen as gen

    rows = gen.generate(folder, check=check, artefact_docs=not no_artefacts)
    states = {
        str(r.path): ("out of date" if check else "written") if r.changed else "up to date"
        for r in rows
    }
    if as_json:
        _dump({"docs": [{"path": p, "state": st} for p, st in states.items()]})
    elif not quiet:
        for path, state in states.items():
            typer.echo(f"{path}: {state}")
    if check and any(r.changed for r in rows):
        _err("generated docs are out of date; run 'hydrocli docs'")
        raise typer.Exit(EXIT_FAILED)


def _stage_command(name: str) -> Callable[..., None]:
    def command(
        manifest_path: ManifestArg = None,
        force: Annotated[bool, typer.Option("--force", help="Run even if up to date.")] = False,
        output: Output = None,
        quiet: Quiet = False,
        as_json: Json = False,
        strict: Strict = False,
        ignore_code: IgnoreCode = False,
        figure_format: FigureFormat = None,
        executor: ExecutorOpt = None,
        scheduler: SchedulerOpt = None,
    ) -> None:
        m = _load(manifest_path, output)
        _execute(
            m,
            quiet=quiet,
            as_json=as_json,
            only=name,
            force=force,
            strict=strict,
            ignore_code=ignore_code,
            figure_formats=_formats(figure_format),
            executor=executor,
            scheduler=scheduler,
        )

    command.__doc__ = stages.summary(name)
    return handle_errors(command)


@handle_errors
def orthogonal_command(
    manifest_path: ManifestArg = None,
    from_table: Annotated[
        Path | None,
        typer.Option(
            "--from-table", help="Only analyse this CSV of levels/values and measured responses."
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Run even if up to date.")] = False,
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
    from hydrocli.stages.orthogonal import stage as orthogonal

    m = _load(manifest_path, output)
    if from_table is None:
        _execute(
            m,
            quiet=quiet,
            as_json=as_json,
            only="orthogonal",
            force=force,
            strict=strict,
            ignore_code=ignore_code,
            figure_formats=_formats(figure_format),
            executor=executor,
            scheduler=scheduler,
        )
        return
    params = m.stages.get("orthogonal")
    if not isinstance(params, orthogonal.Params):  # no orthogonal stage in the manifest
        params = orthogonal.Params()
    out = orthogonal.analyse_table(artefacts.read_table(from_table), params)
    if as_json:
        _dump(out.results)
    elif not quiet:
        typer.echo(orthogonal.format_table(out.results))


@handle_errors
def bench_command(
    manifest_path: ManifestArg = None,
    target: Annotated[
        str | None, typer.Option("--target", help="simulator | serial (default: the manifest's).")
    ] = None,
    port: Annotated[
        str | None, typer.Option("--port", help="Serial device, pty path or socket://HOST:PORT.")
    ] = None,
    baud: Annotated[int | None, typer.Option("--baud", help="Serial baud rate.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Run even if up to date.")] = False,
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
    m = _load(manifest_path, output)
    _execute(
        m,
        quiet=quiet,
        as_json=as_json,
        only="bench",
        force=force or hardware,
        strict=strict,
        ignore_code=ignore_code,
        figure_formats=_formats(figure_format),
        bench=opts,
    )


# stage commands in pipeline order; orthogonal and bench have extra options (above)
_SPECIAL = {"orthogonal": orthogonal_command, "bench": bench_command}
for _name in stages.NAMES:
    app.command(stages.cli_name(_name), rich_help_panel="Stages")(
        _SPECIAL.get(_name) or _stage_command(_name)
    )


@app.command("daq-emulator")
@handle_errors
def daq_emulator(
    manifest_path: ManifestArg = None,
    pty: Annotated[bool, typer.Option("--pty", help="Serve on a new pty; print its path.")] = False,
    tcp: Annotated[
        str | None,
        typer.Option(
            "--tcp", help="Serve on HOST:PORT (e.g. 127.0.0.1:5555); print the socket:// URL."
        ),
    ] = None,
    fault: Annotated[
        list[str] | None,
        typer.Option(
            "--fault",
            help="Inject a fault: KIND@SECONDS[:VALUE] (repeatable); kinds in "
            "docs/daq-protocol.md section 9, e.g. drop, crc, stall, disconnect, loss, nan.",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Sensor-noise seed.")] = 0,
    noise: Annotated[
        float | None,
        typer.Option("--noise", help="Force-sensor noise std [N] (default: bench.sensor.noise)."),
    ] = None,
    listen_all: Annotated[
        bool,
        typer.Option(
            "--listen-all", help="Allow --tcp on every interface (0.0.0.0, ::): anyone can connect."
        ),
    ] = False,
    protocol: Annotated[
        int, typer.Option("--protocol", help="Highest protocol version to speak (1 or 2).")
    ] = 2,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """A DAQ device speaking the hydrocli protocol, backed by the nonlinear plant in real time."""
    from hydrocli.daq.emulator_link import run_emulator
    from hydrocli.stages.physics import plant_params

    m = _load(manifest_path)
    run_emulator(
        plant_params(m.bench),
        pty=pty,
        tcp=tcp,
        faults=fault or [],
        seed=seed,
        force_noise=m.bench.sensor.noise if noise is None else noise,
        announce=lambda line: _announce(line, quiet=quiet, as_json=as_json),
        listen_all=listen_all,
        max_version=protocol,
    )


firmware = _Lazy("hydrocli.firmware")


@app.command("firmware-export")
@handle_errors
def firmware_export(
    manifest_path: ManifestArg = None,
    to: Annotated[Path, typer.Option("--to", help="Folder to write the sources into.")] = Path(
        "firmware"
    ),
    board: Annotated[
        str, typer.Option("--board", help="host (Linux, plant in the loop) or stm32f4.")
    ] = "host",
    tune: Annotated[
        Path | None, typer.Option("--tune", help="A tune.h5 whose controllers go in the header.")
    ] = None,
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """The reference DAQ firmware's C sources with a config header for this manifest."""
    written = firmware.export_manifest(_load(manifest_path), to, board=board, tune=tune)
    if as_json:
        print(json.dumps({"to": str(to), "board": board, "files": [str(p) for p in written]}))
    elif not quiet:
        print(f"{len(written)} files written to {to} (build: make -C {to} {board})")


def _announce(address: str, *, quiet: bool, as_json: bool) -> None:
    """The emulator's address (pty path or socket:// URL), as text or one JSON line."""
    if as_json:
        print(json.dumps({"port": address}), flush=True)
    elif not quiet:
        print(address, flush=True)


# --help is click's plain formatter (rich would add ~0.1 s to every start): each command's
# line there is its docstring's first paragraph in full, not cut after 45 characters
for _info in app.registered_commands:
    if _info.short_help is None and _info.callback is not None and _info.callback.__doc__:
        _info.short_help = " ".join(_info.callback.__doc__.strip().split("\n\n")[0].split())


def _rewrite_force(argv: list[str]) -> list[str]:
    """``run-all --force STAGE`` / ``--force=STAGE`` -> ``--force-stage STAGE``.

    ``--force`` alone (or followed by a manifest path or another option) forces every stage.
    """
    names = {stages.cli_name(n) for n in stages.NAMES} | set(stages.NAMES)
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a.startswith("--force="):
            out += [f"--force-stage={s}" for s in a.split("=", 1)[1].split(",") if s]
        elif a == "--force" and i + 1 < len(argv) and argv[i + 1] in names:
            out += ["--force-stage", argv[i + 1]]
            i += 1
        else:
            out.append(a)
        i += 1
    return out


def _command_name(info: Any) -> str | None:
    if info.name:
        return str(info.name)
    return typer.main.get_command_name(info.callback.__name__) if info.callback else None


def _app_for(args: list[str]) -> typer.Typer:
    """The app, with only the command that ``args`` start with when they name one.

    Typer builds every command's click parameters before it parses anything (~1 ms each, 21
    commands); one command's usage, options and errors do not depend on the others.  Without
    a command name (``--help``, ``--version``, a mistyped name) it is the whole app.
    """
    chosen = [c for c in app.registered_commands if args and _command_name(c) == args[0]]
    if len(chosen) != 1:
        return app
    one = typer.Typer(**_SETTINGS)
    one.registered_callback = app.registered_callback  # a group still: 'hydrocli NAME ...'
    one.registered_commands = chosen
    return one


def main() -> None:
    """The ``hydrocli`` command: exit 130 whenever a SIGINT/SIGTERM arrived, even one whose
    KeyboardInterrupt a finaliser swallowed; leave without interpreter shutdown then.

    The command done, what is still alive is frozen out of the garbage collector (atexit
    handlers and finalisers still run): the interpreter's shutdown collections would
    otherwise scan the ~40,000 objects of the schemas and libraries again, ~0.1 s of a
    ``validate``.
    """
    interrupts.install()
    args = sys.argv[1:]
    if args and args[0] == "run-all":
        args = _rewrite_force(args)
    try:
        _app_for(args)(args, prog_name="hydrocli")
    except SystemExit as exc:
        if exc.code == Interrupted.exit_code or interrupts.requested():
            interrupts.exit_now(None if exc.code == Interrupted.exit_code else "interrupted")
        interrupts.finished()
        try:
            sys.stdout.flush()  # here, not at interpreter exit, so that a closed pipe is quiet
        except BrokenPipeError:
            _silence_stdout()
            raise SystemExit(EXIT_BROKEN_PIPE) from None
        gc.freeze()
        raise
    except KeyboardInterrupt:
        interrupts.exit_now()
