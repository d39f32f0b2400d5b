"""System identification: model structures, fast ZOH simulation, preprocessing, estimators
(state-variable-filter least squares and output-error nonlinear least squares), fit % and
residual analysis.
"""

__all__ = []
