"""System identification: model structures, fast ZOH simulation, preprocessing, estimators
(state-variable-filter least squares and output-error nonlinear least squares), fit % and
residual analysis.
"""

# The experiment-design rules of :mod:`hydrocli.ident.design`, here so that the datagen stage's
# manifest keys can state them without loading the estimators.
__all__ = [
    "RECORD_FACTOR",
    "NYQUIST_FACTOR",
    "RESONANCE_FACTOR",
    "MIN_RECORD_SAMPLES",
    "MIN_WINDOW_SAMPLES",
]

#: Record length in slowest time constants (a step settles to < 1e-4 in 10 tau; the
#: estimation half of the record still spans 5 tau).
RECORD_FACTOR = 10.0
#: Nyquist frequency over the loop crossover.
NYQUIST_FACTOR = 5.0
#: Nyquist frequency over the hydraulic resonance (the fastest lightly damped pole pair of the
#: linearisation): the resonance, and the loop's gain margin near it, lie inside the data.
RESONANCE_FACTOR = 2.0
#: Fewest samples in a derived record: its estimation half (1000 samples) leaves the state
#: variable filter's transient and the least squares a well-determined problem.
MIN_RECORD_SAMPLES = 2000
#: Fewest samples in an estimation window identify accepts (a shorter one is a design failure
#: of the record, named, not a least-squares problem left under-determined).
MIN_WINDOW_SAMPLES = 100
