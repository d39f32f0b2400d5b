"""Every stage's manifest keys: the registry :func:`hydrocli.manifest.load` validates with.

Importing this module gives it to :mod:`hydrocli.manifest` (below the stages, so it imports
none of them): the CLI imports it to load a manifest, the runner through
:mod:`hydrocli.stages.registry`.  Each ``<stage>/params.py`` is pydantic only: no computation
is loaded to check a manifest.
"""

from __future__ import annotations

import sys

from hydrocli import manifest
from hydrocli.manifest import StageConfig
from hydrocli.stages import NAMES, OPERATING_SOURCE, OPERATING_STAGES
from hydrocli.stages.bench import params as _bench
from hydrocli.stages.datagen import params as _datagen
from hydrocli.stages.identify import params as _identify
from hydrocli.stages.orthogonal import params as _orthogonal
from hydrocli.stages.pressure_sweep import params as _pressure_sweep
from hydrocli.stages.sizing import params as _sizing
from hydrocli.stages.tune import params as _tune

__all__ = ["NAMES", "OPERATING_SOURCE", "OPERATING_STAGES", "params_class", "required_inputs"]

_PARAMS = {
    "sizing": _sizing,
    "pressure_sweep": _pressure_sweep,
    "orthogonal": _orthogonal,
    "datagen": _datagen,
    "identify": _identify,
    "tune": _tune,
    "bench": _bench,
}


def params_class(name: str) -> type[StageConfig]:
    """The pydantic model of stage ``name``'s manifest keys."""
    return _PARAMS[name].Params


def required_inputs(name: str) -> tuple[str, ...]:
    """The stages whose artefacts stage ``name`` must read (others it reads are optional)."""
    return tuple(_PARAMS[name].REQUIRES)


manifest.use_stages(sys.modules[__name__])
