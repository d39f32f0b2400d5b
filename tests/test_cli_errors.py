"""CLI errors a person can act on: each names what was wrong and what to do, on one line
(and, under ``--json``, as a JSON object on stdout); a near miss gets "did you mean"."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import load_builtin

from hydrocli.errors import EXIT_ARTEFACT, EXIT_FAILED, EXIT_USAGE


def hydrocli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The installed command's way in (``hydrocli.cli.main``: argument rewriting, usage
    errors), in a fresh process."""
    return subprocess.run(
        [sys.executable, "-m", "hydrocli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("hydrocli: error: "), stderr
    return lines[0]


# ---- --json: the error as a JSON object too
def test_json_error_is_an_object_on_stdout_and_a_line_on_stderr(cli, tmp_path):
    res = cli("validate", str(tmp_path / "nope.yaml"), "--json")
    assert res.exit_code == EXIT_USAGE
    err = json.loads(res.stdout)
    assert err["exit_code"] == EXIT_USAGE and err["kind"] == "InputError"
    assert "nope.yaml" in err["error"] and err["error"] in one_line(res.stderr)
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    res = cli("show", str(bad), "--json")
    assert res.exit_code == EXIT_ARTEFACT
    assert json.loads(res.stdout)["kind"] == "ArtefactError"
    assert cli("show", str(bad)).stdout == ""  # without --json: stderr only


def test_json_usage_error_is_an_object_too():
    res = hydrocli("status", "quick", "--no-such-option", "--json")
    assert res.returncode == EXIT_USAGE
    err = json.loads(res.stdout)
    assert err["kind"] == "UsageError" and "--no-such-option" in err["error"]
    assert "--no-such-option" in res.stderr


# ---- did you mean
def test_a_mistyped_command_gets_the_closest(cli):
    res = cli("tuning", "quick")
    assert res.exit_code == EXIT_USAGE
    assert "No such command 'tuning'. Did you mean 'tune'?" in res.stderr


@pytest.mark.parametrize("force", [["--force", "tuning"], ["--force=tuning"]])
def test_force_with_a_mistyped_stage_names_the_stage(force, tmp_path):
    res = hydrocli("run-all", *force, "quick", "-o", str(tmp_path / "out"), "--dry-run")
    assert res.returncode == EXIT_USAGE
    line = one_line(res.stderr)
    assert "--force 'tuning' is not a stage of this manifest; did you mean 'tune'?" in line
    assert "unexpected extra argument" not in res.stderr
    assert not (tmp_path / "out").exists()


def test_force_before_a_manifest_still_forces_everything(tmp_path):
    """``--force quick``: quick is the manifest, not a mistyped stage."""
    res = hydrocli("run-all", "--force", "quick", "-o", str(tmp_path / "o"), "--dry-run")
    assert res.returncode == 0, res.stderr
    assert all(" would-run " in f" {line} " for line in res.stdout.splitlines())


def test_from_with_a_mistyped_stage(cli, tmp_path):
    res = cli("run-all", "quick", "-o", str(tmp_path), "--from", "identfy", "--dry-run")
    assert res.exit_code == EXIT_USAGE
    line = one_line(res.stderr)
    assert "--from 'identfy' is not a stage of this manifest; did you mean 'identify'?" in line
    assert line.endswith("bench)")


def test_a_mistyped_built_in_manifest_is_named(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = cli("run-all", "smal")
    assert res.exit_code == EXIT_USAGE
    line = one_line(res.stderr)
    assert "smal: no such manifest file" in line and "did you mean 'small'?" in line
    assert "built-in: large, low-pressure, paper, paper-derived, quick" in line
    assert "did you mean" not in cli("validate", "zzzz").stderr  # nothing close: no guess


# ---- show on a folder
def test_show_on_an_output_folder_says_what_to_do_and_touches_nothing(cli, quick_run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    res = cli("show", str(out))
    assert res.exit_code == EXIT_USAGE
    line = one_line(res.stderr)
    assert "a folder, not an artefact" in line and f"hydrocli show {out}/" in line
    assert f"hydrocli runs {out}" in line and "remove" not in line
    res = cli("export", str(out), "-o", str(tmp_path / "csv"))
    assert res.exit_code == EXIT_USAGE and "a folder, not an artefact" in one_line(res.stderr)
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before


# ---- validate: an imported recording
@pytest.fixture
def imported(write_manifest, tmp_path):
    """A manifest whose datagen imports rec.csv (columns time, u, force)."""
    t = np.arange(0.0, 1.0, 1e-3)
    rows = "\n".join(f"{x!r},{np.sin(x)!r},{np.cos(x)!r}" for x in t)
    (tmp_path / "rec.csv").write_text(f"time,u,force\n{rows}\n")

    def make(**spec: str) -> Path:
        data = load_builtin()
        data["stages"]["datagen"] = {"writes": "datagen", "import": {"file": "rec.csv", **spec}}
        return write_manifest(data)

    return make


def test_validate_accepts_a_recording_with_its_columns(cli, imported):
    res = cli("validate", str(imported()))
    assert res.exit_code == 0, res.output


def test_validate_finds_a_missing_recording(cli, imported, tmp_path):
    m = imported(file="records/rec.csv")
    res = cli("validate", str(m))
    assert res.exit_code == EXIT_USAGE
    line = one_line(res.stderr)
    assert "stages.datagen.import.file: 'records/rec.csv': no such file" in line
    assert str(tmp_path / "records" / "rec.csv") in line


def test_validate_finds_a_misspelt_column(cli, imported):
    res = cli("validate", str(imported(force="forse")))
    assert res.exit_code == EXIT_USAGE
    line = one_line(res.stderr)
    assert "stages.datagen.import.force: rec.csv has no column 'forse'" in line
    assert "did you mean 'force'?" in line and "(columns: force, time, u)" in line
    res = cli("validate", str(imported(command="cmd")))
    assert "stages.datagen.import.command: rec.csv has no column 'cmd'" in res.stderr


# ---- a Dask scheduler: checked before the first stage runs
def test_an_unreachable_scheduler_is_reported_before_any_stage(cli, write_manifest, tmp_path):
    data = load_builtin(only=("sizing",))
    data["executor"] = {"kind": "dask", "scheduler": "tcp://127.0.0.1:9", "timeout": "0.5 s"}
    m = write_manifest(data)
    res = cli("run-all", str(m))
    assert res.exit_code == EXIT_FAILED, res.output
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in one_line(res.stderr)
    assert "> sizing" not in res.stderr and not (tmp_path / "out" / "sizing.h5").exists()


def test_a_malformed_scheduler_is_reported_before_any_stage(cli, write_manifest, tmp_path):
    res = cli("sizing", str(write_manifest()), "--scheduler", "tcp://", "--json")
    assert res.exit_code == EXIT_USAGE, res.output
    assert "scheduler" in one_line(res.stderr)
    assert json.loads(res.stdout)["exit_code"] == EXIT_USAGE
    assert not (tmp_path / "out" / "sizing.h5").exists()
