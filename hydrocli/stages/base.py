"""What every stage receives and returns."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from hydrocli.manifest import Bench, Controller

__all__ = ["Dataset", "Task", "null_progress", "StageOutput", "StageContext"]


class Dataset(NamedTuple):
    """An array with its unit and a one-line description (both stored as HDF5 attributes).

    Parameters
    ----------
    data : array_like
        The values (any array or scalar h5py can store).
    units : str, optional
        Unit of ``data`` (SI, e.g. ``"N"`` or ``"V"``); empty for dimensionless values.
    description : str, optional
        One line saying what the values are.
    """

    data: Any
    units: str = ""
    description: str = ""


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
    """A progress context that shows nothing (the default of :attr:`StageContext.progress`).

    Parameters
    ----------
    description : str
        What the task is doing (ignored).
    total : int
        Units of work in the task (ignored).

    Yields
    ------
    Task
        A task whose ``advance`` does nothing.
    """
    yield _NullTask()


@dataclass
class StageOutput:
    """A stage's result: datasets (path -> Dataset) and a JSON-able ``results`` summary.

    ``results`` holds the key numbers (shown by ``show``/``--json``, compared by ``compare``,
    used by the report); big arrays belong in ``datasets``.

    Parameters
    ----------
    datasets : dict of str to Dataset
        HDF5 dataset path (e.g. ``"fit/validation/y"``) -> array with unit and description.
    results : dict, optional
        JSON-able summary of the stage (numbers in SI units, unless a key names its unit).
    """

    datasets: dict[str, Dataset]
    results: dict[str, Any] = field(default_factory=dict)


@dataclass
class StageContext:
    """Everything a stage may use besides its own parameters.

    Parameters
    ----------
    stage : str
        Name of the stage being run (it seeds :meth:`rng`).
    bench : hydrocli.manifest.Bench
        The bench hardware from the manifest (SI units).
    controller : hydrocli.manifest.Controller
        The controller settings from the manifest.
    seed : int
        The manifest's random seed.
    inputs : dict, optional
        Producer stage name -> the :class:`~hydrocli.artefacts.Artefact` it wrote.
    progress : callable, optional
        ``progress(description, total)`` -> a context manager yielding a :class:`Task`.
    options : dict, optional
        CLI-only options (e.g. ``"executor"``, ``"target"``, ``"recorder"``).
    """

    stage: str
    bench: Bench
    controller: Controller
    seed: int
    inputs: dict[str, Any] = field(default_factory=dict)  # producer stage -> Artefact
    progress: Callable[[str, int], Any] = null_progress
    options: dict[str, Any] = field(default_factory=dict)  # CLI-only options (e.g. --target)

    def rng(self, *stream: int | str) -> np.random.Generator:
        """A generator seeded from the manifest seed, the stage name and ``stream``.

        Each stage (and each named stream in it) gets independent, reproducible numbers.

        Parameters
        ----------
        *stream : int or str
            Names of the random stream within the stage (e.g. ``"noise", 3``).

        Returns
        -------
        numpy.random.Generator
        """
        words = [self.stage, *map(str, stream)]
        digest = hashlib.sha256("/".join(words).encode()).digest()
        return np.random.default_rng([self.seed, int.from_bytes(digest[:8], "little")])
