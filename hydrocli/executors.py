"""Where batch simulations run: in this process, on every local core, or on a Dask cluster.

A stage splits its independent scenarios (pressure x force cells, orthogonal-array rows, Monte
Carlo draws) into batches and calls :meth:`Executor.map_batches`; each batch is one call of a
module-level (picklable) function, typically handing the whole batch to the numba-compiled
simulator.  Results come back in batch order, whatever finished first, and anything random is
drawn before batching (from ``ctx.rng``), so the artefact is byte-identical whichever executor
ran it, with however many workers.

``serial``: the calling process (numba's ``prange`` already spreads a batch over all cores).

``processes``: a :class:`concurrent.futures.ProcessPoolExecutor`, one worker per local core.
Workers start from a ``forkserver`` (``spawn`` where unavailable), never plain ``fork``: without
TBB numba's ``prange`` runs on GNU libgomp, which is not fork-safe (a child forked after the
parent ran a parallel kernel inherits a dead thread pool and numba terminates it).  The fork
server preloads hydrocli, so a worker is a cheap fork of a clean process whose machine code
comes from numba's on-disk cache.  Each task is pinned to ``threads`` numba threads (default
1), so workers x threads never oversubscribe the cores.  A worker that dies (OOM killer,
segfault) breaks the pool; the unfinished batches go to a fresh pool, up to ``retries`` times.

``dask``: a :class:`distributed.Client` on ``scheduler`` (``tcp://host:8786``); batches are
``client.map(..., retries=...)`` tasks, and a lost worker's tasks are rescheduled by the
scheduler (up to ``distributed.scheduler.allowed-failures``).  The workers need the same
hydrocli installed.

An unreachable scheduler or a lost pool is an :class:`ExecutorError` (exit 1) naming the
address; a malformed setting an :class:`~hydrocli.errors.InputError` (exit 2).  On Ctrl-C the
outstanding batches are cancelled (futures released, pool workers terminated) and the
interrupt propagates, so the runner writes nothing for the stage.
"""

from __future__ import annotations

import atexit
import contextlib
import math
import multiprocessing
import os
import signal
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import numba
from pydantic import ValidationError

from hydrocli.errors import EXIT_FAILED, HydroError, InputError
from hydrocli.manifest import ExecutorSettings
from hydrocli.manifest_yaml import pattern_message

__all__ = [
    "ExecutorError",
    "settings",
    "merge",
    "get_executor",
    "split",
    "Executor",
    "SerialExecutor",
    "local_cores",
    "ProcessExecutor",
    "shutdown",
    "connect",
    "DaskExecutor",
]

#: Batches per worker when no batch size is given: enough to balance uneven batches, few
#: enough that per-batch overhead (pickling, scheduling) stays small.
BATCHES_PER_WORKER = 4
#: Imported once into the fork server, so each worker forks with them (and numpy, scipy,
#: numba, python-control) already loaded instead of importing them per worker.
PRELOAD = (
    "hydrocli.plant.nonlinear",
    "hydrocli.control.pid",
    "hydrocli.control.bppid",
    "hydrocli.control.metrics",
    "hydrocli.doe.responses",
)


class ExecutorError(HydroError):
    """The execution engine failed: scheduler unreachable, workers lost beyond retries."""

    exit_code = EXIT_FAILED


# --------------------------------------------------------------------------- settings
def settings(options: dict[str, Any] | None = None) -> ExecutorSettings:
    """The executor settings in ``options["executor"]``: missing (serial), a kind name, a mapping
    of :class:`~hydrocli.manifest.ExecutorSettings` fields, or the model; InputError if malformed.

    Parameters
    ----------
    options : dict, optional
        The run's options.
    """
    raw = (options or {}).get("executor")
    if raw is None:
        return ExecutorSettings()
    if isinstance(raw, ExecutorSettings):
        return raw
    if isinstance(raw, str):
        raw = {"kind": raw}
    try:
        return ExecutorSettings.model_validate(dict(raw))
    except ValidationError as exc:
        first = exc.errors()[0]
        key = ".".join(["executor", *(str(p) for p in first["loc"])])
        msg = first["msg"].removeprefix("Value error, ")
        if first["type"] == "string_pattern_mismatch":
            field = ExecutorSettings.model_fields.get(str(first["loc"][-1]))
            msg = pattern_message(first, field.description if field else None)
        raise InputError(f"{key}: {msg}") from None


