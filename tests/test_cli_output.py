"""A stdout that cannot be written: closed (``1>&-``), on a full device (``/dev/full``) or
read by a pipe that went away.  Every registered command ends with the documented code (6,
one line on stderr; 141, quietly, for a gone reader), never a traceback; a command that has
nothing to print is not disturbed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main
from test_cli_conventions import _args

from hydrocli.cli import app
from hydrocli.errors import EXIT_BROKEN_PIPE, EXIT_ENVIRONMENT, EXIT_OK

COMMANDS = sorted(typer.main.get_command(app).commands)  # type: ignore[attr-defined]
#: Commands that start in a moment: checked on every run of the suite (the rest: slow).
LIGHT = ("version", "schema", "validate", "dag")


def run(args: list[str], stdout: str) -> subprocess.CompletedProcess:
    """``hydrocli ARGS`` with stdout ``"closed"`` or ``"full"`` (/dev/full)."""
    cmd = [sys.executable, "-m", "hydrocli", *args]
    if stdout == "closed":
        return subprocess.run(
            cmd, preexec_fn=lambda: os.close(1), stderr=subprocess.PIPE, text=True, timeout=120
        )
    with open("/dev/full", "w") as full:
        return subprocess.run(cmd, stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)


def check(args: list[str], stdout: str, prints: bool) -> None:
    res = run(args, stdout)
    assert "Traceback" not in res.stderr and "Exception ignored" not in res.stderr, res.stderr
    if prints:
        assert res.returncode == EXIT_ENVIRONMENT, (args, res.returncode, res.stderr)
        assert res.stderr.strip().splitlines()[-1].startswith("hydrocli: error: stdout: ")
    else:
        assert res.returncode == EXIT_OK, (args, res.returncode, res.stderr)


def prints(cli, args: list[str]) -> bool:
    """Whether ``hydrocli ARGS`` writes to stdout when it can (in-process)."""
    res = cli(*args)
    assert res.exit_code == 0, (args, res.output)
    return bool(res.stdout)


@pytest.fixture(scope="module")
def folder(quick_run, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("output") / "out"
    shutil.copytree(quick_run.out, out)
    return out


def command_args(name: str, folder: Path, tmp: Path) -> list[str]:
    if name == "daq-emulator":  # announces its address, then serves: the announcement fails
        return [name, "quick", "--tcp", "127.0.0.1:0"]
    args = [name, *_args(name, folder, tmp)]
    return [*args, "--dry-run"] if name == "run-all" else args


@pytest.mark.parametrize("stdout", ["closed", "full"])
def test_help_on_an_unwritable_stdout_is_exit_6_without_a_traceback(stdout):
    check(["--help"], stdout, prints=True)
    check(["status", "--help"], stdout, prints=True)


@pytest.mark.parametrize("stdout", ["closed", "full"])
@pytest.mark.parametrize("name", LIGHT)
def test_a_light_command_on_an_unwritable_stdout(cli, name, stdout, tmp_path):
    args = [name, *_args(name, tmp_path, tmp_path)]
    for extra in ([], ["--json"]):
        check([*args, *extra], stdout, prints=True)
    check([*args, "--quiet"], stdout, prints=False)  # nothing to print: nothing fails


@pytest.mark.slow  # ~20 commands x 2 x 2 fresh processes
@pytest.mark.parametrize("stdout", ["closed", "full"])
@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_on_an_unwritable_stdout(cli, folder, tmp_path, name, stdout):
    args = command_args(name, folder, tmp_path)
    for extra in ([], ["--json"]):
        wrote = True if name == "daq-emulator" else prints(cli, [*args, *extra])
        check([*args, *extra], stdout, prints=wrote)


@pytest.mark.parametrize("args", [["schema"], ["version", "--json"], ["--help"]])
def test_a_reader_that_went_away_is_exit_141_quietly(args):
    """``hydrocli ... | true`` with ``pipefail``: the reader is gone before hydrocli writes
    (``| head`` would race with it), and hydrocli's own code is 141."""
    line = " ".join([sys.executable, "-m", "hydrocli", *args])
    proc = subprocess.run(
        ["bash", "-c", f"set -o pipefail; {line} | true"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.stderr == "" and proc.returncode == EXIT_BROKEN_PIPE, proc.stderr


def test_a_closed_stdout_is_not_a_descriptor_the_run_reuses(tmp_path):
    """With fd 1 closed, the next file opened would take its number (and any output a child
    writes); hydrocli opens /dev/null there first, so an artefact stays clean."""
    out = tmp_path / "out"
    res = subprocess.run(
        [sys.executable, "-m", "hydrocli", "sizing", "quick", "-o", str(out)],
        preexec_fn=lambda: os.close(1),
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
    )
    assert res.returncode == EXIT_OK, res.stderr
    check_clean = subprocess.run(
        [sys.executable, "-m", "hydrocli", "show", str(out / "sizing.h5"), "-q"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert check_clean.returncode == 0, check_clean.stderr
