"""Shared fixtures: a CLI runner and manifests written into a temporary folder."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import pytest
import yaml
from typer.testing import CliRunner

matplotlib.use("Agg")

from hydrocli.cli import app  # noqa: E402
from hydrocli.manifest import builtin_path  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def state_db(tmp_path_factory) -> Path:
    """The session's own digest cache (:mod:`hydrocli.state`), not the user's; subprocesses
    inherit it."""
    path = tmp_path_factory.mktemp("state") / "state.sqlite"
    os.environ["HYDROCLI_STATE"] = str(path)
    return path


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


@dataclass(frozen=True)
class QuickRun:
    """The output folder of a run-all of the quick manifest, and what it printed."""

    out: Path
    stdout: str


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory) -> QuickRun:
    """One run-all of the built-in quick manifest for the whole session.

    Shared by the end-to-end tests: read it, never change it -- copy the folder
    (``shutil.copytree``) to alter anything.
    """
    out = tmp_path_factory.mktemp("quick_run") / "out"
    res = CliRunner().invoke(
        app, ["run-all", "quick", "--output", str(out)], catch_exceptions=False
    )
    assert res.exit_code == 0, res.output
    return QuickRun(out, res.stdout)
