"""Orthogonal test: which model parameters move the closed-loop response most -- checked.

Each factor is a parameter of the linear model (:data:`hydrocli.plant.params.PARAMETERS`) with
a list of levels: multipliers of the bench's nominal value (``scale: [0.7, 0.9, 1.1, 1.3]``,
the default) or absolute values with units (``levels: ["214 rad/s", ...]``).  The nominal
model is the bench's physics linearised into Eq. 12 with the spool lag when the valve has one,
and is checked against the nonlinear plant on a small closed-loop step.  Every run's closed
loop is checked (its poles) before it is simulated: unstable runs are refused or the spread of
the ``scale`` factors is shrunk until every run is stable (``on_unstable``), so no run is
dropped.  Every row of the array is one model; its step response with the manifest's PID gives
overshoot, rise time, settling time (2 %), peak and IAE.  The range analysis (K, k, R) and
ANOVA rank the factors; the ranking is repeated under the other factor-to-column assignments
of the array and set beside the local sensitivities d response / d ln p at nominal.  When no R
stands out of the response's spread, or the selection is not robust, the stage concludes "no
conclusion" and ``results["selected"]`` (what identify reads) is a stated fallback.

With ``--from-table runs.csv`` the same analysis runs on a table of levels (or values) and
measured responses instead of simulations (:func:`analyse_table`).

The stage's figures are in :mod:`.figures`, its summary in :mod:`.summary`.
"""

__all__: list[str] = []
