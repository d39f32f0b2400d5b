"""A stage's figures drawn by two processes: this one and one helper process.

Drawing a figure is matplotlib's Python code (ticks, text, layout: ~0.1-0.5 s each), so a
stage with several figures keeps one core busy while the other waits.  :func:`render` hands
figures one at a time to a helper process (``python -m hydrocli.figure_helper``, started on
first use and kept for the life of this process) and draws the others here, whichever side
is free takes the next one.  A figure is pickled to the helper and drawn there by the same
:func:`hydrocli.artefacts.figure_bytes`, so its bytes do not depend on which side drew it
(the tests compare both).

It is used only while a core is idle (:func:`idle_core`: the load average); on a busy
machine everything is drawn here.  The helper is only an accelerator: it ignores Ctrl-C (the
parent handles it), writes no file (the caller writes the bytes, before its artefact), has
no output (stdout is the pipe, stderr goes nowhere) and inherits no descriptor but its pipes
(so never the output folder's lock).  It exits when its input pipe closes, which the kernel
does when this process ends in any way, SIGKILL included.  Any failure (it cannot start,
dies, cannot pickle a figure) stops using it and the remaining figures are drawn here: same
bytes, only slower.
"""

from __future__ import annotations

import atexit
import os
import pickle
import select
import signal
import subprocess
import sys
import threading
from collections import deque
from pathlib import Path
from typing import IO, Any

from hydrocli import artefacts

__all__ = ["ENABLED", "idle_core", "start", "render", "close"]

#: Whether :func:`render` may use the helper process (tests switch it off to compare).
ENABLED = True
_HEADER = 8  # bytes of a message's length prefix
_READY = b"R"  # the helper's first byte: imports done, waiting for figures


def render(
    figs: dict[str, Any], formats: dict[str, tuple[str, ...]]
) -> dict[str, dict[str, bytes]]:
    """Each figure's bytes in each of its formats, drawn here and in the helper process.

    Parameters
    ----------
    figs : dict of str to matplotlib.figure.Figure
        Figure name -> figure (the name seeds an SVG's element ids, as
        :func:`hydrocli.artefacts.save_figure` does with the file name).
    formats : dict of str to tuple of str
        Figure name -> formats (``"png"``, ``"svg"``, ``"pdf"``).

    Returns
    -------
    dict of str to dict of str to bytes
        Figure name -> format -> bytes, in the order of ``figs``.
    """
    todo = deque(figs)
    done: dict[str, dict[str, bytes]] = {}
    lock = threading.Lock()
    helper = _helper() if len(figs) > 1 else None
    if helper is not None and not helper.ready():
        helper = None  # still starting: never wait for it, draw them all here this time
    thread = None
    if helper is not None:
        thread = threading.Thread(
            target=_feed, args=(helper, figs, formats, todo, done, lock), daemon=True
        )
        thread.start()
    try:
        while True:
            with lock:
                if not todo:
                    break
                name = todo.pop()  # from the back: the helper takes from the front
            done[name] = _draw(figs[name], formats[name], name)
        if thread is not None:
            thread.join()
        while todo:  # the helper failed on its last one
            name = todo.pop()
            done[name] = _draw(figs[name], formats[name], name)
    except BaseException:
        close()  # interrupted: stop the helper at once (its figure is not wanted)
        raise
    return {name: done[name] for name in figs}


def _draw(fig: Any, formats: tuple[str, ...], salt: str) -> dict[str, bytes]:
    return {fmt: artefacts.figure_bytes(fig, fmt, salt=salt) for fmt in formats}


def _feed(
    helper: _Helper,
    figs: dict[str, Any],
    formats: dict[str, tuple[str, ...]],
    todo: deque[str],
    done: dict[str, dict[str, bytes]],
    lock: threading.Lock,
) -> None:
    """Thread: give the helper the next figure until none is left or it fails."""
    while True:
        with lock:
            if not todo:
                return
            name = todo.popleft()
        try:
            done[name] = helper.draw(figs[name], formats[name], name)
        except Exception:  # noqa: BLE001 - any failure: the figure is drawn here instead
            with lock:
                todo.appendleft(name)
            _FAILED.append(True)  # not again in this process
            close()
            return


