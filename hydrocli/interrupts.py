"""Ctrl-C and SIGTERM: one behaviour from the CLI's first instant to its exit.

:func:`install` (called before anything heavy is imported) makes SIGINT and SIGTERM raise
:class:`KeyboardInterrupt` in the main thread, so cleanup code runs and the exit code is 130
wherever the signal lands (start-up, a stage, the report).  A second signal exits at once
after the quick cleanups registered with :func:`on_second_signal` (the OS lock itself goes
with the process).  An interrupt swallowed inside a finaliser (where Python would print
"Exception ignored" and a traceback) is remembered: :func:`check` re-raises it and
:func:`requested` lets the CLI exit 130 instead of 0.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

from hydrocli.errors import EXIT_INTERRUPTED

__all__ = [
    "install",
    "requested",
    "check",
    "on_second_signal",
    "exit_now",
    "installed",
    "finished",
]

EXIT_CODE = EXIT_INTERRUPTED
_state = {"signals": 0, "installed": False}
_cleanups: dict[int, Callable[[], None]] = {}


def install() -> None:
    """Route SIGINT and SIGTERM to :func:`_handler` (main thread only; idempotent)."""
    if _state["installed"] or threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _handler)
    sys.unraisablehook = _unraisable
    _state["installed"] = True


def _unraisable(info: Any) -> None:
    """Keep Python from printing a traceback for an interrupt raised inside a finaliser (a
    weakref callback, a ``__del__``): the signal is counted, so :func:`check` and
    :func:`requested` still end the run with 130 and one line.  Anything else is printed as
    Python prints it."""
    if isinstance(info.exc_value, KeyboardInterrupt):
        return
    sys.__unraisablehook__(info)


def installed() -> bool:
    """Whether :func:`install` has run in this process."""
    return bool(_state["installed"])


def _handler(signum: int, frame: Any) -> None:
    _state["signals"] += 1
    if _state["signals"] > 1:
        exit_now(f"{signal.Signals(signum).name} again: stopping now")
    raise KeyboardInterrupt


def finished() -> None:
    """The work is over: hold further SIGINT/SIGTERM until the process has left.

    Python restores the default handlers while it shuts down, so a signal arriving then
    would kill the process (exit -15) although its outcome is already decided; blocked,
    the signal is dropped with the process and the real exit code stands.
    """
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


def requested() -> bool:
    """Whether a SIGINT/SIGTERM has arrived (even if its KeyboardInterrupt was swallowed)."""
    return _state["signals"] > 0


def check() -> None:
    """Raise KeyboardInterrupt if a signal arrived whose exception was swallowed."""
    if requested():
        raise KeyboardInterrupt


def on_second_signal(key: int, cleanup: Callable[[], None] | None) -> None:
    """Register under ``key`` (replacing the old one), or with None drop, a quick cleanup run
    before an immediate exit."""
    if cleanup is None:
        _cleanups.pop(key, None)
    else:
        _cleanups[key] = cleanup


def exit_now(message: str | None = "interrupted") -> None:
    """Run the quick cleanups, print one line and leave with 130 without finalisation.

    Skipping interpreter shutdown is deliberate: a thread stopped mid-write (an HDF5 append)
    can hold a library lock that shutdown would wait on forever.  Artefacts are written
    atomically, so nothing half-written is left that looks valid.
    """
    for fn in list(_cleanups.values()):
        try:
            fn()
        except Exception:  # noqa: BLE001 - best effort, we are leaving
            pass
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001
            pass
    if message:
        try:
            os.write(2, f"hydrocli: error: {message}\n".encode())
        except OSError:
            pass
    os._exit(EXIT_CODE)
