"""What a stage receives and returns: the neutral vocabulary of the pipeline.

A stage is a function ``run(params, ctx) -> StageOutput``.  Everything besides its parameters
comes in the :class:`StageContext`: bench and controller, the seed, the artefacts it reads
(loaded), and the injected sources (an executor for batches of simulations, a bench target, a
recording sink factory, imported recordings) that the runner builds (:mod:`hydrocli.sources`):
a stage never opens a file or a port.  It sits just above :mod:`hydrocli.manifest`, so that
the stages and the artefact writer can both use it.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np

from hydrocli.errors import HydroWarning
from hydrocli.manifest import Bench

__all__ = [
    "Dataset",
    "Executor",
    "ImportedFile",
    "InProcessExecutor",
    "RecordingSink",
    "StageContext",
    "StageOutput",
    "Target",
    "Task",
    "CAUSES",
    "check",
    "checks_failed",
    "collect_warnings",
    "declare_checks",
    "declared_checks",
    "null_progress",
    "LoopController",
]


class Dataset(NamedTuple):
    """An array with its unit and a one-line description (both stored as HDF5 attributes).

    Parameters
    ----------
    data : array_like
        The values (any array or scalar h5py can store).
    units, description : str, optional
        Unit of ``data`` (SI, e.g. ``"N"``; empty if dimensionless); one line on what it is.
    """

    data: Any
    units: str = ""
    description: str = ""


@dataclass
class StageOutput:
    """A stage's result: datasets and a JSON-able ``results`` summary.

    Parameters
    ----------
    datasets : dict of str to Dataset
        HDF5 dataset path (e.g. ``"fit/validation/y"``) -> array with unit and description.
    results : dict, optional
        The key numbers (SI unless a key names its unit), shown by ``show``/``--json``, compared
        by ``compare``, used by the report; big arrays belong in ``datasets``.
    """

    datasets: dict[str, Dataset]
    results: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------- checks
#: Why a check can fail: the cause a failed check is grouped under on the report's overview.
CAUSES: dict[str, str] = {
    "bench design": "the bench's components or sizing (change the hardware or the requirement)",
    "experiment design": "how the experiment was run on this plant (record, sampling, range)",
    "manifest assumption": "a value the manifest assumes rather than measures",
    "model limits": "what the model structure or the identified model cannot represent",
    "hydrocli choice": "a threshold or method hydrocli chose where the study states none",
    "software failure": "hydrocli did not compute what it should (a bug to report)",
}
_DECLARED: dict[str, str] = {}


def declare_checks(causes: dict[str, str]) -> tuple[str, ...]:
    """Declare a stage's checks and the cause each stands for (its ``results.CHECKS``).

    A name may hold one placeholder (``{controller}``, ``{scenario}``) for checks per controller
    or scenario.  ValueError if a cause is not in :data:`CAUSES`, or a name was declared with
    another cause.

    Parameters
    ----------
    causes : dict of str to str
        Check name -> one of :data:`CAUSES`.

    Returns
    -------
    tuple of str
        The names, in order.
    """
    for name, cause in causes.items():
        if cause not in CAUSES:
            raise ValueError(f"check {name!r}: cause {cause!r} is not one of {list(CAUSES)}")
        if _DECLARED.get(name, cause) != cause:  # one name, one cause, whichever stage
            raise ValueError(f"check {name!r}: declared as {_DECLARED[name]!r}, now {cause!r}")
    _DECLARED.update(causes)
    return tuple(causes)


def declared_checks() -> dict[str, str]:
    """Every check name declared so far (by the stages' ``results`` modules), with its cause."""
    return dict(_DECLARED)


def _declared_cause(name: str) -> str:
    if name in _DECLARED:
        return _DECLARED[name]
    for pattern, cause in _DECLARED.items():
        head, brace, rest = pattern.partition("{")
        tail = rest.partition("}")[2]
        if brace and name.startswith(head) and name.endswith(tail) and len(name) > len(head + tail):
            return cause
    return "undeclared"


def check(
    name: str,
    value: float,
    limit: float,
    unit: str,
    kind: str,
    message: str = "",
    cause: str | None = None,
) -> dict[str, Any]:
    """One entry of a stage's ``results["checks"]`` (docs: tools' CHECKS_CONVENTION).

    Parameters
    ----------
    name : str
        Short identifier of the check (e.g. ``"validation_fit"``).
    value, limit : float
        The measured number and its threshold.
    unit : str
        Unit of both (empty if dimensionless).
    kind : str
        ``"<="`` passes when ``value <= limit``, ``">="`` when ``value >= limit``.
    message : str, optional
        One line a person reads in the report (what was found against what).
    cause : str, optional
        One of :data:`CAUSES`; default the cause declared for ``name`` (:func:`declare_checks`),
        ``"undeclared"`` if none was.

    Returns
    -------
    dict
        ``name, value, limit, unit, kind, margin, passed, message, cause``; a non-finite value
        fails (stored as ``None``, JSON-safe).  ValueError on an unknown ``kind`` or ``cause``.
    """
    if kind not in ("<=", ">="):
        raise ValueError(f"check {name!r}: kind must be '<=' or '>=', got {kind!r}")
    if cause is not None and cause not in CAUSES:
        raise ValueError(f"check {name!r}: cause {cause!r} is not one of {list(CAUSES)}")
    v, lim = float(value), float(limit)
    finite = bool(np.isfinite(v))
    margin = (lim - v if kind == "<=" else v - lim) if finite else float("nan")
    return {
        "name": name,
        "value": v if finite else None,
        "limit": lim,
        "unit": unit,
        "kind": kind,
        "margin": margin if finite else None,
        "passed": bool(finite and margin >= 0),
        "message": message,
        "cause": cause or _declared_cause(name),
    }


def checks_failed(checks: Sequence[dict[str, Any]]) -> list[str]:
    """Names of the checks that did not pass (``results["checks_failed"]``).

    Parameters
    ----------
    checks : sequence of dict
        Entries built by :func:`check`.
    """
    return [c["name"] for c in checks if not c["passed"]]


@contextmanager
def collect_warnings() -> Iterator[list[str]]:
    """Collect the messages of the :class:`~hydrocli.errors.HydroWarning` emitted in the block.

    Every one is kept, in order (a repeated one too); any other warning is passed on after the
    block as if it had not been caught.  Yields the list, filled when the block ends.
    """
    found: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", HydroWarning)
        yield found
    for w in caught:
        if issubclass(w.category, HydroWarning):
            found.append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)


