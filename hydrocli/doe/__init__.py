"""Design of experiments: standard orthogonal arrays, range analysis (K, k, R) and ANOVA."""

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