def merge(
    base: ExecutorSettings | None, kind: str | None = None, scheduler: str | None = None
) -> ExecutorSettings:
    """Command-line ``--executor`` / ``--scheduler`` over the manifest's ``executor:`` section.

    ``--scheduler`` alone implies ``dask``; switching kind drops settings of the old kind.

    Parameters
    ----------
    base : hydrocli.manifest.ExecutorSettings or None
        The manifest's section (default settings when None).
    kind, scheduler : str, optional
        ``--executor`` (``serial``, ``processes`` or ``dask``); ``--scheduler`` address.
    """
    base = base or ExecutorSettings()
    if kind is None and scheduler is None:
        return base
    data = base.model_dump()
    if kind is not None and kind != base.kind:
        data.update(kind=kind, scheduler=None)
    if scheduler is not None:
        data.update(kind=kind or "dask", scheduler=scheduler)
    return settings({"executor": data})


def get_executor(options: dict[str, Any] | None = None) -> Executor:
    """The executor a stage should use (the runner puts it in ``ctx.executor``); engines
    (process pools, Dask clients) are reused across the stages of a run and closed at exit.

    Parameters
    ----------
    options : dict, optional
        ``{"executor": settings}`` (see :func:`settings`).
    """
    s = settings(options)
    cls = {"serial": SerialExecutor, "processes": ProcessExecutor, "dask": DaskExecutor}[s.kind]
    return cls(s)


def split(n: int, batch_size: int) -> list[slice]:
    """Contiguous slices of ``range(n)`` of at most ``batch_size`` (>= 1) items, in order.

    Parameters
    ----------
    n, batch_size : int
        Number of items; most items per slice.
    """
    if batch_size < 1:
        raise ValueError("batch_size must be >= 1")
    return [slice(i, min(i + batch_size, n)) for i in range(0, n, batch_size)]


def _run_batch(fn: Callable[[Any], Any], batch: Any, threads: int | None) -> Any:
    """Run one batch, pinning numba to ``threads`` threads in this (worker) thread.

    ``numba.set_num_threads`` is per calling thread, so it is set on every call: Dask runs
    tasks on a thread pool, not on the thread that imported numba.
    """
    if threads is None or "numba" not in sys.modules:
        return fn(batch)

    previous = numba.get_num_threads()
    # numba.config sets its attributes from the environment at import time (untyped)
    ceiling = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    numba.set_num_threads(max(1, min(threads, ceiling)))
    try:
        return fn(batch)
    finally:
        numba.set_num_threads(previous)  # scoped to the batch: the caller's setting stays


# --------------------------------------------------------------------------- executors
class Executor:
    """Runs ``fn`` over batches of independent items and returns the results in order.

    This base class runs them serially in the calling process.

    Parameters
    ----------
    s : hydrocli.manifest.ExecutorSettings
        The executor section (workers, threads, batch size, scheduler, timeout [s]).
    """

    kind = "serial"

    def __init__(self, s: ExecutorSettings):
        self.settings = s
        self.workers = self._workers(s)
        self.threads = s.threads

    @staticmethod
    def _workers(s: ExecutorSettings) -> int:
        return 1

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def batch_size(self, n: int, suggested: int | None = None) -> int:
        """Items per batch, between 1 and ``n``: the manifest's ``batch_size``, else the
        stage's, else automatic.

        Parameters
        ----------
        n : int
            Number of items.
        suggested : int, optional
            The stage's batch size (e.g. one pressure's forces).
        """
        size = self.settings.batch_size or suggested
        if size is None:
            size = n if self.workers == 1 else math.ceil(n / (BATCHES_PER_WORKER * self.workers))
        return max(1, min(int(size), max(n, 1)))

    def map_batches(
        self,
        fn: Callable[[Any], Any],
        items: Sequence[Any] | Any,
        batch_size: int | None = None,
        progress: Any = None,
    ) -> list[Any]:
        """Call ``fn(items[a:b])`` for consecutive batches; ``fn``'s results in batch order.

        Parameters
        ----------
        fn : callable
            A module-level function (or a :func:`functools.partial` of one) taking a slice of
            ``items``; it must not draw random numbers (draw them before, into ``items``).
        items : sequence or ndarray
            Independent scenarios; sliced along the first axis.
        batch_size : int, optional
            The stage's preferred batch size (memory, vectorisation); the manifest's
            ``executor.batch_size`` overrides it.
        progress : object with ``advance(n)``, optional
            Advanced by the batch length as each batch finishes.
        """
        n = len(items)
        if n == 0:
            return []
        slices = split(n, self.batch_size(n, batch_size))
        return self._map(fn, [items[s] for s in slices], progress)

    def _map(self, fn: Callable, batches: list[Any], progress: Any) -> list[Any]:
        out = []
        for b in batches:
            out.append(_run_batch(fn, b, self.threads))
            _advance(progress, len(b))
        return out


