"""A stage's figures drawn by two processes: this one and one helper process.

Drawing a figure is matplotlib's Python code (ticks, text, layout: ~0.1-0.5 s each), so a
stage with several figures keeps one core busy while the other waits.  :func:`render` hands
figures one at a time to a helper process (``python -m hydrocli.figure_helper``, started on
first use and kept for the life of this process) and draws the others here, whichever side
is free takes the next one.  A figure is pickled to the helper and drawn there by the same
:func:`hydrocli.artefacts.figure_bytes`, so its bytes do not depend on which side drew it
(the tests compare both).

It is used only while a core is idle (:func:`idle_core`: the load average); on a busy
machine everything is drawn here (``$HYDROCLI_FIGURE_HELPER`` overrides: :data:`MODE_VARIABLE`).
The helper is only an accelerator: it ignores Ctrl-C (the parent handles it), writes no
file (the caller writes the bytes, before its artefact), has no output (stdout is the pipe,
stderr goes nowhere) and inherits no descriptor but its pipes (so never the output folder's
lock).  It exits when its input pipe closes, which the kernel
does when this process ends in any way, SIGKILL included.  Any failure (it cannot start,
dies, cannot pickle a figure) stops using it and the remaining figures are drawn here: same
bytes, only slower.

A whole stage's figures can also go to the helper while this process goes on with the next
stage (:func:`submit`): the helper reads the stage's artefact from its temporary file, makes
the figures (``figures(artefact)``) and draws them; the runner renames the artefact into place
only once their bytes are written (:meth:`StageJob.result`), so a kill still never leaves an
artefact without its figures.  Jobs go to the helper in order; a job it has not started yet
can be taken back (:meth:`StageJob.take_back`) and drawn here, by a caller that would
otherwise wait, and while one is waiting (:func:`backlog`) the runner draws the next stage's
figures here: both processes draw when the figures take longer than the computation.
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
from hydrocli.stages.plotting import ZOOMABLE
from hydrocli.stages.registry import STAGES

__all__ = [
    "ENABLED",
    "MODE_VARIABLE",
    "idle_core",
    "start",
    "wanted_formats",
    "render",
    "stage_files",
    "StageJob",
    "submit",
    "backlog",
    "close",
]

#: Whether :func:`render` may use the helper process (tests switch it off to compare).
ENABLED = True
#: ``never``: no helper process; ``always``: one even on a busy machine (benchmarks, tests
#: of the overlap); ``auto`` (default): only while a core is idle (:func:`idle_core`).
MODE_VARIABLE = "HYDROCLI_FIGURE_HELPER"
_HEADER = 8  # bytes of a message's length prefix
_READY = b"R"  # the helper's first byte: imports done, waiting for figures


def wanted_formats(
    stage: str, names: Any, formats: tuple[str, ...] = ()
) -> dict[str, tuple[str, ...]]:
    """The formats each figure of a stage is written in: PNG (the report embeds it), those
    asked for (``--figure-format``), and SVG for the zoomable ones (the report embeds that).

    Parameters
    ----------
    stage : str
        Stage name.
    names : iterable of str
        Its figures' names.
    formats : tuple of str, optional
        Further formats (``"svg"``, ``"pdf"``).

    Returns
    -------
    dict of str to tuple of str
        Figure name -> formats, PNG first.
    """

    zoomable = ZOOMABLE.get(stage, ())
    return {
        name: tuple(dict.fromkeys(("png", *formats, *(("svg",) if name in zoomable else ()))))
        for name in names
    }


def stage_files(
    stage: str, module: Any, art: Any, formats: tuple[str, ...] = ()
) -> dict[str, dict[str, bytes]]:
    """A stage's figures made from its artefact and drawn (with the helper, if it is free).

    Parameters
    ----------
    stage : str
        Stage name.
    module : module
        The stage's module (its ``figures(artefact)`` makes them).
    art : hydrocli.artefacts.Artefact
        The stage's artefact.
    formats : tuple of str, optional
        Further formats besides PNG (:func:`wanted_formats`).

    Returns
    -------
    dict of str to dict of str to bytes
        Figure name -> format -> bytes.
    """
    figs = module.figures(art)
    return render(figs, wanted_formats(stage, figs, formats))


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
    helper = _helper() if len(figs) > 1 and not _busy() else None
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
        root = str(Path(artefacts.__file__).resolve().parents[2])  # this very hydrocli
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
        return self.ask(("figure", fig, formats, salt))

    def ask(self, request: tuple[Any, ...]) -> dict[str, Any]:
        """Send one request, wait for its reply (a dict; anything else is why it failed)."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        if not self._ready and _exactly(self.proc.stdout, 1) != _READY:
            raise RuntimeError("figure helper: it did not start")
        self._ready = True
        _send(self.proc.stdin, pickle.dumps(request, pickle.HIGHEST_PROTOCOL))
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
    mode = os.environ.get(MODE_VARIABLE, "auto")
    if not ENABLED or _FAILED or mode == "never" or (mode != "always" and not idle_core()):
        return None
    if not _HELPERS:
        try:
            _HELPERS.append(_Helper())
        except OSError:
            _FAILED.append(True)
            return None
    return _HELPERS[0]


