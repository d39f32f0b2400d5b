"""What every stage receives and returns."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from hydrocli.manifest import Bench, Controller


class Dataset(NamedTuple):
    """An array with its unit and a one-line description (both stored as HDF5 attributes)."""

    data: Any
    units: str = ""
    description: str = ""


class Task(Protocol):
    def advance(self, n: int = 1) -> None: ...


class _NullTask:
    def advance(self, n: int = 1) -> None:
        pass


@contextmanager
def null_progress(description: str, total: int) -> Iterator[Task]:
    yield _NullTask()


@dataclass
class StageOutput:
    """A stage's result: datasets (path -> Dataset) and a JSON-able ``results`` summary.

    ``results`` holds the key numbers (shown by ``show``/``--json``, compared by ``compare``,
    used by the report); big arrays belong in ``datasets``.
    """

    datasets: dict[str, Dataset]
    results: dict[str, Any] = field(default_factory=dict)


@dataclass
class StageContext:
    """Everything a stage may use besides its own parameters."""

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
        """
        words = [self.stage, *map(str, stream)]
        digest = hashlib.sha256("/".join(words).encode()).digest()
        return np.random.default_rng([self.seed, int.from_bytes(digest[:8], "little")])
