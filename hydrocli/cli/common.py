"""The app, its shared options, and what every command uses: printing, --json output,
error handling, loading a manifest."""

from __future__ import annotations

import difflib
import errno
import functools
import json
import math
import os
import re
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Annotated, Any, Protocol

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
StageForce = Annotated[bool, typer.Option("--force", help="Run even if up to date.")]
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


def printable(text: str) -> str:
    """Control characters (newlines, terminal escapes from a crafted file) shown escaped."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


def echo(text: str) -> None:
    """Print a line that may hold text read from a file."""
    typer.echo(printable(text))


#: The error lines printed so far: an exit 130 without one gets main's "interrupted".
SAID: set[str] = set()


def err(msg: str) -> None:
    """Print ``hydrocli: error: MSG`` on stderr."""
    SAID.add(msg)
    typer.echo(f"hydrocli: error: {printable(msg)}", err=True)


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"; did you mean 'tune'?"`` for the closest of ``choices``, or ``""``."""
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


class OutputFailed(Exception):
    """stdout cannot be written (closed, full, its reader gone).

    No OSError, so that neither typer nor an ``except OSError`` in a command takes it for a
    file of the command's own.
    """

    def __init__(self, code: int | None):
        super().__init__(os.strerror(code) if code else "stdout is closed")
        self.errno = code


def output_failed(exc: OutputFailed) -> int:
    """Stop writing stdout: quietly (141) when its reader went away, else one line (6)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)  # what is still buffered goes nowhere, without a second error
    except OSError:
        pass
    if exc.errno == errno.EPIPE:
        return EXIT_BROKEN_PIPE
    err(f"stdout: cannot write ({exc}); the rest of the output is lost")
    return EXIT_ENVIRONMENT


def error_json(message: str, code: int, kind: str) -> None:
    """Under ``--json`` an error is a JSON object on stdout too (the line is on stderr)."""
    try:
        dump({"error": message, "exit_code": code, "kind": kind})
    except OutputFailed:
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
        except OutputFailed as exc:
            raise typer.Exit(output_failed(exc)) from None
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
        err(message)
        if as_json:
            error_json(message, code, kind)
        raise typer.Exit(code)

    return wrapper


def load(arg: str | None, output: Path | None = None) -> Manifest:
    """The manifest a command names (a file or a built-in), with ``--output`` applied."""
    # start-up boundary: the manifest schemas (pydantic, pint, each stage's params)
    from hydrocli import manifest
    from hydrocli.stages import params

    if arg and not Path(arg).exists() and arg not in manifest.BUILTIN:
        raise InputError(
            f"{arg}: no such manifest file, and no built-in manifest of that name"
            f"{did_you_mean(arg, sorted(manifest.BUILTIN))} "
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


def dump(obj: Any) -> None:
    """Print ``obj`` as strict, sorted, indented JSON."""
    text = json.dumps(_strict_json(obj), indent=2, sort_keys=True, default=str, allow_nan=False)
    typer.echo(text)


class _Row(Protocol):
    stage: str

    def as_dict(self) -> dict[str, Any]: ...


def runs_json(m: Manifest, runs: Iterable[_Row], **extra: Any) -> dict:
    """The ``--json`` object of a run or a status: experiment, output folder, stage rows."""
    return {
        "experiment": m.experiment,
        "output": str(m.output_dir),
        "stages": [r.as_dict() for r in runs],
        **extra,
    }


def stage_option(m: Manifest, option: str, name: str | None) -> str | None:
    """A ``--from`` / ``--until`` / ``--force`` stage name (either spelling), checked against
    the manifest's stages."""
    if name is None:
        return None
    key = name.replace("-", "_")
    if key not in m.stages:
        names = [stages.cli_name(s) for s in m.stages]
        raise InputError(
            f"{option} {name!r} is not a stage of this manifest"
            f"{did_you_mean(stages.cli_name(key), names)} (stages: {', '.join(names)})"
        )
    return key


def build_report(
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
        err(f"report not written: {getattr(exc, 'message', None) or exc}")
        return None