class StageJob:
    """A stage's figures, drawn by the helper process from the artefact's temporary file.

    Parameters
    ----------
    stage : str
        Stage name.
    path : pathlib.Path
        The artefact as written so far (its temporary file), which the helper reads.
    destination : pathlib.Path
        Where the artefact will be (the artefact's ``path`` while its figures are made).
    formats : tuple of str
        Further formats besides PNG (:func:`wanted_formats`).
    """

    def __init__(self, stage: str, path: Path, destination: Path, formats: tuple[str, ...]) -> None:
        self.request = ("stage", stage, str(path), str(destination), tuple(formats))
        self.files: dict[str, dict[str, bytes]] | None = None
        self.done = threading.Event()

    def take_back(self) -> bool:
        """Withdraw the job if the helper has not started it (the caller then draws it).

        Returns
        -------
        bool
            True if it was withdrawn: :meth:`result` is None at once.
        """
        with _JOBS_CHANGED:
            if self not in _JOBS:
                return False
            _JOBS.remove(self)
        self.done.set()
        return True

    def result(self) -> dict[str, dict[str, bytes]] | None:
        """Wait for the helper to finish the job.

        Returns
        -------
        dict of str to dict of str to bytes or None
            Figure name -> format -> bytes, or None when the helper did not draw them (it
            failed, was stopped, or the job was taken back): draw them here then.
        """
        self.done.wait()
        return self.files


_JOBS: deque[StageJob] = deque()  # submitted, not yet sent to the helper
_JOBS_CHANGED = threading.Condition()
_ACTIVE: list[StageJob] = []  # the job the helper is drawing now
_DISPATCHER: list[threading.Thread] = []


def submit(
    stage: str, path: Path, destination: Path, formats: tuple[str, ...] = ()
) -> StageJob | None:
    """Queue a stage's figures for the helper process, without waiting.

    Parameters
    ----------
    stage : str
        Stage name (its module is ``hydrocli.stages.<stage>``: the helper imports it).
    path : pathlib.Path
        The artefact's temporary file, complete (it is not changed until the job is done).
    destination : pathlib.Path
        Where the artefact will be.
    formats : tuple of str, optional
        Further formats besides PNG.

    Returns
    -------
    StageJob or None
        None when the helper may not be used now (off, failed, no idle core): draw here.
    """
    if _helper() is None:
        return None
    job = StageJob(stage, path, destination, formats)
    with _JOBS_CHANGED:
        _JOBS.append(job)
        _JOBS_CHANGED.notify_all()
        if not _DISPATCHER or not _DISPATCHER[0].is_alive():
            _DISPATCHER[:] = [threading.Thread(target=_dispatch, daemon=True)]
            _DISPATCHER[0].start()
    return job


def backlog() -> int:
    """Stage jobs submitted and not yet started by the helper.

    Returns
    -------
    int
        A caller with figures of its own draws them itself while this is not 0: the helper
        has work enough, and both processes draw.
    """
    with _JOBS_CHANGED:
        return len(_JOBS)


def _busy() -> bool:
    """Whether stage jobs hold the helper (then :func:`render` draws alone)."""
    with _JOBS_CHANGED:
        return bool(_JOBS or _ACTIVE)


def _dispatch() -> None:
    """Thread: send the queued stage jobs to the helper one by one, in order."""
    while True:
        with _JOBS_CHANGED:
            while not _JOBS:
                if not _JOBS_CHANGED.wait(timeout=30):  # idle: the thread ends
                    if not _JOBS:
                        _DISPATCHER.clear()
                        return
            job = _JOBS.popleft()
            _ACTIVE.append(job)
        helper = _HELPERS[0] if _HELPERS and not _FAILED else None
        try:
            job.files = helper.ask(job.request) if helper is not None else None
        except Exception:  # noqa: BLE001 - any failure: the caller draws them here
            if helper in _HELPERS:  # it failed (not stopped by close()): not used again
                _FAILED.append(True)
                close()
        finally:
            with _JOBS_CHANGED:
                _ACTIVE.clear()
            job.done.set()


@atexit.register
def close() -> None:
    """Stop the helper process (if any); :func:`render` then draws everything here, and the
    stage jobs still queued come back to their callers undrawn."""
    with _JOBS_CHANGED:
        queued = list(_JOBS)
        _JOBS.clear()
    for job in queued:
        job.done.set()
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


def _answer(request: tuple[Any, ...]) -> Any:
    """A figure's bytes, or a stage's figures' bytes made from its artefact's file."""
    if request[0] == "figure":
        _, fig, formats, salt = request
        return _draw(fig, formats, salt)
    _, stage, path, destination, extra = request

    art = artefacts.read(Path(path), stage)
    art.path = Path(destination)
    figs = STAGES[stage].figures(art)
    wanted = wanted_formats(stage, figs, extra)
    return {name: _draw(fig, wanted[name], name) for name, fig in figs.items()}


def _serve() -> None:
    """The helper's loop: a pickled request in (:func:`_answer`), its bytes (or why not) out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the group: the parent acts
    inp, out = sys.stdin.buffer, sys.stdout.buffer

    out.write(_READY)
    out.flush()
    while True:
        try:
            request = pickle.loads(_receive(inp))
        except EOFError:  # the parent is gone or done
            return
        try:
            reply: Any = _answer(request)
        except Exception as exc:  # noqa: BLE001 - reported to the parent, which draws it
            reply = f"{type(exc).__name__}: {exc}"
        _send(out, pickle.dumps(reply, pickle.HIGHEST_PROTOCOL))


if __name__ == "__main__":
    _serve()
