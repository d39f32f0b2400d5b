"""The plant parameters a stage simulates: the manifest's bench, completed by the sizing stage.

A manifest may leave the cylinder to the ``sizing`` stage (``bench.cylinder.bore: null`` and
``rod: null``: choose an ISO 3320 pair).  Simulating stages then take the chosen bore and rod
from the sizing artefact, so the plant they simulate is the one that stage sized.
"""

from __future__ import annotations

from typing import Any

from hydrocli.errors import InputError
from hydrocli.manifest import Bench
from hydrocli.plant.params import PlantParams, from_bench

__all__ = ["sized_bench", "plant_params"]


def sized_bench(bench: Bench, inputs: dict[str, Any] | None = None) -> Bench:
    """``bench`` with a cylinder left to sizing filled in from the sizing artefact.

    Parameters
    ----------
    bench : hydrocli.manifest.Bench
        The manifest's bench section.
    inputs : dict, optional
        A stage's ``ctx.inputs`` (producer stage -> Artefact).

    Returns
    -------
    hydrocli.manifest.Bench
        ``bench`` itself when bore and rod are given, else a copy with the sized ones [m].

    Raises
    ------
    hydrocli.errors.InputError
        If the bore or rod is left open and no sizing artefact is read.
    """
    cyl = bench.cylinder
    if cyl.bore is not None and cyl.rod is not None:
        return bench
    sizing = (inputs or {}).get("sizing")
    if sizing is None:
        raise InputError(
            "bench.cylinder.bore/rod: left to sizing (null) but this stage does not read the "
            "sizing artefact; add it to the stage's 'reads' or give bore and rod"
        )
    bore = cyl.bore if cyl.bore is not None else float(sizing["quantities/bore"])
    rod = cyl.rod if cyl.rod is not None else float(sizing["quantities/rod"])
    return bench.model_copy(update={"cylinder": cyl.model_copy(update={"bore": bore, "rod": rod})})


def plant_params(bench: Bench, inputs: dict[str, Any] | None = None) -> PlantParams:
    """The plant to simulate: :func:`~hydrocli.plant.params.from_bench` of :func:`sized_bench`.

    Parameters
    ----------
    bench : hydrocli.manifest.Bench
        The manifest's bench section.
    inputs : dict, optional
        A stage's ``ctx.inputs`` (producer stage -> Artefact); read for a sized cylinder.

    Returns
    -------
    hydrocli.plant.params.PlantParams

    Raises
    ------
    hydrocli.errors.InputError
        If the bore or rod is left open and no sizing artefact is read.
    """
    return from_bench(sized_bench(bench, inputs))
