"""README's command reference matches the CLI, and the docs point only at files that exist."""

from __future__ import annotations

import re
from pathlib import Path

import typer.main

from hydrocli.cli import app

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _commands() -> dict:
    return dict(typer.main.get_command(app).commands)  # type: ignore[attr-defined]


def _reference_rows() -> list[tuple[list[str], str]]:
    section = README.split("### Command reference", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 and cells[0].startswith("`"):
            rows.append((re.findall(r"`([a-z-]+)`", cells[0]), cells[1]))
    return rows


def test_reference_lists_exactly_the_registered_commands():
    listed = [name for names, _ in _reference_rows() for name in names]
    assert sorted(listed) == sorted(_commands())


def test_options_named_in_the_reference_exist():
    commands = _commands()
    root = {o for p in typer.main.get_command(app).params for o in p.opts}
    for names, text in _reference_rows():
        for opt in re.findall(r"(--[a-z][a-z-]*)", text):
            owners = [n for n in names if opt in {o for p in commands[n].params for o in p.opts}]
            assert owners or opt in root, f"README says {names} take {opt}"


def test_example_command_lines_parse():
    """Every `hydrocli ...` line of README's Commands block names a command and its options."""
    block = README.split("## Commands", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    commands = _commands()
    for line in block.strip().splitlines():
        words = line.split("#", 1)[0].split()
        assert words[0] == "hydrocli", line
        if words[1].startswith("-"):
            continue  # hydrocli --version
        cmd = commands[words[1]]
        opts = {o for p in cmd.params for o in p.opts} | {"--help", "-h"}
        for w in words[2:]:
            if w.startswith("--"):
                assert w.split("=")[0] in opts, line


def test_docs_link_only_to_files_in_the_repository():
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = doc.read_text(encoding="utf-8")
        assert "../shared" not in text, doc
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if "://" in target:
                continue
            assert (doc.parent / target).exists(), f"{doc.name} links to missing {target}"
    assert (ROOT / "docs" / "plant-parameters.md").is_file()
