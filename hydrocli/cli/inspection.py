"""Commands that read what runs wrote, or describe hydrocli: schema, show, unlock, version,
compare, runs, dag, export, report, docs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from hydrocli import __version__
from hydrocli.cli.common import (
    Json,
    ManifestArg,
    Output,
    Quiet,
    build_report,
    dump,
    echo,
    err,
    handle_errors,
    load,
    printable,
)
from hydrocli.errors import EXIT_FAILED, InputError


@handle_errors
def schema(quiet: Quiet = False, as_json: Json = False) -> None:
    """Print the manifest's JSON Schema (for editors); it is JSON with or without --json."""
    # start-up boundary: the manifest schemas (pydantic, pint, each stage's params)
    from hydrocli import manifest
    from hydrocli.stages import params

    if not quiet:
        dump(manifest.json_schema(stages=params))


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
        dump(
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
    echo(
        f"{artefact}: stage {art.stage}, hydrocli {art.provenance['hydrocli_version']}, "
        f"seed {art.provenance['seed']}, params {art.provenance['params_hash']}"
    )
    for name, digest in art.provenance["inputs"].items():
        echo(f"  input {name}: {digest}")
    echo("datasets:")
    for name in sorted(art.data):
        shape = getattr(art.data[name], "shape", ())
        echo(f"  {name:40} {str(shape):14} {art.units[name]:8} {art.descriptions[name]}")
    echo("results:")
    for key, value in art.results.items():
        text = json.dumps(value, default=str)
        echo(f"  {key}: {text[:100]}{'...' if len(text) > 100 else ''}")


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

    m = load(manifest_path, output)
    message = artefacts.clear_lock(m.output_dir, force=force)
    if as_json:
        dump({"output": str(m.output_dir), "message": message})
    elif not quiet:
        echo(message)


@handle_errors
def version(quiet: Quiet = False, as_json: Json = False) -> None:
    """Print the hydrocli version (also: hydrocli --version)."""
    if as_json:
        dump({"version": __version__})
    elif not quiet:
        typer.echo(__version__)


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
        dump(result.as_dict())
    elif not quiet:
        typer.echo(cmp.format_table(result))
    if not result.ok:
        raise typer.Exit(EXIT_FAILED)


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
            typer.echo(f"hydrocli: note: {printable(note)}", err=True)
    if trend is not None:
        figure_files.save_figure(across.trend_figure(table), trend.with_suffix(".png"))
    if as_json:
        dump(table.as_dict())
    elif as_csv:
        typer.echo(table.to_csv(), nl=False)
    elif not quiet:
        for line in table.to_text().splitlines():
            echo(line)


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

    text = graph.render(graph.build(load(manifest_path)), "json" if as_json else fmt)
    if as_json or not quiet:
        typer.echo(text)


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
        dump(result.as_dict())
    elif not quiet:
        typer.echo(f"{artefact} -> {result.output} ({len(result.files)} file(s))")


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
    built = build_report(load(manifest_path, output), force=force, to=to)
    if as_json:
        dump(built.as_dict())
    elif not quiet:
        typer.echo(f"report: {built.html}")
        typer.echo(f"summary: {built.markdown}")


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
        dump({"docs": [{"path": p, "state": st} for p, st in states.items()]})
    elif not quiet:
        for path, state in states.items():
            typer.echo(f"{path}: {state}")
    if check and any(r.changed for r in rows):
        err("generated docs are out of date; run 'hydrocli docs'")
        raise typer.Exit(EXIT_FAILED)
