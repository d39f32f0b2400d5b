"""hydrocli.outputs.check: the one shape every stage's checks take."""

import math

import pytest

from hydrocli.outputs import check, checks_failed


def test_check_passes_and_fails_on_both_sides():
    ok = check("fit", 80.0, 60.0, "%", ">=", "fit 80 % >= 60 %")
    bad = check("overshoot", 25.0, 20.0, "%", "<=")
    assert ok["passed"] and ok["margin"] == 20.0 and ok["message"] == "fit 80 % >= 60 %"
    assert not bad["passed"] and bad["margin"] == -5.0
    assert checks_failed([ok, bad]) == ["overshoot"]


def test_non_finite_value_fails_and_is_json_safe():
    c = check("gain", math.nan, 1.5, "", "<=")
    assert not c["passed"] and c["value"] is None and c["margin"] is None


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="kind"):
        check("x", 1.0, 2.0, "", "<")