# --------------------------------------------------------------------------- progress
class LoopController(Protocol):
    """The study's PID as the stages get it (:class:`hydrocli.plant.params.PIDSettings`,
    resolved from the manifest and the bench: every value given)."""

    @property
    def kp(self) -> float:
        """Proportional gain [V/V]."""

    @property
    def ki(self) -> float:
        """Integral gain per sample [V/V]."""

    @property
    def kd(self) -> float:
        """Derivative gain per sample [V/V]."""

    @property
    def sample_time(self) -> float:
        """Sample time [s]."""

    @property
    def output_limit(self) -> float:
        """+/- output limit: the valve's effective command limit [V]."""

    @property
    def derivative_filter(self) -> float:
        """Derivative filter time constant [s] (0: none)."""


class Task(Protocol):
    """A progress-bar task: what ``ctx.progress(...)`` yields."""

    def advance(self, n: int = 1) -> None:
        """Mark ``n`` more units of work as done.

        Parameters
        ----------
        n : int, optional
            Units of work completed since the last call.
        """
        ...


class _NullTask:
    def advance(self, n: int = 1) -> None:
        pass


@contextmanager
def null_progress(description: str, total: int) -> Iterator[Task]:
    """A progress context that shows nothing (library use, tests, ``--quiet``).

    Parameters
    ----------
    description, total : str, int
        What is counted and how many steps (both ignored).
    """
    yield _NullTask()


