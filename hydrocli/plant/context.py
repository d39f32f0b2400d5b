"""The operating point a stage simulates at: the supply pressure and the relief setting for it.

The study runs its later stages (datagen, identify, tune, bench) at one supply pressure: the
pressure sweep's choice, a pinned value, or the bench's own relief setting.  "Supply pressure"
is the settled gauge pressure with the valve closed (the pump flow passing the relief); the
simulator is set by the relief's *cracking* pressure, which lies below it by the relief's
override at that flow (:func:`hydrocli.plant.nonlinear.cracking_for_supply`).  An
:class:`OperatingPoint` carries both, and where the value came from, so every stage applies it
the same way (:func:`at_operating_point`) and records it the same way (:meth:`as_results`).

Plain dataclasses and floats, like the rest of :mod:`hydrocli.plant`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hydrocli.plant import nonlinear as nl
from hydrocli.plant.params import PlantParams

__all__ = ["OperatingPoint", "at_supply", "at_relief", "at_operating_point"]


@dataclass(frozen=True)
class OperatingPoint:
    """Where a stage's plant is operated.

    Attributes
    ----------
    supply_pressure : float
        Settled supply (gauge) pressure with the valve closed [Pa].
    relief_setting : float
        Relief cracking pressure that gives it [Pa] (the plant's ``p_relief``).
    source : str
        Where it came from, e.g. ``"pressure_sweep"`` (the sweep's chosen pressure),
        ``"operating_pressure"`` (pinned in the manifest), ``"bench.relief.pressure"``.
    detail : str
        One line on how the source chose it (e.g. the sweep's verdict and rule).
    """

    supply_pressure: float
    relief_setting: float
    source: str
    detail: str = ""

    def as_results(self) -> dict[str, Any]:
        """The keys a stage's results record it under: ``operating_pressure`` [Pa],
        ``operating_pressure_source``, ``relief_setting`` [Pa] and ``operating_pressure_detail``.
        """
        return {
            "operating_pressure": float(self.supply_pressure),
            "operating_pressure_source": self.source,
            "operating_pressure_detail": self.detail,
            "relief_setting": float(self.relief_setting),
        }


def at_supply(plant: PlantParams, supply: float, source: str, detail: str = "") -> OperatingPoint:
    """The operating point whose settled supply pressure is ``supply`` [Pa].

    The relief setting sits below it by the offset the pump's flow and leakage and the relief
    override set.
    """
    cracking = float(nl.cracking_for_supply(plant, supply))
    return OperatingPoint(float(supply), cracking, source, detail)


def at_relief(plant: PlantParams, relief: float, source: str, detail: str = "") -> OperatingPoint:
    """The operating point of the relief cracking setting ``relief`` [Pa]."""
    supply = float(nl.settled_supply_pressure(plant, relief))
    return OperatingPoint(supply, float(relief), source, detail)


def at_operating_point(plant: PlantParams, op: OperatingPoint) -> PlantParams:
    """``plant`` with its relief set for the operating point."""
    return plant.with_(p_relief=op.relief_setting)
