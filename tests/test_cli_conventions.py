"""CLI conventions (issue 18): --version/-V and -h, --quiet and --json on every command."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main

from hydrocli import __version__
from hydrocli.cli import app

ROOT = Path(__file__).resolve().parent.parent


def _commands() -> dict:
    return dict(typer.main.get_command(app).commands)  # type: ignore[attr-defined]


def test_root_version_and_short_help(cli):
    for flag in ("--version", "-V"):
        res = cli(flag)
        assert res.exit_code == 0 and res.stdout.strip() == __version__
    res = cli("-h")
    assert res.exit_code == 0 and "Usage: hydrocli" in res.stdout and "run-all" in res.stdout
    assert cli("status", "-h").exit_code == 0


def test_every_command_has_quiet_and_json():
    missing = {
        name: [opt for opt in ("--quiet", "--json") if opt not in _options(cmd)]
        for name, cmd in _commands().items()
    }
    assert {n: m for n, m in missing.items() if m} == {}


def _options(cmd) -> set[str]:
    return {o for p in cmd.params for o in p.opts}


@pytest.fixture(scope="module")
def folder(quick_run, tmp_path_factory) -> Path:
    """A copy of the session's quick run: every stage command finds its stage up to date."""
    out = tmp_path_factory.mktemp("conventions") / "out"
    shutil.copytree(quick_run.out, out)
    return out


def _args(name: str, out: Path, tmp: Path) -> list[str]:
    """Arguments that make ``name`` do its real job quickly (on an up-to-date folder)."""
    by_name = {
        "validate": ["quick"],
        "schema": [],
        "version": [],
        "show": [str(out / "sizing.h5")],
        "compare": [str(out), str(out)],
        "runs": [str(out)],
        "dag": ["quick"],
        "export": [str(out / "sizing.h5"), "-o", str(tmp / "export")],
        "docs": ["--check", "--no-artefacts", "--dir", str(ROOT / "docs")],
        "firmware-export": ["quick", "--to", str(tmp / "fw")],
    }
    return by_name.get(name, ["quick", "-o", str(out)])


def test_quiet_and_json_work_on_every_command(cli, folder, tmp_path):
    for name in sorted(_commands()):
        if name == "daq-emulator":
            continue  # serves until stopped: tested in its own process below
        args = _args(name, folder, tmp_path)
        quiet = cli(name, *args, "--quiet")
        assert quiet.exit_code == 0, (name, quiet.output)
        assert quiet.stdout == "", (name, quiet.stdout)
        res = cli(name, *args, "--json")
        assert res.exit_code == 0, (name, res.output)
        assert isinstance(json.loads(res.stdout), dict | list), name


def test_daq_emulator_json_announces_its_address():
    proc = subprocess.Popen(
        [sys.executable, "-m", "hydrocli", "daq-emulator", "quick", "--tcp", "127.0.0.1:0"]
        + ["--json"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert json.loads(line)["port"].startswith("socket://127.0.0.1:")
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_status_exit_code_quiet_says_nothing(cli, folder):
    res = cli("status", "quick", "-o", str(folder), "--exit-code", "--quiet")
    assert res.exit_code == 0 and res.stdout == ""


def test_malformed_scheduler_is_one_line_without_a_regex(cli, folder):
    res = cli("run-all", "quick", "-o", str(folder), "--scheduler", "not an address", "--dry-run")
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "tcp://host:8786" in lines[0]
    assert "^" not in lines[0] and "\\S" not in lines[0]


def test_pipe_closed_early_is_quiet():
    """``hydrocli schema | head -1``: no BrokenPipe traceback, the reader's exit wins."""
    proc = subprocess.run(
        f"{sys.executable} -m hydrocli schema | head -c 1",
        shell=True,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.stdout == "{" and "Traceback" not in proc.stderr and "Broken" not in proc.stderr
