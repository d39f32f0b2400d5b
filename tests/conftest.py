"""Shared fixtures: a CLI runner and manifests written into a temporary folder."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pytest
import yaml
from typer.testing import CliRunner

matplotlib.use("Agg")

from hydrocli.cli import app  # noqa: E402
from hydrocli.manifest import builtin_path  # noqa: E402


@pytest.fixture
def cli():
    """Invoke the real CLI: ``cli("run-all", str(path))`` -> click Result."""
    runner = CliRunner()

    def invoke(*args: str):
        return runner.invoke(app, list(args), catch_exceptions=False)

    return invoke


def load_builtin(name: str = "quick") -> dict:
    return yaml.safe_load(builtin_path(name).read_text())


@pytest.fixture
def write_manifest(tmp_path: Path):
    """Write a manifest dict (default: the built-in quick one) to tmp_path; return its path."""

    def write(data: dict | None = None, name: str = "m.yaml", text: str | None = None) -> Path:
        p = tmp_path / name
        if text is None:
            data = load_builtin() if data is None else data
            data.setdefault("output", "out")
            text = yaml.safe_dump(data, sort_keys=False)
        p.write_text(text)
        return p

    return write