# --------------------------------------------------------------------------- injected sources
class Executor(Protocol):
    """Runs ``fn`` over batches of independent items, results in batch order
    (:class:`hydrocli.executors.Executor` is the full implementation)."""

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
            A module-level (picklable) function taking a slice of ``items``; it must not draw
            random numbers (draw them before, into ``items``).
        items : sequence or ndarray
            Independent scenarios, sliced along the first axis.
        batch_size : int, optional
            The stage's preferred batch size.
        progress : Task, optional
            Advanced by each batch's length as it finishes.
        """
        ...


class InProcessExecutor:
    """Batches one after another in this process: the executor a stage gets by default.

    Parameters
    ----------
    batch_size : int, optional
        Items per batch (default: the stage's preference, else everything in one batch).
    """

    def __init__(self, batch_size: int | None = None):
        self.forced = batch_size

    def map_batches(
        self,
        fn: Callable[[Any], Any],
        items: Sequence[Any] | Any,
        batch_size: int | None = None,
        progress: Any = None,
    ) -> list[Any]:
        """As :meth:`Executor.map_batches`, one batch after another.

        Parameters
        ----------
        fn, items, batch_size, progress
            As for :meth:`Executor.map_batches`.
        """
        n = len(items)
        size = max(1, min(int(self.forced or batch_size or n or 1), max(n, 1)))
        out = []
        for a in range(0, n, size):
            part = items[a : a + size]
            out.append(fn(part))
            if progress is not None:
                progress.advance(len(part))
        return out


class Target(Protocol):
    """A bench target: the nonlinear-plant simulator or a DAQ behind a serial link, built (not
    yet opened) by the runner, driven by :func:`hydrocli.daq.loop.run_loop` (the one protocol
    of a target; :mod:`hydrocli.daq` implements it).

    Callers ask its capabilities, never its name: ``is_simulator`` (the simulated plant: its
    sensor noise is drawn from the stage's generator, and an interlock trip is a result to
    record, not a fault) and ``records_real_hardware`` (a real bench: samples come at the
    device's pace, so the host loop runs on wall time, and its artefact is never overwritten
    by a simulated run).
    """

    name: str  # "simulator" or "serial": what the artefact records as results["target"]
    identity: str
    link_errors: dict[str, int]
    is_simulator: bool
    records_real_hardware: bool

    def open(self) -> None:
        """Connect (a serial target handshakes here); may raise DAQError."""
        ...

    def configure(self, cfg: Any) -> None:
        """Set rate, channels and device-side limits.

        Parameters
        ----------
        cfg : hydrocli.daq.protocol.Configure
            The run's configuration.
        """
        ...

    def start(self) -> None:
        """Begin a run from rest."""
        ...

    def read(self, timeout: float) -> Any:
        """The next sample.

        Parameters
        ----------
        timeout : float
            How long to wait for it [s].
        """
        ...

    def write_valve(self, volts: float, ref_seq: int) -> None:
        """Send the valve command answering sample ``ref_seq``.

        Parameters
        ----------
        volts, ref_seq : float, int
            Valve command [V]; the sample it answers.
        """
        ...

    def start_device_run(self, controller: Any, command: np.ndarray, sensor_gain: float) -> None:
        """Start a run whose loop the device closes itself (a downloaded PID and profile).

        Parameters
        ----------
        controller : hydrocli.control.pid.PID
            The controller whose gains and limits the device runs.
        command : numpy.ndarray
            The force profile [N], one value a sample.
        sensor_gain : float
            Force sensor gain K_fF [V/N].
        """
        ...

    def stop(self) -> None:
        """End the run: valve to 0 V, stream stopped."""
        ...

    def safe(self) -> str:
        """Force the valve to 0 V and stop the stream, never raising; what reached the device, step
        by step (for the abort reason).
        """
        ...

    def close(self) -> None:
        """Release the link (also after a failed :meth:`open`)."""
        ...


class RecordingSink(Protocol):
    """Where a bench run is written *while* it runs (:class:`hydrocli.artefacts.Recording`,
    or the loop's :class:`~hydrocli.daq.recording.BackgroundSink` around one)."""

    where: str

    def append(self, group: str, block: dict[str, np.ndarray], units: dict[str, str]) -> None:
        """Append equal-length columns to ``group`` (the controller's name).

        Parameters
        ----------
        group : str
            The run's group.
        block, units : dict of str to ndarray, dict of str to str
            Column name -> the new rows; column name -> unit.
        """
        ...

    def close(self, status: str, reason: str = "") -> None:
        """Record the outcome and close.

        Parameters
        ----------
        status, reason : str
            ``complete`` or ``aborted``; why it was aborted.
        """
        ...


@dataclass(frozen=True)
class ImportedFile:
    """A file outside the output folder that a stage analyses (a recording), already read.

    Attributes
    ----------
    path : Path
        Where it was read from (for messages; the stage does not open it).
    columns : dict of str to ndarray
        Its columns by header name.
    sha256 : str
        Digest of the file's bytes (provenance).
    """

    path: Path
    columns: dict[str, Any]
    sha256: str


# --------------------------------------------------------------------------- context
@dataclass
class StageContext:
    """Everything a stage may use besides its own parameters.

    Attributes
    ----------
    stage : str
        The stage's name (seeds its random streams).
    bench : Bench
        The manifest's bench section (at the stage's operating point).
    controller : LoopController
        The study's PID: the manifest's gains, or designed from the bench, with the valve's
        effective command limit (:func:`hydrocli.stages.physics.study_controller`).
    seed : int
        The manifest's seed.
    inputs : dict
        Producer stage -> the artefact it wrote (read by the runner).
    progress : callable
        ``progress(description, total)`` -> context manager yielding a :class:`Task`.
    executor : Executor
        Where batches of simulations run (default: in this process).
    target : Target, optional
        The bench target (bench stage only), built but not opened.
    recorder : callable, optional
        ``recorder(attrs) -> RecordingSink`` for stages that write while they run; without one
        the rows stay in memory.
    files : dict
        Imported files the stage's parameters name (manifest path string -> ImportedFile).
    from_table : object, optional
        A table of measured responses to analyse instead of simulating (orthogonal).
    operating_point : object, optional
        The study's operating point (:class:`hydrocli.plant.context.OperatingPoint`) for the
        stages that run at it; ``bench.relief.pressure`` is then already set for it.
    controller_record : dict
        How ``controller`` came about (:func:`hydrocli.stages.physics.study_controller`):
        designed from the bench or the manifest's, its margins, and checks for the stage.
    """

    stage: str
    bench: Bench
    controller: LoopController
    seed: int
    inputs: dict[str, Any] = field(default_factory=dict)
    progress: Callable[[str, int], Any] = null_progress
    executor: Executor = field(default_factory=InProcessExecutor)
    target: Target | None = None
    recorder: Callable[..., RecordingSink] | None = None
    files: dict[str, ImportedFile] = field(default_factory=dict)
    from_table: Any = None
    operating_point: Any = None
    controller_record: dict[str, Any] = field(default_factory=dict)

    def rng(self, *stream: int | str) -> np.random.Generator:
        """A generator seeded from the manifest seed, the stage name and ``stream``: each stage,
        and each named stream in it, gets independent, reproducible numbers.

        Parameters
        ----------
        *stream : int or str
            Names of the stream within the stage.
        """
        words = [self.stage, *map(str, stream)]
        digest = hashlib.sha256("/".join(words).encode()).digest()
        return np.random.default_rng([self.seed, int.from_bytes(digest[:8], "little")])
