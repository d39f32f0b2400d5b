"""What a run prints on stderr: why each stage runs, how it ended, and progress bars on a
terminal (the CLI's :class:`~hydrocli.runner.Reporter`)."""

from __future__ import annotations

import functools
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import typer
from rich.console import Console
from rich.progress import Progress

from hydrocli import runner, stages
from hydrocli.outputs import null_progress

__all__ = ["ConsoleReporter"]


class ConsoleReporter(runner.Reporter):
    """Prints why each stage runs, and progress bars when stderr is a terminal."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.bars = not quiet and sys.stderr.isatty()

    def stage_start(self, stage: str, reason: str) -> None:
        """One line: the stage and why it runs."""
        if not self.quiet:
            typer.echo(f"> {stages.cli_name(stage)}: running ({reason})", err=True)

    def stage_done(self, run: runner.StageRun) -> None:
        """One line: up to date, or how long it took and where its artefact is."""
        if self.quiet:
            return
        name = stages.cli_name(run.stage)
        if run.action == "skipped":
            typer.echo(f"  {name}: up to date", err=True)
        else:
            typer.echo(f"  {name}: done in {run.seconds:.2f} s -> {run.artefact}", err=True)

    @contextmanager
    def progress(self, description: str, total: int) -> Iterator[Any]:
        """A progress bar on a terminal, else nothing."""
        if not self.bars:
            with null_progress(description, total) as task:
                yield task
            return
        with Progress(transient=True, console=_stderr_console()) as bar:
            task_id = bar.add_task(description, total=total)

            class _Task:
                def advance(self, n: int = 1) -> None:
                    bar.advance(task_id, n)

            yield _Task()


@functools.lru_cache(maxsize=1)
def _stderr_console() -> Console:
    return Console(stderr=True)
