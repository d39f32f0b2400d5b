"""Shared fixtures: a CLI runner, manifests written into a temporary folder, and the runs
that many tests read (made once per test session, even when pytest-xdist's workers share it).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import pytest
import yaml
from typer.testing import CliRunner

matplotlib.use("Agg")

from hydrocli.cli import app  # noqa: E402
from hydrocli.manifest import ControllerConfig, builtin_path  # noqa: E402
from hydrocli.stages import params as _stage_params  # noqa: E402, F401  (manifest.load's stages)


def pytest_collection_modifyitems(config, items) -> None:
    """Under pytest-xdist, the long end-to-end runs (the ``slow`` marker) go first, each to
    the next free worker (``--maxschedchunk=1``): the workers then finish together instead
    of one of them starting a long run last.  Of those, the ones that read the session's
    quick run come first, so it is made while the other workers start on the benches (not
    later, with a worker waiting for it)."""
    if hasattr(config, "workerinput"):  # a worker: every worker sorts the same way
        items.sort(
            key=lambda item: (
                item.get_closest_marker("slow") is None,
                "quick_run" not in item.fixturenames,
            )
        )


@pytest.fixture
def cli():
    """Invoke the real CLI: ``cli("run-all", str(path))`` -> click Result."""
    runner = CliRunner()

    def invoke(*args: str):
        return runner.invoke(app, list(args), catch_exceptions=False)

    return invoke


#: Python's own report of a KeyboardInterrupt raised inside a finaliser (a weakref callback,
#: a ``__del__``), which it swallows: a signal lands there by chance; hydrocli remembers it
#: and still exits 130 (test_an_interrupt_swallowed_by_a_finaliser_still_exits_130).
SWALLOWED_INTERRUPT = re.compile(
    r"Exception ignored in: [^\n]*\nTraceback \(most recent call last\):\n"
    r"(?:[ \t][^\n]*\n)*KeyboardInterrupt:?[^\n]*\n"
)


def without_swallowed_interrupts(stderr: str) -> str:
    """``stderr`` less Python's reports of swallowed interrupts (:data:`SWALLOWED_INTERRUPT`):
    what is left is hydrocli's own output, which never holds a traceback."""
    return SWALLOWED_INTERRUPT.sub("", stderr)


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


@contextlib.contextmanager
def _exclusive(lock: Path) -> Iterator[None]:
    """Hold an exclusive lock on the file ``lock`` (other processes wait for it)."""
    with open(lock, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def shared_folder(tmp_path_factory, name: str, make: Callable[[Path], None]) -> Path:
    """A folder that ``make`` fills once per test session, then only read.

    Under pytest-xdist every worker has its own base temporary folder inside the session's;
    the folder is made there, in the session's, by the first worker that asks, under a file
    lock: the others wait for it and read the same folder (pytest-xdist's recipe for
    session-scoped data).  Read it, never change it: copy it (``shutil.copytree``) first.

    Parameters
    ----------
    tmp_path_factory : pytest.TempPathFactory
    name : str
        The folder's name, unique in the session.
    make : callable
        ``make(folder)`` writes into the (empty) folder; an exception leaves nothing made,
        so the next worker that asks tries again (and fails the same way).

    Returns
    -------
    pathlib.Path
    """
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the session's, shared by its workers
    folder, done = root / "shared" / name, root / "shared" / f"{name}.done"
    folder.parent.mkdir(exist_ok=True)
    with _exclusive(root / "shared" / f"{name}.lock"):
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            make(folder)
            done.touch()
    return folder


@dataclass(frozen=True)
class QuickRun:
    """The output folder of a run-all of the quick manifest, what it printed, and how long
    it took [s]."""

    out: Path
    stdout: str
    seconds: float


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory) -> QuickRun:
    """One run-all of the built-in quick manifest for the whole session.

    Shared by the end-to-end tests (and by pytest-xdist's workers, :func:`shared_folder`):
    read it, never change it -- copy the folder (``shutil.copytree``) to alter anything.
    """

    def make(folder: Path) -> None:
        started = time.monotonic()
        res = CliRunner().invoke(
            app, ["run-all", "quick", "--output", str(folder / "out")], catch_exceptions=False
        )
        assert res.exit_code == 0, res.output
        info = {"stdout": res.stdout, "seconds": time.monotonic() - started}
        (folder / "run.json").write_text(json.dumps(info))

    folder = shared_folder(tmp_path_factory, "quick_run", make)
    info = json.loads((folder / "run.json").read_text())
    return QuickRun(folder / "out", info["stdout"], info["seconds"])


@dataclass(frozen=True)
class QuickPaperReport:
    """A copy of the session's quick run, reported for the quick manifest plus
    ``reference: paper``: the folder, its manifest, and the first build's verdict counts."""

    out: Path
    manifest_path: Path
    comparisons: dict[str, int]


@pytest.fixture(scope="session")
def quick_paper_report(quick_run, tmp_path_factory) -> QuickPaperReport:
    """The quick run's artefacts reported against the paper, once for the session (shared
    like :func:`quick_run`): read it, never change it."""
    from hydrocli import manifest, report

    def make(folder: Path) -> None:
        shutil.copytree(quick_run.out, folder / "out")
        data = load_builtin()
        data["reference"] = "paper"
        (folder / "quick_paper.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
        m = manifest.load(folder / "quick_paper.yaml").with_output(folder / "out")
        built = report.build(m)
        assert built.rebuilt
        (folder / "built.json").write_text(json.dumps(built.comparisons))

    folder = shared_folder(tmp_path_factory, "quick_paper_report", make)
    comparisons = json.loads((folder / "built.json").read_text())
    return QuickPaperReport(folder / "out", folder / "quick_paper.yaml", comparisons)


#: The paper's PID (Eq. 19), stated: a controller section without gains is designed from the
#: bench, so tests that mean the paper's loop say so.
PAPER_GAINS = {"kp": 9.0, "ki": 0.9, "kd": 0.2, "output_limit": 24.0}
PAPER_PID = ControllerConfig(**PAPER_GAINS)
