"""Paths and the environment: symlinks never lead writes out of the output folder, imports
never read data stored outside the file, a read-only archive still reads, a closed pipe is
quiet, compare on a foreign file is a bad artefact."""

from __future__ import annotations

import errno
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from hydrocli import artefacts, manifest
from hydrocli.artefacts import tables
from hydrocli.errors import EnvironmentFailure, InputError


def test_a_symlinked_figures_folder_is_refused(cli, write_manifest, tmp_path):
    path = write_manifest()
    out = manifest.load(path).output_dir
    outside = tmp_path / "outside"
    outside.mkdir()
    out.mkdir()
    (out / "figures").symlink_to(outside)
    res = cli("run-all", str(path), "-q")
    assert res.exit_code == 6 and "symbolic link" in res.stderr
    assert not any(outside.rglob("*"))


def test_a_planted_symlink_artefact_is_refused(cli, write_manifest, tmp_path):
    path = write_manifest()
    out = manifest.load(path).output_dir
    victim = tmp_path / "victim"
    victim.write_text("precious")
    out.mkdir()
    (out / "sizing.h5").symlink_to(victim)
    res = cli("run-all", str(path), "-q")
    assert res.exit_code == 6 and "symbolic link" in res.stderr
    assert victim.read_text() == "precious"


def test_confine_refuses_a_recording_link(tmp_path):
    (tmp_path / "bench.recording.h5").symlink_to(tmp_path / "elsewhere.h5")
    with pytest.raises(EnvironmentFailure, match="symbolic link"):
        artefacts.confine(tmp_path / "bench.recording.h5", tmp_path)
    assert artefacts.confine(tmp_path / "sub" / "a.h5", tmp_path)  # plain paths pass


def test_an_import_with_external_storage_is_refused(tmp_path):
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(8, dtype="<f8").tobytes())
    rec = tmp_path / "rec.h5"
    with h5py.File(rec, "w") as f:
        f.create_dataset("force", shape=(8,), dtype="<f8", external=[(str(secret), 0, 64)])
        f["time"] = np.arange(8.0)
    with pytest.raises(InputError, match="outside the file"):
        tables.read_signals(rec)


def test_a_read_only_archive_still_runs_all_as_a_no_op(cli, write_manifest, monkeypatch):
    path = write_manifest()
    assert cli("run-all", str(path), "-q").exit_code == 0
    art = manifest.load(path).artefact_path("sizing")
    before = art.read_bytes()

    def read_only(self):
        raise EnvironmentFailure(
            artefacts.io_message(OSError(errno.EROFS, "Read-only file system"), self.path, "lock")
        )

    monkeypatch.setattr(artefacts.OutputLock, "__enter__", read_only)
    res = cli("run-all", str(path), "--json")
    assert res.exit_code == 0, res.output
    assert cli("status", str(path), "--exit-code").exit_code == 0
    assert cli("show", str(art)).exit_code == 0
    assert art.read_bytes() == before
    res = cli("run-all", str(path), "--force")  # something to write: the one-line refusal
    assert res.exit_code == 6 and "read-only" in res.stderr


def test_compare_on_a_foreign_file_is_a_bad_artefact(cli, write_manifest, tmp_path):
    path = write_manifest()
    assert cli("run-all", str(path), "-q").exit_code == 0
    out = manifest.load(path).output_dir
    other = tmp_path / "other"
    other.mkdir()
    with h5py.File(other / "sizing.h5", "w") as f:
        f["x"] = [1, 2]
    res = cli("compare", str(out), str(other))
    assert res.exit_code == 3, res.output


def test_show_into_a_closed_pipe_is_quiet(cli, write_manifest):
    path = write_manifest()
    assert cli("run-all", str(path), "-q").exit_code == 0
    art = manifest.load(path).artefact_path("sizing")
    env = {**os.environ, "PYTHONPATH": str(Path(artefacts.__file__).resolve().parents[2])}
    shell = f"{sys.executable} -m hydrocli show {art} --json | true; echo rc=${{PIPESTATUS[0]}}"
    proc = subprocess.run(["bash", "-c", shell], env=env, capture_output=True, text=True)
    assert proc.stderr == "", proc.stderr
    assert proc.stdout.strip() in ("rc=0", "rc=141")


def test_a_read_only_archive_is_quiet_about_its_report_and_reports_elsewhere(
    cli, write_manifest, monkeypatch, tmp_path
):
    """An up-to-date report needs no lock; ``report --to DIR`` writes one without writing the
    archive, its Markdown linking the archive's figures, and leaves it alone when up to date."""
    path = write_manifest()
    assert cli("run-all", str(path), "-q").exit_code == 0
    out = manifest.load(path).output_dir
    before = {f: f.read_bytes() for f in sorted(out.rglob("*")) if f.is_file()}

    def read_only(self):
        raise EnvironmentFailure(
            artefacts.io_message(OSError(errno.EROFS, "Read-only file system"), self.path, "lock")
        )

    monkeypatch.setattr(artefacts.OutputLock, "__enter__", read_only)
    res = cli("run-all", str(path))
    assert res.exit_code == 0 and "report" not in res.stderr, res.output  # progress only
    elsewhere = tmp_path / "elsewhere"
    res = cli("report", str(path), "--to", str(elsewhere))
    assert res.exit_code == 0 and "error" not in res.stderr, res.output
    md = (elsewhere / "report.md").read_text()
    links = re.findall(r"\]\(([^)]+\.png)\)", md)
    assert links and all((elsewhere / link).resolve().is_file() for link in links), links
    assert "hydrocli report inputs" in (elsewhere / "report.html").read_text()
    assert {f: f.read_bytes() for f in sorted(out.rglob("*")) if f.is_file()} == before
    stamps = {f.name: f.stat().st_mtime_ns for f in elsewhere.iterdir()}
    assert cli("report", str(path), "--to", str(elsewhere), "-q").exit_code == 0
    assert {f.name: f.stat().st_mtime_ns for f in elsewhere.iterdir()} == stamps
