"""Quantities in manifests: the prefix and factor tables of :mod:`hydrocli.units` give pint's
own numbers, and any other unit goes through pint."""

from __future__ import annotations

import numpy as np
import pytest

from hydrocli import units


@pytest.mark.parametrize(("text", "unit"), sorted(units._FACTORS))
def test_the_factor_table_gives_pint_s_numbers(text, unit):
    ureg = units.registry()
    numbers = np.concatenate(
        [np.round(np.random.default_rng(5).uniform(0, 1e4, 300), 3), [0.1, 0.3, 18, 20, 1440]]
    )
    for x in numbers:
        ref = float(ureg.Quantity(float(x), ureg.parse_units(text)).to(unit).magnitude)
        assert units.to_si(f"{float(x)!r} {text}", unit) == ref, (x, text)


@pytest.mark.parametrize("unit", ["Pa", "m", "N", "s", "V", "A", "W", "Hz"])
@pytest.mark.parametrize("prefix", ["", "k", "M", "G", "m", "u", "µ", "n"])
def test_si_prefixes_give_pint_s_numbers(unit, prefix):
    ureg = units.registry()
    text = prefix + unit
    numbers = np.concatenate(
        [np.round(np.random.default_rng(3).uniform(0, 1e4, 300), 3), [0.1, 0.3, 63, 2155, 6.4]]
    )
    for x in numbers:
        got = units.to_si(f"{float(x)!r} {text}", unit)
        ref = float(ureg.Quantity(float(x), ureg.parse_units(text)).to(unit).magnitude)
        assert got == ref, (x, text)


def test_other_units_go_through_pint():
    assert units.to_si("20 L/min", "m^3/s") == pytest.approx(20e-3 / 60)
    assert units.to_si("1440 rpm", "rad/s") == pytest.approx(1440 * 2 * np.pi / 60)
    assert units.to_si("63 cm", "m") == pytest.approx(0.63)
    assert units.to_si("159 kg", "kg") == 159.0 and units.to_si("2 g", "kg") == 0.002
    with pytest.raises(ValueError, match="wrong unit"):
        units.to_si("6 MN", "Pa")
    with pytest.raises(ValueError, match="unknown unit"):
        units.to_si("5 mkg", "kg")  # as pint: no prefix on a prefixed unit