def _advance(progress: Any, n: int) -> None:
    if progress is not None:
        progress.advance(n)


class SerialExecutor(Executor):
    """Batches one after another in the calling process (numba threads: all cores)."""

    kind = "serial"


# ---- processes
def local_cores() -> int:
    """Cores this process may run on (respects CPU affinity, e.g. ``taskset``, cgroups)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


_POOLS: dict[tuple, ProcessPoolExecutor] = {}


def _init_worker() -> None:
    # Ctrl-C goes to the whole process group; only the parent should react (it cancels and
    # terminates us), otherwise every worker prints its own KeyboardInterrupt traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _deferred_interrupts() -> Iterator[None]:
    """Hold Ctrl-C / SIGTERM while workers are being started, then raise it.

    ``submit`` starts worker processes; interrupted half-way, a started worker would not yet
    be registered with the pool, so it could not be terminated and would die noisily after
    we exit.  Deferring the interrupt by the few moments a start takes avoids that.
    """
    caught: list[int] = []
    previous: dict[int, Any] = {}
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(s) not in (signal.SIG_IGN, None):
                previous[s] = signal.signal(s, lambda n, f: caught.append(n))
    except ValueError:  # not the main thread: signals are not delivered here anyway
        pass
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if caught:
            signal.raise_signal(caught[0])  # now handled as it would have been


def _mp_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        # Preloaded into the fork server once, so workers fork with numpy/numba/hydrocli
        # already imported (a fresh ``spawn`` would re-import them per worker).
        ctx.set_forkserver_preload(list(PRELOAD))
        return ctx
    return multiprocessing.get_context("spawn")


class ProcessExecutor(Executor):
    """Batches on a pool of local worker processes (default: one per core).

    Parameters
    ----------
    s : hydrocli.manifest.ExecutorSettings
        The executor section (workers, threads, batch size, scheduler, timeout [s]).
    """

    kind = "processes"

    @staticmethod
    def _workers(s: ExecutorSettings) -> int:
        return s.workers or local_cores()

    def __init__(self, s: ExecutorSettings):
        super().__init__(s)
        self.threads = s.threads or 1

    def _pool(self) -> ProcessPoolExecutor:
        key = (self.workers,)
        pool = _POOLS.get(key)
        if pool is None:
            pool = ProcessPoolExecutor(
                self.workers, mp_context=_mp_context(), initializer=_init_worker
            )
            _POOLS[key] = pool
        return pool

    def _discard_pool(self, terminate: bool) -> None:
        pool = _POOLS.pop((self.workers,), None)
        if pool is None:
            return
        if terminate:
            # Python 3.11 has no public way to stop running tasks; without this a Ctrl-C
            # would wait for every running batch to finish.  Joined, so no worker outlives us.
            procs = list(getattr(pool, "_processes", {}).values())
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.join(timeout=5)
        pool.shutdown(wait=not terminate, cancel_futures=True)

    def _map(self, fn: Callable, batches: list[Any], progress: Any) -> list[Any]:
        results: dict[int, Any] = {}
        attempts = 0
        while True:
            todo = [i for i in range(len(batches)) if i not in results]
            try:
                self._collect(fn, batches, todo, results, progress)
                return [results[i] for i in range(len(batches))]
            except BrokenProcessPool:
                self._discard_pool(terminate=True)
                attempts += 1
                if attempts > self.settings.retries:
                    raise ExecutorError(
                        f"processes executor: a worker process died {attempts} times (killed, "
                        f"out of memory, or it could not start: see any messages above); try "
                        f"a smaller executor.batch_size, or --executor serial"
                    ) from None
            except BaseException:
                self._discard_pool(terminate=True)
                raise

    def _collect(
        self,
        fn: Callable,
        batches: list[Any],
        todo: list[int],
        results: dict[int, Any],
        progress: Any,
    ) -> None:
        with _deferred_interrupts():
            pool = self._pool()
            futures: dict[Future, int] = {
                pool.submit(_run_batch, fn, batches[i], self.threads): i for i in todo
            }
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                results[futures[f]] = f.result()
                _advance(progress, len(batches[futures[f]]))


@atexit.register
def shutdown() -> None:
    """Close the cached process pools and Dask clients (also run at interpreter exit)."""
    for pool in list(_POOLS.values()):
        pool.shutdown(wait=False, cancel_futures=True)
    _POOLS.clear()
    for client in list(_CLIENTS.values()):
        try:
            client.close()
        except Exception:  # noqa: BLE001 - best effort at interpreter exit
            pass
    _CLIENTS.clear()


# ---- dask
_CLIENTS: dict[str, Any] = {}


def connect(address: str, timeout: float) -> Any:
    """A cached :class:`distributed.Client` for ``address``.

    ExecutorError if distributed is missing or the scheduler unreachable within ``timeout``;
    InputError if ``address`` is not a scheduler address.

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``tcp://host:8786``.
    timeout : float
        Connection timeout [s].
    """
    client = _CLIENTS.get(address)
    if client is not None and client.status == "running":
        return client
    try:
        from distributed import Client
    except ImportError:
        raise ExecutorError(
            "executor 'dask' needs Dask's distributed: pip install 'hydrocli[dask]'"
        ) from None
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ExecutorError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s "
            f"({type(exc).__name__}); start one with 'dask scheduler' or use "
            f"--executor processes"
        ) from None
    except ValueError as exc:  # malformed address, unknown protocol
        raise InputError(
            f"executor.scheduler: {address!r} is not a scheduler address ({exc})"
        ) from None
    _CLIENTS[address] = client
    return client


class DaskExecutor(Executor):
    """Batches as tasks on a Dask ``distributed`` cluster (InputError without a scheduler).

    Parameters
    ----------
    s : hydrocli.manifest.ExecutorSettings
        The executor section (workers, threads, batch size, scheduler, timeout [s]).
    """

    kind = "dask"

    def __init__(self, s: ExecutorSettings):
        if not s.scheduler:
            raise InputError(
                "executor.scheduler: the dask executor needs a scheduler address "
                "(--scheduler tcp://host:8786)"
            )
        super().__init__(s)
        self.scheduler: str = s.scheduler
        self.threads = s.threads or 1
        self._client: Any = None

    @property
    def client(self) -> Any:
        """The connected client (connects on first use; the worker count is then known)."""
        if self._client is None:
            self._client = connect(self.scheduler, self.settings.timeout)
            self.workers = max(1, sum(self._client.nthreads().values()))
        return self._client

    def batch_size(self, n: int, suggested: int | None = None) -> int:
        """As :meth:`Executor.batch_size`, once connected (the worker count decides it).

        Parameters
        ----------
        n, suggested
            As for :meth:`Executor.batch_size`.
        """
        _ = self.client  # the worker count decides the automatic batch size
        return super().batch_size(n, suggested)

    def _map(self, fn: Callable, batches: list[Any], progress: Any) -> list[Any]:
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        client = self.client
        n = len(batches)
        with warnings.catch_warnings():
            # The batches travel inside the task graph rather than being scattered to the
            # workers first: scattered data dies with its worker, whereas a task whose
            # arguments live in the graph can be rerun elsewhere when its worker is lost.
            warnings.filterwarnings("ignore", "Sending large graph", UserWarning)
            futures = client.map(
                _run_batch,
                [fn] * n,
                batches,
                [self.threads] * n,
                retries=self.settings.retries,
                pure=False,
            )
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for f in as_completed(futures, loop=client.loop):
                _advance(progress, len(batches[index[f.key]]))
            return client.gather(futures)
        except KilledWorker as exc:
            raise ExecutorError(
                f"dask at {self.settings.scheduler}: a batch killed its workers repeatedly "
                f"({exc}); try a smaller executor.batch_size"
            ) from None
        except BaseException:
            client.cancel(futures)
            raise
        finally:
            del futures
