"""The ``hydrocli`` command line: thin commands over the library.

Each command parses options, calls one library function and prints the result.  Errors from
the library (:class:`~hydrocli.errors.HydroError`) become one line on stderr (and, under
``--json``, a JSON object on stdout) and the error's exit code; only this module knows about
exit codes.

Exit codes (named in :mod:`hydrocli.errors`, ``EXIT_*``; this module writes no literal one):
0 ok; 1 a stage failed, or ``status --exit-code`` found stale stages; 2 bad manifest, input or
option; 3 bad artefact; 4 output folder locked by another run; 5 bench/DAQ fault or interlock;
6 the operating system refused (read-only or full disk, permissions, a path in the way, stdout
closed or full); 130 interrupted; 141 stdout closed by its reader.

Start-up: this module imports the light layers only (typer, the stages' names and
docstrings), so ``--help`` loads no pydantic; a command that reads a manifest loads the schemas
(each stage's ``params.py``), and ``validate`` stops there: it never loads the simulation or
plotting stack.  A command that needs a heavy layer imports it in its body, marked
``# start-up boundary``: the one kind of function-local import in the package.
"""

from __future__ import annotations

import difflib
import errno
import functools
import json
import math
import os
import re
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Annotated, Any, Protocol, TextIO

import typer
from typer._click import ClickException  # typer's own click: its usage errors

from hydrocli import __version__, interrupts, stages
from hydrocli.errors import (
    EXIT_BROKEN_PIPE,
    EXIT_ENVIRONMENT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    HydroError,
    InputError,
    Interrupted,
    ManifestError,
)

#: :class:`hydrocli.Manifest`: the schemas (pydantic, pint) load when a command reads
#: a manifest, not for ``--help``
Manifest = Any

app = typer.Typer(
    name="hydrocli",
    help="Reproducible experiment pipeline for electro-hydraulic force servo test benches.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain text help, the same on a terminal, in a pipe and in a log
    context_settings={"help_option_names": ["-h", "--help"]},
)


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
Json = Annotated[bool, typer.Option("--json", help="Print a JSON result (or error) on stdout.")]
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


#: The error lines printed so far: an exit 130 without one gets main's "interrupted".
_SAID: set[str] = set()


def _err(msg: str) -> None:
    _SAID.add(msg)
    typer.echo(f"hydrocli: error: {_printable(msg)}", err=True)


def _did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"; did you mean 'tune'?"`` for the closest of ``choices``, or ``""``."""
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


class _OutputFailed(Exception):
    """stdout cannot be written (closed, full, its reader gone): no OSError, so that neither
    typer nor an ``except OSError`` in a command takes it for a file of the command's own."""

    def __init__(self, code: int | None):
        super().__init__(os.strerror(code) if code else "stdout is closed")
        self.errno = code


def _error_json(message: str, code: int, kind: str) -> None:
    """Under ``--json`` an error is a JSON object on stdout too (the line is on stderr)."""
    try:
        _dump({"error": message, "exit_code": code, "kind": kind})
    except _OutputFailed:
        pass  # stdout is gone as well: the line on stderr is all there is


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Map library errors to one line on stderr (a JSON object on stdout under ``--json``)
    and the error's exit code."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        as_json = bool(kwargs.get("as_json"))
        try:
            return fn(*args, **kwargs)
        except HydroError as exc:
            message, code, kind = exc.message, exc.exit_code, type(exc).__name__
        except KeyboardInterrupt:
            message, code, kind = (
                Interrupted("interrupted").message,
                EXIT_INTERRUPTED,
                "Interrupted",
            )
        except (typer.Exit, typer.Abort):
            raise
        except _OutputFailed as exc:
            raise typer.Exit(_output_failed(exc)) from None
        except OSError as exc:
            # start-up boundary: the artefact layer words the OS's refusals
            from hydrocli.artefacts import io_message

            message = io_message(exc, getattr(exc, "filename", None) or "?", "failed")
            code, kind = EXIT_ENVIRONMENT, "EnvironmentFailure"
        except Exception as exc:
            if interrupts.requested():  # a signal broke something mid-way (e.g. an import):
                message, code, kind = "interrupted", EXIT_INTERRUPTED, "Interrupted"
            elif os.environ.get("HYDROCLI_DEBUG"):
                raise
            else:
                message = f"internal error: {type(exc).__name__}: {exc} (set HYDROCLI_DEBUG=1)"
                code, kind = EXIT_FAILED, "InternalError"
        _err(message)
        if as_json:
            _error_json(message, code, kind)
        raise typer.Exit(code)

    return wrapper


