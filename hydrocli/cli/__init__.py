"""The ``hydrocli`` command line: thin commands over the library.

Each command parses options, calls one library function and prints the result.  Errors from
the library (:class:`~hydrocli.errors.HydroError`) become one line on stderr (and, under
``--json``, a JSON object on stdout) and the error's exit code; only this package knows about
exit codes.

Exit codes (named in :mod:`hydrocli.errors`, ``EXIT_*``; this package writes no literal one):
0 ok; 1 a stage failed, or ``status --exit-code`` found stale stages; 2 bad manifest, input or
option; 3 bad artefact; 4 output folder locked by another run; 5 bench/DAQ fault or interlock;
6 the operating system refused (read-only or full disk, permissions, a path in the way, stdout
closed or full); 130 interrupted; 141 stdout closed by its reader.

Start-up: the package imports the light layers only (typer, the stages' names and
docstrings), so ``--help`` loads no pydantic; a command that reads a manifest loads the schemas
(each stage's ``params.py``), and ``validate`` stops there: it never loads the simulation or
plotting stack.  A command that needs a heavy layer imports it in its body, marked
``# start-up boundary``: the one kind of function-local import in the package.

Modules: ``common`` (the app, shared options, errors, ``--json``), ``pipeline`` (the run and
the stage commands), ``inspection`` (reading what runs wrote), ``daq_commands``, ``entry``
(:func:`main`).
"""

from __future__ import annotations

from hydrocli import stages
from hydrocli.cli import daq_commands, inspection, pipeline
from hydrocli.cli.common import app
from hydrocli.cli.entry import main

__all__ = ["app", "main"]

# the commands, in the order --help lists them
for _name, _command in (
    ("run-all", pipeline.run_all),
    ("status", pipeline.status),
    ("validate", pipeline.validate),
    ("schema", inspection.schema),
    ("show", inspection.show),
    ("unlock", inspection.unlock),
    ("version", inspection.version),
    ("compare", inspection.compare),
    ("runs", inspection.runs),
    ("dag", inspection.dag),
    ("export", inspection.export),
    ("report", inspection.report),
    ("docs", inspection.docs),
):
    app.command(_name)(_command)
for _name in stages.NAMES:  # in pipeline order
    app.command(stages.cli_name(_name), rich_help_panel="Stages")(pipeline.stage_command(_name))
app.command("daq-emulator")(daq_commands.daq_emulator)
app.command("firmware-export")(daq_commands.firmware_export)

# --help lists each command with its docstring's first paragraph in full (click's plain
# formatter would cut it after 45 characters)
for _info in app.registered_commands:
    if _info.short_help is None and _info.callback is not None and _info.callback.__doc__:
        _info.short_help = " ".join(_info.callback.__doc__.strip().split("\n\n")[0].split())
