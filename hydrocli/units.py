"""Physical quantities in manifests: ``"63 mm"``, ``"6 MPa"``, ``"20 L/min"`` -> SI floats.

Units are parsed once, at manifest load, with pint; everything inside hydrocli is SI.
A bare number is taken as already SI.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Any

import pint
from pydantic import BeforeValidator, Field, WithJsonSchema


@lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry[Any]:
    """The shared pint unit registry (with ``rev`` defined as one revolution).

    Returns
    -------
    pint.UnitRegistry
        Built on first call and cached.
    """
    ureg: pint.UnitRegistry[Any] = pint.UnitRegistry()
    ureg.define("rev = revolution")
    return ureg


def to_si(value: Any, unit: str) -> float:
    """Convert ``value`` (number or ``"<number> <unit>"`` string) to a float in ``unit``.

    Parameters
    ----------
    value : float, int or str
        A bare number (taken as SI) or a quantity string such as ``"6 MPa"``.
    unit : str
        The SI unit the caller works in, e.g. ``"Pa"`` or ``"m^3/s"``.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        With a message saying which unit was expected.
    """
    if isinstance(value, bool):
        raise ValueError(f"expected a quantity in {unit} (e.g. '{_example(unit)}'), got {value!r}")
    if isinstance(value, int | float):
        return float(value)
    if not isinstance(value, str):
        raise ValueError(f"expected a quantity in {unit} (e.g. '{_example(unit)}'), got {value!r}")
    ureg = registry()
    try:
        q: pint.Quantity[Any] = ureg.Quantity(value.strip())
    except Exception as exc:  # pint raises several unrelated types
        raise ValueError(f"cannot read {value!r} as a quantity in {unit}") from exc
    try:
        return float(q.to(unit).magnitude) if not isinstance(q, int | float) else float(q)
    except pint.DimensionalityError:
        raise ValueError(
            f"{value!r} has the wrong unit: expected {unit} or compatible (e.g. '{_example(unit)}')"
        ) from None


_EXAMPLES = {
    "Pa": "6 MPa",
    "m": "63 mm",
    "N": "10 kN",
    "m^3/s": "20 L/min",
    "s": "10 ms",
    "kg": "159 kg",
    "m^2": "2155 mm^2",
    "m^3": "0.5 L",
    "rad/s": "1440 rpm",
    "m^3/rad": "18 mL/rev",
    "A": "810 mA",
    "V": "24 V",
    "W": "5.5 kW",
    "m/s": "0.1 m/s",
    "A/V": "33.75 mA/V",
    "V/N": "1 mV/N",
    "N/m": "1e6 N/m",
    "N*s/m": "1.55e4 N*s/m",
}


def _example(unit: str) -> str:
    return _EXAMPLES.get(unit, f"1 {unit}")


def Quantity(unit: str, *, positive: bool = True, nonneg: bool = False) -> Any:
    """A pydantic field type holding an SI float parsed from a number or a unit string."""
    bound = Field(gt=0.0) if positive and not nonneg else (Field(ge=0.0) if nonneg else Field())
    return Annotated[
        float,
        BeforeValidator(lambda v: to_si(v, unit)),
        bound,
        WithJsonSchema(
            {
                "anyOf": [{"type": "number"}, {"type": "string"}],
                "description": f"quantity in {unit} (bare number = SI), e.g. '{_example(unit)}'",
                "x-unit": unit,
            }
        ),
    ]


Pressure = Quantity("Pa")
Length = Quantity("m")
Force = Quantity("N")
Flow = Quantity("m^3/s")
Duration = Quantity("s")
Frequency = Quantity("Hz")
Mass = Quantity("kg")
Volume = Quantity("m^3")
Speed = Quantity("m/s")
AngularSpeed = Quantity("rad/s")
Displacement = Quantity("m^3/rad")
Current = Quantity("A")
Voltage = Quantity("V")
Power = Quantity("W")
Stiffness = Quantity("N/m")
Damping = Quantity("N*s/m")
FlowPressureCoeff = Quantity("m^3/s/Pa")
