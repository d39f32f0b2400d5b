"""``identify``: fit the cylinder's transfer function G(s) to the datagen record; honest fit %.

What is identified.  The structured TF of Eq. 13 with a few free parameters.  The tuning stage
needs the *plant*, from the controller
output u [V] to the force-sensor voltage y = K_fF F [V], so that is the model fitted here --
with the parameters named in the manifest (``parameters:``, which wins) or else those the
orthogonal stage selected (``results["selected"]`` of its artefact), the rest fixed at the
linearisation of the manifest's bench (``from_physical(from_bench(bench))``).  An orthogonal
selection is completed with a parameter that moves the static gain (``gain_parameter``) and
with the slow pole ``omega_r`` (``slow_pole``) where it lacks them; two free parameters the
data cannot tell apart (correlation above ``checks.max_parameter_correlation``) lose the
later-listed one to its nominal value (``confounded``).  A plain TF of given orders is fitted
alongside for comparison.

Estimators: (a) SVF equation-error least squares (:mod:`hydrocli.ident.svf`), then (b) the
output-error fit on the exact ZOH simulation (:mod:`hydrocli.ident.oe`) started from (a) (or
from the nominal values when (a) is not physical, or when ``start: nominal``).  Both are
reported with standard errors, 95 % intervals, iterations, cost and convergence.

Two passes: *raw* (the whole record, no preprocessing) and
*preprocessed* (estimation/validation windows, offset, filter, decimation as in the manifest).
Fit % is reported for every model, window and initial-condition convention (zero, carried over
from the record start, estimated); they differ a lot on a slow plant.  The artefact's
``model/num`` and ``model/den`` are the preprocessed output-error model (or, if it did not
converge, the SVF model, with a warning -- an error under ``require_convergence``).

The record is judged by its data (:mod:`.data_checks`): the validated band ends where input and
output stop being coherent; residual whiteness, the input's independence of the residuals and
the model against the data's own estimate at the loop crossover are checks; a closed-loop
record (declared, a command column, or detected) identified directly is a failed check naming
its static-gain bias and the remedy.
"""

__all__: list[str] = []