def _load(arg: str | None, output: Path | None = None) -> Manifest:
    # start-up boundary: the manifest schemas (pydantic, pint, each stage's params)
    from hydrocli import manifest
    from hydrocli.stages import params

    if arg and not Path(arg).exists() and arg not in manifest.BUILTIN:
        raise InputError(
            f"{arg}: no such manifest file, and no built-in manifest of that name"
            f"{_did_you_mean(arg, sorted(manifest.BUILTIN))} "
            f"(built-in: {', '.join(sorted(manifest.BUILTIN))})"
        )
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


class _Row(Protocol):
    stage: str

    def as_dict(self) -> dict[str, Any]: ...


def _runs_json(m: Manifest, runs: Iterable[_Row], **extra: Any) -> dict:
    return {
        "experiment": m.experiment,
        "output": str(m.output_dir),
        "stages": [r.as_dict() for r in runs],
        **extra,
    }


def _stage_option(m: Manifest, option: str, name: str | None) -> str | None:
    """A ``--from`` / ``--until`` / ``--force`` stage name (either spelling), checked against
    the manifest's stages."""
    if name is None:
        return None
    key = name.replace("-", "_")
    if key not in m.stages:
        names = [stages.cli_name(s) for s in m.stages]
        raise InputError(
            f"{option} {name!r} is not a stage of this manifest"
            f"{_did_you_mean(stages.cli_name(key), names)} (stages: {', '.join(names)})"
        )
    return key


