"""Physical quantities in manifests: ``"63 mm"``, ``"6 MPa"``, ``"20 L/min"`` -> SI floats.

Units are parsed once, at manifest load: an SI prefix on the unit itself ("6 MPa") and the
common units of :data:`_FACTORS` with pint's own factors, any other unit with pint (which takes
~0.5 s to load); everything inside hydrocli is SI.
A bare number is taken as already SI.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from typing import Annotated, Any

import pint
from pydantic import BeforeValidator, Field, WithJsonSchema

__all__ = ["registry", "to_si", "Quantity", "limit"]


@lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry[Any]:
    """The shared pint unit registry (with ``rev`` defined as one revolution)."""

    ureg: pint.UnitRegistry[Any] = pint.UnitRegistry()
    ureg.define("rev = revolution")
    return ureg


#: "<number> <unit>": a decimal number, then a unit made of names, small integer powers and
#: ``*`` ``/`` or spaces.  Nothing else is read, so no expression is ever evaluated.
_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d{1,3})?"
_NAME = r"[A-Za-z\u00b5\u03bc\u00b0\u03a9%][A-Za-z_\u00b5\u03bc\u00b0\u03a9%]{0,30}"
_POWER = r"(?:\s*(?:\^|\*\*)\s*-?[1-9])?"
_UNIT = rf"{_NAME}{_POWER}(?:\s*(?:[*/\u00b7]|\s)\s*{_NAME}{_POWER}){{0,8}}"
_QUANTITY = re.compile(rf"\s*({_NUMBER})\s*({_UNIT})?\s*")
_MAX_TEXT = 80


def to_si(value: Any, unit: str) -> float:
    """Convert ``value`` (number or ``"<number> <unit>"`` string) to a finite float in ``unit``."""
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise ValueError(f"expected a quantity in {unit} (e.g. '{_example(unit)}'), got {value!r}")
    if isinstance(value, int | float):
        return _finite(float(value) if abs(value) < 1e308 else math.inf, value, unit)
    m = _QUANTITY.fullmatch(value) if len(value) <= _MAX_TEXT else None
    if m is None:
        raise ValueError(
            f"cannot read {value[:_MAX_TEXT]!r} as a quantity in {unit}: expected a number and "
            f"a unit, e.g. '{_example(unit)}'"
        )
    number = _finite(float(m.group(1)), value, unit)
    if not m.group(2) or m.group(2) == unit:
        return number
    factor = _known_factor(m.group(2), unit)
    if factor is not None:
        return _finite(number * factor, value, unit)

    ureg = registry()
    try:
        q: pint.Quantity[Any] = ureg.Quantity(number, ureg.parse_units(m.group(2)))
    except Exception as exc:  # pint raises several unrelated types
        raise ValueError(f"cannot read {value!r} as a quantity in {unit}: unknown unit") from exc
    try:
        si = float(q.to(unit).magnitude)
    except pint.DimensionalityError:
        raise ValueError(
            f"{value!r} has the wrong unit: expected {unit} or compatible (e.g. '{_example(unit)}')"
        ) from None
    except (OverflowError, ArithmeticError):
        si = math.inf
    return _finite(si, value, unit)


#: SI prefixes of a plain unit symbol ("6 MPa" for Pa, "10 ms" for s) read without pint: most
#: manifest quantities, so that loading a manifest seldom needs pint (~0.5 s to import).  The
#: same numbers as pint's conversion (tested).
_PREFIXES = {"k": 1e3, "M": 1e6, "G": 1e9, "m": 1e-3, "u": 1e-6, "µ": 1e-6, "n": 1e-9}
_PREFIXABLE = frozenset({"Pa", "m", "N", "s", "V", "A", "W", "Hz"})  # not kg: no "mkg"


#: Other units manifests use, with pint's conversion factor to the SI unit (pint converts
#: ``x`` to ``x * factor`` with exactly these floats, tested), so the common manifests never
#: load pint; any other unit text goes to pint.
_FACTORS = {
    ("L", "m^3"): 0.0010000000000000002,
    ("mL", "m^3"): 1.0000000000000002e-06,
    ("cm^3", "m^3"): 1.0000000000000002e-06,
    ("mm^3", "m^3"): 1e-09,
    ("mm^2", "m^2"): 1e-06,
    ("cm^2", "m^2"): 0.0001,
    ("cm", "m"): 0.01,
    ("g", "kg"): 0.001,
    ("bar", "Pa"): 100000.0,
    ("min", "s"): 60.0,
    ("h", "s"): 3600.0,
    ("L/min", "m^3/s"): 1.666666666666667e-05,
    ("L/s", "m^3/s"): 0.0010000000000000002,
    ("mL/rev", "m^3/rad"): 1.5915494309189538e-07,
    ("cm^3/rev", "m^3/rad"): 1.5915494309189538e-07,
    ("rpm", "rad/s"): 0.10471975511965977,
    ("mm/s", "m/s"): 0.001,
    ("mA/V", "A/V"): 0.001,
    ("mV/N", "V/N"): 0.001,
    ("N/mm", "N/m"): 1000.0,
    ("kN/mm", "N/m"): 1000000.0,
    ("MN/m", "N/m"): 1000000.0,
    ("kN*s/m", "N*s/m"): 1000.0,
}


def _known_factor(text: str, unit: str) -> float | None:
    """The factor from ``text`` to ``unit`` without pint, or None when pint must read it."""
    if unit in _PREFIXABLE and len(text) == len(unit) + 1 and text[1:] == unit:
        factor = _PREFIXES.get(text[0])
        if factor is not None:
            return factor
    return _FACTORS.get((text, unit))  # "cm" has a prefix of no _PREFIXES entry


def _finite(x: float, value: Any, unit: str) -> float:
    if not math.isfinite(x):
        raise ValueError(f"{value!r:.40} is not a finite quantity in {unit}")
    return x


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


#: The largest plausible magnitude (SI) of each kind of quantity on a hydraulic test bench:
#: generous, but finite, so that a typo (``1e300``, ``12 parsecs``) is an error at validation.
LIMITS = {
    "Pa": 1e10,  # 10 GPa: above any pressure or oil bulk modulus
    "m": 100.0,
    "N": 1e8,
    "m^3/s": 10.0,
    "s": 1e6,  # ~11.6 days
    "kg": 1e6,
    "m^2": 100.0,
    "m^3": 100.0,
    "m/s": 100.0,
    "rad/s": 1e6,
    "m^3/rad": 1.0,
    "A": 1e3,
    "V": 1e4,
    "W": 1e8,
    "N/m": 1e12,
    "N*s/m": 1e10,
    "m^3/s/Pa": 1e-3,
    "A/V": 1e3,
    "V/N": 1e3,
    "kg/m^3": 1e5,
    "Pa*s^2/m^6": 1e20,
    "Hz": 1e6,
}
DEFAULT_LIMIT = 1e12


def limit(unit: str) -> float:
    """The largest magnitude accepted for a quantity in ``unit`` (see :data:`LIMITS`)."""
    return LIMITS.get(unit, DEFAULT_LIMIT)


@lru_cache(maxsize=256)
def Quantity(unit: str, *, positive: bool = True, nonneg: bool = False) -> Any:
    """A pydantic field type holding a finite SI float parsed from a number or a unit string.

    The magnitude is at most :func:`limit` (``unit``); ``positive`` (default) requires > 0,
    ``nonneg`` >= 0, neither allows negative values down to minus the limit.  The same
    object for the same arguments, its core schema built once (:class:`_OnceBuilt`).
    """
    top = limit(unit)
    if positive and not nonneg:
        low, bound = {"exclusiveMinimum": 0.0}, Field(gt=0.0, le=top)
    elif nonneg:
        low, bound = {"minimum": 0.0}, Field(ge=0.0, le=top)
    else:
        low, bound = {"minimum": -top}, Field(ge=-top, le=top)
    quantity = Annotated[
        float,
        BeforeValidator(lambda v: to_si(v, unit)),
        bound,
        WithJsonSchema(
            {
                "anyOf": [{"type": "number"}, {"type": "string"}],
                "description": f"quantity in {unit} (bare number = SI), e.g. '{_example(unit)}'",
                "x-unit": unit,
                **low,
                "maximum": top,  # in SI; a number or, for a string, its value in SI
            }
        ),
    ]
    return Annotated[float, _OnceBuilt(quantity)]


class _OnceBuilt:
    """Pydantic metadata: a quantity type's core schema, generated at its first field and
    shared by every later one, instead of once per field (~200 in a manifest).

    Safe because the schema refers to no model (a float, its parser and bounds) and pydantic
    only wraps it.  Measured: ``validate paper`` 0.56 s CPU with it, 0.63 s without (median
    of 7, loaded machine).
    """

    def __init__(self, annotated: Any):
        self._annotated = annotated
        self._schema: Any = None

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        if self._schema is None:
            self._schema = handler.generate_schema(self._annotated)
        return self._schema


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
Stiffness = Quantity("N/m")
Damping = Quantity("N*s/m")
FlowPressureCoeff = Quantity("m^3/s/Pa")
