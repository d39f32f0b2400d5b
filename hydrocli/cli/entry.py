"""The ``hydrocli`` command's way in: ``run-all --force STAGE``, guarded standard streams,
and the exit code (130 after a signal, 141 when stdout's reader went away)."""

from __future__ import annotations

import difflib
import errno
import os
import sys
from pathlib import Path
from typing import Any, TextIO

import typer
from typer._click import ClickException  # typer's own click: its usage errors

from hydrocli import interrupts, stages
from hydrocli.cli.common import SAID, OutputFailed, app, err, error_json, output_failed
from hydrocli.errors import EXIT_FAILED, EXIT_INTERRUPTED


def _rewrite_force(argv: list[str]) -> list[str]:
    """``run-all --force STAGE`` / ``--force=STAGE`` -> ``--force-stage STAGE``.

    ``--force`` alone (or followed by a manifest path or another option) forces every stage;
    a word after it that is no manifest but close to a stage name is taken for a mistyped
    stage, so that ``run_all`` says which stage was meant.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a.startswith("--force="):
            out += [f"--force-stage={s}" for s in a.split("=", 1)[1].split(",") if s]
        elif a == "--force" and i + 1 < len(argv) and _names_a_stage(argv[i + 1]):
            out += ["--force-stage", argv[i + 1]]
            i += 1
        else:
            out.append(a)
        i += 1
    return out


def _names_a_stage(word: str) -> bool:
    names = [stages.cli_name(n) for n in stages.NAMES]
    if word in names or word in stages.NAMES:
        return True
    # start-up boundary: run-all reads a manifest anyway
    from hydrocli.manifest import BUILTIN

    if word.startswith("-") or word in BUILTIN or Path(word).exists():
        return False
    return bool(difflib.get_close_matches(stages.cli_name(word), names, n=1))


class _Guarded:
    """A standard stream whose failed writes (closed at start, a full device, its reader gone)
    raise :class:`OutputFailed` (stdout) or are dropped (stderr: nowhere left to say so);
    after a failure, writes are dropped."""

    def __init__(self, stream: TextIO | None, raises: bool):
        self._stream = stream
        self._raises = raises
        self.failed = False
        self.encoding = getattr(stream, "encoding", None) or "utf-8"
        self.errors = getattr(stream, "errors", None) or "strict"

    def _fail(self, code: int | None) -> None:
        self.failed = True
        if self._raises:
            raise OutputFailed(code)

    def write(self, text: str) -> int:
        if not isinstance(text, str):
            raise TypeError("a text stream")  # click probes for a binary stream this way
        if self.failed or not text:  # click probes with "": not a write
            return len(text)
        if self._stream is None:
            self._fail(errno.EBADF)
            return len(text)
        try:
            return self._stream.write(text)
        except OSError as exc:
            self._fail(exc.errno)
            return len(text)

    def flush(self) -> None:
        if self._stream is None or self.failed:
            return
        try:
            self._stream.flush()
        except OSError as exc:
            self._fail(exc.errno)

    def isatty(self) -> bool:
        return self._stream is not None and not self.failed and self._stream.isatty()

    def fileno(self) -> int:
        if self._stream is None:
            raise OSError(errno.EBADF, "closed at start")
        return self._stream.fileno()

    def __getattr__(self, name: str) -> Any:
        if name == "_stream":  # not set yet (a copy being made): no recursion
            raise AttributeError(name)
        return getattr(self._stream, name)


def _guard_streams() -> None:
    """stdout and stderr as :class:`_Guarded` streams.  A standard descriptor closed at start
    (``1>&-``) is opened on /dev/null first, so that no file the run opens takes its number
    (and a child process's output); writing stdout still fails, as it should."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            os.open(os.devnull, os.O_RDWR)  # the lowest free descriptor: this one
    sys.stdout = _Guarded(sys.stdout, raises=True)  # type: ignore[assignment]
    sys.stderr = _Guarded(sys.stderr, raises=False)  # type: ignore[assignment]


def _invoke(args: list[str]) -> int:
    """Run the command line; a usage error is printed here (and, under ``--json``, also as
    a JSON object on stdout)."""
    try:
        result = typer.main.get_command(app).main(args, prog_name="hydrocli", standalone_mode=False)
    except ClickException as exc:
        exc.show()
        if "--json" in args:
            error_json(exc.format_message(), exc.exit_code, "UsageError")
        return exc.exit_code
    except typer.Abort:
        err("aborted")
        return EXIT_FAILED
    return result if isinstance(result, int) else 0


def main() -> None:
    """The ``hydrocli`` command: exit 130 whenever a SIGINT/SIGTERM arrived, even one whose
    KeyboardInterrupt a finaliser swallowed (then without interpreter shutdown); a stdout
    that cannot be written ends the command with its code, never a traceback."""
    interrupts.install()
    _guard_streams()
    args = sys.argv[1:]
    if args[:1] == ["run-all"]:
        args = _rewrite_force(args)
    try:
        code = _invoke(args)
        sys.stdout.flush()  # here, not at interpreter exit, so that a failure is reported
    except OutputFailed as exc:
        code = output_failed(exc)
    except KeyboardInterrupt:  # outside a command (typer turns one inside parsing into 130)
        code = EXIT_INTERRUPTED
    if code == EXIT_INTERRUPTED or interrupts.requested():
        said = code == EXIT_INTERRUPTED and SAID  # the command's own line said it
        interrupts.exit_now(None if said else "interrupted")
    interrupts.finished()
    raise SystemExit(code)
