"""Controllers, their closed loops and their design.

:mod:`~hydrocli.control.pid` (Eq. 19) and :mod:`~hydrocli.control.bppid` (Eq. 16-24) are the
readable controllers; :mod:`~hydrocli.control.closed_loop` closes them around a sampled plant,
:mod:`~hydrocli.control.kernels` does the same in numba; :mod:`~hydrocli.control.metrics`
measures steps; :mod:`~hydrocli.control.design` (optimised PID, margins, compiled parts in
:mod:`~hydrocli.control.design_kernels`) and :mod:`~hydrocli.control.margin_design` design
them; :mod:`~hydrocli.control.robustness` draws plants around a model;
:mod:`~hydrocli.control.reference` integrates the loop with general ODE solvers;
:mod:`~hydrocli.control.store` stores controllers as datasets.
"""

__all__ = ["TRUNCATE"]

#: Normal Monte Carlo draws are truncated at this many standard deviations (keeps parameters
#: positive); here so that the tune stage's manifest keys can check spreads against it.
TRUNCATE = 3.0