class _Helper:
    """The helper process and its two pipes."""

    def __init__(self) -> None:
        root = str(Path(artefacts.__file__).resolve().parents[1])  # this very hydrocli
        path = os.environ.get("PYTHONPATH")
        env = {**os.environ, "PYTHONPATH": root + (os.pathsep + path if path else "")}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hydrocli.figure_helper"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=env,
            close_fds=True,
        )
        self._ready = False

    def ready(self) -> bool:
        """Whether it has started (its imports done), without waiting for it."""
        assert self.proc.stdout is not None
        if not self._ready and select.select([self.proc.stdout], [], [], 0)[0]:
            if self.proc.stdout.read(1) != _READY:
                _FAILED.append(True)
                close()
                return False
            self._ready = True
        return self._ready

    def draw(self, fig: Any, formats: tuple[str, ...], salt: str) -> dict[str, bytes]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        if not self._ready and _exactly(self.proc.stdout, 1) != _READY:
            raise RuntimeError("figure helper: it did not start")
        self._ready = True
        _send(self.proc.stdin, pickle.dumps((fig, formats, salt), pickle.HIGHEST_PROTOCOL))
        reply = pickle.loads(_receive(self.proc.stdout))
        if not isinstance(reply, dict):
            raise RuntimeError(f"figure helper: {reply}")
        return reply

    def stop(self) -> None:
        self.proc.kill()
        self.proc.wait()
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                pipe.close()


_HELPERS: list[_Helper] = []
_FAILED: list[bool] = []


def start() -> None:
    """Start the helper process now (if it may run), so that it is ready when figures come.

    The runner calls this before a stage with figures runs: the helper's start-up (an
    interpreter, numpy, matplotlib) overlaps the stage's computation.
    """
    _helper()


def idle_core() -> bool:
    """Whether a core is free for the helper: the 1-minute load average (this process's own
    1.0 included) is at least half a core below the cores this process may use.

    On a busy machine a second process only competes for the same cores (and pickling the
    figures costs ~15 % more CPU in all), so the figures are drawn here alone, like
    ``make -l``.

    Returns
    -------
    bool
    """
    cores = len(os.sched_getaffinity(0))
    return cores >= 2 and os.getloadavg()[0] < cores - 0.5


def _helper() -> _Helper | None:
    """The running helper, started on first use; None when off, failed or no core is idle."""
    if not ENABLED or _FAILED or not idle_core():
        return None
    if not _HELPERS:
        try:
            _HELPERS.append(_Helper())
        except OSError:
            _FAILED.append(True)
            return None
    return _HELPERS[0]


@atexit.register
def close() -> None:
    """Stop the helper process (if any); :func:`render` then draws everything here."""
    while _HELPERS:
        _HELPERS.pop().stop()


def _send(pipe: IO[bytes], data: bytes) -> None:
    pipe.write(len(data).to_bytes(_HEADER, "little") + data)
    pipe.flush()


def _receive(pipe: IO[bytes]) -> bytes:
    n = int.from_bytes(_exactly(pipe, _HEADER), "little")
    return _exactly(pipe, n)


def _exactly(pipe: IO[bytes], n: int) -> bytes:
    data = pipe.read(n)
    if len(data) != n:
        raise EOFError("figure helper: the pipe closed")
    return data


def _serve() -> None:
    """The helper's loop: a pickled (figure, formats, salt) in, its bytes (or why not) out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the group: the parent acts
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    import matplotlib.backends.backend_agg  # noqa: F401 - what every figure needs, loaded now
    import matplotlib.figure  # noqa: F401

    out.write(_READY)
    out.flush()
    while True:
        try:
            fig, formats, salt = pickle.loads(_receive(inp))
        except EOFError:  # the parent is gone or done
            return
        try:
            reply: Any = _draw(fig, formats, salt)
        except Exception as exc:  # noqa: BLE001 - reported to the parent, which draws it
            reply = f"{type(exc).__name__}: {exc}"
        _send(out, pickle.dumps(reply, pickle.HIGHEST_PROTOCOL))


if __name__ == "__main__":
    _serve()
