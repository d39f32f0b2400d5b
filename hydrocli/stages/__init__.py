"""The study's stages, in order, and their manifest keys.

Each stage is a package here: ``params.py`` holds its manifest keys (``Params``, pydantic only)
and the stages whose artefacts it must read (``REQUIRES``); ``stage.py`` declares its
:class:`~hydrocli.stages.base.Stage` (run, figures, summary, result keys), collected in
:mod:`hydrocli.stages.registry`.  This module is the start-up boundary: the CLI and
``validate`` load it and the ``params.py`` modules, never a stage's computation.
"""

from __future__ import annotations

import importlib

from hydrocli import manifest
from hydrocli.manifest import StageConfig
from hydrocli.stages.bench import params as _bench
from hydrocli.stages.datagen import params as _datagen
from hydrocli.stages.identify import params as _identify
from hydrocli.stages.orthogonal import params as _orthogonal
from hydrocli.stages.pressure_sweep import params as _pressure_sweep
from hydrocli.stages.sizing import params as _sizing
from hydrocli.stages.tune import params as _tune

__all__ = [
    "ORDER",
    "NAMES",
    "OPERATING_STAGES",
    "OPERATING_SOURCE",
    "params_class",
    "required_inputs",
    "doc",
    "summary",
    "cli_name",
]

#: The study's stage order.
ORDER = ("sizing", "pressure_sweep", "orthogonal", "datagen", "identify", "tune", "bench")
NAMES = ORDER
_PARAMS = {
    "sizing": _sizing,
    "pressure_sweep": _pressure_sweep,
    "orthogonal": _orthogonal,
    "datagen": _datagen,
    "identify": _identify,
    "tune": _tune,
    "bench": _bench,
}
#: Stages that run at the study's operating point (``operating_pressure``), and the stage whose
#: chosen pressure ``operating_pressure: sweep`` takes (see :mod:`hydrocli.stages.physics`).
OPERATING_STAGES = ("datagen", "identify", "tune", "bench")
OPERATING_SOURCE = "pressure_sweep"


def params_class(name: str) -> type[StageConfig]:
    """The pydantic model of stage ``name``'s manifest keys.

    Parameters
    ----------
    name : str
        Stage name as in the manifest, e.g. ``"pressure_sweep"``.
    """
    return _PARAMS[name].Params


def required_inputs(name: str) -> tuple[str, ...]:
    """Stages whose artefacts stage ``name`` must read (others it reads are optional).

    Parameters
    ----------
    name : str
        Stage name as in the manifest, e.g. ``"pressure_sweep"``.
    """
    return tuple(_PARAMS[name].REQUIRES)


def doc(name: str) -> str:
    """The docstring of stage ``name``'s package (what it does, its artefact).

    Parameters
    ----------
    name : str
        Stage name as in the manifest, e.g. ``"pressure_sweep"``.
    """
    return importlib.import_module(f"hydrocli.stages.{name}").__doc__ or name


def summary(name: str) -> str:
    """What stage ``name`` does: the first line of its package's docstring, capitalised.

    Parameters
    ----------
    name : str
        Stage name as in the manifest, e.g. ``"pressure_sweep"``.
    """
    line = doc(name).strip().splitlines()[0]
    line = line.split(":", 1)[1].strip() if line.startswith("Stage ``") else line
    return line[:1].upper() + line[1:]


def cli_name(name: str) -> str:
    """The stage name as the CLI spells it: ``pressure_sweep`` -> ``pressure-sweep``.

    Parameters
    ----------
    name : str
        Stage name as in the manifest, e.g. ``"pressure_sweep"``.
    """
    return name.replace("_", "-")


# manifest.load validates each stage's section with these models (manifest imports no stage)
manifest.use_stages(importlib.import_module(__name__))
