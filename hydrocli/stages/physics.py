"""The manifest's bench and controller as the plain parameter sets the physics takes.

:mod:`hydrocli.plant` works on frozen dataclasses (:class:`~hydrocli.plant.params.PlantParams`,
:class:`~hydrocli.plant.params.PIDSettings`) and never sees the manifest's pydantic models;
this module converts.

A manifest may leave the cylinder to the ``sizing`` stage (``bench.cylinder.bore: null`` and
``rod: null``: choose an ISO 3320 pair).  Simulating stages then take the chosen bore and rod
from the sizing artefact, so the plant they simulate is the one that stage sized.
"""

from __future__ import annotations

import math
from typing import Any

from hydrocli.errors import InputError, ManifestError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.plant.params import PIDSettings, PlantParams, annulus_area

__all__ = ["from_bench", "pid_settings", "plant_params", "sized_bench"]


def from_bench(bench: Bench) -> PlantParams:
    """Build :class:`PlantParams` from the manifest's bench section.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section, with bore and rod given.

    Returns
    -------
    PlantParams

    Raises
    ------
    ManifestError
        If the bore or rod is left to sizing (null).
    """
    cyl, valve = bench.cylinder, bench.valve
    if cyl.bore is None or cyl.rod is None:
        raise ManifestError(
            "manifest",
            "bench.cylinder.bore",
            "not given: the sizing stage proposes an ISO 3320 pair; write it into the manifest",
        )
    A_p = annulus_area(cyl.bore, cyl.rod)
    return PlantParams(
        A_p=A_p,
        x_max=cyl.stroke,
        V_0=A_p * cyl.stroke + cyl.line_volume,
        beta_e=bench.fluid.bulk_modulus,
        m_t=bench.load.mass,
        B_p=bench.load.damping,
        K=bench.load.stiffness,
        C_tp=cyl.cross_leakage,
        Q_n=valve.rated_flow,
        dp_n=valve.rated_pressure_drop,
        K_v=valve.rated_flow / math.sqrt(valve.rated_pressure_drop / 2.0),
        C_l=valve.null_leakage,
        dp_tr=valve.transition_pressure,
        tau_v=valve.time_constant,
        i_n=valve.rated_current,
        i_max=bench.amplifier.max_current,
        K_a=bench.amplifier.gain,
        K_fF=bench.sensor.gain,
        Q_pump=bench.pump.displacement * bench.pump.motor_speed,
        C_pump=bench.pump.leakage,
        p_relief=bench.relief.pressure,
        K_rv=bench.relief.override,
        V_s=bench.lines.supply_volume,
        beta_s=bench.lines.supply_bulk_modulus,
        k_s=bench.lines.supply_loss,
        k_r=bench.lines.return_loss,
    )


def pid_settings(controller: ControllerConfig) -> PIDSettings:
    """The manifest's controller section as the simulator's :class:`PIDSettings`.

    Parameters
    ----------
    controller : ControllerConfig
        The manifest's controller section (or anything with its fields).

    Returns
    -------
    PIDSettings
    """
    return PIDSettings(
        kp=float(controller.kp),
        ki=float(controller.ki),
        kd=float(controller.kd),
        sample_time=float(controller.sample_time),
        output_limit=float(controller.output_limit),
        derivative_filter=float(controller.derivative_filter),
    )


def sized_bench(bench: Bench, inputs: dict[str, Any] | None = None) -> Bench:
    """``bench`` with a cylinder left to sizing filled in from the sizing artefact.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section.
    inputs : dict, optional
        A stage's ``ctx.inputs`` (producer stage -> Artefact).

    Returns
    -------
    Bench

    Raises
    ------
    InputError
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
    """:func:`from_bench` of :func:`sized_bench`.

    Parameters
    ----------
    bench : Bench
        The manifest's bench section.
    inputs : dict, optional
        A stage's ``ctx.inputs``.

    Returns
    -------
    PlantParams
    """
    return from_bench(sized_bench(bench, inputs))
