"""Nothing is followed out of a folder: ``--inputs-from``, ``report`` and ``runs`` read only
regular files inside the folder they were given; folder walks are bounded, so a crafted tree
is one line."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from hydrocli import artefacts
from hydrocli.errors import ArtefactError

SECRET = b"-----BEGIN OPENSSH PRIVATE KEY----- hydrocli-secret"


@pytest.fixture
def source(quick_run, tmp_path) -> Path:
    """A copy of the session's quick run, to plant things in."""
    src = tmp_path / "src"
    shutil.copytree(quick_run.out, src)
    return src


@pytest.fixture
def secret(tmp_path) -> Path:
    folder = tmp_path / "secret"
    folder.mkdir()
    (folder / "id_rsa").write_bytes(SECRET)
    (folder / "leak.png").write_bytes(SECRET)
    return folder


def _plant(src: Path, secret: Path, how: str) -> Path:
    """Plant one thing in ``src``; return the path the refusal must name."""
    figs = src / "figures" / "identify"
    if how == "file-link":
        (figs / "leak.png").symlink_to(secret / "leak.png")
        return figs / "leak.png"
    if how == "folder-link":
        shutil.rmtree(figs)
        figs.symlink_to(secret)
        return figs
    if how == "fifo":
        os.mkfifo(figs / "x.png")
        return figs / "x.png"
    (src / "identify.md").unlink()  # "summary-link"
    (src / "identify.md").symlink_to(secret / "id_rsa")
    return src / "identify.md"


def _leaked(folder: Path) -> bool:
    return any(SECRET in p.read_bytes() for p in folder.rglob("*") if p.is_file())


HOW = ["file-link", "folder-link", "fifo", "summary-link"]


@pytest.mark.parametrize("how", HOW)
def test_inputs_from_copies_only_regular_files_inside_the_source(cli, source, secret, how):
    named = _plant(source, secret, how)
    dst = source.parent / "dst"
    args = ("run-all", "quick", "--from", "tune", "--until", "tune", "-o", str(dst))
    res = cli(*args, "--inputs-from", str(source), "-q")
    assert res.exit_code == 3, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(named) in lines[0] and "refused" in lines[0], lines
    assert not dst.exists() or not _leaked(dst)


@pytest.mark.parametrize("how", ["file-link", "folder-link", "fifo"])
def test_report_embeds_only_regular_files_inside_the_output_folder(cli, source, secret, how):
    named = _plant(source, secret, how)
    res = cli("report", "quick", "-o", str(source), "--force", "-q")
    assert res.exit_code == 3, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(named) in lines[0], lines
    html = (source / "report.html").read_bytes()
    assert SECRET not in html and b"LS0tLS1CRUdJTiBPUEVOU1NI" not in html  # nor in base64


@pytest.mark.parametrize("command", ["runs", "compare"])
def test_runs_and_compare_refuse_an_artefact_leading_out(cli, source, quick_run, tmp_path, command):
    outside = tmp_path / "outside.h5"
    shutil.copy(source / "sizing.h5", outside)
    (source / "extra.h5").symlink_to(outside)
    args = (str(source), str(quick_run.out)) if command == "compare" else (str(source),)
    res = cli(command, *args)
    assert res.exit_code == 3, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "extra.h5" in lines[0] and "outside" in lines[0], lines


def test_a_folder_walk_lists_regular_entries_and_enters_no_linked_folder(tmp_path, secret):
    top = tmp_path / "top"
    (top / "a" / "b").mkdir(parents=True)
    (top / "a" / "b" / "x.h5").write_bytes(b"x")
    (top / "link").symlink_to(secret)
    assert artefacts.walk(top) == [top / "a" / "b" / "x.h5", top / "link"]
    with pytest.raises(ArtefactError, match="more than 2 files"):
        artefacts.walk(top, entries=2)


def _deep(folder: Path, levels: int) -> Path:
    """Nest ``levels`` folders in ``folder`` (without recursion); return the deepest."""
    here = folder
    for _ in range(levels):
        here = here / "d"
        os.mkdir(here)
    return here


def _undeep(folder: Path) -> None:
    """Remove what :func:`_deep` made, deepest first (``shutil.rmtree`` recurses)."""
    levels = []
    here = folder / "d"
    while here.is_dir():
        levels.append(here)
        here = here / "d"
    for p in reversed(levels):
        p.rmdir()


@pytest.mark.parametrize(
    "command",
    [
        ("runs", "{out}"),
        ("compare", "{out}", "{quick}"),
        ("show", "{out}/sizing.h5", "--json"),
        ("report", "quick", "-o", "{out}", "--force"),
        ("run-all", "quick", "-o", "{out}"),
    ],
    ids=["runs", "compare", "show-json", "report-force", "no-op-run-all"],
)
def test_a_1500_level_tree_is_one_line(cli, source, quick_run, command):
    _deep(source, 1500)
    try:
        args = [a.format(out=source, quick=quick_run.out) for a in command]
        res = cli(*args)
    finally:
        _undeep(source)
    assert "Traceback" not in res.output and "internal error" not in res.stderr, res.output
    if command[0] == "show":  # reads one artefact: the tree is not its business
        assert res.exit_code == 0, res.output
        return
    assert res.exit_code == 3, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "nested more than" in lines[0], lines
