"""Controllers (discrete PID, BP-neural-network PID), closed-loop simulation, step metrics.

Modules: :mod:`~hydrocli.control.pid` (Eq. 19 PID, ZOH loop simulation),
:mod:`~hydrocli.control.bppid` (Eq. 16-24 network), :mod:`~hydrocli.control.metrics`
(step metrics), :mod:`~hydrocli.control.design` (optimised PID, margins),
:mod:`~hydrocli.control.reference` (the closed loop integrated by general ODE solvers),
:mod:`~hydrocli.control.store` (controllers to and from datasets:
``load_controllers(artefact) -> {name: PID | BPPID}``, pure functions over the arrays).
"""

__all__ = ["TRUNCATE"]

#: Normal Monte Carlo draws are truncated at this many standard deviations (keeps parameters
#: positive); here so that the tune stage's manifest keys can check spreads against it.
TRUNCATE = 3.0
