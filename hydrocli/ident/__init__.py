"""System identification: model structures, fast ZOH simulation, preprocessing, estimators
(state-variable-filter least squares and output-error nonlinear least squares), fit % and
residual analysis.
"""

# The experiment-design rules of :mod:`hydrocli.ident.design`, here so that the datagen stage's
# manifest keys can state them without loading the estimators.
__all__ = ["RECORD_FACTOR", "NYQUIST_FACTOR"]

#: Record length in slowest time constants (a step settles to < 1e-4 in 10 tau; the
#: estimation half of the record still spans 5 tau).
RECORD_FACTOR = 10.0
#: Nyquist frequency over the loop crossover.
NYQUIST_FACTOR = 5.0
