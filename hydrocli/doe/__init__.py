"""Design of experiments: standard orthogonal arrays, range analysis (K, k, R) and ANOVA.

The names below load their module on first use (:mod:`hydrocli.doe.analysis` needs scipy), so
that validating an orthogonal stage's design needs only :mod:`hydrocli.doe.arrays`.
"""

from __future__ import annotations

import importlib
from typing import Any

from hydrocli.doe.analysis import Anova, RangeAnalysis, anova, range_analysis
from hydrocli.doe.arrays import (
    Array,
    assign,
    catalogue,
    get,
    is_orthogonal,
    names,
    smallest_fitting,
)

_HOME = {
    "Anova": "analysis",
    "RangeAnalysis": "analysis",
    "anova": "analysis",
    "range_analysis": "analysis",
    "Array": "arrays",
    "assign": "arrays",
    "catalogue": "arrays",
    "get": "arrays",
    "is_orthogonal": "arrays",
    "names": "arrays",
    "smallest_fitting": "arrays",
}

__all__ = [
    "Anova",
    "Array",
    "RangeAnalysis",
    "anova",
    "assign",
    "catalogue",
    "get",
    "is_orthogonal",
    "names",
    "range_analysis",
    "smallest_fitting",
]


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(f"hydrocli.doe.{_HOME[name]}"), name)
    raise AttributeError(f"module 'hydrocli.doe' has no attribute {name!r}")
