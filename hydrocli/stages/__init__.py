"""The study's stages: their order, names and what each does.

Each stage is a package here: ``params.py`` holds its manifest keys (``Params``, pydantic only)
and the stages whose artefacts it must read (``REQUIRES``), collected in
:mod:`hydrocli.stages.params`; ``stage.py`` declares its :class:`~hydrocli.stages.base.Stage`
(run, figures, summary, result keys), collected in :mod:`hydrocli.stages.registry`.  This
module imports none of them (``--help`` reads only names and docstrings); ``validate`` loads
the ``params`` modules, never a stage's computation.
"""

from __future__ import annotations

import importlib

__all__ = [
    "ORDER",
    "NAMES",
    "OPERATING_STAGES",
    "OPERATING_SOURCE",
    "doc",
    "summary",
    "cli_name",
]

#: The study's stage order.
ORDER: tuple[str, ...] = (
    "sizing",
    "pressure_sweep",
    "orthogonal",
    "datagen",
    "identify",
    "tune",
    "bench",
)
NAMES: tuple[str, ...] = ORDER
#: Stages that run at the study's operating point (``operating_pressure``), and the stage whose
#: chosen pressure ``operating_pressure: sweep`` takes (see :mod:`hydrocli.stages.physics`).
OPERATING_STAGES: tuple[str, ...] = ("datagen", "identify", "tune", "bench")
OPERATING_SOURCE = "pressure_sweep"


def doc(name: str) -> str:
    """The docstring of stage ``name``'s package (what it does, its artefact)."""
    return importlib.import_module(f"hydrocli.stages.{name}").__doc__ or name


def summary(name: str) -> str:
    """What stage ``name`` does: its package docstring's first line, capitalised."""
    line = doc(name).strip().splitlines()[0]
    line = line.split(":", 1)[1].strip() if line.startswith(("Stage ``", "``")) else line
    return line[:1].upper() + line[1:]


def cli_name(name: str) -> str:
    """The stage name as the CLI spells it: ``pressure_sweep`` -> ``pressure-sweep``."""
    return name.replace("_", "-")
