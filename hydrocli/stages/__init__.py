"""Stage registry.  Each stage is a module here with the same small interface:

``Params``
    a :class:`hydrocli.manifest.StageConfig` subclass: the stage's manifest keys;
``REQUIRES``
    names of stages whose artefacts it must read (others it reads are optional);
``run(params, ctx) -> StageOutput``
    pure: no file or port I/O; inputs come in ``ctx.inputs``, keyed by producer stage, and
    what it drives or imports (executor, bench target, recorder, files) is injected in ``ctx``
    by the runner (:mod:`hydrocli.sources`);
``figures(artefact) -> dict[str, Figure]``
    the PNG figures made from the artefact it wrote.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
from types import ModuleType

from hydrocli.manifest import StageConfig

__all__ = [
    "ORDER",
    "NAMES",
    "OPERATING_STAGES",
    "OPERATING_SOURCE",
    "module",
    "params_class",
    "required_inputs",
    "summary",
    "cli_name",
]

#: Canonical stage order (the study's); a stage is available once its module exists.
ORDER = ("sizing", "pressure_sweep", "orthogonal", "datagen", "identify", "tune", "bench")
NAMES = tuple(n for n in ORDER if importlib.util.find_spec(f"hydrocli.stages.{n}") is not None)
#: Stages that run at the study's operating point (``operating_pressure``), and the stage whose
#: chosen pressure ``operating_pressure: sweep`` takes (see :mod:`hydrocli.stages.physics`).
OPERATING_STAGES = ("datagen", "identify", "tune", "bench")
OPERATING_SOURCE = "pressure_sweep"


def module(name: str) -> ModuleType:
    """The stage module ``hydrocli.stages.<name>`` (imported on first use).

    Parameters
    ----------
    name : str
        Stage name as in the manifest, e.g. ``"pressure_sweep"``.

    Returns
    -------
    types.ModuleType

    Raises
    ------
    ModuleNotFoundError
        If no stage of that name exists.
    """
    return importlib.import_module(f"hydrocli.stages.{name}")


def params_class(name: str) -> type[StageConfig]:
    """The pydantic model of a stage's manifest keys (its module's ``Params``).

    Parameters
    ----------
    name : str
        Stage name, e.g. ``"tune"``.

    Returns
    -------
    type[hydrocli.manifest.StageConfig]
    """
    return module(name).Params


def required_inputs(name: str) -> tuple[str, ...]:
    """Stages whose artefacts the stage ``name`` must read (its module's ``REQUIRES``).

    Parameters
    ----------
    name : str
        Stage name.

    Returns
    -------
    tuple of str
        Producer stage names; empty when the stage needs no input artefact.
    """
    return tuple(getattr(module(name), "REQUIRES", ()))


#: A module's docstring: its first statement, a triple-quoted string (after comments).
_DOCSTRING = re.compile(r"\s*(?:#[^\n]*\n\s*)*[rRuU]?(\"\"\"|\'\'\')(.*?)\1", re.DOTALL)


def summary(name: str) -> str:
    """First line of the stage module's docstring, read without importing it (fast CLI start).

    Parameters
    ----------
    name : str
        Stage name.

    Returns
    -------
    str
        What the stage does, capitalised, without the leading "Stage ``name``:".
    """
    spec = importlib.util.find_spec(f"hydrocli.stages.{name}")
    source = open(spec.origin, encoding="utf-8").read() if spec and spec.origin else ""
    m = _DOCSTRING.match(source)  # not ast.parse: the CLI reads this for every stage at start
    line = ((m.group(2) if m else "") or name).strip().splitlines()[0]
    # module docstrings open with "Stage ``name``: what it does." -- keep what it does
    line = re.sub(r"^(Stage\s+)?``[a-z_]+``\s*:\s*", "", line)
    return line[:1].upper() + line[1:]


def cli_name(name: str) -> str:
    """The stage name as the CLI spells it: ``pressure_sweep`` -> ``pressure-sweep``.

    Parameters
    ----------
    name : str
        Stage name as in the manifest.

    Returns
    -------
    str
    """
    return name.replace("_", "-")
