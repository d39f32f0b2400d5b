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


def load_builtin(name: str = "quick", only: tuple[str, ...] | None = None) -> dict:
    """A built-in manifest as a dict, optionally trimmed to the ``only`` stages."""
    data = yaml.safe_load(builtin_path(name).read_text())
    if only is not None:
        data["stages"] = {k: v for k, v in data["stages"].items() if k in only}
        keep = {v.get("writes") or k for k, v in data["stages"].items()}
        data["artefacts"] = {k: v for k, v in data["artefacts"].items() if k in keep}
    return data


@pytest.fixture
def write_manifest(tmp_path: Path):
    """Write a manifest dict (default: quick, sizing only) to tmp_path; return its path."""

    def write(data: dict | None = None, name: str = "m.yaml", text: str | None = None) -> Path:
        p = tmp_path / name
        if text is None:
            data = load_builtin(only=("sizing",)) if data is None else data
            data.setdefault("output", "out")
            text = yaml.safe_dump(data, sort_keys=False)
        p.write_text(text)
        return p

    return write