def _execute(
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
    forced: bool | set[str] = force or {
        str(_stage_option(m, "--force", f)) for f in force_stage or []
    }
    runs = _execute(
        m,
        quiet=quiet or as_json,
        as_json=False,
        force=forced,
        dry_run=dry_run,
        start=_stage_option(m, "--from", start),
        until=_stage_option(m, "--until", until),
        inputs_from=inputs_from,
        strict=strict,
        ignore_code=ignore_code,
        figure_formats=figure_format,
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
    # start-up boundary: the up-to-date check reads the artefacts (h5py)
    from hydrocli import staleness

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
    """Check a manifest without running anything (and that the recordings it imports hold
    the columns it names)."""
    m = _load(manifest_path)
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
        _dump(info)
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
                f"{path.name} has no column {column!r}{_did_you_mean(column, found)} "
                f"(columns: {', '.join(found) or 'none'})",
            )


@app.command()
@handle_errors
def schema(quiet: Quiet = False, as_json: Json = False) -> None:
    """Print the manifest's JSON Schema (for editors); it is JSON with or without --json."""
    # start-up boundary: the manifest schemas (pydantic, pint, each stage's params)
    from hydrocli import manifest
    from hydrocli.stages import params

    if not quiet:
        _dump(manifest.json_schema(stages=params))


def _output_folder(path: Path) -> bool:
    """A folder given where an artefact belongs (a folder named ``*.h5`` is a damaged
    artefact: the artefact layer says so)."""
    return path.is_dir() and path.suffix.lower() != ".h5"


def _folder_message(folder: Path) -> str:
    """What to do with a folder given where an artefact belongs (nothing is touched)."""
    found = sorted(p.name for p in folder.glob("*.h5"))
    name = (
        f"one of its artefacts, e.g. 'hydrocli show {folder / found[0]}'"
        if found
        else ("an artefact (.h5) a stage wrote")
    )
    return (
        f"{folder}: a folder, not an artefact; give {name} "
        f"(or 'hydrocli runs {folder}' for the key results of an output folder)"
    )


@app.command()
@handle_errors
def show(
    artefact: Annotated[Path, typer.Argument(help="An artefact (.h5) written by a stage.")],
    quiet: Quiet = False,
    as_json: Json = False,
) -> None:
    """Print what an artefact holds: provenance, results and datasets."""
    # start-up boundary: reading an artefact needs h5py and numpy
    from hydrocli import artefacts

    if _output_folder(artefact):
        raise InputError(_folder_message(artefact))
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
    # start-up boundary: the output folder's lock lives in the artefact layer
    from hydrocli import artefacts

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
    # start-up boundary: comparing reads artefacts (h5py, numpy)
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
    # start-up boundary: the table reads artefacts, the trend draws (matplotlib)
    from hydrocli import runs as across
    from hydrocli.artefacts import figures as figure_files

    table = across.collect(list(folders), key)
    if not quiet:
        for note in table.skipped:
            typer.echo(f"hydrocli: note: {_printable(note)}", err=True)
    if trend is not None:
        figure_files.save_figure(across.trend_figure(table), trend.with_suffix(".png"))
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
    # start-up boundary: the graph is read from the stage registry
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
    # start-up boundary: exporting reads artefacts, writes CSV (pandas) or MATLAB (scipy.io)
    from hydrocli import export as exporter

    if _output_folder(artefact):
        raise InputError(_folder_message(artefact))
    result = exporter.export(artefact, fmt, output)
    if as_json:
        _dump(result.as_dict())
    elif not quiet:
        typer.echo(f"{artefact} -> {result.output} ({len(result.files)} file(s))")


def _build_report(
    m: Manifest, *, strict: bool = True, force: bool = False, to: Path | None = None
) -> Any:
    """Build the report; after ``run-all`` (``strict=False``) a failure only warns, since the
    stages' artefacts are already written."""
    # start-up boundary: the report reads every artefact and the paper's numbers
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
    # start-up boundary: the artefact reference comes from a quick run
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
            figure_formats=figure_format,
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
    # start-up boundary: the orthogonal analysis (numpy, scipy) and the CSV reader (pandas)
    from hydrocli.artefacts import tables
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
            figure_formats=figure_format,
            executor=executor,
            scheduler=scheduler,
        )
        return
    params = m.stages.get("orthogonal")
    if not isinstance(params, orthogonal.Params):  # no orthogonal stage in the manifest
        params = orthogonal.Params()
    out = orthogonal.analyse_table(tables.read_table(from_table), params)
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
        figure_formats=figure_format,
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
    # start-up boundary: the emulator simulates the nonlinear plant (numba)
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
    # start-up boundary: the firmware's config header is made from the plant and controllers
    from hydrocli import firmware

    written = firmware.export_manifest(_load(manifest_path), to, board=board, tune=tune)
    if as_json:
        _dump({"to": str(to), "board": board, "files": [str(p) for p in written]})
    elif not quiet:
        typer.echo(f"{len(written)} files written to {to} (build: make -C {to} {board})")


def _announce(address: str, *, quiet: bool, as_json: bool) -> None:
    """The emulator's address (pty path or socket:// URL), as text or one JSON line."""
    if as_json:
        print(json.dumps({"port": address}), flush=True)
    elif not quiet:
        print(address, flush=True)


# --help lists each command with its docstring's first paragraph in full (click's plain
# formatter would cut it after 45 characters)
for _info in app.registered_commands:
    if _info.short_help is None and _info.callback is not None and _info.callback.__doc__:
        _info.short_help = " ".join(_info.callback.__doc__.strip().split("\n\n")[0].split())


