"""Design of experiments: standard orthogonal arrays (:mod:`~hydrocli.doe.levels`,
:mod:`~hydrocli.doe.arrays`), range analysis (K, k, R) and ANOVA (:mod:`~hydrocli.doe.analysis`),
the closed-loop responses of a design's runs and their robustness to column assignment."""

__all__: list[str] = []