def _rewrite_force(argv: list[str]) -> list[str]:
    """``run-all --force STAGE`` / ``--force=STAGE`` -> ``--force-stage STAGE``.

    ``--force`` alone (or followed by a manifest path or another option) forces every stage;
    a word after it that is no manifest but close to a stage name is taken for a mistyped
    stage, so that ``run_all`` says which stage was meant.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a.startswith("--force="):
            out += [f"--force-stage={s}" for s in a.split("=", 1)[1].split(",") if s]
        elif a == "--force" and i + 1 < len(argv) and _names_a_stage(argv[i + 1]):
            out += ["--force-stage", argv[i + 1]]
            i += 1
        else:
            out.append(a)
        i += 1
    return out


def _names_a_stage(word: str) -> bool:
    names = [stages.cli_name(n) for n in stages.NAMES]
    if word in names or word in stages.NAMES:
        return True
    # start-up boundary: run-all reads a manifest anyway
    from hydrocli.manifest import BUILTIN

    if word.startswith("-") or word in BUILTIN or Path(word).exists():
        return False
    return bool(difflib.get_close_matches(stages.cli_name(word), names, n=1))


class _Guarded:
    """A standard stream whose failed writes (closed at start, a full device, its reader gone)
    raise :class:`_OutputFailed` (stdout) or are dropped (stderr: nowhere left to say so);
    after a failure, writes are dropped."""

    def __init__(self, stream: TextIO | None, raises: bool):
        self._stream = stream
        self._raises = raises
        self.failed = False
        self.encoding = getattr(stream, "encoding", None) or "utf-8"
        self.errors = getattr(stream, "errors", None) or "strict"

    def _fail(self, code: int | None) -> None:
        self.failed = True
        if self._raises:
            raise _OutputFailed(code)

    def write(self, text: str) -> int:
        if not isinstance(text, str):
            raise TypeError("a text stream")  # click probes for a binary stream this way
        if self.failed or not text:  # click probes with "": not a write
            return len(text)
        if self._stream is None:
            self._fail(errno.EBADF)
            return len(text)
        try:
            return self._stream.write(text)
        except OSError as exc:
            self._fail(exc.errno)
            return len(text)

    def flush(self) -> None:
        if self._stream is None or self.failed:
            return
        try:
            self._stream.flush()
        except OSError as exc:
            self._fail(exc.errno)

    def isatty(self) -> bool:
        return self._stream is not None and not self.failed and self._stream.isatty()

    def fileno(self) -> int:
        if self._stream is None:
            raise OSError(errno.EBADF, "closed at start")
        return self._stream.fileno()

    def __getattr__(self, name: str) -> Any:
        if name == "_stream":  # not set yet (a copy being made): no recursion
            raise AttributeError(name)
        return getattr(self._stream, name)


def _guard_streams() -> None:
    """stdout and stderr as :class:`_Guarded` streams.  A standard descriptor closed at start
    (``1>&-``) is opened on /dev/null first, so that no file the run opens takes its number
    (and a child process's output); writing stdout still fails, as it should."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            os.open(os.devnull, os.O_RDWR)  # the lowest free descriptor: this one
    sys.stdout = _Guarded(sys.stdout, raises=True)  # type: ignore[assignment]
    sys.stderr = _Guarded(sys.stderr, raises=False)  # type: ignore[assignment]


def _output_failed(exc: _OutputFailed) -> int:
    """Stop writing stdout: quietly (141) when its reader went away, else one line (6)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)  # what is still buffered goes nowhere, without a second error
    except OSError:
        pass
    if exc.errno == errno.EPIPE:
        return EXIT_BROKEN_PIPE
    _err(f"stdout: cannot write ({exc}); the rest of the output is lost")
    return EXIT_ENVIRONMENT


def _invoke(args: list[str]) -> int:
    """Run the command line; a usage error is printed here (and, under ``--json``, also as
    a JSON object on stdout)."""
    try:
        result = typer.main.get_command(app).main(args, prog_name="hydrocli", standalone_mode=False)
    except ClickException as exc:
        exc.show()
        if "--json" in args:
            _error_json(exc.format_message(), exc.exit_code, "UsageError")
        return exc.exit_code
    except typer.Abort:
        _err("aborted")
        return EXIT_FAILED
    return result if isinstance(result, int) else 0


def main() -> None:
    """The ``hydrocli`` command: exit 130 whenever a SIGINT/SIGTERM arrived, even one whose
    KeyboardInterrupt a finaliser swallowed (then without interpreter shutdown); a stdout
    that cannot be written ends the command with its code, never a traceback."""
    interrupts.install()
    _guard_streams()
    args = sys.argv[1:]
    if args[:1] == ["run-all"]:
        args = _rewrite_force(args)
    try:
        code = _invoke(args)
        sys.stdout.flush()  # here, not at interpreter exit, so that a failure is reported
    except _OutputFailed as exc:
        code = _output_failed(exc)
    except KeyboardInterrupt:  # outside a command (typer turns one inside parsing into 130)
        code = EXIT_INTERRUPTED
    if code == EXIT_INTERRUPTED or interrupts.requested():
        said = code == EXIT_INTERRUPTED and _SAID  # the command's own line said it
        interrupts.exit_now(None if said else "interrupted")
    interrupts.finished()
    raise SystemExit(code)
